// rl/learned_policy.h — a trained Model as an env::Policy, for evaluation
// and rendering. Actions are sampled from the policy (as the paper
// evaluated), or greedy. The recurrent state is carried from step to step as
// plain values, so the tape holds one step at a time.
#pragma once

#include "env/policies.h"
#include "rl/model.h"

namespace hn::rl {

class LearnedPolicy : public env::Policy {
public:
    LearnedPolicy(Model& model, uint64_t seed, bool greedy = false) : model_(model), rng_(seed), greedy_(greedy) {}
    std::string name() const override { return model_.name() + (greedy_ ? ", greedy" : ""); }
    void begin_episodes(const env::VecEnv& env) override;
    void act(env::VecEnv& env, std::vector<int>& actions) override;

private:
    Model& model_;
    Rng rng_;
    bool greedy_;
    Tape<float> tape_;
    std::vector<Matf> h_, c_;
    std::vector<float> gates_;
};

}  // namespace hn::rl
