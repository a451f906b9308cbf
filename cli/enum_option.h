// cli/enum_option.h — an option whose value is one of a fixed set of names.
//
// A bad value is refused by CLI11 with the list of allowed names, e.g.
//   --policy: foo not in {oracle,random}
#pragma once

#include "io/enum_names.h"

#include <CLI/CLI.hpp>

#include <map>
#include <string>
#include <vector>

namespace hn::cli {

template <class E>
CLI::Option* add_enum(CLI::App* app, const std::string& flag, E& target, const std::map<std::string, E>& names,
                      const std::string& help) {
    std::vector<std::string> keys;
    std::string current;
    for (const auto& [k, v] : names) {
        keys.push_back(k);
        if (v == target) current = k;
    }
    return app
        ->add_option_function<std::string>(
            flag, [&target, names](const std::string& s) { target = names.at(CLI::detail::to_lower(s)); }, help)
        ->check(CLI::IsMember(keys, CLI::ignore_case))
        ->default_str(current);
}

// The same from the enum's one name table.
template <class E, size_t N>
CLI::Option* add_enum(CLI::App* app, const std::string& flag, E& target, const io::EnumNames<E, N>& names,
                      const std::string& help) {
    return add_enum(app, flag, target, names.map(), help);
}

}  // namespace hn::cli
