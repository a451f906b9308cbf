// JSON writing, atomic files and SVG charts.
#include "env/grid_world.h"
#include "io/file.h"
#include "io/json.h"
#include "io/metadata.h"
#include "io/svg.h"
#include "rl/train/trainer.h"
#include "rl/policy/model.h"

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

namespace {
template <class E, size_t N>
void require_round_trip(const EnumNames<E, N>& t) {
    INFO(t.what);
    for (const auto& e : t.entries) REQUIRE(t.parse(t.name(e.value)) == e.value);
    REQUIRE(t.map().size() == N);  // the names are distinct
}
}  // namespace

TEST_CASE("every enum has one name table: each value named once, names read back, unknown names refused", "[io][enum]") {
    require_round_trip(hn::env::kRewardNames);
    require_round_trip(hn::rl::kCriticNames);
    require_round_trip(hn::rl::kModelNames);
    require_round_trip(hn::rl::kOptimizerNames);
    require_round_trip(hn::rl::kRolloutNames);
    REQUIRE(std::string(hn::rl::to_string(hn::rl::CriticKind::per_class)) == "per-class");
    REQUIRE_THROWS_WITH(hn::rl::kOptimizerNames.parse("Adam"), "unknown optimizer 'Adam' (known: adam or rmsprop)");
    REQUIRE_THROWS_WITH(hn::env::kRewardNames.parse(""), "unknown reward '' (known: mixed, cooperative or competitive)");
}

TEST_CASE("metadata numbers are written with 17 digits and read back exactly", "[io][metadata]") {
    for (double v : {0.1, 1e-4, -1.0, 0.95, 1.0 / 3.0, 123456.789e10}) {
        const Metadata m = {{"x", format_double(v)}};
        REQUIRE(meta_double(m, "x", -1e300, 1e300) == v);
    }
    REQUIRE(format_double(-1.0) == "-1");
}

TEST_CASE("numbers are read whole: an embedded NUL, trailing junk, a leading space or overflow is refused", "[io][parse]") {
    using namespace std::string_literals;
    double d = 0;
    long long l = 0;
    uint64_t u = 0;
    REQUIRE(parse_finite("0.001", d));
    REQUIRE(d == 0.001);
    REQUIRE(parse_long("-42", l));
    REQUIRE(l == -42);
    for (const std::string& bad : {"0.001\0junk"s, "0.001junk"s, " 1"s, ""s, "1 "s, "nan"s, "inf"s, "1e999"s, "0x10"s, "0X1p3"s})
        REQUIRE_FALSE(parse_finite(bad, d));
    REQUIRE_FALSE(parse_number("0x10", d));  // decimal only (strtod would read 16)
    REQUIRE(parse_number("nan", d));         // a log's NaN loss is a number to read back
    for (const std::string& bad : {"5\0"s, "5x"s, " 5"s, "99999999999999999999"s, "1.0"s}) REQUIRE_FALSE(parse_long(bad, l));
    REQUIRE_FALSE(parse_u64("-1", u));
    REQUIRE_FALSE(parse_u64("1\0"s, u));
    // in a checkpoint's metadata, every numeric key alike
    const Metadata m = {{"lr", "0.001\0junk"s}, {"batch", "32\0"s}, {"bad", "\x1b[31m"s}};
    REQUIRE_THROWS_WITH(meta_double(m, "lr", 0, 1), "checkpoint: metadata 'lr' = '0.001\\x00junk' is not a number");
    REQUIRE_THROWS_WITH(meta_int(m, "batch", 1, 100), "checkpoint: metadata 'batch' = '32\\x00' is not a whole number");
    // a message quotes its input escaped and cut short
    REQUIRE_THROWS_WITH(meta_int(m, "bad", 1, 2), "checkpoint: metadata 'bad' = '\\x1b[31m' is not a whole number");
    REQUIRE(quote(std::string(100000, 'x')).size() == 40 + 5);
}
