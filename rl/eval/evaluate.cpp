#include "rl/eval/evaluate.h"

#include "io/json.h"
#include "io/parse.h"

#include <cmath>
#include <cstdio>

namespace hn::rl {

EvalResult evaluate(const env::Game& game, env::Policy& policy, int episodes, uint64_t seed,
                    const std::string& env_name) {
    return evaluate(game, policy, game.eval_starts(episodes), seed, env_name, "ours");
}

EvalResult evaluate(const env::Game& game, env::Policy& policy, const std::vector<env::Start>& starts,
                    uint64_t seed, const std::string& env_name, const std::string& starts_name) {
    const int episodes = int(starts.size());
    env::VecEnv venv(game, episodes, seed, /*auto_reset=*/false);
    venv.reset(starts);
    policy.begin_episodes(venv);
    std::vector<env::EpisodeStats> stats;
    std::vector<int> actions;
    std::vector<double> sent, real;
    double bits = 0, real_bits = 0, agent_steps = 0;
    bool counted = false;
    while (!venv.all_over()) {
        policy.act(venv, actions);
        if (policy.sent_bits(sent, real)) {
            counted = true;
            for (int b = 0; b < venv.batch(); ++b) {
                if (venv.over(b)) continue;
                bits += sent.at(size_t(b));
                real_bits += real.at(size_t(b));
                agent_steps += venv.team().n_agents();
            }
        }
        venv.step(actions);
        stats.insert(stats.end(), venv.finished().begin(), venv.finished().end());
    }
    EvalResult r;
    r.env = env_name;
    r.policy = policy.name();
    r.starts = starts_name;
    r.episodes = episodes;
    if (counted) {
        r.messages = policy.messages();
        r.bits_per_agent_step = agent_steps > 0 ? bits / agent_steps : 0.0;
        r.real_bits_per_agent_step = agent_steps > 0 ? real_bits / agent_steps : 0.0;
    }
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
    if (bits_per_agent_step >= 0) {
        o.add("messages", messages).add("bits_per_agent_step", bits_per_agent_step)
            .add("real_bits_per_agent_step", real_bits_per_agent_step);
        const double ratio = bandwidth_ratio();
        if (std::isfinite(ratio)) o.add("bandwidth_ratio", ratio);
        else o.add_raw("bandwidth_ratio", "null");  // nothing sent: JSON has no infinity
    } else {
        o.add_raw("messages", "null").add_raw("bits_per_agent_step", "null").add_raw("real_bits_per_agent_step", "null")
            .add_raw("bandwidth_ratio", "null");
    }
    return o.str();
}

double EvalResult::bandwidth_ratio() const {
    if (bits_per_agent_step < 0) return -1;
    if (bits_per_agent_step == 0) return real_bits_per_agent_step > 0 ? INFINITY : 1.0;
    return real_bits_per_agent_step / bits_per_agent_step;
}

std::string EvalResult::summary() const {
    char buf[1024];
    std::snprintf(buf, sizeof buf, "%s on %s, %d episodes (%s starts): avg steps %.2f +- %.2f, success %.1f%%, avg reward %.3f +- %.3f",
                  policy.c_str(), env.c_str(), episodes, starts == "ours" ? "our" : io::printable(starts, 200).c_str(), avg_steps, se_steps,
                  100.0 * success_rate, avg_reward,
                  se_reward);
    std::string line = buf;
    if (bits_per_agent_step >= 0) {
        char b[256];
        const double ratio = bandwidth_ratio();
        if (bits_per_agent_step == 0)
            std::snprintf(b, sizeof b, "; messages %s: nothing sent", messages.c_str());
        else if (ratio == 1.0)
            std::snprintf(b, sizeof b, "; messages %s: %.0f bits per agent per step", messages.c_str(), bits_per_agent_step);
        else
            std::snprintf(b, sizeof b, "; messages %s: %.1f bits per agent per step (real-valued: %.0f, %.0fx fewer)",
                          messages.c_str(), bits_per_agent_step, real_bits_per_agent_step, ratio);
        line += b;
    }
    return line;
}

}  // namespace hn::rl
