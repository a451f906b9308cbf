#include "io/parse.h"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace hn::io {

namespace {
// No empty string, no leading space (strtod and strtoll would skip it), no NUL inside.
bool plain(const std::string& s) {
    return !s.empty() && !std::isspace(static_cast<unsigned char>(s[0])) && s.find('\0') == std::string::npos;
}
}  // namespace

bool parse_long(const std::string& s, long long& out) {
    if (!plain(s)) return false;
    char* end = nullptr;
    errno = 0;
    const long long x = std::strtoll(s.c_str(), &end, 10);
    if (end != s.c_str() + s.size() || errno == ERANGE) return false;
    out = x;
    return true;
}

bool parse_u64(const std::string& s, uint64_t& out) {
    if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos) return false;
    errno = 0;
    const unsigned long long x = std::strtoull(s.c_str(), nullptr, 10);
    if (errno == ERANGE) return false;
    out = x;
    return true;
}

bool parse_number(const std::string& s, double& out) {
    // decimal only: strtod also reads hexadecimal ("0x10" is 16), which no value here means
    if (!plain(s) || s.find_first_of("xX") != std::string::npos) return false;
    char* end = nullptr;
    const double x = std::strtod(s.c_str(), &end);
    if (end != s.c_str() + s.size()) return false;
    out = x;
    return true;
}

bool parse_finite(const std::string& s, double& out) {
    double x = 0;
    if (!parse_number(s, x) || !std::isfinite(x)) return false;
    out = x;
    return true;
}

std::string printable(const std::string& v, size_t max) {
    std::string out;
    size_t shown = 0;
    for (unsigned char ch : v) {
        if (shown == max) {
            out += "...";
            break;
        }
        if (ch >= 0x20 && ch < 0x7f) {
            out += char(ch);
        } else {
            char b[8];
            std::snprintf(b, sizeof b, "\\x%02x", ch);
            out += b;
        }
        ++shown;
    }
    return out;
}

std::string quote(const std::string& v, size_t max) { return "'" + printable(v, max) + "'"; }

}  // namespace hn::io
