// JSON writing, atomic files and SVG charts.
#include "io/file.h"
#include "io/json.h"
#include "io/svg.h"

#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>

using namespace hn::io;

TEST_CASE("JSON: strings are escaped, non-finite numbers become null, order is kept", "[io]") {
    JsonObject o;
    o.add("b", "say \"hi\"\n").add("a", 1.5).add("nan", std::nan("")).add("ok", true);
    REQUIRE(o.str(0) == "{\"b\": \"say \\\"hi\\\"\\n\",\"a\": 1.5,\"nan\": null,\"ok\": true}");
    REQUIRE(json_array({"1", "2"}, 0) == "[1,2]");
}

TEST_CASE("write_file_atomic replaces the file whole and leaves no temporary behind", "[io]") {
    const auto dir = std::filesystem::temp_directory_path() / "hetnet-test-atomic";
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    const std::string path = (dir / "f.txt").string();
    write_file_atomic(path, "first");
    write_file_atomic(path, "second");
    REQUIRE(read_file(path) == "second");
    REQUIRE(std::distance(std::filesystem::directory_iterator(dir), std::filesystem::directory_iterator()) == 1);
    REQUIRE_THROWS_WITH(write_file_atomic((dir / "no" / "such" / "dir.txt").string(), "x"),
                        Catch::Contains("cannot write"));
    std::filesystem::remove_all(dir);
}

TEST_CASE("an SVG line chart holds every series, escapes text and survives empty data", "[io]") {
    LineChart c{"a < b", "x", "y", {{"s1", {0, 1, 2}, {3, 1, 2}}, {"s2", {0, 1}, {NAN, 5}}}, {{"oracle", 1.0}}};
    const std::string svg = c.svg();
    REQUIRE(svg.rfind("<svg", 0) == 0);
    REQUIRE(svg.find("a &lt; b") != std::string::npos);
    REQUIRE(svg.find(">s1<") != std::string::npos);
    REQUIRE(svg.find(">s2<") != std::string::npos);
    REQUIRE(svg.find("oracle 1") != std::string::npos);
    LineChart empty{"none", "x", "y", {}, {}};
    REQUIRE(empty.svg().find("</svg>") != std::string::npos);
}
