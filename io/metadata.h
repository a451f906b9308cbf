// io/metadata.h — typed reads of a checkpoint's string metadata.
//
// Each read parses the whole string (no "5x" read as 5, no "1e3" read as 1),
// checks the allowed range and names the key in its error:
//   checkpoint: metadata 'batch' = '5x' is not a whole number
//   checkpoint: metadata 'head_dim' = 100000 is outside 1 .. 1024
#pragma once

#include <cstdint>
#include <map>
#include <string>

namespace hn::io {

using Metadata = std::map<std::string, std::string>;

// Whole-string decimal 0 .. 2^64-1 (digits only: no sign, space or exponent); false otherwise.
// The one reader of seeds, for the command line and for checkpoints alike.
bool parse_u64(const std::string& s, uint64_t& out);

// The value of `key`; throws std::runtime_error when it is missing.
const std::string& meta_string(const Metadata& m, const std::string& key);
// Whole-string integer in [lo, hi]. With a default, a missing key reads as it.
long long meta_int(const Metadata& m, const std::string& key, long long lo, long long hi);
long long meta_int(const Metadata& m, const std::string& key, long long lo, long long hi, long long dflt);
uint64_t meta_u64(const Metadata& m, const std::string& key);
// Whole-string finite number in [lo, hi].
double meta_double(const Metadata& m, const std::string& key, double lo, double hi);

}  // namespace hn::io
