#include "env/fire_commander.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>

namespace hn::env::fire {

namespace {

constexpr double kTwoPi = 6.283185307179586;
constexpr double kInside = 1e-9;  // a clamped coordinate sits this far inside the border

void require(bool ok, const std::string& field, int value, const std::string& allowed) {
    if (!ok)
        throw std::invalid_argument("fire commander: " + field + " = " + std::to_string(value) + " is not allowed (" +
                                    allowed + ")");
}

int cell_index(const FireConfig& cfg, int r, int c) { return r * cfg.dim + c; }

// The draws of front f in step t: indices into the pools.
int pool_pick(uint64_t seed, int t, int f, int which, int dim) {
    const uint64_t key = mix64(seed ^ mix64(uint64_t(t) * 0x9E3779B97F4A7C15ULL + uint64_t(f) * 4 + uint64_t(which)));
    return int(key % uint64_t(dim));
}

void detect(FireWorld& w, const FireConfig& cfg) {
    const int D = cfg.dim, v = cfg.vision;
    for (int i = 0; i < cfg.n_perception; ++i) {
        const Cell& p = w.pos[size_t(i)];
        for (int r = std::max(0, p[0] - v); r <= std::min(D - 1, p[0] + v); ++r)
            for (int c = std::max(0, p[1] - v); c <= std::min(D - 1, p[1] + v); ++c) {
                const size_t k = size_t(cell_index(cfg, r, c));
                if (w.burning[k]) w.discovered[k] = 1;
            }
    }
}

}  // namespace

void FireConfig::validate() const {
    require(dim >= 2 && dim <= 64, "dim", dim, "2..64");
    require(n_perception >= 0 && n_perception <= 64, "perception agents", n_perception, "0..64");
    require(n_action >= 0 && n_action <= 64, "action agents", n_action, "0..64");
    require(n_agents() >= 1, "agents", n_agents(), "at least one agent in all");
    require(n_fires >= 1 && n_fires <= 64, "fires", n_fires, "1..64");
    require(n_agents() + n_fires <= dim * dim, "agents + fires", n_agents() + n_fires,
            "agents and initial fires on distinct cells: at most " + std::to_string(dim * dim));
    require(max_steps >= 1 && max_steps <= 100000, "max_steps", max_steps, "1..100000");
    require(vision >= 0 && vision <= 16, "vision", vision, "0..16");
}

int FireWorld::burning_cells() const {
    int n = 0;
    for (unsigned char b : burning) n += b;
    return n;
}

FireStart sample_fire_start(const FireConfig& cfg, Rng& rng) {
    const int ncell = cfg.dim * cfg.dim, n = cfg.n_agents() + cfg.n_fires;
    std::vector<int> cells(static_cast<size_t>(ncell));
    for (int i = 0; i < ncell; ++i) cells[size_t(i)] = i;
    for (int i = 0; i < n; ++i) {  // partial Fisher-Yates: the first n cells are the draw
        const int j = i + int(rng.below(uint64_t(ncell - i)));
        std::swap(cells[size_t(i)], cells[size_t(j)]);
    }
    FireStart s;
    for (int i = 0; i < cfg.n_agents(); ++i) s.agents.push_back({cells[size_t(i)] / cfg.dim, cells[size_t(i)] % cfg.dim});
    for (int f = 0; f < cfg.n_fires; ++f) {
        const int k = cells[size_t(cfg.n_agents() + f)];
        s.fires.push_back({k / cfg.dim, k % cfg.dim});
    }
    s.wind_speed = rng.uniform(0.0, cfg.dim / 5.0);
    s.wind_direction = rng.uniform(0.0, kTwoPi);
    for (int k = 0; k < ncell; ++k) {
        double r = 0;
        while (r == 0) r = rng.uniform(0.0, 7.0);  // the open interval (0, 7)
        s.spread.push_back(r);
    }
    for (int k = 0; k < cfg.dim; ++k) s.speeds.push_back(s.wind_speed + 2.0 * rng.normal());
    for (int k = 0; k < cfg.dim; ++k) s.directions.push_back(s.wind_direction + 2.0 * rng.normal());
    s.fire_seed = rng.next_u64() >> 11;  // 53 bits: exact in a start file's numbers
    return s;
}

void reset_fire_world(FireWorld& w, const FireConfig& cfg, const FireStart& start) {
    const size_t ncell = size_t(cfg.dim * cfg.dim);
    if (int(start.agents.size()) != cfg.n_agents() || int(start.fires.size()) != cfg.n_fires ||
        start.spread.size() != ncell || int(start.speeds.size()) != cfg.dim || int(start.directions.size()) != cfg.dim)
        throw std::invalid_argument("fire commander: a start made for another configuration (" +
                                    std::to_string(start.agents.size()) + " agents, " + std::to_string(start.fires.size()) +
                                    " fires, " + std::to_string(start.spread.size()) + " cells)");
    w.pos = start.agents;
    w.burning.assign(ncell, 0);
    w.wet.assign(ncell, 0);
    w.discovered.assign(ncell, 0);
    w.fronts.clear();
    for (const Cell& c : start.fires) {
        w.burning[size_t(cell_index(cfg, c[0], c[1]))] = 1;
        w.fronts.push_back({c[0] + 0.5, c[1] + 0.5, true});
    }
    w.start = start;
    w.t = 0;
    w.over = false;
    w.episode_reward.assign(size_t(cfg.n_agents()), 0.0f);
    detect(w, cfg);  // what the perception agents see where they start
}

void move_front(Front& f, double spread_rate, double speed, double direction, int dim) {
    const double U = speed;
    const double LB = 0.936 * std::exp(0.2566 * U) + 0.461 * std::exp(-0.1548 * U) - 0.397;
    const double s = std::sqrt(std::fabs(LB * LB - 1.0));
    const double C = 0.5 * (spread_rate - spread_rate * (LB - s) / (LB + s));  // R / HB, never divided by 0
    const double hi = double(dim) - kInside;
    f.x = std::clamp(f.x + C * std::sin(direction), 0.0, hi);
    f.y = std::clamp(f.y + C * std::cos(direction), 0.0, hi);
}

void step_fire_world(FireWorld& w, const FireConfig& cfg, const int* actions, float* rewards) {
    if (w.over) throw std::logic_error("fire commander: step on a world that is over");
    const int n = cfg.n_agents(), D = cfg.dim;
    // 1. moves and douses (a douse uses what was discovered up to the previous step)
    std::vector<int> doused(size_t(n), 0);  // 0 none, 1 a live front's cell, 2 another burning cell, 3 a false drop
    for (int i = 0; i < n; ++i) {
        Cell& p = w.pos[size_t(i)];
        switch (actions[i]) {
            case UP: p[0] = std::max(0, p[0] - 1); break;
            case DOWN: p[0] = std::min(D - 1, p[0] + 1); break;
            case LEFT: p[1] = std::max(0, p[1] - 1); break;
            case RIGHT: p[1] = std::min(D - 1, p[1] + 1); break;
            case DOUSE: {
                const size_t k = size_t(cell_index(cfg, p[0], p[1]));
                if (!(w.burning[k] && w.discovered[k])) {
                    doused[size_t(i)] = 3;
                    break;
                }
                bool front_here = false;
                for (Front& f : w.fronts)
                    if (f.alive && int(f.x) == p[0] && int(f.y) == p[1]) front_here = true, f.alive = false;
                w.burning[k] = 0;
                w.wet[k] = 1;
                doused[size_t(i)] = front_here ? 1 : 2;
                break;
            }
            default: break;  // STAY
        }
    }
    // 2. the fronts move and ignite where they land (a wet cell stops them)
    for (size_t f = 0; f < w.fronts.size(); ++f) {
        Front& fr = w.fronts[f];
        if (!fr.alive) continue;
        const double R = w.start.spread[size_t(cell_index(cfg, int(fr.x), int(fr.y)))];
        const double U = w.start.speeds[size_t(pool_pick(w.start.fire_seed, w.t, int(f), 0, D))];
        const double Theta = w.start.directions[size_t(pool_pick(w.start.fire_seed, w.t, int(f), 1, D))];
        move_front(fr, R, U, Theta, D);
        const size_t k = size_t(cell_index(cfg, int(fr.x), int(fr.y)));
        if (w.wet[k]) fr.alive = false;
        else w.burning[k] = 1;
    }
    // 3. detection, 4. rewards
    detect(w, cfg);
    ++w.t;
    const int burning = w.burning_cells();
    for (int i = 0; i < n; ++i) {
        float r = kBurningPenalty * float(burning);
        if (doused[size_t(i)] == 1) r = kFrontReward;
        else if (doused[size_t(i)] == 2) r = 0.0f;
        else if (doused[size_t(i)] == 3) r += kFalseDropPenalty;
        rewards[i] = r;
        w.episode_reward[size_t(i)] += r;
    }
    w.over = burning == 0 || w.t >= cfg.max_steps;
}

void encode_fire_obs(const FireWorld& w, const FireConfig& cfg, int agent, float* row) {
    const int D = cfg.dim, v = cfg.vision, width = cfg.cell_width();
    const bool blind = cfg.class_of(agent) == 1;
    std::memset(row, 0, sizeof(float) * size_t(cfg.obs_width(0)));
    const Cell& me = w.pos[size_t(agent)];
    int k = 0;
    for (int dr = -v; dr <= v; ++dr)
        for (int dc = -v; dc <= v; ++dc, ++k) {
            float* cell = row + size_t(k) * size_t(width);
            const int r = me[0] + dr, c = me[1] + dc;
            const bool inside = r >= 0 && r < D && c >= 0 && c < D;
            if (inside) cell[r * D + c] = 1.0f;
            if (blind) continue;  // the four class channels stay 0
            float* ch = cell + D * D;
            if (!inside) {
                ch[1] = 1.0f;
                continue;
            }
            for (int i = 0; i < cfg.n_agents(); ++i)
                if (w.pos[size_t(i)] == Cell{r, c}) ch[cfg.class_of(i) == 1 ? 0 : 3] += 1.0f;
            ch[2] = float(w.burning[size_t(r * D + c)]);
        }
}

bool fire_success(const FireWorld& w) { return w.over && w.burning_cells() == 0; }

}  // namespace hn::env::fire
