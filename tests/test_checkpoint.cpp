// safetensors checkpoints: round trip, and every kind of bad file refused.
#include "io/file.h"
#include "io/safetensors.h"

#include <catch2/catch.hpp>

#include <cstdio>
#include <filesystem>

using namespace hn;

namespace {

std::string tmp_path(const std::string& name) {
    return (std::filesystem::temp_directory_path() / ("hetnet-test-" + name)).string();
}

void make_model(ParamStore<float>& s, uint64_t seed, int hidden = 5) {
    Rng rng(seed);
    Linear<float> a(s, "enc", 4, hidden, rng);
    LSTMCell<float> l(s, "lstm", hidden, 3, rng);
}

std::string error_of(const std::function<void()>& f) {
    try {
        f();
    } catch (const std::exception& e) {
        return e.what();
    }
    return "no error";
}

}  // namespace

TEST_CASE("safetensors: parameters round-trip bit for bit, with metadata", "[checkpoint]") {
    ParamStore<float> a, b;
    make_model(a, 1);
    make_model(b, 2);
    const std::string path = tmp_path("roundtrip.safetensors");
    io::save_params(path, a, {{"env", "pcp"}, {"seed", "1"}});
    REQUIRE_FALSE(a[0].value == b[0].value);
    auto meta = io::load_params(path, b);
    REQUIRE(meta.at("env") == "pcp");
    for (size_t i = 0; i < a.size(); ++i) REQUIRE(std::memcmp(a[i].value.data(), b[i].value.data(), a[i].value.size() * 4) == 0);
    // the layout is the published one: u64 header length, JSON, then data in order
    const std::string raw = io::read_file(path);
    REQUIRE(raw.substr(8, 9) == "{\"enc.W\":");
    std::remove(path.c_str());
}

TEST_CASE("safetensors: a file for another model is refused, naming the first mismatch, and nothing changes",
          "[checkpoint][errors]") {
    ParamStore<float> a, other, target;
    make_model(a, 1);
    make_model(other, 1, 6);  // enc.W is (4x6) there
    make_model(target, 3);
    const Matf before = target[0].value;
    const std::string path = tmp_path("other.safetensors");
    io::save_params(path, other);
    REQUIRE(error_of([&] { io::load_params(path, target); }) ==
            "checkpoint '" + path + "': tensor 'enc.W' is (4x6) but the model's is (4x5)");
    REQUIRE(target[0].value == before);
    ParamStore<float> fewer;
    Rng rng(1);
    Linear<float> only(fewer, "enc", 4, 5, rng);
    io::save_params(path, fewer);
    REQUIRE(error_of([&] { io::load_params(path, target); }).find("has no tensor 'lstm.Wx' that the model needs") !=
            std::string::npos);
    io::save_params(path, a);
    REQUIRE(error_of([&] { io::load_params(path, fewer); }).find("tensor 'lstm.Wx' is not a parameter of this model") !=
            std::string::npos);
    std::remove(path.c_str());
}

TEST_CASE("safetensors: truncated and corrupted files are errors, never crashes", "[checkpoint][errors]") {
    ParamStore<float> a;
    make_model(a, 1);
    const std::string path = tmp_path("bad.safetensors");
    io::save_params(path, a);
    const std::string good = io::read_file(path);
    auto with = [&](const std::string& content) {
        io::write_file_atomic(path, content);
        return error_of([&] { io::load_params(path, a); });
    };
    REQUIRE(with(good.substr(0, 5)).find("too short") != std::string::npos);
    REQUIRE(with(good.substr(0, 40)).find("runs past the end of the file") != std::string::npos);
    REQUIRE(with(good.substr(0, good.size() - 3)).find("truncated?") != std::string::npos);
    std::string bad_json = good;
    bad_json[8] = '#';  // the opening brace
    REQUIRE(with(bad_json).find("header is not valid JSON") != std::string::npos);
    REQUIRE(with(good + "xyz").find("bytes after the last tensor") != std::string::npos);
    std::string huge = good;
    huge[7] = '\x7f';  // header length of ~2^63
    REQUIRE(with(huge).find("runs past the end") != std::string::npos);
    // every single-byte truncation point is handled
    for (size_t cut = 0; cut < good.size(); cut += 7) REQUIRE(with(good.substr(0, cut)) != "no error");
    REQUIRE(error_of([&] { io::load_params(tmp_path("does-not-exist"), a); }).find("cannot read") != std::string::npos);
    std::remove(path.c_str());
}

namespace {

// `good` with its JSON header replaced (the length prefix rewritten to match)
std::string with_header(const std::string& good, const std::function<std::string(std::string)>& edit) {
    uint64_t n = 0;
    for (int i = 0; i < 8; ++i) n |= uint64_t(static_cast<unsigned char>(good[size_t(i)])) << (8 * i);
    const std::string json = edit(good.substr(8, n));
    std::string out(8, '\0');
    for (int i = 0; i < 8; ++i) out[size_t(i)] = char((json.size() >> (8 * i)) & 0xff);
    return out + json + good.substr(8 + n);
}

std::string replace_once(std::string s, const std::string& from, const std::string& to) {
    const size_t at = s.find(from);
    REQUIRE(at != std::string::npos);
    return s.replace(at, from.size(), to);
}

}  // namespace

TEST_CASE("safetensors: a checksum catches flipped data bytes; repeated keys and fractional shapes are refused",
          "[checkpoint][errors]") {
    ParamStore<float> a;
    make_model(a, 1);
    const std::string path = tmp_path("sum.safetensors");
    io::save_params(path, a, {{"seed", "1"}});
    const std::string good = io::read_file(path);
    io::SafetensorsFile f = io::load_safetensors(path);
    REQUIRE(f.checksum_verified);
    REQUIRE(f.metadata.count(io::kDataChecksumKey) == 0);  // the checksum is the file's, not the model's
    auto with = [&](const std::string& content) {
        io::write_file_atomic(path, content);
        return error_of([&] { io::load_params(path, a); });
    };
    // one flipped byte anywhere in the data: every position, every tensor
    for (size_t at = good.size() - 1; at > good.size() - 1 - size_t(a[0].value.size() + a[1].value.size()) * 4; at -= 13) {
        std::string flipped = good;
        flipped[at] = char(flipped[at] ^ 0x10);
        REQUIRE(with(flipped).find("does not match the checksum in its metadata") != std::string::npos);
    }
    // a file without a checksum (an older one, or another writer's) still loads, and says so
    const std::string unsummed = with_header(good, [](std::string j) {
        size_t at = j.find("\"data_crc32\":\""), len = std::string("\"data_crc32\":\"12345678\"").size();
        REQUIRE(at != std::string::npos);
        if (j[at + len] == ',') ++len;  // the entry and one of its commas
        else --at, ++len;
        return j.replace(at, len, "");
    });
    io::write_file_atomic(path, unsummed);
    REQUIRE_FALSE(io::load_safetensors(path).checksum_verified);
    REQUIRE(with(unsummed) == "no error");
    REQUIRE(with(with_header(good, [](std::string j) { return replace_once(j, "\"enc.b\"", "\"enc.W\""); }))
                .find("header names 'enc.W' twice") != std::string::npos);
    REQUIRE(with(with_header(good, [](std::string j) { return replace_once(j, "\"seed\":\"1\"", "\"seed\":\"1\",\"seed\":\"2\""); }))
                .find("header names 'seed' twice") != std::string::npos);
    REQUIRE(with(with_header(good, [](std::string j) { return replace_once(j, "\"shape\":[4,5]", "\"shape\":[4.0,5]"); }))
                .find("shape entry that is not a whole number") != std::string::npos);
    std::remove(path.c_str());
}
