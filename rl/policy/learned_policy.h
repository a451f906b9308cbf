// rl/policy/learned_policy.h — a trained Model as an env::Policy, for evaluation
// and rendering. Actions are sampled from the policy (as the paper
// evaluated), or greedy. The recurrent state is carried from step to step as
// plain values, so the tape holds one step at a time. Binary messages are
// sampled (as the authors' code evaluates), or with greedy_bits deterministic
// (bit = 1 iff P(bit = 1) > 1/2); the draws are keyed by (seed, step, world).
#pragma once

#include "env/policies.h"
#include "rl/policy/model.h"

namespace hn::rl {

class LearnedPolicy : public env::Policy {
public:
    LearnedPolicy(Model& model, uint64_t seed, bool greedy = false, bool greedy_bits = false)
        : model_(model), rng_(seed), seed_(seed), greedy_(greedy), greedy_bits_(greedy_bits) {}
    std::string name() const override { return model_.name() + (greedy_ ? ", greedy" : ""); }
    void begin_episodes(const env::VecEnv& env) override;
    void act(env::VecEnv& env, std::vector<int>& actions) override;
    bool sent_bits(std::vector<double>& sent, std::vector<double>& real) const override;
    std::string messages() const override;

private:
    Model& model_;
    Rng rng_;
    uint64_t seed_;
    long step_ = 0;
    bool greedy_, greedy_bits_;
    Tape<float> tape_;
    std::vector<Matf> h_, c_;
    std::vector<float> gates_;
};

}  // namespace hn::rl
