// io/metadata.h — typed reads of a checkpoint's string metadata.
//
// Each read parses the whole string (no "5x" read as 5, no "1e3" read as 1),
// checks the allowed range and names the key in its error:
//   checkpoint: metadata 'batch' = '5x' is not a whole number
//   checkpoint: metadata 'head_dim' = 100000 is outside 1 .. 1024
#pragma once

#include "io/enum_names.h"
#include "io/parse.h"  // parse_u64, parse_long, parse_finite, quote

#include <cstdint>
#include <map>
#include <string>

namespace hn::io {

using Metadata = std::map<std::string, std::string>;

// The value of `key`; throws std::runtime_error when it is missing.
const std::string& meta_string(const Metadata& m, const std::string& key);
// Whole-string integer in [lo, hi]. With a default, a missing key reads as it.
long long meta_int(const Metadata& m, const std::string& key, long long lo, long long hi);
long long meta_int(const Metadata& m, const std::string& key, long long lo, long long hi, long long dflt);
uint64_t meta_u64(const Metadata& m, const std::string& key);
// Whole-string finite number in [lo, hi].
double meta_double(const Metadata& m, const std::string& key, double lo, double hi);
double meta_double(const Metadata& m, const std::string& key, double lo, double hi, double dflt);

// Metadata as "KEY<TAB>VALUE" lines (keys without tabs, values without newlines) and
// back: how processes of one job send each other a configuration or their part of a
// checkpoint's metadata. Reading adds to `into`; a line without a tab is skipped.
std::string metadata_lines(const Metadata& m);
void read_metadata_lines(const std::string& text, Metadata& into);

// Throws "checkpoint: metadata 'KEY' = 'VALUE' WHY".
[[noreturn]] void bad_metadata(const std::string& key, const std::string& value, const std::string& why);

// One of the enum's names (no fallback: an unknown one is refused with the known ones).
// With a default, a missing key reads as it.
template <class E, size_t N>
E meta_enum(const Metadata& m, const std::string& key, const EnumNames<E, N>& names) {
    const std::string& v = meta_string(m, key);
    if (const E* e = names.find(v)) return *e;
    bad_metadata(key, v, "is not a known " + std::string(names.what) + " (known: " + names.list() + ")");
}
template <class E, size_t N>
E meta_enum(const Metadata& m, const std::string& key, const EnumNames<E, N>& names, E dflt) {
    return m.count(key) ? meta_enum(m, key, names) : dflt;
}

// The one way numbers are written into metadata: 17 significant digits, so a
// double reads back exactly.
std::string format_double(double v);

}  // namespace hn::io
