// rl/mahac.h — multi-agent heterogeneous actor-critic (paper eq. 9).
//
// One update:
//   1. the `batch` worlds start fresh episodes (each world its own seeded
//      Rng for its starts and another for its agents' actions);
//   2. the model acts in all of them for one rollout, sampling each agent's
//      action from its class's policy, the whole rollout on one tape, with
//      the recurrent state detached every `detach_every` steps (truncated
//      backprop through time). Two rollout kinds:
//        segments  `segment` steps for every world; a world whose episode ends
//                  restarts at once (its recurrent state zeroed), so every
//                  step of every world is a step of some episode and the cost
//                  per env-step does not depend on how good the policy is. An
//                  episode cut by the segment's end is bootstrapped with the
//                  critic's value of the state it reached.
//        episodes  one whole episode per world; the batch steps until its
//                  longest episode ends (finished worlds idle): the published
//                  code's accounting, kept for comparison.
//   3. each value row regresses to its return signal (the team's mean reward,
//      the class's mean, or the agent's own: rl/model.h), with GAE(gamma,
//      lambda) advantages; advantages are normalised per class over the
//      whole batch;
//   4. loss = policy_coef * mean(-log pi(a) * A) + value_coef * mean((V - R)^2)
//            - entropy_coef * mean(entropy), over the agent-steps that count
//      (an agent that is done, or an episode that is over, adds nothing);
//   5. gradients clipped to a global norm, one optimizer step (the learning
//      rate and the entropy weight optionally decay linearly to 0 over the run).
//   With ppo_epochs = K > 1 (PPO), steps 4-5 run K times on one rollout: each
//   later pass replays the rollout (the worlds as each step saw them, the same
//   actions, restarts and detaches) through the updated policy on a fresh tape
//   and weights each taken action by its ratio pi / pi_old, or by 0 where the
//   clipped surrogate is the smaller; advantages and value targets stay the
//   rollout's.
// Threads: the batch is split into one contiguous slice of worlds per thread
// (a "shard": its own replica of the model, tape and worlds), so each thread
// runs whole rollouts and backward passes on its own: two hand-offs per update
// (1 + K with PPO) to a pool of threads that sleep between them (WorkerPool,
// autograd/parallel.h), so that on a busy machine an idle thread gives its
// core away instead of spinning for it; gradients are summed in shard order and the
// master parameters are copied back to every replica after the step.
// Everything random comes from per-world seeded Rngs whose state is in the
// checkpoint, so the same seed and thread count give the same run, a resumed
// run continues exactly, and every world plays the same episodes whatever
// the thread count (the gradients then differ only by float summation order).
// Processes (dist::Comm, e.g. `mpirun -np N`): the batch is first split into one
// contiguous slice per process, then each slice into shards; the statistics and
// the gradients are summed over the processes (one sum of a flat buffer per
// update), and each process steps its own identical copy of the parameters. N
// processes of T threads play exactly the worlds and shards of one process of
// N x T threads; the sums differ only in float summation order (with 2
// processes not even that: a + b is b + a, so the run is bit for bit the same).
#pragma once

#include "dist/comm.h"
#include "autograd/optim.h"
#include "io/safetensors.h"
#include "rl/model.h"

#include <map>
#include <memory>
#include <string>

namespace hn {
class WorkerPool;
}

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

// The checkpoint format this build writes, in every checkpoint's metadata as
// "format_version". 1: the files before the key existed (they load as before);
// 2: the key itself. A newer format is refused with a message, not misread.
inline constexpr int kCheckpointFormat = 2;
// Throws when the metadata's format_version is newer than kCheckpointFormat (or malformed).
void check_checkpoint_format(const std::map<std::string, std::string>& metadata);

struct TrainConfig {
    std::string env_name = "pcp";  // recorded only; the rules are in `env`
    env::EnvConfig env = env::EnvConfig::pcp();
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
    double grad_clip = 0.75;
    int detach_every = 20;      // backprop through 20 LSTM steps (the published code: 5)
    // Passes over each rollout. 1: one actor-critic step (the paper's MAHAC). K > 1: PPO,
    // K optimizer steps per rollout, each after replaying the rollout's observations
    // through the current policy, with the ratio pi/pi_old of every taken action clipped
    // to [1 - ppo_clip, 1 + ppo_clip] (the clipped surrogate; advantages and value
    // targets stay the rollout's).
    int ppo_epochs = 1;
    double ppo_clip = 0.2;
    int checkpoint_every = 10;  // epochs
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

// Wall time of one update's phases (seconds; phases run inside the shards are
// those of shard 0, which runs in parallel with the others).
struct PhaseTimes {
    double act = 0;       // forward passes of the policy (observation encoding, graph, HetGAT, heads)
    double env = 0;       // sampling actions and stepping the worlds
    double loss = 0;      // returns, advantages and building the loss on the tape
    double backward = 0;  // the reverse pass
    double optim = 0;     // gradient reduction across shards, clipping, optimizer, parameter copy-back
    double total = 0;     // the whole update
    double cpu = 0;       // CPU seconds the update's threads got (the shards' and the caller's): cpu / total
                          // is how many cores it had, 2 on a quiet 2-core machine, fewer on a busy one
    PhaseTimes& operator+=(const PhaseTimes& o);
};

struct UpdateStats {
    long env_steps = 0;          // team-steps played in this update (over envs x steps)
    PhaseTimes time;
    int episodes = 0;
    double avg_steps = 0, success = 0, avg_reward = 0;
    double policy_loss = 0, value_loss = 0, entropy = 0, grad_norm = 0;
    // PPO (ppo_epochs > 1), in the last pass: the share of acting agent-steps whose ratio
    // was clipped, and the largest |ratio - 1|. 0 with one pass.
    double clip_fraction = 0, max_ratio_dev = 0;
};

struct EpochStats {
    int epoch = 0;
    long env_steps = 0;        // cumulative
    UpdateStats mean;          // averaged over the epoch's updates
    double seconds = 0;        // wall time of the epoch
};

struct Shard;

class Trainer {
public:
    // threads: how many shards this process's part of the batch is split into (at most
    // its worlds; 1 = serial). comm: the job's processes; each plays a contiguous slice of
    // the batch (world w is seeded as in a one-process run), gradients and statistics are
    // summed over them, and every process keeps identical parameters (compared by hash
    // after every epoch). The default is a one-process job.
    explicit Trainer(const TrainConfig& cfg, int threads = 1, dist::Comm& comm = dist::single_process());
    ~Trainer();
    UpdateStats update();
    EpochStats epoch();
    int epochs_done() const { return epochs_done_; }
    long env_steps() const { return env_steps_; }
    Model& model() { return model_; }
    const TrainConfig& config() const { return cfg_; }
    int shards() const { return int(shards_.size()); }
    // Shard k's tape (the benchmark's per-op profile of an update reads it).
    Tape<float>& shard_tape(int k);

    // Parameters, optimizer state and every world's generators, atomically written by the
    // job's root (a collective: every process calls it; a failed write throws on all).
    void save_checkpoint(const std::string& path) const;
    // Restores a checkpoint written by save_checkpoint for the same configuration
    // (from its path, or from the file already read by read_checkpoint).
    void load_checkpoint(const std::string& path);
    void load_checkpoint(const io::SafetensorsFile& file, const std::string& path);

    // FNV-1a hash of the master parameters' bytes (equal on every process of a job).
    uint64_t parameter_hash() const;

private:
    // Compares every process's parameter hash; throws dist::JobError on all when they differ.
    void check_same_parameters();
    // Sums the shards' gradients into the master (and over the processes), clips them,
    // takes one optimizer step at `lr` and copies the parameters back to every shard.
    // Returns the gradient norm before clipping.
    double step_parameters(double lr);
    TrainConfig cfg_;
    dist::Comm* comm_;
    Model model_;  // the master parameters; the shards hold replicas
    std::vector<std::unique_ptr<Shard>> shards_;
    Adam<float> adam_;
    RMSprop<float> rmsprop_;
    std::unique_ptr<WorkerPool> pool_;  // a thread per shard (none with one shard)
    long updates_done_ = 0;
    int epochs_done_ = 0;
    long env_steps_ = 0;
    std::vector<float> flat_;  // (every parameter's scalars): the gradient sum over processes
};

// Samples a row's action from its log-probabilities (greedy: the most likely).
int sample_action(const Matf& log_probs, Eigen::Index row, Rng& rng, bool greedy = false);

std::map<std::string, std::string> env_metadata(const env::EnvConfig& e);
env::EnvConfig env_from_metadata(const std::map<std::string, std::string>& m);

// The one reader of checkpoint files (rl/checkpoint.cpp): the file whole, its data
// checksum verified (a note on stderr when an older file has none) and its format
// version checked. Everything that restores a model goes through it.
io::SafetensorsFile read_checkpoint(const std::string& path);

// A model restored from a checkpoint for evaluation (its configuration is in the file).
struct LoadedModel {
    TrainConfig cfg;
    std::unique_ptr<Model> model;
};
LoadedModel load_model(const std::string& path);

}  // namespace hn::rl
