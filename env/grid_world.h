// env/grid_world.h — the composite-team grid world: rules of one environment.
//
// A dim x dim grid (cells (row, col), row 0 at the top) with one stationary
// prey and a team of agents in classes:
//   class 0 "P" (perception / predator): observes a (2v+1)^2 window, 5 actions;
//   class 1 "A" (action / capture):      blind by default, 6 actions (5 = CAPTURE).
// Actions: 0 UP (row-1), 1 RIGHT (col+1), 2 DOWN (row+1), 3 LEFT (col-1), 4 STAY, 5 CAPTURE.
// Moves off the grid leave the agent in place. Agents never block each other.
//
// Rules (IC3Net-compatible; docs/method.md section 6):
//   * an agent on the prey's cell stays there: a predator on it is done and
//     ignores further actions; a capture agent on it can only CAPTURE, which
//     makes it done; CAPTURE anywhere else does nothing;
//   * reward per agent per step, computed after the move: -0.05 while not done,
//     0 once done ("mixed"); "cooperative" gives each agent on the prey
//     +0.05 x (number of agents on the prey), "competitive" +0.05 / that number;
//   * the episode ends when every agent is done (success) or after max_steps
//     steps; steps_taken is the number of steps played (max_steps on failure).
//     This holds in every reward mode (IC3Net's cooperative mode never ends
//     early; here a team that is all done is finished whatever it is paid).
// Agent order inside a team: all of class 0, then all of class 1.
//
// Observation of agent i, one row: for each cell of its window, in row-major
// window order, a block of dim^2 + 4 values: the one-hot of the cell's grid
// position (all zero outside the grid), then counts of
// [capture agents, outside (0/1), prey, predators] in that cell. A blind
// agent keeps its position one-hots but sees -1 in all four class channels;
// this touches only its own row (the published code's bug, which blanked the
// predators' view through a shared grid, is not reproduced).
#pragma once

#include "io/enum_names.h"

#include "autograd/random.h"
#include "env/game.h"

#include <array>
#include <string>
#include <vector>

namespace hn::env {

enum class RewardMode { mixed, cooperative, competitive };
inline constexpr io::EnumNames<RewardMode, 3> kRewardNames{
    "reward", {{{RewardMode::mixed, "mixed"}, {RewardMode::cooperative, "cooperative"}, {RewardMode::competitive, "competitive"}}}};
static_assert(kRewardNames.size() == size_t(RewardMode::competitive) + 1, "every reward mode has a name");
inline const char* to_string(RewardMode m) { return kRewardNames.name(m); }

enum Action : int { UP = 0, RIGHT = 1, DOWN = 2, LEFT = 3, STAY = 4, CAPTURE = 5 };

constexpr float kStepPenalty = -0.05f;
constexpr float kPreyReward = 0.05f;  // cooperative / competitive modes

struct EnvConfig {
    int dim = 5;             // grid side
    int vision = 0;          // predators' window radius (the paper: 0, only their own cell)
    int n_predators = 2;     // class P
    int n_capture = 1;       // class A
    int max_steps = 80;
    RewardMode reward = RewardMode::mixed;
    int capture_vision = -1; // -1: blind capture agents (window of `vision`, class channels -1)

    static EnvConfig pp() { EnvConfig c; c.n_predators = 3; c.n_capture = 0; return c; }
    static EnvConfig pcp() { return EnvConfig{}; }

    int n_agents() const { return n_predators + n_capture; }
    int n_classes() const { return 2; }
    int class_of(int agent) const { return agent < n_predators ? 0 : 1; }
    int count(int cls) const { return cls == 0 ? n_predators : n_capture; }
    int first_agent(int cls) const { return cls == 0 ? 0 : n_predators; }
    int n_actions(int cls) const { return cls == 0 ? 5 : 6; }
    bool blind(int cls) const { return cls == 1 && capture_vision < 0; }
    int window_radius(int cls) const { return cls == 1 && capture_vision >= 0 ? capture_vision : vision; }
    int cells(int cls) const { int w = 2 * window_radius(cls) + 1; return w * w; }
    int cell_width() const { return dim * dim + 4; }
    // Length of one observation row of class `cls` (the width a model sizes itself by).
    int obs_width(int cls) const { return cells(cls) * cell_width(); }
    const char* class_name(int cls) const { return cls == 0 ? "P" : "A"; }

    // Throws std::invalid_argument naming the bad field and its allowed range.
    void validate() const;
};

// Where an episode starts: the prey and every agent, all on distinct cells.
struct StartConfig {
    Cell prey{};
    std::vector<Cell> agents;
};

// Uniform start: n_agents + 1 distinct cells drawn without replacement.
StartConfig sample_start(const EnvConfig& cfg, Rng& rng);

// The whole state of one environment.
struct World {
    Cell prey{};
    std::vector<Cell> pos;        // (n_agents)
    std::vector<unsigned char> done;  // (n_agents): P on the prey / A captured
    int t = 0;                    // steps played
    bool over = false;
    std::vector<float> episode_reward;  // (n_agents): reward summed over the episode so far
};

void reset_world(World& w, const EnvConfig& cfg, const StartConfig& start);

// Plays one step. actions: (n_agents), already checked (env::Team::check_actions).
// rewards: (n_agents) written. Must not be called on a world that is over.
void step_world(World& w, const EnvConfig& cfg, const int* actions, float* rewards);

// Writes agent's observation into row (obs_width(class) floats).
// counts: per cell [capture agents, predators], from count_agents().
void count_agents(const World& w, const EnvConfig& cfg, std::vector<unsigned char>& counts);
void encode_obs(const World& w, const EnvConfig& cfg, const std::vector<unsigned char>& counts, int agent,
                float* row);

bool success(const World& w);

}  // namespace hn::env
