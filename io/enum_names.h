// io/enum_names.h — one name table per enum: the names it is written and
// read by, in files and on the command line alike.
//
//   inline constexpr io::EnumNames<RewardMode, 3> kRewardNames{
//       "reward", {{{RewardMode::mixed, "mixed"}, ...}}};
//   static_assert(kRewardNames.size() == size_t(RewardMode::competitive) + 1);  // every value named
//
// name(v) is the one to_string; parse(s) refuses an unknown name with the list
// of known ones (std::invalid_argument), never falls back to a default.
#pragma once

#include <array>
#include <cstddef>
#include <map>
#include <stdexcept>
#include <string>
#include <string_view>

namespace hn::io {

template <class E>
struct NamedValue {
    E value;
    const char* name;
};

template <class E, size_t N>
struct EnumNames {
    const char* what;  // what the enum is, for errors: "reward", "optimizer", ...
    std::array<NamedValue<E>, N> entries;

    static constexpr size_t size() { return N; }

    const char* name(E v) const {
        for (const auto& e : entries)
            if (e.value == v) return e.name;
        throw std::logic_error(std::string(what) + ": a value without a name (its table is incomplete)");
    }

    // "a, b or c"
    std::string list() const {
        std::string s;
        for (size_t i = 0; i < N; ++i) s += (i == 0 ? "" : i + 1 == N ? " or " : ", ") + std::string(entries[i].name);
        return s;
    }

    // The value named s, or nullptr: the one lookup behind parse and io::meta_enum.
    const E* find(std::string_view s) const {
        for (const auto& e : entries)
            if (s == e.name) return &e.value;
        return nullptr;
    }

    E parse(std::string_view s) const {
        if (const E* v = find(s)) return *v;
        throw std::invalid_argument("unknown " + std::string(what) + " '" + std::string(s) + "' (known: " + list() + ")");
    }

    std::map<std::string, E> map() const {
        std::map<std::string, E> m;
        for (const auto& e : entries) m[e.name] = e.value;
        return m;
    }
};

}  // namespace hn::io
