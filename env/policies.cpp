#include "env/policies.h"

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
