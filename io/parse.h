// io/parse.h — the one reader of numbers, and the one way a message quotes its input, for
// the command line, checkpoints, config files, start files and the run directory's CSVs.
//
// A number is the whole string or nothing: no leading space, no trailing junk, no embedded
// NUL byte ("0.001\0junk" is not 0.001), no overflow; a double must be finite.
//   double lr;  if (!io::parse_finite(v, lr)) throw ...("--lr: " + io::quote(v) + " is not a number");
// quote(v) is 'v' cut to `max` characters (then "...") with control and non-ASCII bytes shown
// as \xNN, so a 100 KB cell or a terminal escape sequence never reaches the terminal whole.
#pragma once

#include <cstdint>
#include <string>

namespace hn::io {

bool parse_long(const std::string& s, long long& out);  // decimal, an optional '-'
bool parse_u64(const std::string& s, uint64_t& out);    // decimal digits only: 0 .. 2^64-1
bool parse_number(const std::string& s, double& out);   // strtod's decimal syntax, inf and nan included (no hexadecimal)
bool parse_finite(const std::string& s, double& out);   // the same, finite only

std::string quote(const std::string& v, size_t max = 40);
// The same without the quotes, for a path a message shows in full (up to `max` characters).
std::string printable(const std::string& v, size_t max = 1024);

}  // namespace hn::io
