#include "env/game.h"

#include "io/file.h"
#include "io/parse.h"

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <mutex>
#include <set>
#include <sstream>

namespace hn::env {

int Team::n_agents() const {
    int n = 0;
    for (const AgentClass& c : classes) n += c.count;
    return n;
}

int Team::first_agent(int cls) const {
    int n = 0;
    for (int c = 0; c < cls; ++c) n += count(c);
    return n;
}

int Team::class_of(int agent) const {
    for (int c = 0; c < n_classes(); ++c) {
        if (agent < count(c)) return c;
        agent -= count(c);
    }
    throw std::out_of_range("team: agent index past the last agent");
}

void Team::validate() const {
    auto bad = [](const std::string& why) { throw std::invalid_argument("team: " + why); };
    if (classes.empty()) bad("no agent class");
    std::set<std::string> names;
    for (const AgentClass& c : classes) {
        const std::string who = "class " + io::quote(c.name);
        if (c.name.empty()) bad("a class without a name");
        for (char ch : c.name)
            if (!(std::isalnum(static_cast<unsigned char>(ch)) || ch == '_'))
                bad(who + ": a name is letters, digits and '_'");
        if (c.name == "S") bad(who + ": 'S' is the name of the state node's type");
        if (!names.insert(c.name).second) bad(who + " appears twice");
        if (c.count < 0 || c.count > 100000) bad(who + ": count = " + std::to_string(c.count) + " (allowed 0..100000)");
        if (c.obs_width < 1) bad(who + ": obs_width = " + std::to_string(c.obs_width) + " (at least 1)");
        if (c.n_actions < 1) bad(who + ": n_actions = " + std::to_string(c.n_actions) + " (at least 1)");
    }
    if (n_agents() < 1) bad("no agent in any class");
}

void Team::check_actions(const int* actions, const char* who) const {
    for (int i = 0; i < n_agents(); ++i) {
        const int c = class_of(i), a = actions[i];
        if (a < 0 || a >= n_actions(c))
            throw std::invalid_argument(std::string(who) + ": agent " + std::to_string(i) + " (class " + class_name(c) +
                                        ") got action " + std::to_string(a) + "; allowed 0.." +
                                        std::to_string(n_actions(c) - 1));
    }
}

bool Team::operator==(const Team& o) const {
    if (classes.size() != o.classes.size()) return false;
    for (size_t c = 0; c < classes.size(); ++c) {
        const AgentClass &a = classes[c], &b = o.classes[c];
        if (a.name != b.name || a.count != b.count || a.obs_width != b.obs_width || a.n_actions != b.n_actions)
            return false;
    }
    return true;
}

std::string Team::describe() const {
    std::string s;
    for (const AgentClass& c : classes) {
        if (!s.empty()) s += " + ";
        s += std::to_string(c.count) + " " + c.name + " (obs " + std::to_string(c.obs_width) + ", " +
             std::to_string(c.n_actions) + " actions)";
    }
    return s;
}

void Game::check_start(const Start& s) const {
    const size_t want = start_columns().size();
    if (s.size() != want)
        throw StartError(int(std::min(s.size(), want)),
                         std::to_string(s.size()) + " numbers, expected " + std::to_string(want));
}

std::vector<Start> Game::eval_starts(int episodes) const {
    if (episodes < 1 || episodes > kEvalSetSize)
        throw std::invalid_argument("evaluation: episodes = " + std::to_string(episodes) + " is not allowed (1.." +
                                    std::to_string(kEvalSetSize) + ")");
    uint64_t key = mix64(kEvalSeed);
    for (char ch : kind()) key = mix64(key ^ uint64_t(static_cast<unsigned char>(ch)));
    for (const auto& [k, v] : settings())
        for (char ch : k + "=" + v + ";") key = mix64(key ^ uint64_t(static_cast<unsigned char>(ch)));
    Rng rng(key);
    std::vector<Start> starts;
    for (int k = 0; k < episodes; ++k) starts.push_back(draw_start(rng));
    return starts;
}

std::string Game::starts_csv(const std::vector<Start>& starts) const {
    std::ostringstream os;
    os << "episode";
    for (const std::string& c : start_columns()) os << "," << c;
    os << "\n";
    char buf[32];
    for (size_t k = 0; k < starts.size(); ++k) {
        os << k;
        for (double x : starts[k]) {
            std::snprintf(buf, sizeof buf, "%.17g", x);
            os << "," << buf;
        }
        os << "\n";
    }
    return os.str();
}

void for_each_start_row(const std::string& text, const std::string& source, const StartRowFn& fn) {
    std::istringstream in(text);
    std::string line;
    int line_no = 0, rows = 0;
    while (std::getline(in, line)) {
        ++line_no;
        if (!line.empty() && line.back() == '\r') line.pop_back();
        if (line.empty()) continue;
        if (line_no == 1 && line.rfind("episode", 0) == 0) continue;  // the header
        auto fail = [&](int col, const std::string& what) {
            std::string where = source + ": line " + std::to_string(line_no);
            if (col > 0) where += ", column " + std::to_string(col);
            throw std::invalid_argument(where + ": " + what);
        };
        std::vector<std::string> cells;
        std::stringstream ss(line);
        std::string cell;
        while (std::getline(ss, cell, ',')) cells.push_back(cell);
        if (line.back() == ',') cells.push_back("");
        // the episode column numbers the rows from 0, in order (what eval-set writes): a row
        // moved, repeated or left out is refused rather than read as another episode
        if (cells.empty() || cells[0] != std::to_string(rows))
            fail(1, "episode " + io::quote(cells.empty() ? "" : cells[0]) + ", expected " + std::to_string(rows) +
                        " (episodes numbered from 0, one row each, in order)");
        fn(cells, fail);
        ++rows;
    }
    if (rows == 0) throw std::invalid_argument(source + ": no start configurations in it");
}

std::vector<Start> Game::parse_starts(const std::string& text, const std::string& source) const {
    const int columns = 1 + int(start_columns().size());
    std::vector<Start> starts;
    for_each_start_row(text, source, [&](const std::vector<std::string>& cells, const StartRowFail& fail) {
        if (int(cells.size()) != columns)
            fail(0, std::to_string(cells.size()) + " columns, expected " + std::to_string(columns) + " (episode, then the " +
                        std::to_string(columns - 1) + " numbers of a " + kind() + " start: " + start_columns().front() +
                        " .. " + start_columns().back() + ")");
        Start s;
        for (int k = 1; k < columns; ++k) {
            double x = 0;
            if (!io::parse_finite(cells[size_t(k)], x)) fail(k + 1, io::quote(cells[size_t(k)]) + " is not a finite number");
            s.push_back(x);
        }
        try {
            check_start(s);
        } catch (const StartError& e) {
            fail(e.index + 2, e.what());
        }
        starts.push_back(std::move(s));
    });
    return starts;
}

std::vector<Start> load_starts(const Game& game, const std::string& spec, int episodes) {
    std::vector<Start> all;
    std::string name = spec;
    if (spec == "ours") {
        return game.eval_starts(episodes > 0 ? episodes : 100);
    } else if (spec == "published") {
        all = game.published_starts();  // a game with a published set explains when this team has none
        if (all.empty())
            throw std::invalid_argument("--starts published: the " + game.kind() +
                                        " game has no published start set (allowed: ours, or a CSV file)");
        name = "the published starts";
    } else {
        std::string text;
        try {
            text = io::read_file(spec, 16 << 20);
        } catch (const std::exception& e) {
            throw std::invalid_argument(std::string("--starts: ") + e.what() +
                                        " (allowed: ours, published, or a CSV file of at most 16 MiB)");
        }
        all = game.parse_starts(text, spec);
    }
    if (episodes <= 0) return all;
    if (episodes > int(all.size()))
        throw std::invalid_argument(name + " has " + std::to_string(all.size()) + " start configurations; " +
                                    std::to_string(episodes) + " were asked for");
    all.resize(size_t(episodes));
    return all;
}

// ---- the registry

namespace {

struct Registry {
    std::mutex mu;
    std::map<std::string, GameMaker> makers;
};

Registry& registry() {
    static Registry r;
    return r;
}

}  // namespace

// env/games.cpp: the built-in games, their settings read as m[prefix + name]; nullptr for another kind.
GamePtr make_builtin_game(const std::string& kind, const std::map<std::string, std::string>& m, const std::string& prefix);

void register_game(const std::string& kind, GameMaker maker) {
    if (kind.empty() || kind == "grid" || kind == "fire")
        throw std::invalid_argument("register_game: " + io::quote(kind) + " is empty or the name of a built-in game");
    Registry& r = registry();
    std::lock_guard<std::mutex> lock(r.mu);
    r.makers[kind] = std::move(maker);
}

std::vector<std::string> game_kinds() {
    std::vector<std::string> k{"grid", "fire"};
    Registry& r = registry();
    std::lock_guard<std::mutex> lock(r.mu);
    for (const auto& [name, m] : r.makers) k.push_back(name);
    return k;
}

GamePtr make_game(const std::string& kind, const std::map<std::string, std::string>& settings, const std::string& prefix) {
    if (GamePtr g = make_builtin_game(kind, settings, prefix)) return g;
    GameMaker maker;
    {
        Registry& r = registry();
        std::lock_guard<std::mutex> lock(r.mu);
        auto it = r.makers.find(kind);
        if (it != r.makers.end()) maker = it->second;
    }
    if (!maker) {
        std::string known;
        for (const std::string& k : game_kinds()) known += (known.empty() ? "" : ", ") + k;
        throw std::invalid_argument("environment: unknown game " + io::quote(kind) + " (known: " + known +
                                    "; a game of your own needs env::register_game first)");
    }
    std::map<std::string, std::string> own;
    for (const auto& [k, v] : settings)
        if (k.size() > prefix.size() && k.compare(0, prefix.size(), prefix) == 0 && k != prefix + "game")
            own[k.substr(prefix.size())] = v;
    GamePtr g = maker(own);
    if (!g) throw std::invalid_argument("environment: the maker of game " + io::quote(kind) + " returned nothing");
    g->team().validate();
    return g;
}

}  // namespace hn::env
