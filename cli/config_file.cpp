#include "cli/config_file.h"

#include "io/file.h"

#include <set>
#include <sstream>
#include <stdexcept>

namespace hn::cli {
namespace {

std::string trim(const std::string& s) {
    const size_t a = s.find_first_not_of(" \t\r"), b = s.find_last_not_of(" \t\r");
    return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

constexpr std::uintmax_t kMaxConfigBytes = 1 << 20;  // a config file is a few hundred bytes

// a line quoted in an error message: at most 80 characters, control bytes shown as '?'
std::string shorten(const std::string& s) {
    std::string out = s.size() > 80 ? s.substr(0, 77) + "..." : s;
    for (char& c : out)
        if (static_cast<unsigned char>(c) < 32 || static_cast<unsigned char>(c) == 127) c = '?';
    return out;
}

}  // namespace

std::vector<std::string> expand_config(int argc, char** argv, const std::string& sub) {
    std::vector<std::string> in(argv, argv + argc), out;
    bool in_sub = false;
    std::set<std::string> given;  // long options given on the command line
    for (const std::string& a : in)
        if (a.rfind("--", 0) == 0) given.insert(a.substr(0, a.find('=')));
    for (size_t i = 0; i < in.size(); ++i) {
        const std::string& a = in[i];
        if (i > 0 && a == sub) in_sub = true;
        std::string path;
        if (in_sub && a == "--config" && i + 1 < in.size()) path = in[++i];
        else if (in_sub && a.rfind("--config=", 0) == 0) path = a.substr(9);
        else {
            out.push_back(a);
            continue;
        }
        std::string text;
        try {
            text = io::read_file(path, kMaxConfigBytes);
        } catch (const std::exception& e) {
            throw std::runtime_error(std::string("--config: ") + e.what());
        }
        if (text.rfind("\xEF\xBB\xBF", 0) == 0) text.erase(0, 3);  // a UTF-8 byte-order mark, as some editors write
        std::istringstream f(text);
        std::string line;
        for (int n = 1; std::getline(f, line); ++n) {
            const std::string where = "--config: " + path + ":" + std::to_string(n) + ": ";
            if (line.find('\0') != std::string::npos)
                throw std::runtime_error(where + "a NUL byte; a config file is text ('name = value' lines)");
            // a comment starts at a '#' outside quotes
            char open = 0;
            size_t hash = std::string::npos;
            for (size_t k = 0; k < line.size() && hash == std::string::npos; ++k) {
                const char ch = line[k];
                if (open) open = ch == open ? 0 : open;
                else if (ch == '"' || ch == '\'') open = ch;
                else if (ch == '#') hash = k;
            }
            line = trim(line.substr(0, hash));
            if (line.empty() || line == "[" + sub + "]") continue;
            const size_t eq = line.find('=');
            if (eq == std::string::npos || trim(line.substr(0, eq)).empty())
                throw std::runtime_error(where + "expected 'name = value', got '" + shorten(line) + "'");
            const std::string name = trim(line.substr(0, eq));
            if (name.find_first_not_of("abcdefghijklmnopqrstuvwxyz0123456789-") != std::string::npos)
                throw std::runtime_error(where + "'" + shorten(name) +
                                         "' is not an option name (lower-case letters, digits and '-', as after '--')");
            const std::string key = "--" + name;
            if (key == "--config")
                throw std::runtime_error(where + "a config file cannot read another ('config = ...'); give both with --config");
            std::string value = trim(line.substr(eq + 1));
            if (value.size() >= 2 && (value.front() == '"' || value.front() == '\'') && value.back() == value.front())
                value = value.substr(1, value.size() - 2);
            if (value.empty())
                throw std::runtime_error(where + "'" + name + "' has no value (a flag takes true or false)");
            if (given.count(key)) continue;  // the command line wins
            // one argument "--name=value": a flag reads true / false (and yes / no, 1 / 0) itself,
            // and an option that is not a flag refuses "false" instead of losing the line
            out.push_back(key + "=" + value);
        }
    }
    return out;
}

}  // namespace hn::cli
