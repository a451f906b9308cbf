#include "env/grid_world.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>

namespace hn::env {

namespace {
void require(bool ok, const std::string& field, int value, const std::string& allowed) {
    if (!ok)
        throw std::invalid_argument("environment: " + field + " = " + std::to_string(value) + " is not allowed (" +
                                    allowed + ")");
}
}  // namespace

void EnvConfig::validate() const {
    require(dim >= 2 && dim <= 64, "dim", dim, "2..64");
    require(vision >= 0 && vision <= 16, "vision", vision, "0..16");
    require(capture_vision >= -1 && capture_vision <= 16, "capture_vision", capture_vision, "-1 (blind) or 0..16");
    require(n_predators >= 0 && n_predators <= 64, "predators", n_predators, "0..64");
    require(n_capture >= 0 && n_capture <= 64, "capture agents", n_capture, "0..64");
    require(n_agents() >= 1, "agents", n_agents(), "at least one agent in all");
    require(n_agents() + 1 <= dim * dim, "agents", n_agents(),
            "agents + prey must fit on distinct cells: at most " + std::to_string(dim * dim - 1) + " agents");
    require(max_steps >= 1 && max_steps <= 100000, "max_steps", max_steps, "1..100000");
}

StartConfig sample_start(const EnvConfig& cfg, Rng& rng) {
    // Partial Fisher-Yates over the dim^2 cells: the first n+1 are the draw.
    const int ncell = cfg.dim * cfg.dim;
    const int n = cfg.n_agents();
    std::vector<int> cells(static_cast<size_t>(ncell));
    for (int i = 0; i < ncell; ++i) cells[static_cast<size_t>(i)] = i;
    for (int i = 0; i <= n; ++i) {
        int j = i + static_cast<int>(rng.below(static_cast<uint64_t>(ncell - i)));
        std::swap(cells[static_cast<size_t>(i)], cells[static_cast<size_t>(j)]);
    }
    StartConfig s;
    s.prey = {cells[0] / cfg.dim, cells[0] % cfg.dim};
    for (int i = 1; i <= n; ++i) s.agents.push_back({cells[static_cast<size_t>(i)] / cfg.dim, cells[static_cast<size_t>(i)] % cfg.dim});
    return s;
}

void reset_world(World& w, const EnvConfig& cfg, const StartConfig& start) {
    const size_t n = static_cast<size_t>(cfg.n_agents());
    if (start.agents.size() != n)
        throw std::invalid_argument("environment: start configuration has " + std::to_string(start.agents.size()) +
                                    " agents, the team has " + std::to_string(n));
    auto inside = [&](const Cell& c) { return c[0] >= 0 && c[0] < cfg.dim && c[1] >= 0 && c[1] < cfg.dim; };
    if (!inside(start.prey)) throw std::invalid_argument("environment: the prey's start cell is off the grid");
    for (const Cell& c : start.agents) {
        if (!inside(c)) throw std::invalid_argument("environment: an agent's start cell is off the grid");
        if (c == start.prey) throw std::invalid_argument("environment: an agent starts on the prey's cell");
    }
    w.prey = start.prey;
    w.pos = start.agents;
    w.done.assign(n, 0);
    w.episode_reward.assign(n, 0.0f);
    w.t = 0;
    w.over = false;
}

void step_world(World& w, const EnvConfig& cfg, const int* actions, float* rewards) {
    const int n = cfg.n_agents();
    for (int i = 0; i < n; ++i) {
        Cell& p = w.pos[static_cast<size_t>(i)];
        const bool on_prey = p == w.prey;
        if (w.done[static_cast<size_t>(i)]) continue;
        if (on_prey) {  // frozen on the prey; only CAPTURE does anything
            if (cfg.class_of(i) == 1 && actions[i] == CAPTURE) w.done[static_cast<size_t>(i)] = 1;
            continue;
        }
        switch (actions[i]) {
            case UP: p[0] = std::max(0, p[0] - 1); break;
            case RIGHT: p[1] = std::min(cfg.dim - 1, p[1] + 1); break;
            case DOWN: p[0] = std::min(cfg.dim - 1, p[0] + 1); break;
            case LEFT: p[1] = std::max(0, p[1] - 1); break;
            default: break;  // STAY, or CAPTURE off the prey
        }
        // a predator is done the moment it stands on the prey
        if (cfg.class_of(i) == 0 && p == w.prey) w.done[static_cast<size_t>(i)] = 1;
    }
    int n_on_prey = 0;
    for (int i = 0; i < n; ++i) n_on_prey += w.pos[static_cast<size_t>(i)] == w.prey;
    for (int i = 0; i < n; ++i) {
        const size_t k = static_cast<size_t>(i);
        float r = kStepPenalty;
        switch (cfg.reward) {
            case RewardMode::mixed: r = w.done[k] ? 0.0f : kStepPenalty; break;
            case RewardMode::cooperative:
                if (w.pos[k] == w.prey) r = kPreyReward * static_cast<float>(n_on_prey);
                break;
            case RewardMode::competitive:
                if (w.pos[k] == w.prey) r = kPreyReward / static_cast<float>(n_on_prey);
                break;
        }
        rewards[i] = r;
        w.episode_reward[k] += r;
    }
    ++w.t;
    w.over = success(w) || w.t >= cfg.max_steps;
}

bool success(const World& w) {
    return std::all_of(w.done.begin(), w.done.end(), [](unsigned char d) { return d != 0; });
}

void count_agents(const World& w, const EnvConfig& cfg, std::vector<unsigned char>& counts) {
    counts.assign(static_cast<size_t>(2 * cfg.dim * cfg.dim), 0);
    for (int i = 0; i < cfg.n_agents(); ++i) {
        const Cell& p = w.pos[static_cast<size_t>(i)];
        const int slot = cfg.class_of(i) == 1 ? 0 : 1;  // [capture agents, predators]
        ++counts[static_cast<size_t>(2 * (p[0] * cfg.dim + p[1]) + slot)];
    }
}

void encode_obs(const World& w, const EnvConfig& cfg, const std::vector<unsigned char>& counts, int agent,
                float* row) {
    const int cls = cfg.class_of(agent);
    const int v = cfg.window_radius(cls);
    const int D = cfg.dim * cfg.dim;
    const int cw = cfg.cell_width();
    const bool blind = cfg.blind(cls);
    std::memset(row, 0, sizeof(float) * static_cast<size_t>(cfg.obs_width(cls)));
    const Cell& me = w.pos[static_cast<size_t>(agent)];
    float* cell = row;
    for (int dr = -v; dr <= v; ++dr)
        for (int dc = -v; dc <= v; ++dc, cell += cw) {
            const int r = me[0] + dr, c = me[1] + dc;
            const bool inside = r >= 0 && r < cfg.dim && c >= 0 && c < cfg.dim;
            if (inside) cell[r * cfg.dim + c] = 1.0f;
            float* cls_ch = cell + D;  // [capture agents, outside, prey, predators]
            if (blind) {
                cls_ch[0] = cls_ch[1] = cls_ch[2] = cls_ch[3] = -1.0f;
            } else if (!inside) {
                cls_ch[1] = 1.0f;
            } else {
                const size_t k = static_cast<size_t>(2 * (r * cfg.dim + c));
                cls_ch[0] = counts[k];
                cls_ch[2] = (r == w.prey[0] && c == w.prey[1]) ? 1.0f : 0.0f;
                cls_ch[3] = counts[k + 1];
            }
        }
}

}  // namespace hn::env
