// rl/policy/policy.h — what every team policy (HetNet, CommNet, IC3Net) is to the
// trainer: the TeamPolicy interface, its recurrent memory between steps and one step's
// outputs.
#pragma once

#include "autograd/nn.h"
#include "autograd/random.h"
#include "env/vec_env.h"

#include <string>
#include <utility>

#include <unordered_map>
#include <vector>

namespace hn::rl {

// Recurrent state, as Vars on the step's tape. HetNet: one LSTMState per
// class, (B*n_c, H). CommNet / IC3Net: one shared LSTMState over all agents
// (class-major rows) in lstm[0], and IC3Net's last gate actions in gates.
struct PolicyMemory {
    std::vector<LSTMState<float>> lstm;
    std::vector<float> gates;  // IC3Net: (sum_c B*n_c), 1 = the agent communicates
};

// Where one forward's random messages come from (binary messages with Gumbel noise): the
// draws of world w's agents are a function of (key, w, agent, bit), so a later pass that
// replays a step with the same key sees the same bits, whatever the thread or process.
struct MessageNoise {
    bool sample = false;   // false: deterministic bits (1 iff P(bit = 1) > 1/2)
    uint64_t key = 0;      // the step's key
    int first_world = 0;   // the global index of the forward's world 0
    bool train = false;    // a training forward: Binarize::relaxed sends its soft samples
    bool entropy = false;  // report the sampled bits' entropy (PolicyOutput::bit_entropy)
};

// The key of step `t` of update `update` of a run seeded `seed` (training), or of step t of
// an evaluation seeded `seed` (update = -1).
inline uint64_t message_key(uint64_t seed, long update, long t) {
    return mix64(mix64(seed ^ 0xB175B175B175ULL) ^ mix64(uint64_t(update) * 0x100000001B3ULL + uint64_t(t)));
}

// The odds u / (1 - u) of one uniform draw of `noise`: bit m of agent j (index within its
// class) of world w (the forward's local index), for the message source `salt` (a layer and
// class). Its log is a standard logistic draw; logistic_draws takes the logs of a whole
// matrix of them at once (vectorised: the draws cost a small part of a forward).
inline float message_odds(const MessageNoise& noise, uint64_t salt, int w, int j, int m) {
    const uint64_t world = uint64_t(noise.first_world) + uint64_t(w);
    const double u = hashed_uniform(mix64(noise.key ^ mix64(salt)), (world << 32) | (uint64_t(j) << 8) | uint64_t(m));
    return float(u / (1.0 - u));
}
// Odds to logistic draws, in place.
inline void logistic_draws(Matf& odds) { odds = odds.array().log().matrix(); }

// The draws of recent forwards by (key, world offset, source): a PPO pass replaying a step
// finds the rollout's draws here instead of drawing them again. Bounded: it forgets
// everything once it holds `kCapacity` matrices (a few updates' worth).
class NoiseCache {
public:
    static constexpr size_t kCapacity = 4096;
    // The (rows, cols) draws of `source` for this forward, made by fill(L) when not held.
    template <class Fill>
    const Matf& draws(const MessageNoise& noise, uint64_t source, Eigen::Index rows, Eigen::Index cols, Fill fill) {
        const uint64_t k = mix64(noise.key ^ mix64(source)) ^ mix64(uint64_t(noise.first_world) + 0x51ED);
        auto it = cache_.find(k);
        if (it != cache_.end() && it->second.rows() == rows && it->second.cols() == cols) return it->second;
        if (cache_.size() >= kCapacity) cache_.clear();
        Matf& m = cache_[k];
        m.resize(rows, cols);
        fill(m);
        return m;
    }

private:
    std::unordered_map<uint64_t, Matf> cache_;
};

// Samples a row's action from its log-probabilities (greedy: the most likely).
int sample_action(const Matf& log_probs, Eigen::Index row, Rng& rng, bool greedy = false);

struct PolicyOutput {
    std::vector<Var<float>> log_probs;  // per class: (B*n_c, n_actions_c)
    std::vector<Var<float>> values;     // HetNet: see rl/hetnet.h's critic table; CommNet: per class (B*n_c, 1)
    Var<float> gate_log_probs;          // IC3Net only: (sum_c B*n_c, 2), class-major rows
    // Asked for by MessageNoise::entropy, with Gumbel-Softmax bits (gumbel or relaxed): (1,1)
    // the mean entropy (nats) of the forward's sampled bits, over every agent, bit and layer.
    Var<float> bit_entropy;
};

// Which return a value row predicts, for the agents it serves.
//   team_mean  the mean return over the team's agents (centralized critic; CommNet)
//   class_mean the mean return over the class's agents in the team (per-class critic)
//   own        the agent's own return (per-agent critic; IC3Net)
enum class ValueTarget { team_mean, class_mean, own };

// A team policy with its critic, as the trainer and the evaluation drive it (rl::Model
// holds one; rl/hetnet.h and rl/commnet.h are the two families). B teams are stepped at
// once; class c's agent j of team b is row b*n_c + j of the class's outputs.
class TeamPolicy {
public:
    virtual ~TeamPolicy() = default;
    // The recurrent state of `batch` teams at the start of an episode; also starts a new rollout.
    virtual PolicyMemory initial_memory(Tape<float>& tape, int batch) = 0;
    // One step for every team of `env`; `memory` is read and replaced by the new state.
    virtual PolicyOutput forward(Tape<float>& tape, const env::VecEnv& env, PolicyMemory& memory,
                                 const MessageNoise& noise) = 0;
    // Per team, the bits its agents sent each other in the last forward, and what the same
    // policy with real-valued messages would have sent.
    virtual const std::vector<double>& sent_bits() const = 0;
    virtual const std::vector<double>& real_bits() const = 0;
    // Where class c's agent j of team b (of B) lives in PolicyMemory: {entry of lstm, row}
    // (the row of `gates` too, for a gated policy).
    virtual std::pair<int, int> memory_row(int B, int c, int b, int j) const = 0;
    // Which entry of PolicyOutput::values, and which row of it, is that agent's baseline.
    virtual std::pair<int, int> value_of(int b, int c, int j) const = 0;
    virtual ValueTarget value_target() const = 0;
    // True if the policy also samples a gate action per agent (PolicyOutput::gate_log_probs).
    virtual bool gated() const { return false; }
    // "hetnet (per-class critic)", "commnet", ... (without the message kind)
    virtual std::string name() const = 0;
    // The parameters whose rows are the observation columns of a class: {name, class}
    // (a curriculum maps them from another configuration of the game, env::Game::observation_map).
    virtual std::vector<std::pair<std::string, int>> observation_inputs() const { return {}; }
};

}  // namespace hn::rl
