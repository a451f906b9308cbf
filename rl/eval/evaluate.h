// rl/eval/evaluate.h — evaluation of any Policy on the fixed evaluation episodes.
//
// As in the paper: episodes played to the end with the policy's own
// (sampled, unless the policy is greedy) actions; reported as the mean over
// episodes of steps taken (a failure counts max_steps) with its standard
// error, the success rate, and the mean over episodes of the team-averaged
// cumulative reward.
#pragma once

#include "env/policies.h"

#include <string>

namespace hn::rl {

struct EvalResult {
    std::string env;       // a preset's name (env/presets.h) or "custom"
    std::string policy;
    std::string starts = "ours";  // which start set: ours, published, or a file
    int episodes = 0;
    double avg_steps = 0, se_steps = 0;
    double success_rate = 0;
    double avg_reward = 0, se_reward = 0;
    // The bandwidth, counted from what was sent: bits per agent per step over the agent-steps
    // played (every agent of a world until its episode ends), the same for the model with
    // real-valued messages, and their ratio; -1 where the policy counts nothing.
    std::string messages;  // how they were sent ("16 bits (gumbel), sampled bits"; "" if not counted)
    double bits_per_agent_step = -1, real_bits_per_agent_step = -1;
    double bandwidth_ratio() const;  // real / sent; 1 for real-valued, inf if nothing sent, -1 if not counted
    // fields: env, policy, starts, episodes, avg_steps, se_steps, success_rate, avg_reward, se_reward,
    // messages, bits_per_agent_step, real_bits_per_agent_step, bandwidth_ratio (null: not counted)
    std::string to_json() const;
    std::string summary() const;  // one human-readable line
};

// Plays the first `episodes` evaluation starts of the game (Game::eval_starts), all at once
// (one world per episode), with `seed` seeding the worlds' per-episode Rngs.
EvalResult evaluate(const env::Game& game, env::Policy& policy, int episodes, uint64_t seed,
                    const std::string& env_name);
// The same on the given starts (one episode each), recorded as set `starts_name`.
EvalResult evaluate(const env::Game& game, env::Policy& policy, const std::vector<env::Start>& starts,
                    uint64_t seed, const std::string& env_name, const std::string& starts_name);

}  // namespace hn::rl
