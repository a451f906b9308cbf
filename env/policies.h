// env/policies.h — the policy interface and the two reference policies.
//
//   OraclePolicy  knows where the prey is: walks a shortest path (rows first,
//                 then columns), then CAPTUREs (class A) or stays (class P).
//                 No policy can finish an episode in fewer steps: it is the
//                 lower bound every learned policy is measured against.
//   SearchPolicy  a team that communicates perfectly and plans simply: the
//                 predators share a record of every cell any of them has
//                 seen (their windows); before the prey is seen, each
//                 predator in turn walks to the nearest unseen cell not
//                 already claimed by a teammate (Manhattan distance, ties to
//                 the lowest cell index), and capture agents walk to the
//                 unseen cell nearest the centre of the unseen cells; once a
//                 predator sees the prey, everyone walks to it (as the oracle
//                 does) and capture agents CAPTURE. It uses only what the
//                 predators observe, shared at once: how close a learned team
//                 comes to it says how well it learned to communicate.
//                 Deterministic.
//   RandomPolicy  uniform over each agent's class actions, drawn from the
//                 env's per-environment Rng (so it is thread-count independent).
//                 Any game.
//   FireSearchPolicy  FireCommander's reference team: the perception agents
//                 sweep (each walks to the cell the team has gone longest
//                 without seeing, not claimed by a teammate; nearest first,
//                 ties to the lowest cell index) and share at once what they
//                 see; an action agent walks to the nearest discovered burning
//                 cell, preferring one under a live front, and DOUSEs on it;
//                 with nothing discovered it waits at the centre. Deterministic.
// Oracle and search are for the grid world; their act() refuses another game.
#pragma once

#include "env/grid_game.h"
#include "env/vec_env.h"

#include <memory>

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
    // A policy that sends messages over a channel: per world, the bits its agents sent each
    // other in the last act(), and what the same policy with real-valued (32-bit float)
    // messages would have sent. False (the default): nothing is counted (the reference teams).
    virtual bool sent_bits(std::vector<double>& /*sent*/, std::vector<double>& /*real*/) const { return false; }
    // How its messages are sent, in words ("" when nothing is counted).
    virtual std::string messages() const { return ""; }
};

// A reference policy by name for `game`: random (any game), oracle and search (grid),
// search (fire). std::invalid_argument naming what the game has otherwise.
std::unique_ptr<Policy> reference_policy(const std::string& name, const Game& game);
std::vector<std::string> reference_policies(const Game& game);

// The oracle's action for one agent of one world.
int oracle_action(const World& w, const EnvConfig& cfg, int agent);

class OraclePolicy : public Policy {
public:
    std::string name() const override { return "oracle"; }
    void act(VecEnv& env, std::vector<int>& actions) override;
};

class SearchPolicy : public Policy {
public:
    std::string name() const override { return "search"; }
    void begin_episodes(const VecEnv& env) override;
    void act(VecEnv& env, std::vector<int>& actions) override;

private:
    struct Memory {
        std::vector<unsigned char> seen;  // (dim*dim): a predator's window has covered the cell
        bool prey_known = false;
        Cell prey{};
        int t = -1;                       // the world's step count when last updated
    };
    std::vector<Memory> memory_;          // per world
};

// One step toward `to`: rows first, then columns (STAY when there).
int step_toward(const Cell& from, const Cell& to);

class RandomPolicy : public Policy {
public:
    std::string name() const override { return "random"; }
    void act(VecEnv& env, std::vector<int>& actions) override;
};

class FireSearchPolicy : public Policy {
public:
    std::string name() const override { return "search"; }
    void begin_episodes(const VecEnv& env) override;
    void act(VecEnv& env, std::vector<int>& actions) override;

private:
    struct Memory {
        std::vector<int> last_seen;  // (dim*dim): the step a P agent's window last covered it; -1 never
        int t = -1;
    };
    std::vector<Memory> memory_;
};

}  // namespace hn::env
