#include "io/metadata.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace hn::io {

[[noreturn]] void bad_metadata(const std::string& key, const std::string& value, const std::string& why) {
    throw std::runtime_error("checkpoint: metadata " + quote(key) + " = " + quote(value) + " " + why);
}

std::string format_double(double v) {
    std::ostringstream os;
    os.precision(17);
    os << v;
    return os.str();
}

const std::string& meta_string(const Metadata& m, const std::string& key) {
    auto it = m.find(key);
    if (it == m.end()) throw std::runtime_error("checkpoint: metadata has no '" + key + "'");
    return it->second;
}

long long meta_int(const Metadata& m, const std::string& key, long long lo, long long hi) {
    const std::string& v = meta_string(m, key);
    long long x = 0;
    if (!parse_long(v, x)) bad_metadata(key, v, "is not a whole number");
    if (x < lo || x > hi) bad_metadata(key, v, "is outside " + std::to_string(lo) + " .. " + std::to_string(hi));
    return x;
}

long long meta_int(const Metadata& m, const std::string& key, long long lo, long long hi, long long dflt) {
    return m.count(key) ? meta_int(m, key, lo, hi) : dflt;
}

uint64_t meta_u64(const Metadata& m, const std::string& key) {
    const std::string& v = meta_string(m, key);
    uint64_t x = 0;
    if (!parse_u64(v, x)) bad_metadata(key, v, "is not a whole number from 0 to 18446744073709551615");
    return x;
}

double meta_double(const Metadata& m, const std::string& key, double lo, double hi) {
    const std::string& v = meta_string(m, key);
    double x = 0;
    if (!parse_number(v, x)) bad_metadata(key, v, "is not a number");
    if (!std::isfinite(x)) bad_metadata(key, v, "is not finite");
    if (!(x >= lo && x <= hi)) {
        std::ostringstream os;
        os << "is outside " << lo << " .. " << hi;
        bad_metadata(key, v, os.str());
    }
    return x;
}

double meta_double(const Metadata& m, const std::string& key, double lo, double hi, double dflt) {
    return m.count(key) ? meta_double(m, key, lo, hi) : dflt;
}

std::string metadata_lines(const Metadata& m) {
    std::string out;
    for (const auto& [k, v] : m) out += k + "\t" + v + "\n";
    return out;
}

void read_metadata_lines(const std::string& text, Metadata& into) {
    size_t at = 0;
    while (at < text.size()) {
        size_t end = text.find('\n', at);
        if (end == std::string::npos) end = text.size();
        const size_t tab = text.find('\t', at);
        if (tab < end) into[text.substr(at, tab - at)] = text.substr(tab + 1, end - tab - 1);
        at = end + 1;
    }
}

}  // namespace hn::io
