#include "env/grid_game.h"

#include "env/eval_set.h"
#include "env/presets.h"
#include "env/render.h"
#include "io/metadata.h"

#include <cmath>
#include <cstdio>

namespace hn::env {

GridGame::GridGame(const EnvConfig& cfg) : cfg_(cfg) {
    cfg_.validate();
    team_ = team_of(cfg_);
    Rng rng(1);  // any start: a world is never read before its reset
    reset(draw_start(rng));
}

std::map<std::string, std::string> GridGame::settings() const {
    return {{"dim", std::to_string(cfg_.dim)},
            {"vision", std::to_string(cfg_.vision)},
            {"predators", std::to_string(cfg_.n_predators)},
            {"capture", std::to_string(cfg_.n_capture)},
            {"max_steps", std::to_string(cfg_.max_steps)},
            {"reward", to_string(cfg_.reward)},
            {"capture_vision", std::to_string(cfg_.capture_vision)}};
}

EnvConfig grid_config(const std::map<std::string, std::string>& m, const std::string& p) {
    EnvConfig e;
    e.dim = int(io::meta_int(m, p + "dim", 1, 100000));
    e.vision = int(io::meta_int(m, p + "vision", 0, 100000));
    e.n_predators = int(io::meta_int(m, p + "predators", 0, 100000));
    e.n_capture = int(io::meta_int(m, p + "capture", 0, 100000));
    e.max_steps = int(io::meta_int(m, p + "max_steps", 1, 100000000));
    e.reward = io::meta_enum(m, p + "reward", kRewardNames);
    e.capture_vision = int(io::meta_int(m, p + "capture_vision", -1, 100000));
    e.validate();
    return e;
}

const GridGame& as_grid(const Game& game, const std::string& what) {
    const auto* g = dynamic_cast<const GridGame*>(&game);
    if (!g) throw std::invalid_argument(what + " plays the grid world (pp, pcp, ...) only, not the " + game.kind() + " game");
    return *g;
}

Start GridGame::to_start(const StartConfig& s) {
    Start v{double(s.prey[0]), double(s.prey[1])};
    for (const Cell& c : s.agents) v.push_back(c[0]), v.push_back(c[1]);
    return v;
}

namespace {
// Agent i's name in start columns and messages: its class and its index in the class ("P0").
std::string agent_name(const EnvConfig& cfg, int i) {
    const int c = cfg.class_of(i);
    return std::string(cfg.class_name(c)) + std::to_string(i - cfg.first_agent(c));
}
}  // namespace

std::vector<std::string> GridGame::start_columns() const {
    std::vector<std::string> cols{"prey_row", "prey_col"};
    for (int i = 0; i < cfg_.n_agents(); ++i) {
        const std::string who = agent_name(cfg_, i);
        cols.push_back(who + "_row");
        cols.push_back(who + "_col");
    }
    return cols;
}

void GridGame::check_start(const Start& s) const {
    Game::check_start(s);
    // entity k: the prey (k = 0) or agent k-1, named as its columns are
    auto name = [&](size_t k) { return k == 0 ? std::string("the prey") : agent_name(cfg_, int(k) - 1); };
    std::vector<Cell> cells;
    for (size_t k = 0; 2 * k < s.size(); ++k) {
        for (size_t d = 0; d < 2; ++d) {
            const double x = s[2 * k + d];
            char text[32];
            std::snprintf(text, sizeof text, "%.17g", x);
            if (x != std::floor(x)) throw StartError(int(2 * k + d), std::string(text) + " is not a whole number");
            if (x < 0 || x >= cfg_.dim)
                throw StartError(int(2 * k + d), std::string(text) + " is outside the " + std::to_string(cfg_.dim) + "x" +
                                                     std::to_string(cfg_.dim) + " grid (0.." + std::to_string(cfg_.dim - 1) +
                                                     ") for " + name(k));
        }
        const Cell c{int(s[2 * k]), int(s[2 * k + 1])};
        for (size_t o = 0; o < cells.size(); ++o)
            if (cells[o] == c)
                throw StartError(int(2 * k), name(o) + " and " + name(k) + " share the cell (" + std::to_string(c[0]) +
                                                 ", " + std::to_string(c[1]) + ")");
        cells.push_back(c);
    }
}

StartConfig GridGame::from_start(const Start& s) const {
    check_start(s);
    StartConfig c;
    c.prey = {int(s[0]), int(s[1])};
    for (size_t k = 2; k < s.size(); k += 2) c.agents.push_back({int(s[k]), int(s[k + 1])});
    return c;
}

std::vector<Start> GridGame::eval_starts(int episodes) const {
    std::vector<Start> v;
    for (const StartConfig& s : env::eval_starts(cfg_, episodes)) v.push_back(to_start(s));
    return v;
}

std::vector<Start> GridGame::published_starts() const {
    const PublishedSet* set = published_set(cfg_);
    if (!set)
        throw std::invalid_argument("--starts published: there are published starts for " + published_sets_list() +
                                    " only, not for a " + std::to_string(cfg_.dim) + "x" + std::to_string(cfg_.dim) +
                                    " grid with " + std::to_string(cfg_.n_predators) + " predators + " +
                                    std::to_string(cfg_.n_capture) + " capture");
    return parse_starts(published_starts_csv(set->name), std::string("published starts (") + set->name + ")");
}

std::string GridGame::starts_csv(const std::vector<Start>& starts) const {
    std::vector<StartConfig> s;
    for (const Start& x : starts) s.push_back(from_start(x));
    return eval_set_csv(cfg_, s);
}

void GridGame::reset(const Start& start) {
    reset_world(w_, cfg_, from_start(start));
    count_agents(w_, cfg_, counts_);
}

void GridGame::step(const int* actions, float* rewards) {
    step_world(w_, cfg_, actions, rewards);
    count_agents(w_, cfg_, counts_);
}

void GridGame::observe(int agent, float* row) const { encode_obs(w_, cfg_, counts_, agent, row); }

std::string GridGame::render() const { return render_frame(w_, cfg_); }

std::vector<int> GridGame::observation_map(const Game& from, int cls) const {
    const auto* other = dynamic_cast<const GridGame*>(&from);
    if (!other || cls < 0 || cls >= team_.n_classes() || cls >= other->team().n_classes()) return {};
    const EnvConfig& o = other->config();
    if (o.window_radius(cls) != cfg_.window_radius(cls) || o.blind(cls) != cfg_.blind(cls)) return {};
    const int D = cfg_.dim, Do = o.dim, cw = cfg_.cell_width(), cwo = o.cell_width();
    std::vector<int> map(static_cast<size_t>(cfg_.obs_width(cls)), -1);
    for (int w = 0; w < cfg_.cells(cls); ++w) {
        for (int r = 0; r < D; ++r)
            for (int c = 0; c < D; ++c)
                map[size_t(w * cw + r * D + c)] = w * cwo + (r * Do / D) * Do + c * Do / D;
        for (int k = 0; k < 4; ++k) map[size_t(w * cw + D * D + k)] = w * cwo + Do * Do + k;
    }
    return map;
}

std::string GridGame::action_name(int /*cls*/, int action) const {
    static const char* names[] = {"UP", "RIGHT", "DOWN", "LEFT", "STAY", "CAPTURE"};
    return action >= 0 && action < 6 ? names[action] : std::to_string(action);
}

}  // namespace hn::env
