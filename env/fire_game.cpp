#include "env/fire_game.h"

#include "io/metadata.h"

#include <cmath>

namespace hn::env {

FireGame::FireGame(const fire::FireConfig& cfg) : cfg_(cfg) {
    cfg_.validate();
    team_ = team_of(cfg_);
    Rng rng(1);  // any start: a world is never read before its reset
    reset(draw_start(rng));
}

std::map<std::string, std::string> FireGame::settings() const {
    return {{"dim", std::to_string(cfg_.dim)},           {"perception", std::to_string(cfg_.n_perception)},
            {"action", std::to_string(cfg_.n_action)},   {"fires", std::to_string(cfg_.n_fires)},
            {"max_steps", std::to_string(cfg_.max_steps)}, {"vision", std::to_string(cfg_.vision)}};
}

fire::FireConfig fire_config(const std::map<std::string, std::string>& m, const std::string& p) {
    fire::FireConfig c;
    c.dim = int(io::meta_int(m, p + "dim", 2, 64));
    c.n_perception = int(io::meta_int(m, p + "perception", 0, 64));
    c.n_action = int(io::meta_int(m, p + "action", 0, 64));
    c.n_fires = int(io::meta_int(m, p + "fires", 1, 64));
    c.max_steps = int(io::meta_int(m, p + "max_steps", 1, 100000));
    c.vision = int(io::meta_int(m, p + "vision", 0, 16));
    c.validate();
    return c;
}

const FireGame& as_fire(const Game& game, const std::string& what) {
    const auto* g = dynamic_cast<const FireGame*>(&game);
    if (!g) throw std::invalid_argument(what + " plays FireCommander (fc) only, not the " + game.kind() + " game");
    return *g;
}

std::vector<std::string> FireGame::start_columns() const {
    std::vector<std::string> cols;
    for (int i = 0; i < cfg_.n_agents(); ++i) {
        const int c = cfg_.class_of(i);
        const std::string who = std::string(cfg_.class_name(c)) + std::to_string(i - cfg_.first_agent(c));
        cols.push_back(who + "_row");
        cols.push_back(who + "_col");
    }
    for (int f = 0; f < cfg_.n_fires; ++f) {
        cols.push_back("fire" + std::to_string(f) + "_row");
        cols.push_back("fire" + std::to_string(f) + "_col");
    }
    cols.push_back("wind_speed");
    cols.push_back("wind_direction");
    for (int k = 0; k < cfg_.dim * cfg_.dim; ++k) cols.push_back("spread" + std::to_string(k));
    for (int k = 0; k < cfg_.dim; ++k) cols.push_back("speed" + std::to_string(k));
    for (int k = 0; k < cfg_.dim; ++k) cols.push_back("direction" + std::to_string(k));
    cols.push_back("fire_seed");
    return cols;
}

Start FireGame::to_start(const fire::FireStart& s) {
    Start v;
    for (const Cell& c : s.agents) v.push_back(c[0]), v.push_back(c[1]);
    for (const Cell& c : s.fires) v.push_back(c[0]), v.push_back(c[1]);
    v.push_back(s.wind_speed);
    v.push_back(s.wind_direction);
    v.insert(v.end(), s.spread.begin(), s.spread.end());
    v.insert(v.end(), s.speeds.begin(), s.speeds.end());
    v.insert(v.end(), s.directions.begin(), s.directions.end());
    v.push_back(double(s.fire_seed));
    return v;
}

void FireGame::check_start(const Start& s) const {
    Game::check_start(s);
    const int cells = cfg_.n_agents() + cfg_.n_fires;
    std::vector<Cell> seen;
    for (int k = 0; k < 2 * cells; k += 2) {
        for (int d = 0; d < 2; ++d) {
            const double x = s[size_t(k + d)];
            if (x != std::floor(x) || x < 0 || x >= cfg_.dim)
                throw StartError(k + d, io::format_double(x) + " is not a cell index of the " + std::to_string(cfg_.dim) +
                                            "x" + std::to_string(cfg_.dim) + " grid (0.." + std::to_string(cfg_.dim - 1) + ")");
        }
        const Cell c{int(s[size_t(k)]), int(s[size_t(k + 1)])};
        for (const Cell& o : seen)
            if (o == c)
                throw StartError(k, "two agents or fires share the cell (" + std::to_string(c[0]) + ", " + std::to_string(c[1]) + ")");
        seen.push_back(c);
    }
    const size_t spread = size_t(2 * cells + 2), ncell = size_t(cfg_.dim * cfg_.dim);
    for (size_t k = spread; k < spread + ncell; ++k)
        if (!(s[k] > 0 && s[k] < 7)) throw StartError(int(k), "a spread rate is in (0, 7), not " + io::format_double(s[k]));
    const double seed = s.back();
    if (seed != std::floor(seed) || seed < 0 || seed >= 9007199254740992.0)
        throw StartError(int(s.size() - 1), "the fire seed is a whole number in 0 .. 2^53-1, not " + io::format_double(seed));
}

fire::FireStart FireGame::from_start(const Start& s) const {
    check_start(s);
    fire::FireStart f;
    size_t k = 0;
    for (int i = 0; i < cfg_.n_agents(); ++i, k += 2) f.agents.push_back({int(s[k]), int(s[k + 1])});
    for (int i = 0; i < cfg_.n_fires; ++i, k += 2) f.fires.push_back({int(s[k]), int(s[k + 1])});
    f.wind_speed = s[k++];
    f.wind_direction = s[k++];
    const size_t ncell = size_t(cfg_.dim * cfg_.dim), D = size_t(cfg_.dim);
    f.spread.assign(s.begin() + long(k), s.begin() + long(k + ncell));
    k += ncell;
    f.speeds.assign(s.begin() + long(k), s.begin() + long(k + D));
    k += D;
    f.directions.assign(s.begin() + long(k), s.begin() + long(k + D));
    k += D;
    f.fire_seed = uint64_t(s[k]);
    return f;
}

void FireGame::reset(const Start& start) { fire::reset_fire_world(w_, cfg_, from_start(start)); }

std::string FireGame::render() const {
    std::string out;
    const int D = cfg_.dim;
    for (int r = 0; r < D; ++r) {
        for (int c = 0; c < D; ++c) {
            const size_t k = size_t(r * D + c);
            std::string cell;
            if (w_.burning[k]) {
                cell += w_.discovered[k] ? 'F' : 'f';
                for (const fire::Front& f : w_.fronts)
                    if (f.alive && int(f.x) == r && int(f.y) == c) {
                        cell += '*';
                        break;
                    }
            } else if (w_.wet[k]) {
                cell += '~';
            }
            for (int i = 0; i < cfg_.n_agents(); ++i)
                if (w_.pos[size_t(i)] == Cell{r, c}) cell += cfg_.class_name(cfg_.class_of(i));
            if (cell.empty()) cell = ".";
            if (cell.size() > 4) cell = cell.substr(0, 3) + "+";
            out += cell + std::string(5 - cell.size(), ' ');
        }
        out += "\n";
    }
    out += "burning " + std::to_string(w_.burning_cells()) + "\n";
    return out;
}

std::string FireGame::action_name(int /*cls*/, int action) const {
    static const char* names[] = {"UP", "RIGHT", "DOWN", "LEFT", "STAY", "DOUSE"};
    return action >= 0 && action < 6 ? names[action] : std::to_string(action);
}

}  // namespace hn::env
