// The Debian archive reader of examples/debian_sections: the control format and its graph.
#include "examples/debian_archive.h"
#include "io/file.h"

#include <catch2/catch.hpp>

#include <algorithm>

using namespace hn;

namespace {
// The edges of relation `name` as (source name, destination name) pairs, package ids mapped to names.
std::vector<std::pair<std::string, std::string>> edges(const debian::Archive& a, const std::string& rel) {
    const graph::Schema& s = a.graph.schema();
    const int r = s.edge_type("package", rel, "package");
    std::vector<std::pair<std::string, std::string>> out;
    const graph::Relation& R = a.graph.relation(r);
    for (int e = 0; e < R.num_edges(); ++e) out.emplace_back(a.packages[size_t(R.src[size_t(e)])], a.packages[size_t(R.dst[size_t(e)])]);
    std::sort(out.begin(), out.end());
    return out;
}
}  // namespace

TEST_CASE("Debian archive: dependencies, alternatives, qualifiers, continuations, missing fields", "[debian]") {
    const std::string text =
        "Package: app\n"
        "Maintainer: Team A <a@x.org>\n"
        "Depends: libfoo (>= 1.2), libbar:any | libbaz [amd64], virtual-thing, app\n"
        "Recommends: doc-pkg <!nocheck>\n"
        "Tag: role::program,\n"
        " use::editing\n"
        "Section: editors\n"
        "Installed-Size: 100\n"
        "Priority: optional\n"
        "\n"
        "Package: libfoo\n"
        "Maintainer: Team A <a@x.org>\n"
        "Section: libs\n"
        "\n"
        "Package: libbar\n"
        "Section: libs\n"
        "\n"
        "Package: libbaz\n"
        "\n"
        "Package: doc-pkg\n"
        "Suggests: app\n"
        "Tag: role::documentation\n"
        "Section: doc\n"
        "\n"
        "Package: libfoo\n"  // a second version of a known name: skipped
        "Section: oldlibs\n";
    const debian::Archive a = debian::parse_archive(text);
    REQUIRE(a.packages == std::vector<std::string>{"app", "libfoo", "libbar", "libbaz", "doc-pkg"});
    using E = std::vector<std::pair<std::string, std::string>>;
    REQUIRE(edges(a, "depends") == E{{"app", "libbar"}, {"app", "libbaz"}, {"app", "libfoo"}});  // no self loop
    REQUIRE(edges(a, "depended_by") == E{{"libbar", "app"}, {"libbaz", "app"}, {"libfoo", "app"}});
    REQUIRE(edges(a, "recommends") == E{{"app", "doc-pkg"}});
    REQUIRE(edges(a, "suggests") == E{{"doc-pkg", "app"}});
    REQUIRE(a.skipped_dependencies == 1);  // virtual-thing
    REQUIRE(a.maintainers == 1);
    REQUIRE(a.graph.num_edges(a.graph.schema().edge_type("package", "maintained_by", "maintainer")) == 2);
    REQUIRE(a.tags == 3);  // role::program, use::editing (a continuation line), role::documentation
    REQUIRE(a.sections == std::vector<std::string>{"editors", "libs", "doc"});
    REQUIRE(a.section == std::vector<int>{0, 1, 1, -1, 2});  // libbaz has no Section
    REQUIRE(a.package_x.rows() == 5);
    REQUIRE(a.package_x(0, debian::kNameBuckets) == Approx(std::log1p(100.0) / 10.0));
    REQUIRE(a.package_x(0, debian::kNameBuckets + 1 + 3) == 1.0f);      // optional
    REQUIRE(a.package_x(1, debian::kNameBuckets) == 0.0f);             // no Installed-Size
    REQUIRE(a.package_x.row(0).head(debian::kNameBuckets).sum() == Approx(1.0));  // trigram shares
    for (int r = 0; r < a.graph.schema().num_edge_types(); ++r) REQUIRE(a.graph.relation(r).given_sorted);
}

TEST_CASE("Debian archive: text that is not the control format is refused naming the line", "[debian][errors]") {
    REQUIRE_THROWS_WITH(debian::parse_archive(" continued\n"), "archive line 1: a continuation line before any field");
    REQUIRE_THROWS_WITH(debian::parse_archive("Package: a\nno colon here\n"),
                        "archive line 2: 'no colon here' is not a 'Field: value' line");
    REQUIRE(debian::parse_archive("").packages.empty());
}

TEST_CASE("Debian archive: the committed sample of apt-cache dumpavail reads into a connected graph", "[debian]") {
    const debian::Archive a = debian::parse_archive(io::read_file(std::string(HETNET_SOURCE_DIR) + "/examples/data/dumpavail_sample.txt"));
    REQUIRE(a.packages.size() == 356);
    REQUIRE(a.graph.num_edges(a.graph.schema().edge_type("package", "depends", "package")) > 300);
    REQUIRE(a.sections.size() > 5);
    REQUIRE(a.maintainers > 50);
}
