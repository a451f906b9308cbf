// rl/train/shard.h — one slice of a Trainer's batch, and the steps of an update that
// run on it (internal to rl/train/: rollout.cpp plays, loss.cpp learns, trainer.cpp hands
// the shards to the threads and steps the parameters, checkpoint.cpp saves and restores
// their generators).
#pragma once

#include "autograd/tape.h"
#include "env/vec_env.h"
#include "rl/policy/model.h"
#include "rl/train/trainer.h"

#include <array>
#include <chrono>
#include <vector>

namespace hn::rl {

// Seeds of world w's two generators (starts: inside VecEnv; actions: here).
inline uint64_t action_seed(uint64_t seed, int w) { return seed * 0x2545F4914F6CDD1DULL + 17 + 0x9E3779B97F4A7C15ULL * uint64_t(w); }

// One slice of the batch: worlds [first, first + count), a replica of the
// model, a tape, and what the rollout recorded.
struct Shard {
    struct Step {
        std::vector<Var<float>> logp;       // per class: (B*n_c, 1), the taken actions
        std::vector<Var<float>> log_probs;  // per class: (B*n_c, actions), the policy's
        Var<float> gate_logp;               // IC3Net: (N, 1)
        Var<float> bit_entropy;             // with --bit-entropy-coef: (1,1), the bits' mean entropy
        std::vector<Var<float>> values;
        std::vector<std::vector<int>> picked;  // per class: (B*n_c) the actions taken
        std::vector<int> gate_pick;            // IC3Net: (N) the gates taken
        std::vector<Matf> logp_old;            // PPO: per class, logp's values in the rollout
        Matf gate_logp_old;                    // PPO, IC3Net: gate_logp's values in the rollout
        std::vector<unsigned char> acting;  // (B*n), env-major: the agent's action mattered
        std::vector<unsigned char> running; // (B): the world was in an episode at this step
        std::vector<unsigned char> ended;   // (B): its episode ended with this step
        Matf rewards;                       // (B, n)
    };

    Shard(const TrainConfig& cfg, int first, int count)
        : first(first), model(cfg.game->team(), cfg.model, cfg.seed),
          venv(*cfg.game, count, cfg.seed ^ 0xE57E5EEDULL, cfg.rollout == RolloutKind::segments, first) {
        for (int b = 0; b < count; ++b) act_rng.emplace_back(action_seed(cfg.seed, first + b));
    }

    int first;
    Model model;
    env::VecEnv venv;
    std::vector<Rng> act_rng;  // per world: action sampling
    Tape<float> tape;
    std::vector<Step> steps;
    std::vector<env::VecEnv> snapshots;  // PPO: the worlds before each step's forward, for the replays
    double clipped = 0;                  // PPO: acting agent-steps whose ratio was clipped, last pass
    std::vector<Matf> bootstrap;  // per value entry: (rows, 1), the value after the last step
    // per value entry q: (rows, T) of values, returns, advantages; owner of each row
    std::vector<Matf> V, R, A;
    std::vector<std::vector<std::array<int, 3>>> owner;
    std::vector<Matf> adv;  // per class: (B*n_c, T), the acting agents' advantages
    UpdateStats st;
    double steps_sum = 0, success_sum = 0, reward_sum = 0;
    double n_act = 0, n_val = 0;
    std::vector<double> adv_s1, adv_s2, adv_n;  // per class
};

using Clock = std::chrono::steady_clock;
inline double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Truncated backprop through time: the recurrent state goes on as constants.
void detach_memory(PolicyMemory& mem);
// Step 2 (rollout.cpp): one rollout of the shard's worlds on its tape, update `update` of the run.
void rollout(Shard& sh, const TrainConfig& cfg, long update, PhaseTimes& tm);
// PPO (rollout.cpp): the rollout again, on a fresh tape, through the current parameters.
void replay(Shard& sh, const TrainConfig& cfg, long update, PhaseTimes& tm);
// Step 3 (loss.cpp): returns and advantages of the shard's rows, and its sums for the
// batch-wide normalisation.
void advantages(Shard& sh, const TrainConfig& cfg);
// Step 4 (loss.cpp): the shard's loss on its tape and its backward, for pass `pass` (> 0: PPO),
// with this update's weights of the entropy bonus and of the bits' entropy penalty.
float loss_and_backward(Shard& sh, const TrainConfig& cfg, int pass, double entropy_coef, double bit_entropy_coef,
                        const std::vector<double>& mean, const std::vector<double>& sd, double n_act, double n_val,
                        PhaseTimes& tm);

}  // namespace hn::rl
