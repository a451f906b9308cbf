// env/fire_commander.h — FireCommander: a composite team must find a spreading wildfire
// and put it out; neither class can do it alone. The rules of one world.
//
// A dim x dim grid (cells (row, col), row 0 at the top; continuous coordinates x along the
// rows, y along the columns, a cell spanning [row, row + 1) x [col, col + 1)) with a team:
//   class 0 "P" (perception): sees a (2v+1)^2 window, cannot put fires out; 5 actions;
//   class 1 "A" (action):     blind, puts out fires; 6 actions (5 = DOUSE).
// Actions: 0 UP (row-1), 1 RIGHT, 2 DOWN, 3 LEFT, 4 STAY, 5 DOUSE. Moves off the grid leave the
// agent in place; agents never block each other.
//
// The fire (a simplified FARSITE): per episode a mean wind speed U0 ~ U[0, dim/5) and direction
// th0 ~ U[0, 2 pi); per cell a spread rate R ~ U(0, 7); pools of dim wind speeds ~ N(U0, 2) and
// dim directions ~ N(th0, 2). Each fire is a front, a point starting at its cell's centre. Each
// step a live front draws a speed U and a direction Theta uniformly from the pools and moves by
//   C = 0.5 (R - R / HB),  R the spread rate of the front's cell,
//   LB = 0.936 e^(0.2566 U) + 0.461 e^(-0.1548 U) - 0.397,  HB = (LB + s) / (LB - s),
//   s = sqrt(|LB^2 - 1|):  x += C sin(Theta),  y += C cos(Theta)
// (R / HB is computed as R (LB - s) / (LB + s): LB >= 0.77 for every U, so it is always finite).
// A coordinate that would leave [0, dim) is clamped just inside, so a front slides along the
// border. The cell it lands in ignites (only that cell); a burning cell burns until it is put
// out. A wet (doused) cell never burns again, and a front that lands on it dies there.
// The draws of a step are a hash of (the episode's fire seed, step, front), so an episode's
// fire is the same whichever team plays it, until a douse changes it.
//
// Order within a step: every agent's move or DOUSE (a douse uses what was discovered up to the
// previous step), then the fronts move and ignite, then detection, then the rewards.
//   * detection: a burning cell within a P agent's window (Chebyshev distance <= v) is
//     discovered, for the whole team, from then on;
//   * DOUSE by an A agent on its own cell: if the cell burns and has been discovered, its fire
//     is out (a front standing on it is gone) and the cell is wet; otherwise it is a false
//     water drop;
//   * reward per agent per step: -0.1 x (number of burning cells after the step); an A agent
//     that doused the cell of a live front gets +10 instead, one that doused another burning
//     cell gets 0 instead; a false water drop adds -0.1 to that A agent;
//   * the episode succeeds at the first step after which no cell burns (every fire discovered
//     and put out); it ends then, or after max_steps steps.
//
// Observation of agent i, one row: for each cell of its window in row-major order, a block of
// dim^2 + 4 values: the one-hot of the cell's grid position (all zero outside the grid), then
// [A agents, outside (0/1), fire (burning), P agents] in that cell (a P agent counts itself).
// An A agent keeps its position one-hots and sees 0 in the four class channels, in its own row
// only. Fronts and wet cells are not observed. Agent order: all of class 0, then class 1.
#pragma once

#include "env/grid_world.h"

#include <vector>

namespace hn::env::fire {

enum Action : int { UP = 0, RIGHT = 1, DOWN = 2, LEFT = 3, STAY = 4, DOUSE = 5 };

constexpr float kBurningPenalty = -0.1f;   // per agent, per burning cell, per step
constexpr float kFrontReward = 10.0f;      // an A agent that puts out a live front's cell
constexpr float kFalseDropPenalty = -0.1f; // a douse on a cell that is not a discovered fire

struct FireConfig {
    int dim = 5;
    int n_perception = 2;  // class P
    int n_action = 1;      // class A
    int n_fires = 1;       // initial fires (fronts)
    int max_steps = 300;
    int vision = 1;        // P agents' window radius

    int n_agents() const { return n_perception + n_action; }
    int n_classes() const { return 2; }
    int class_of(int agent) const { return agent < n_perception ? 0 : 1; }
    int count(int cls) const { return cls == 0 ? n_perception : n_action; }
    int first_agent(int cls) const { return cls == 0 ? 0 : n_perception; }
    int n_actions(int cls) const { return cls == 0 ? 5 : 6; }
    int cells_seen() const { int w = 2 * vision + 1; return w * w; }
    int cell_width() const { return dim * dim + 4; }
    int obs_width(int /*cls*/) const { return cells_seen() * cell_width(); }
    const char* class_name(int cls) const { return cls == 0 ? "P" : "A"; }
    // Throws std::invalid_argument naming the bad field and its allowed range.
    void validate() const;
};

// Where an episode starts and how its fire behaves: everything random in it.
struct FireStart {
    std::vector<Cell> agents;       // (n_agents)
    std::vector<Cell> fires;        // (n_fires); agents and fires on distinct cells
    double wind_speed = 0;          // U0
    double wind_direction = 0;      // th0, radians
    std::vector<double> spread;     // (dim * dim) R per cell, row-major
    std::vector<double> speeds;     // (dim) the pool of wind speeds
    std::vector<double> directions; // (dim) the pool of directions
    uint64_t fire_seed = 0;         // keys the fronts' per-step draws
};

FireStart sample_fire_start(const FireConfig& cfg, Rng& rng);

struct Front {
    double x = 0, y = 0;
    bool alive = true;
};

struct FireWorld {
    std::vector<Cell> pos;                   // (n_agents)
    std::vector<unsigned char> burning;      // (dim * dim)
    std::vector<unsigned char> wet;          // (dim * dim)
    std::vector<unsigned char> discovered;   // (dim * dim): a burning cell the team has seen
    std::vector<Front> fronts;
    FireStart start;                         // the episode's draws
    int t = 0;
    bool over = false;
    std::vector<float> episode_reward;       // (n_agents)
    int burning_cells() const;
};

void reset_fire_world(FireWorld& w, const FireConfig& cfg, const FireStart& start);

// The move of one front by the rule above, given its draws (U, Theta) and its cell's spread
// rate; clamped just inside the grid. For tests and for the step.
void move_front(Front& f, double spread_rate, double speed, double direction, int dim);

// Plays one step. actions: (n_agents), already checked (env::Team::check_actions); rewards: (n_agents) written.
// Must not be called on a world that is over.
void step_fire_world(FireWorld& w, const FireConfig& cfg, const int* actions, float* rewards);
// Writes agent's observation into row (obs_width floats).
void encode_fire_obs(const FireWorld& w, const FireConfig& cfg, int agent, float* row);
bool fire_success(const FireWorld& w);

}  // namespace hn::env::fire
