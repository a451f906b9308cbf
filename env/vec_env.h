// env/vec_env.h — B worlds of any game (env/game.h) stepped together.
//
// Layout (env-major everywhere): agent j of env b has flat index b*n + j
// (n = agents per team); its observation is row b*count(c) + (j - first(c))
// of obs(c) for its class c. Each env has its own Rng, seeded from
// (seed, env index), and envs are stepped in parallel with OpenMP, so a run
// is identical at any thread count. A VecEnv may hold a slice of a larger
// batch: `first` is the global index of its env 0, and env b is seeded as
// env first + b of the whole batch would be (training splits its batch into
// one slice per thread this way).
//
// auto_reset = true: an env whose episode ends is recorded in finished() and
// restarts at once from a new random start; obs() then shows the new episode,
// while rewards()/done()/ended() still describe the step that ended the old one.
// auto_reset = false: an ended env stays over (its rows are frozen, rewards 0)
// until reset(); all_over() tells when a batch of whole episodes is complete.
// Actions are checked against the team's classes before any world moves. A copy clones
// every world with its generator: a snapshot (PPO replays the rollout from them).
#pragma once

#include "autograd/tensor.h"
#include "env/game.h"

#include <memory>
#include <vector>

namespace hn::env {

struct EpisodeStats {
    int env = 0;
    int steps = 0;            // steps played (max_steps on failure)
    bool success = false;
    float mean_reward = 0;    // episode reward, averaged over the team's agents
};

class VecEnv {
public:
    // One clone of `game` per world.
    VecEnv(const Game& game, int batch, uint64_t seed, bool auto_reset = true, int first = 0);
    VecEnv(const VecEnv& o);
    VecEnv& operator=(const VecEnv& o);
    VecEnv(VecEnv&&) = default;
    VecEnv& operator=(VecEnv&&) = default;

    void reset();                                   // every env from a fresh random start
    void reset(const std::vector<Start>& starts);   // env b from starts[b] (starts.size() == batch)
    // actions: (batch * n_agents), env-major. Invalid actions throw before anything changes.
    void step(const std::vector<int>& actions);

    const Team& team() const { return team_; }
    int batch() const { return batch_; }
    int max_steps() const { return worlds_[0]->max_steps(); }
    const Matf& obs(int cls) const { return obs_[static_cast<size_t>(cls)]; }  // (batch*count(cls), obs_width(cls))
    const Matf& rewards() const { return rewards_; }  // (batch, n_agents): the last step's rewards
    bool done(int b, int agent) const { return done_[static_cast<size_t>(b * team_.n_agents() + agent)] != 0; }
    bool ended(int b) const { return ended_[static_cast<size_t>(b)] != 0; }  // did env b's episode end in the last step
    bool over(int b) const { return world(b).over(); }
    bool all_over() const;
    const std::vector<EpisodeStats>& finished() const { return finished_; }  // episodes ended in the last step
    const Game& world(int b) const { return *worlds_[static_cast<size_t>(b)]; }
    // The agent's cell; std::invalid_argument when the game has no positions.
    Cell position(int b, int agent) const;
    int time_step(int b) const { return world(b).steps(); }
    Rng& rng(int b) { return rngs_[static_cast<size_t>(b)]; }
    const Rng& rng(int b) const { return rngs_[static_cast<size_t>(b)]; }

private:
    void encode(int b);  // writes env b's observation rows
    Team team_;
    int batch_;
    bool auto_reset_;
    std::vector<std::unique_ptr<Game>> worlds_;
    std::vector<Rng> rngs_;
    std::vector<Matf> obs_;                    // one per class
    Matf rewards_;
    std::vector<unsigned char> done_, ended_;  // (batch*n), (batch)
    std::vector<float> episode_reward_;        // (batch*n): summed over the episode so far
    std::vector<EpisodeStats> finished_;
    std::vector<EpisodeStats> last_stats_;     // per env, written when its episode ends
};

}  // namespace hn::env
