// rl/train/trainer.h — multi-agent heterogeneous actor-critic (paper eq. 9).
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
// parallel/threads.h), so that on a busy machine an idle thread gives its
// core away instead of spinning for it; gradients are summed in shard order and the
// master parameters are copied back to every replica after the step.
// Everything random comes from per-world seeded Rngs whose state is in the
// checkpoint, so the same seed and thread count give the same run, a resumed
// run continues exactly, and every world plays the same episodes whatever
// the thread count (the gradients then differ only by float summation order).
// Processes (parallel::Comm, e.g. `mpirun -np N`): the batch is first split into one
// contiguous slice per process, then each slice into shards; the statistics and
// the gradients are summed over the processes (one sum of a flat buffer per
// update), and each process steps its own identical copy of the parameters. N
// processes of T threads play exactly the worlds and shards of one process of
// N x T threads; the sums differ only in float summation order (with 2
// processes not even that: a + b is b + a, so the run is bit for bit the same).
#pragma once

#include "autograd/optim.h"
#include "parallel/comm.h"
#include "io/safetensors.h"
#include "rl/train/checkpoint.h"
#include "rl/train/config.h"
#include "rl/train/optimizer.h"

#include <map>
#include <memory>
#include <string>

namespace hn {
class WorkerPool;
}

namespace hn::rl {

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
    double bit_entropy = 0;  // with a bit-entropy penalty: the sampled bits' mean entropy (nats)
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

// For a checkpoint trained on another configuration of the game (a smaller grid): the row
// maps of the model's observation encoders (TeamPolicy::observation_inputs through
// env::Game::observation_map) for io::load_matching_params; empty when none applies (the same
// game, another kind of game, or classes whose maps differ on a shared encoder).
std::map<std::string, std::vector<int>> observation_row_maps(const io::SafetensorsFile& file, const env::Game& game,
                                                             const Model& model);

class Trainer {
public:
    // threads: how many shards this process's part of the batch is split into (at most
    // its worlds; 1 = serial). comm: the job's processes; each plays a contiguous slice of
    // the batch (world w is seeded as in a one-process run), gradients and statistics are
    // summed over them, and every process keeps identical parameters (compared by hash
    // after every epoch). The default is a one-process job.
    explicit Trainer(const TrainConfig& cfg, int threads = 1, parallel::Comm& comm = parallel::single_process());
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
    // Before the first update: every parameter the file (a checkpoint of a related model, read
    // by read_checkpoint) holds under the same name and shape replaces the seed's; the rest,
    // the optimizer state and the generators stay as they were (io::load_matching_params).
    // The observation encoders' rows are mapped when the file was trained on another
    // configuration of the game (observation_row_maps): a curriculum from a smaller grid.
    io::MatchedParams init_parameters(const io::SafetensorsFile& file, const std::string& path);

    // FNV-1a hash of the master parameters' bytes (equal on every process of a job).
    uint64_t parameter_hash() const;

private:
    // Compares every process's parameter hash; throws parallel::JobError on all when they differ.
    void check_same_parameters();
    // Copies the master parameters' values into every shard's model.
    void copy_parameters_to_shards();
    // Sums the shards' gradients into the master (and over the processes), clips them,
    // takes one optimizer step at `lr` and copies the parameters back to every shard.
    // Returns the gradient norm before clipping.
    double step_parameters(double lr);
    TrainConfig cfg_;
    parallel::Comm* comm_;
    Model model_;  // the master parameters; the shards hold replicas
    std::vector<std::unique_ptr<Shard>> shards_;
    std::unique_ptr<RunOptimizer> optimizer_;  // rl/train/optimizer.h
    std::unique_ptr<WorkerPool> pool_;  // a thread per shard (none with one shard)
    long updates_done_ = 0;
    int epochs_done_ = 0;
    long env_steps_ = 0;
    std::vector<float> flat_;  // (every parameter's scalars): the gradient sum over processes
};

}  // namespace hn::rl
