// cli/validators.h — CLI11 checks of option values that read the whole string with
// io/parse.h (CLI11's own Range lets NaN through, its unsigned reader takes "-1" as 2^64 - 1).
// Used by hetnet and by the example programs alike.
#pragma once

#include "io/parse.h"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <string>

namespace hn::cli {

inline std::string short_number(double x) {
    char b[32];
    std::snprintf(b, sizeof b, "%g", x);
    return b;
}

// A finite number in [lo, hi], or any finite number when lo > hi.
// Option errors in one line on stderr, "PROGRAM: what was wrong" (CLI11's default adds a second
// line pointing at --help), the input CLI11 quotes escaped and the line cut at 600 characters
// (a terminal escape or a 100 KB value is not echoed). Call before adding subcommands: they inherit it.
inline void one_line_errors(CLI::App& app, const std::string& program) {
    app.failure_message(
        [program](const CLI::App*, const CLI::Error& e) { return program + ": " + io::printable(e.what(), 600) + "\n"; });
}

// Every whole-number option of app and of its subcommands (CLI11's INT and UINT options)
// reads decimal digits only: CLI11's own reader takes "010" as 8 (octal), "0x10" as 16 and
// " 5" as 5. Call once every option is added, before parsing (config-file values pass the
// same checks).
inline void decimal_integers(CLI::App& app) {
    const CLI::Validator decimal(
        [](std::string& v) {
            const size_t digits = v.size() - (!v.empty() && v[0] == '-' ? 1 : 0);
            const std::string d = v.substr(v.size() - digits);
            if (d.empty() || d.find_first_not_of("0123456789") != std::string::npos || (d.size() > 1 && d[0] == '0'))
                return io::quote(v) + " is not a whole number in decimal digits (no leading zeros, sign or spaces)";
            return std::string();
        },
        "", "DECIMAL");
    for (CLI::Option* opt : app.get_options()) {
        const std::string type = opt->get_type_name();
        if (type.rfind("INT", 0) == 0 || type.rfind("UINT", 0) == 0) opt->check(decimal);
    }
    for (CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) decimal_integers(*sub);
}

inline CLI::Validator finite_in(double lo, double hi) {
    const std::string what = lo > hi ? "FINITE" : "[" + short_number(lo) + " - " + short_number(hi) + "]";
    return CLI::Validator(
        [lo, hi](std::string& v) {
            double x = 0;
            if (!io::parse_finite(v, x)) return io::quote(v) + " is not a finite number";
            if (lo <= hi && (x < lo || x > hi))
                return io::quote(v) + " is outside [" + short_number(lo) + ", " + short_number(hi) + "]";
            return std::string();
        },
        what, "FINITE");
}

inline CLI::Validator finite() { return finite_in(1.0, 0.0); }

// > 0, said in a few words (CLI::PositiveNumber prints the largest double in full).
inline CLI::Validator positive() {
    return CLI::Validator(
        [](std::string& v) {
            double x = 0;
            return io::parse_finite(v, x) && x > 0 ? std::string() : io::quote(v) + " is not a positive number";
        },
        "POSITIVE", "POSITIVE");
}

// A seed: a whole number from 0 to 2^64 - 1, digits only.
inline CLI::Validator seed_value() {
    return CLI::Validator(
        [](std::string& v) {
            uint64_t x = 0;
            return io::parse_u64(v, x) ? std::string() : io::quote(v) + " is not a whole number from 0 to 18446744073709551615";
        },
        "", "");
}

}  // namespace hn::cli
