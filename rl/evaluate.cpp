#include "rl/evaluate.h"

#include "env/eval_set.h"
#include "io/json.h"

#include <cmath>
#include <cstdio>

namespace hn::rl {

std::string preset_name(const env::EnvConfig& c) {
    auto same_team = [&](const env::EnvConfig& p) {
        return c.dim == p.dim && c.n_predators == p.n_predators && c.n_capture == p.n_capture;
    };
    if (same_team(env::EnvConfig::pp())) return "pp";
    if (same_team(env::EnvConfig::pcp())) return "pcp";
    return "custom";
}

EvalResult evaluate(const env::EnvConfig& cfg, env::Policy& policy, int episodes, uint64_t seed,
                    const std::string& env_name) {
    return evaluate(cfg, policy, env::eval_starts(cfg, episodes), seed, env_name, "ours");
}

EvalResult evaluate(const env::EnvConfig& cfg, env::Policy& policy, const std::vector<env::StartConfig>& starts,
                    uint64_t seed, const std::string& env_name, const std::string& starts_name) {
    const int episodes = int(starts.size());
    env::VecEnv venv(cfg, episodes, seed, /*auto_reset=*/false);
    venv.reset(starts);
    policy.begin_episodes(venv);
    std::vector<env::EpisodeStats> stats;
    std::vector<int> actions;
    while (!venv.all_over()) {
        policy.act(venv, actions);
        venv.step(actions);
        stats.insert(stats.end(), venv.finished().begin(), venv.finished().end());
    }
    EvalResult r;
    r.env = env_name;
    r.policy = policy.name();
    r.starts = starts_name;
    r.episodes = episodes;
    double s = 0, s2 = 0, rw = 0, rw2 = 0, ok = 0;
    for (const env::EpisodeStats& e : stats) {
        s += e.steps;
        s2 += double(e.steps) * e.steps;
        rw += e.mean_reward;
        rw2 += double(e.mean_reward) * e.mean_reward;
        ok += e.success;
    }
    const double n = static_cast<double>(stats.size());
    r.avg_steps = s / n;
    r.avg_reward = rw / n;
    r.success_rate = ok / n;
    // standard error of the mean, with the sample (n-1) variance
    auto se = [n](double sum, double sum2) {
        if (n < 2) return 0.0;
        const double var = std::max(0.0, (sum2 - sum * sum / n) / (n - 1));
        return std::sqrt(var / n);
    };
    r.se_steps = se(s, s2);
    r.se_reward = se(rw, rw2);
    return r;
}

std::string EvalResult::to_json() const {
    io::JsonObject o;
    o.add("env", env).add("policy", policy).add("starts", starts).add("episodes", episodes).add("avg_steps", avg_steps)
        .add("se_steps", se_steps).add("success_rate", success_rate).add("avg_reward", avg_reward)
        .add("se_reward", se_reward);
    return o.str();
}

std::string EvalResult::summary() const {
    char buf[1024];
    std::snprintf(buf, sizeof buf, "%s on %s, %d episodes (%s starts): avg steps %.2f +- %.2f, success %.1f%%, avg reward %.3f +- %.3f",
                  policy.c_str(), env.c_str(), episodes, starts.c_str(), avg_steps, se_steps, 100.0 * success_rate, avg_reward,
                  se_reward);
    return buf;
}

}  // namespace hn::rl
