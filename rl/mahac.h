// rl/mahac.h — multi-agent heterogeneous actor-critic (paper eq. 9).
//
// One update:
//   1. `batch` environments start fresh episodes (each its own seeded Rng);
//   2. the model acts in all of them, step after step, until every episode
//      is over, sampling each agent's action from its class's policy; the
//      whole rollout stays on one tape, with the recurrent state detached
//      every `detach_every` steps (truncated backprop through time);
//   3. each value row regresses to its return signal (the team's mean reward,
//      the class's mean, or the agent's own: rl/model.h), with GAE(gamma,
//      lambda) advantages; advantages are normalised per class;
//   4. loss = policy_coef * mean(-log pi(a) * A) + value_coef * mean((V - R)^2)
//            - entropy_coef * mean(entropy), over the agent-steps that count
//      (an agent that is done, or an episode that is over, adds nothing);
//   5. gradients clipped to a global norm, one optimizer step.
// Everything random comes from seeded Rngs whose state is in the checkpoint,
// so the same seed and thread count give the same run, and a resumed run
// continues exactly.
#pragma once

#include "autograd/optim.h"
#include "rl/model.h"

#include <map>
#include <string>

namespace hn::rl {

enum class OptimizerKind { adam, rmsprop };

struct TrainConfig {
    std::string env_name = "pcp";  // recorded only; the rules are in `env`
    env::EnvConfig env = env::EnvConfig::pcp();
    ModelConfig model;
    uint64_t seed = 1;
    int batch = 32;             // episodes per update, played together
    int epochs = 100;
    int updates_per_epoch = 10;
    OptimizerKind optimizer = OptimizerKind::adam;
    double lr = 1e-3;
    double gamma = 1.0;
    double gae_lambda = 0.95;   // 1 = Monte-Carlo returns
    double policy_coef = 1.0;
    double value_coef = 0.5;
    double entropy_coef = 0.01;
    double grad_clip = 0.75;
    int detach_every = 5;
    int checkpoint_every = 10;  // epochs
    // Every setting as strings, for config.json and checkpoints, and back.
    std::map<std::string, std::string> to_metadata() const;
    static TrainConfig from_metadata(const std::map<std::string, std::string>& m);
};

struct UpdateStats {
    long env_steps = 0;          // team-steps played in this update (over envs x steps)
    int episodes = 0;
    double avg_steps = 0, success = 0, avg_reward = 0;
    double policy_loss = 0, value_loss = 0, entropy = 0, grad_norm = 0;
};

struct EpochStats {
    int epoch = 0;
    long env_steps = 0;        // cumulative
    UpdateStats mean;          // averaged over the epoch's updates
    double seconds = 0;        // wall time of the epoch
};

class Trainer {
public:
    explicit Trainer(const TrainConfig& cfg);
    UpdateStats update();
    EpochStats epoch();
    int epochs_done() const { return epochs_done_; }
    long env_steps() const { return env_steps_; }
    Model& model() { return model_; }
    const TrainConfig& config() const { return cfg_; }

    // Parameters, optimizer state and every Rng, atomically written.
    void save_checkpoint(const std::string& path) const;
    // Restores a checkpoint written by save_checkpoint for the same configuration.
    void load_checkpoint(const std::string& path);

private:
    TrainConfig cfg_;
    Model model_;
    env::VecEnv venv_;
    Adam<float> adam_;
    RMSprop<float> rmsprop_;
    Rng rng_;  // action sampling
    Tape<float> tape_;
    int epochs_done_ = 0;
    long env_steps_ = 0;
};

// Samples a row's action from its log-probabilities (greedy: the most likely).
int sample_action(const Matf& log_probs, Eigen::Index row, Rng& rng, bool greedy = false);

std::map<std::string, std::string> env_metadata(const env::EnvConfig& e);
env::EnvConfig env_from_metadata(const std::map<std::string, std::string>& m);

}  // namespace hn::rl
