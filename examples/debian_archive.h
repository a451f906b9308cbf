// examples/debian_archive.h — the Debian package archive as a heterogeneous graph.
//
// Every Debian machine has one: `apt-cache dumpavail` prints the metadata of
// every package the archive offers, in the Debian control format (stanzas of
// "Field: value" lines separated by blank lines; a line starting with a space
// continues the field above). This reads that text into
//
//   node types  package (one per distinct Package name; features below),
//               maintainer (one per distinct Maintainer field), tag (debtags, "role::program")
//   edge types  (package, depends, package)      p -> q when p Depends or Pre-Depends on q
//               (package, recommends, package), (package, suggests, package)
//               (package, maintained_by, maintainer), (package, tagged, tag)
//               and each reversed: depended_by, recommended_by, suggested_by, maintains, tags
//
// Dependencies keep only the package name: version constraints "(>= 1.2)",
// architecture qualifiers ":any" and restrictions "[amd64]" / "<!nocheck>" are
// dropped, and every alternative of "a | b" becomes an edge. A dependency on a
// name that is not a package of the archive (a virtual package) is skipped, as
// is a repeated stanza of a name already read. Missing fields are fine: no
// Section gives label -1, no Installed-Size gives 0.
//
// Package features (what a model sees besides the graph): the package name's
// character trigrams hashed into 128 buckets (counts / number of trigrams),
// log(1 + Installed-Size in KiB) / 10, and the Priority one-hot (required,
// important, standard, optional, extra). The label is the Section.
#pragma once

#include "autograd/tensor.h"
#include "graph/hetero_graph.h"

#include <string>
#include <vector>

namespace debian {

struct Archive {
    hn::graph::HeteroGraph graph;
    std::vector<std::string> packages;    // (P) package names, node ids of type package
    hn::Matf package_x;                   // (P, kFeatures)
    std::vector<int> section;             // (P) label, -1 when the stanza had no Section
    std::vector<std::string> sections;    // label names, by label id
    int maintainers = 0, tags = 0;        // node counts of the other two types
    long long skipped_dependencies = 0;   // on names that are not packages of the archive
};

inline constexpr int kNameBuckets = 128;
inline constexpr int kFeatures = kNameBuckets + 1 + 5;

// Parses the text of `apt-cache dumpavail`. Throws std::runtime_error naming
// the line for text that is not in the control format (a field line without
// "Field:", a continuation line before any field).
Archive parse_archive(const std::string& text);

// What both examples do first: run on `threads` OpenMP threads, keep freed memory in the
// process (a step's buffers change size from batch to batch, and fresh pages from the kernel
// cost a page fault each, as the hetnet programs know), and read the archive at `path`.
// A fault prints "program: what" to stderr and exits with status 1.
Archive start_example(const char* program, const std::string& path, int threads);

}  // namespace debian
