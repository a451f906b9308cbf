// rl/train/config.h — a training run's settings: the recipe, the model, the environment,
// the seed; their names (one table per enum), their metadata form (config.json and
// checkpoints) and their validation.
#pragma once

#include "io/enum_names.h"
#include "env/grid_game.h"
#include "rl/policy/model.h"

#include <map>
#include <string>

namespace hn::rl {

enum class OptimizerKind { adam, rmsprop };
inline constexpr io::EnumNames<OptimizerKind, 2> kOptimizerNames{
    "optimizer", {{{OptimizerKind::adam, "adam"}, {OptimizerKind::rmsprop, "rmsprop"}}}};
static_assert(kOptimizerNames.size() == size_t(OptimizerKind::rmsprop) + 1, "every optimizer has a name");
inline const char* to_string(OptimizerKind k) { return kOptimizerNames.name(k); }

enum class RolloutKind { segments, episodes };
inline constexpr io::EnumNames<RolloutKind, 2> kRolloutNames{
    "rollout", {{{RolloutKind::segments, "segments"}, {RolloutKind::episodes, "episodes"}}}};
static_assert(kRolloutNames.size() == size_t(RolloutKind::episodes) + 1, "every rollout kind has a name");
inline const char* to_string(RolloutKind k) { return kRolloutNames.name(k); }

struct TrainConfig {
    std::string env_name = "pcp";  // recorded only; the rules are in `game`
    env::GamePtr game = env::GridGame::make(env::EnvConfig::pcp());  // a prototype world: any game (env/game.h)
    ModelConfig model;
    uint64_t seed = 1;
    int batch = 32;             // worlds per update, played together
    RolloutKind rollout = RolloutKind::segments;
    int segment = 0;            // steps per world per update (segments rollouts); 0 = env.max_steps
    bool lr_decay = true;       // linear decay of lr to 0 over epochs x updates_per_epoch
    bool entropy_decay = true;  // the entropy weight decays the same way (a sharper policy at the end)
    int epochs = 1000;          // 25.6 M env-steps with the defaults below: the paper's budget
    int updates_per_epoch = 10;
    OptimizerKind optimizer = OptimizerKind::adam;
    double lr = 1e-3;
    double gamma = 1.0;
    double gae_lambda = 0.95;   // 1 = Monte-Carlo returns
    double policy_coef = 1.0;
    double value_coef = 0.5;
    double entropy_coef = 0.01;
    // Weight of a penalty on the entropy of the sampled message bits (Gumbel-Softmax bits
    // only; 0 = none, the published loss): the mean entropy per bit, added to the loss, makes
    // the bits decisive so that what a receiver reads is what the sender meant. Its weight
    // rises linearly from 0 at the first update to this at the last.
    double bit_entropy_coef = 0.0;
    double grad_clip = 0.75;
    int detach_every = 20;      // backprop through 20 LSTM steps (the published code: 5)
    // Passes over each rollout. 1: one actor-critic step (the paper's MAHAC). K > 1: PPO,
    // K optimizer steps per rollout, each after replaying the rollout's observations
    // through the current policy, with the ratio pi/pi_old of every taken action clipped
    // to [1 - ppo_clip, 1 + ppo_clip] (the clipped surrogate; advantages and value
    // targets stay the rollout's).
    int ppo_epochs = 1;
    double ppo_clip = 0.2;
    // Rewards are multiplied by this before returns and advantages (the statistics and
    // evaluations report the game's own): keeps the value targets of a game with large
    // rewards (FireCommander's -0.1 per burning cell per step, +10 a douse) near PP's scale.
    double reward_scale = 1.0;
    int checkpoint_every = 10;  // epochs
    // A checkpoint whose parameters of the same name and shape start the run (a fine-tuning
    // start: io::load_matching_params); empty = the seed's initialisation.
    std::string init_from;
    // Every setting as strings, for config.json and checkpoints, and back.
    std::map<std::string, std::string> to_metadata() const;
    static TrainConfig from_metadata(const std::map<std::string, std::string>& m);  // validated
    // Throws std::invalid_argument naming the first setting outside its allowed range, when
    // the batch has fewer worlds than the job has processes, or when memory_estimate() is
    // more than half of the machine's physical memory.
    void validate(int threads = 1, int processes = 1) const;
    // A generous estimate of the bytes a training run holds at its peak: parameters with their
    // gradients and optimizer state (and one replica per thread), the batch of worlds, and one
    // update's tape of activations and gradients. Used to refuse a run before it allocates.
    double memory_estimate(int threads = 1) const;
};

// The game as metadata ("env.game" = its kind, "env.<setting>" each setting) and back; a
// checkpoint without "env.game" holds a grid world.
std::map<std::string, std::string> env_metadata(const env::Game& g);
env::GamePtr env_from_metadata(const std::map<std::string, std::string>& m);

}  // namespace hn::rl
