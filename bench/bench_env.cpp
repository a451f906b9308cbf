// Suite "env": environment throughput, B worlds stepped together with
// random actions (pre-drawn, so the policy's cost is not counted).
//
// Before timing, a grid batch is checked against the single-world reference
// (step_world + encode_obs on a copy) for a few steps. FireCommander (fc) runs
// through the same VecEnv.
#include "bench/suites.h"
#include "env/policies.h"
#include "env/presets.h"

#include <stdexcept>

namespace hn::bench {
namespace {

void check_against_single_worlds(const env::EnvConfig& cfg) {
    env::VecEnv venv(env::GridGame(cfg), 8, 3, /*auto_reset=*/false);
    std::vector<env::World> ref;
    for (int b = 0; b < 8; ++b) ref.push_back(env::as_grid(venv.world(b), "the env bench").world());
    env::RandomPolicy pol;
    std::vector<int> actions;
    std::vector<float> r(static_cast<size_t>(cfg.n_agents()));
    std::vector<unsigned char> counts;
    std::vector<float> row;
    const int n = cfg.n_agents();
    for (int t = 0; t < 20; ++t) {
        pol.act(venv, actions);
        venv.step(actions);
        for (int b = 0; b < 8; ++b) {
            if (!ref[static_cast<size_t>(b)].over)
                env::step_world(ref[static_cast<size_t>(b)], cfg, actions.data() + b * n, r.data());
            env::count_agents(ref[static_cast<size_t>(b)], cfg, counts);
            for (int i = 0; i < n; ++i) {
                const int c = cfg.class_of(i);
                row.assign(static_cast<size_t>(cfg.obs_width(c)), 0.0f);
                env::encode_obs(ref[static_cast<size_t>(b)], cfg, counts, i, row.data());
                const float* got = venv.obs(c).row(b * cfg.count(c) + i - cfg.first_agent(c)).data();
                if (!std::equal(row.begin(), row.end(), got))
                    throw std::runtime_error("env bench: batched observation differs from the single-world reference");
            }
        }
    }
}

}  // namespace

void run_env_suite(Report& report, const BenchOptions& opt) {
    const int B = opt.quick ? 64 : 512;
    for (const char* name : {"pcp", "pp", "fc"}) {
        const std::string case_name = std::string("step_") + name + "_b" + std::to_string(B);
        if (!opt.selected(case_name)) continue;
        const env::GamePtr game = env::preset(name).game();
        if (env::preset(name).grid()) check_against_single_worlds(env::preset(name).config);
        const env::Team& team = game->team();
        for (int threads : opt.threads) {
            set_threads(threads);
            env::VecEnv venv(*game, B, 7, /*auto_reset=*/true);
            env::RandomPolicy pol;
            std::vector<std::vector<int>> action_bank(64);
            for (auto& a : action_bank) pol.act(venv, a);
            size_t k = 0;
            const int steps_per_run = 50;
            Timing t = time_runs([&] {
                for (int s = 0; s < steps_per_run; ++s) venv.step(action_bank[k++ % action_bank.size()]);
            }, opt.timing);
            const double agent_steps = double(steps_per_run) * B * team.n_agents();
            report.add({"env", case_name,
                        {{"batch", std::to_string(B)}, {"threads", std::to_string(threads)}},
                        {{"env_steps_per_s", steps_per_run * B / t.median_s},
                         {"agent_steps_per_s", agent_steps / t.median_s},
                         {"us_per_batch_step", t.median_s / steps_per_run * 1e6},
                         {"cold_us_per_batch_step", t.cold_s / steps_per_run * 1e6}}});
        }
    }
}

}  // namespace hn::bench
