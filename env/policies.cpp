#include "env/policies.h"

#include "env/fire_game.h"

#include <algorithm>
#include <cstdlib>
#include <limits>

namespace hn::env {

int oracle_action(const World& w, const EnvConfig& cfg, int agent) {
    const Cell& p = w.pos[static_cast<size_t>(agent)];
    if (p == w.prey) return cfg.class_of(agent) == 1 ? CAPTURE : STAY;
    if (p[0] != w.prey[0]) return p[0] > w.prey[0] ? UP : DOWN;
    return p[1] > w.prey[1] ? LEFT : RIGHT;
}

void OraclePolicy::act(VecEnv& env, std::vector<int>& actions) {
    const int n = env.team().n_agents();
    actions.resize(static_cast<size_t>(env.batch() * n));
    for (int b = 0; b < env.batch(); ++b) {
        const GridGame& g = as_grid(env.world(b), "the oracle");
        for (int i = 0; i < n; ++i) actions[static_cast<size_t>(b * n + i)] = oracle_action(g.world(), g.config(), i);
    }
}

int step_toward(const Cell& from, const Cell& to) {
    if (from[0] != to[0]) return from[0] > to[0] ? UP : DOWN;
    if (from[1] != to[1]) return from[1] > to[1] ? LEFT : RIGHT;
    return STAY;
}

void SearchPolicy::begin_episodes(const VecEnv& env) {
    memory_.assign(static_cast<size_t>(env.batch()), Memory{});
}

void SearchPolicy::act(VecEnv& env, std::vector<int>& actions) {
    const EnvConfig& cfg = as_grid(env.world(0), "the search team").config();
    const int n = cfg.n_agents(), D = cfg.dim;
    actions.resize(static_cast<size_t>(env.batch() * n));
    if (static_cast<int>(memory_.size()) != env.batch()) begin_episodes(env);
    auto dist = [](const Cell& a, const Cell& b) { return std::abs(a[0] - b[0]) + std::abs(a[1] - b[1]); };
    for (int b = 0; b < env.batch(); ++b) {
        const World& w = as_grid(env.world(b), "the search team").world();
        Memory& m = memory_[static_cast<size_t>(b)];
        if (w.t < m.t || m.seen.empty()) m = Memory{};  // the world restarted
        m.t = w.t;
        m.seen.resize(static_cast<size_t>(D * D), 0);
        // what the predators see now goes into the shared record
        for (int i = 0; i < cfg.n_predators; ++i) {
            const Cell& p = w.pos[static_cast<size_t>(i)];
            const int v = cfg.vision;
            for (int r = std::max(0, p[0] - v); r <= std::min(D - 1, p[0] + v); ++r)
                for (int c = std::max(0, p[1] - v); c <= std::min(D - 1, p[1] + v); ++c) {
                    m.seen[static_cast<size_t>(r * D + c)] = 1;
                    if (Cell{r, c} == w.prey) m.prey_known = true, m.prey = w.prey;
                }
        }
        int* a = actions.data() + static_cast<size_t>(b * n);
        if (m.prey_known) {
            for (int i = 0; i < n; ++i) {
                const Cell& p = w.pos[static_cast<size_t>(i)];
                a[i] = p == m.prey ? (cfg.class_of(i) == 1 ? int(CAPTURE) : int(STAY)) : step_toward(p, m.prey);
            }
            continue;
        }
        std::vector<unsigned char> claimed(m.seen);
        auto nearest_unseen = [&](const Cell& from, const std::vector<unsigned char>& excluded) {
            Cell best = from;
            int best_d = std::numeric_limits<int>::max();
            for (int k = 0; k < D * D; ++k) {
                if (excluded[static_cast<size_t>(k)]) continue;
                const int d = dist(from, {k / D, k % D});
                if (d < best_d) best_d = d, best = {k / D, k % D};
            }
            return best;
        };
        for (int i = 0; i < cfg.n_predators; ++i) {
            const Cell& p = w.pos[static_cast<size_t>(i)];
            Cell target = nearest_unseen(p, claimed);
            if (target == p) target = nearest_unseen(p, m.seen);  // every unseen cell is claimed: share one
            if (target != p) claimed[static_cast<size_t>(target[0] * D + target[1])] = 1;
            a[i] = step_toward(p, target);
        }
        // capture agents wait near the middle of what is still unseen
        double r_sum = 0, c_sum = 0, count = 0;
        for (int k = 0; k < D * D; ++k)
            if (!m.seen[static_cast<size_t>(k)]) r_sum += k / D, c_sum += k % D, ++count;
        const Cell centre = count > 0 ? Cell{int(r_sum / count + 0.5), int(c_sum / count + 0.5)} : Cell{D / 2, D / 2};
        const Cell wait = count > 0 ? nearest_unseen(centre, m.seen) : centre;
        for (int i = cfg.n_predators; i < n; ++i) a[i] = step_toward(w.pos[static_cast<size_t>(i)], wait);
    }
}

void RandomPolicy::act(VecEnv& env, std::vector<int>& actions) {
    const Team& cfg = env.team();
    const int n = cfg.n_agents();
    actions.resize(static_cast<size_t>(env.batch() * n));
    for (int b = 0; b < env.batch(); ++b)
        for (int i = 0; i < n; ++i)
            actions[static_cast<size_t>(b * n + i)] =
                static_cast<int>(env.rng(b).below(static_cast<uint64_t>(cfg.n_actions(cfg.class_of(i)))));
}

void FireSearchPolicy::begin_episodes(const VecEnv& env) { memory_.assign(static_cast<size_t>(env.batch()), Memory{}); }

void FireSearchPolicy::act(VecEnv& env, std::vector<int>& actions) {
    const int n = env.team().n_agents();
    actions.resize(static_cast<size_t>(env.batch() * n));
    if (static_cast<int>(memory_.size()) != env.batch()) begin_episodes(env);
    auto dist = [](const Cell& a, const Cell& b) { return std::abs(a[0] - b[0]) + std::abs(a[1] - b[1]); };
    for (int b = 0; b < env.batch(); ++b) {
        const FireGame& g = as_fire(env.world(b), "the fire search team");
        const fire::FireConfig& cfg = g.config();
        const fire::FireWorld& w = g.world();
        const int D = cfg.dim, v = cfg.vision;
        Memory& m = memory_[static_cast<size_t>(b)];
        if (w.t < m.t || m.last_seen.empty()) m = Memory{}, m.last_seen.assign(size_t(D * D), -1);  // a new episode
        m.t = w.t;
        for (int i = 0; i < cfg.n_perception; ++i) {
            const Cell& p = w.pos[size_t(i)];
            for (int r = std::max(0, p[0] - v); r <= std::min(D - 1, p[0] + v); ++r)
                for (int c = std::max(0, p[1] - v); c <= std::min(D - 1, p[1] + v); ++c) m.last_seen[size_t(r * D + c)] = w.t;
        }
        int* a = actions.data() + static_cast<size_t>(b * n);
        // perception agents: the stalest unclaimed cell, nearest first
        std::vector<unsigned char> claimed(size_t(D * D), 0);
        for (int i = 0; i < cfg.n_perception; ++i) {
            const Cell& p = w.pos[size_t(i)];
            int best = -1;
            for (int k = 0; k < D * D; ++k) {
                if (claimed[size_t(k)]) continue;
                if (best < 0) { best = k; continue; }
                const int sk = m.last_seen[size_t(k)], sb = m.last_seen[size_t(best)];
                const Cell ck{k / D, k % D}, cb{best / D, best % D};
                if (sk < sb || (sk == sb && dist(p, ck) < dist(p, cb))) best = k;
            }
            if (best < 0) best = p[0] * D + p[1];
            claimed[size_t(best)] = 1;
            a[i] = step_toward(p, {best / D, best % D});
        }
        // action agents: the nearest discovered fire, a live front's cell first
        std::vector<unsigned char> front(size_t(D * D), 0);
        for (const fire::Front& f : w.fronts)
            if (f.alive) front[size_t(int(f.x) * D + int(f.y))] = 1;
        for (int i = cfg.n_perception; i < n; ++i) {
            const Cell& p = w.pos[size_t(i)];
            int best = -1, best_key = 0;
            for (int k = 0; k < D * D; ++k) {
                if (!(w.burning[size_t(k)] && w.discovered[size_t(k)])) continue;
                const int key = dist(p, {k / D, k % D}) + (front[size_t(k)] ? 0 : 4 * D);
                if (best < 0 || key < best_key) best = k, best_key = key;
            }
            const Cell target = best < 0 ? Cell{D / 2, D / 2} : Cell{best / D, best % D};
            a[i] = best >= 0 && p == target ? int(fire::DOUSE) : step_toward(p, target);
        }
    }
}

std::vector<std::string> reference_policies(const Game& game) {
    if (game.kind() == "grid") return {"oracle", "search", "random"};
    if (game.kind() == "fire") return {"search", "random"};
    return {"random"};
}

std::unique_ptr<Policy> reference_policy(const std::string& name, const Game& game) {
    const bool grid = game.kind() == "grid", fire = game.kind() == "fire";
    if (name == "random") return std::make_unique<RandomPolicy>();
    if (name == "oracle" && grid) return std::make_unique<OraclePolicy>();
    if (name == "search" && grid) return std::make_unique<SearchPolicy>();
    if (name == "search" && fire) return std::make_unique<FireSearchPolicy>();
    std::string known;
    for (const std::string& p : reference_policies(game)) known += (known.empty() ? "" : ", ") + p;
    throw std::invalid_argument("--policy " + name + ": the " + game.kind() + " game's reference policies are " + known);
}

}  // namespace hn::env
