// env/policies.h — the policy interface and the two reference policies.
//
//   OraclePolicy  knows where the prey is: walks a shortest path (rows first,
//                 then columns), then CAPTUREs (class A) or stays (class P).
//                 No policy can finish an episode in fewer steps: it is the
//                 lower bound every learned policy is measured against.
//   RandomPolicy  uniform over each agent's class actions, drawn from the
//                 env's per-environment Rng (so it is thread-count independent).
#pragma once

#include "env/vec_env.h"

#include <string>
#include <vector>

namespace hn::env {

class Policy {
public:
    virtual ~Policy() = default;
    virtual std::string name() const = 0;
    // Called when the envs start new episodes (after env.reset()).
    virtual void begin_episodes(const VecEnv& /*env*/) {}
    // Writes one action per agent: actions (batch * n_agents), env-major.
    virtual void act(VecEnv& env, std::vector<int>& actions) = 0;
};

// The oracle's action for one agent of one world.
int oracle_action(const World& w, const EnvConfig& cfg, int agent);

class OraclePolicy : public Policy {
public:
    std::string name() const override { return "oracle"; }
    void act(VecEnv& env, std::vector<int>& actions) override;
};

class RandomPolicy : public Policy {
public:
    std::string name() const override { return "random"; }
    void act(VecEnv& env, std::vector<int>& actions) override;
};

}  // namespace hn::env
