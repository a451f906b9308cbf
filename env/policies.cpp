#include "env/policies.h"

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
    const EnvConfig& cfg = env.config();
    const int n = cfg.n_agents();
    actions.resize(static_cast<size_t>(env.batch() * n));
    for (int b = 0; b < env.batch(); ++b)
        for (int i = 0; i < n; ++i) actions[static_cast<size_t>(b * n + i)] = oracle_action(env.world(b), cfg, i);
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
    const EnvConfig& cfg = env.config();
    const int n = cfg.n_agents(), D = cfg.dim;
    actions.resize(static_cast<size_t>(env.batch() * n));
    if (static_cast<int>(memory_.size()) != env.batch()) begin_episodes(env);
    auto dist = [](const Cell& a, const Cell& b) { return std::abs(a[0] - b[0]) + std::abs(a[1] - b[1]); };
    for (int b = 0; b < env.batch(); ++b) {
        const World& w = env.world(b);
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
    const EnvConfig& cfg = env.config();
    const int n = cfg.n_agents();
    actions.resize(static_cast<size_t>(env.batch() * n));
    for (int b = 0; b < env.batch(); ++b)
        for (int i = 0; i < n; ++i)
            actions[static_cast<size_t>(b * n + i)] =
                static_cast<int>(env.rng(b).below(static_cast<uint64_t>(cfg.n_actions(cfg.class_of(i)))));
}

}  // namespace hn::env
