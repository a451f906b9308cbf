#include "examples/debian_archive.h"

#include "io/parse.h"

#include "io/file.h"

#include <malloc.h>
#include <omp.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstdint>
#include <map>
#include <stdexcept>
#include <string_view>
#include <unordered_map>

namespace debian {
namespace {

std::string_view trim(std::string_view s) {
    while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
    while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
    return s;
}

// One stanza's fields (name -> value, continuation lines joined with a space).
using Stanza = std::map<std::string, std::string, std::less<>>;

// The stanzas of the control-format text, in order.
std::vector<Stanza> split_stanzas(const std::string& text) {
    std::vector<Stanza> out;
    Stanza cur;
    std::string last;  // the field the next continuation line extends
    size_t pos = 0;
    int line_no = 0;
    while (pos <= text.size()) {
        size_t end = text.find('\n', pos);
        if (end == std::string::npos) end = text.size();
        std::string_view line(text.data() + pos, end - pos);
        pos = end + 1;
        ++line_no;
        if (trim(line).empty()) {
            if (!cur.empty()) out.push_back(std::move(cur));
            cur.clear();
            last.clear();
            if (end == text.size()) break;
            continue;
        }
        if (line[0] == ' ' || line[0] == '\t') {
            if (last.empty())
                throw std::runtime_error("archive line " + std::to_string(line_no) + ": a continuation line before any field");
            cur[last] += " ";
            cur[last] += trim(line);
        } else {
            const size_t colon = line.find(':');
            if (colon == std::string_view::npos || colon == 0)
                throw std::runtime_error("archive line " + std::to_string(line_no) + ": '" +
                                         std::string(line.substr(0, 40)) + "' is not a 'Field: value' line");
            last = std::string(line.substr(0, colon));
            cur[last] = std::string(trim(line.substr(colon + 1)));
        }
        if (end == text.size()) break;
    }
    if (!cur.empty()) out.push_back(std::move(cur));
    return out;
}

// The non-empty items of `field` between any of the characters in `seps`, trimmed, each cut
// at the first character of `cut_at` (none: kept whole).
std::vector<std::string> split(std::string_view field, const char* seps, const char* cut_at = "") {
    std::vector<std::string> out;
    size_t i = 0;
    while (i <= field.size()) {
        size_t j = field.find_first_of(seps, i);
        if (j == std::string_view::npos) j = field.size();
        std::string_view item = trim(field.substr(i, j - i));
        const size_t cut = *cut_at ? item.find_first_of(cut_at) : std::string_view::npos;
        if (cut != std::string_view::npos) item = item.substr(0, cut);
        if (!item.empty()) out.emplace_back(item);
        i = j + 1;
    }
    return out;
}

// "a (>= 1) | b:any [amd64], c <!nocheck>" -> {a, b, c}
std::vector<std::string> dependency_names(std::string_view field) { return split(field, ",|", " (:[<\t"); }

std::string_view field_of(const Stanza& s, const char* name) {
    auto it = s.find(name);
    return it == s.end() ? std::string_view() : std::string_view(it->second);
}

// FNV-1a of a trigram, for the name-feature buckets.
uint32_t hash3(std::string_view s) {
    uint32_t h = 2166136261u;
    for (char c : s) h = (h ^ static_cast<unsigned char>(c)) * 16777619u;
    return h;
}

}  // namespace

Archive parse_archive(const std::string& text) {
    const std::vector<Stanza> stanzas = split_stanzas(text);
    Archive a;
    std::unordered_map<std::string, int> pkg_id, maint_id, tag_id, section_id;
    std::vector<const Stanza*> chosen;
    for (const Stanza& s : stanzas) {
        const std::string name(trim(field_of(s, "Package")));
        if (name.empty() || pkg_id.count(name)) continue;  // no name, or a second version of a known one
        pkg_id[name] = static_cast<int>(a.packages.size());
        a.packages.push_back(name);
        chosen.push_back(&s);
    }
    const int P = static_cast<int>(a.packages.size());
    auto schema = std::make_shared<hn::graph::Schema>();
    schema->add_node_type("package");
    schema->add_node_type("maintainer");
    schema->add_node_type("tag");
    const int depends = schema->add_edge_type("package", "depends", "package");
    const int recommends = schema->add_edge_type("package", "recommends", "package");
    const int suggests = schema->add_edge_type("package", "suggests", "package");
    const int depended_by = schema->add_edge_type("package", "depended_by", "package");
    const int recommended_by = schema->add_edge_type("package", "recommended_by", "package");
    const int suggested_by = schema->add_edge_type("package", "suggested_by", "package");
    const int maintained_by = schema->add_edge_type("package", "maintained_by", "maintainer");
    const int maintains = schema->add_edge_type("maintainer", "maintains", "package");
    const int tagged = schema->add_edge_type("package", "tagged", "tag");
    const int tags = schema->add_edge_type("tag", "tags", "package");
    std::vector<hn::graph::EdgeList> e(static_cast<size_t>(schema->num_edge_types()));
    for (int r = 0; r < schema->num_edge_types(); ++r) e[size_t(r)].edge_type = r;
    auto link = [&](int r, int rev, int u, int v) {
        e[size_t(r)].src.push_back(u);
        e[size_t(r)].dst.push_back(v);
        e[size_t(rev)].src.push_back(v);
        e[size_t(rev)].dst.push_back(u);
    };
    a.package_x = hn::Matf::Zero(P, kFeatures);
    a.section.assign(size_t(P), -1);
    const std::vector<std::string> priorities = {"required", "important", "standard", "optional", "extra"};
    for (int p = 0; p < P; ++p) {
        const Stanza& s = *chosen[size_t(p)];
        for (auto [field, r, rev] : {std::tuple{"Depends", depends, depended_by}, {"Pre-Depends", depends, depended_by},
                                     {"Recommends", recommends, recommended_by}, {"Suggests", suggests, suggested_by}})
            for (const std::string& dep : dependency_names(field_of(s, field))) {
                auto it = pkg_id.find(dep);
                if (it == pkg_id.end()) {
                    ++a.skipped_dependencies;
                    continue;
                }
                if (it->second != p) link(r, rev, p, it->second);
            }
        const std::string maint(trim(field_of(s, "Maintainer")));
        if (!maint.empty()) {
            auto [it, fresh] = maint_id.try_emplace(maint, static_cast<int>(maint_id.size()));
            link(maintained_by, maintains, p, it->second);
        }
        for (const std::string& t : split(field_of(s, "Tag"), ",")) {
            auto [it, fresh] = tag_id.try_emplace(t, static_cast<int>(tag_id.size()));
            link(tagged, tags, p, it->second);
        }
        const std::string sec(trim(field_of(s, "Section")));
        if (!sec.empty()) {
            auto [it, fresh] = section_id.try_emplace(sec, static_cast<int>(a.sections.size()));
            if (fresh) a.sections.push_back(sec);
            a.section[size_t(p)] = it->second;
        }
        // features: name trigrams, size, priority
        const std::string padded = "^" + a.packages[size_t(p)] + "$";
        const int n3 = static_cast<int>(padded.size()) - 2;
        for (int i = 0; i < n3; ++i)
            a.package_x(p, int(hash3(std::string_view(padded).substr(size_t(i), 3)) % kNameBuckets)) += 1.0f / float(n3);
        const std::string size(trim(field_of(s, "Installed-Size")));
        double kib = 0;
        if (!hn::io::parse_finite(size, kib) || kib < 0) kib = 0;  // missing, malformed, "inf" or negative: unknown
        a.package_x(p, kNameBuckets) = float(std::log1p(std::max(0.0, kib)) / 10.0);
        const std::string prio(trim(field_of(s, "Priority")));
        for (size_t k = 0; k < priorities.size(); ++k)
            if (prio == priorities[k]) a.package_x(p, kNameBuckets + 1 + int(k)) = 1.0f;
    }
    a.maintainers = static_cast<int>(maint_id.size());
    a.tags = static_cast<int>(tag_id.size());
    for (hn::graph::EdgeList& el : e) hn::graph::sort_by_destination(el);  // the internal order: no permutations
    a.graph = hn::graph::HeteroGraph(schema, {P, a.maintainers, a.tags}, std::move(e));
    return a;
}

Archive start_example(const char* program, const std::string& path, int threads) {
    omp_set_num_threads(threads);
    mallopt(M_TRIM_THRESHOLD, 1 << 30);
    mallopt(M_MMAP_THRESHOLD, 1 << 30);
    try {
        return parse_archive(hn::io::read_file(path));
    } catch (const std::exception& e) {
        std::fprintf(stderr, "%s: %s\n", program, hn::io::printable(e.what(), 2000).c_str());
        std::exit(1);
    }
}

}  // namespace debian
