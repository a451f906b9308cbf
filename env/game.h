// env/game.h — the environment interface: what a game must tell the trainer, and the rules
// of one world behind it.
//
// A game has a team of agents in classes (class c: `count` agents, each with an observation
// row of `obs_width` floats and `n_actions` discrete actions; agents are numbered class by
// class), an episode limit, and settings that say which game it is. One Game object is one
// world: VecEnv (env/vec_env.h) clones a prototype once per world and steps the batch
// together, with auto-reset, rewards, dones and episode statistics, so a game only writes
// the rules of a single world:
//
//   draw_start(rng)   everything random about an episode, as numbers (a Start); the world's
//                     own randomness after that must follow from them (keep a seed in it),
//                     so a fixed start set replays exactly;
//   reset(start)      begin that episode;
//   step(actions, rewards)  one step of every agent (actions already checked against the team);
//   observe(agent, row)     the agent's observation row;
//   done / over / success / steps   the agent's part is finished / the episode ended / won /
//                     steps played (max_steps() on failure).
//
// start_columns() names a start's numbers (the columns of a start file). Optional:
// position() (grid cells, for communication-range graphs), render() (a text frame),
// action_name(), size() (a feature of HetNet's state node), published_starts(), check_start()
// and the start-file format (the defaults read and write one CSV row of numbers per episode).
// The trainer, evaluation, `render`, `reproduce` and the benchmarks use nothing else.
// examples/your_own_game.cpp is a complete game of its own in about a hundred lines.
#pragma once

#include "autograd/random.h"

#include <array>
#include <functional>
#include <map>
#include <stdexcept>
#include <memory>
#include <string>
#include <vector>

namespace hn::env {

using Cell = std::array<int, 2>;  // (row, col)

constexpr uint64_t kEvalSeed = 20220501;  // seeds every game's fixed evaluation set
constexpr int kEvalSetSize = 1000;        // the most episodes an evaluation set holds

struct AgentClass {
    std::string name;   // a node type name: letters, digits and '_' ("P", "A", "scout")
    int count = 0;      // agents of this class per team
    int obs_width = 0;  // floats per observation row
    int n_actions = 0;  // discrete actions 0 .. n_actions-1
};

// The team's classes, with the index helpers every model uses.
struct Team {
    std::vector<AgentClass> classes;

    int n_classes() const { return int(classes.size()); }
    int n_agents() const;
    int count(int cls) const { return classes[size_t(cls)].count; }
    int first_agent(int cls) const;
    int class_of(int agent) const;
    int obs_width(int cls) const { return classes[size_t(cls)].obs_width; }
    int n_actions(int cls) const { return classes[size_t(cls)].n_actions; }
    const char* class_name(int cls) const { return classes[size_t(cls)].name.c_str(); }
    // Throws std::invalid_argument naming the first class that cannot form a team (no class,
    // no agent, a width or action count below 1, an empty or repeated name).
    void validate() const;
    // The same classes in the same order, with the same counts, widths and action counts:
    // a model built for one can act in the other.
    bool operator==(const Team& o) const;
    bool operator!=(const Team& o) const { return !(*this == o); }
    // Throws std::invalid_argument("WHO: agent i (class P) got action a; allowed 0..k") for the
    // first agent whose action is outside [0, n_actions(its class)). actions: (n_agents).
    void check_actions(const int* actions, const char* who = "environment") const;
    std::string describe() const;  // "2 P (obs 29, 5 actions) + 1 A (obs 29, 6 actions)"
};

// An episode's start: numbers only (one row of a start file).
using Start = std::vector<double>;

class Game {
public:
    virtual ~Game() = default;

    // --- what the game is (fixed for the object's life)
    virtual std::string kind() const = 0;  // "grid", "fire", or your own
    // Every setting that changes the rules, as strings; make_game(kind(), settings())
    // rebuilds the game (checkpoints store them under "env.").
    virtual std::map<std::string, std::string> settings() const = 0;
    virtual const Team& team() const = 0;
    virtual int max_steps() const = 0;
    virtual std::unique_ptr<Game> clone() const = 0;  // the world with its state

    // --- starts
    virtual Start draw_start(Rng& rng) const = 0;
    // Names of a start's numbers, in order (the CSV header after "episode").
    virtual std::vector<std::string> start_columns() const = 0;
    // Throws StartError(k, why) when number k (from 0) of `s` cannot start an episode of this
    // game. The default checks only how many numbers there are.
    virtual void check_start(const Start& s) const;
    // The fixed evaluation set: episode k is the k-th draw from an Rng seeded with kEvalSeed
    // and this game's settings, unless the game keeps one of its own.
    virtual std::vector<Start> eval_starts(int episodes) const;
    // The start set published with a game's original code, or empty when there is none.
    virtual std::vector<Start> published_starts() const { return {}; }
    // Start files: a header ("episode", then start_columns()) and one episode per line. The
    // default reader checks each line (column count, numbers, check_start) and throws
    // std::invalid_argument("SOURCE: line L, column C: what is wrong").
    virtual std::string starts_csv(const std::vector<Start>& starts) const;
    virtual std::vector<Start> parse_starts(const std::string& text, const std::string& source) const;

    // --- one world
    virtual void reset(const Start& start) = 0;
    virtual void step(const int* actions, float* rewards) = 0;  // (n_agents) each; not over()
    virtual void observe(int agent, float* row) const = 0;      // obs_width(class_of(agent)) floats
    virtual bool done(int agent) const = 0;  // the agent's actions no longer matter this episode
    virtual bool over() const = 0;
    virtual bool success() const = 0;
    virtual int steps() const = 0;
    // The agent's cell, for graphs with a communication range; false when the game has none.
    virtual bool position(int /*agent*/, Cell& /*out*/) const { return false; }
    virtual std::string render() const { return ""; }  // a text frame, "" when none
    // The world's size, one of the features HetNet's state node reads (the grid side; 0 if none).
    virtual float size() const { return 0; }
    virtual std::string action_name(int /*cls*/, int action) const { return std::to_string(action); }
    // How class cls's observation columns correspond to those of `from`, another configuration
    // of a game (a smaller grid, say): per column of this game's row, the column of from's row
    // that means the same, or -1 for none; empty when there is no correspondence (the default).
    // `train --init-from` then maps the observation encoders' rows of a model trained on `from`
    // (a curriculum from a smaller world) instead of leaving them to the seed.
    virtual std::vector<int> observation_map(const Game& /*from*/, int /*cls*/) const { return {}; }
};

using GamePtr = std::shared_ptr<const Game>;

// The game of `kind` with these settings: the built-in "grid" (env/grid_game.h) and "fire"
// (env/fire_game.h), or one added with register_game(). Throws std::invalid_argument for an
// unknown kind or settings the game refuses. With a prefix, the settings are the entries of
// `settings` whose keys begin with it (a checkpoint's "env." entries), read without it.
using GameMaker = std::function<GamePtr(const std::map<std::string, std::string>& settings)>;
GamePtr make_game(const std::string& kind, const std::map<std::string, std::string>& settings,
                  const std::string& prefix = "");
// Lets checkpoints of your own game be resumed and evaluated (call once, before loading one).
void register_game(const std::string& kind, GameMaker maker);
std::vector<std::string> game_kinds();

struct StartError : std::invalid_argument {
    StartError(int index, const std::string& what) : std::invalid_argument(what), index(index) {}
    int index;  // which number of the start
};

// The rows of a start file, each split at its commas (the header and blank lines skipped):
// fn(cells, fail) reads one; fail(column, why) throws std::invalid_argument("SOURCE: line L,
// column C: why") (column 0: the line only). A file without a row is refused.
using StartRowFail = std::function<void(int column, const std::string& why)>;
using StartRowFn = std::function<void(const std::vector<std::string>& cells, const StartRowFail& fail)>;
void for_each_start_row(const std::string& text, const std::string& source, const StartRowFn& fn);

// The classes of a game whose settings name them (count, class_name, obs_width, n_actions per class).
template <class Config>
Team team_of(const Config& c) {
    Team t;
    for (int k = 0; k < c.n_classes(); ++k) t.classes.push_back({c.class_name(k), c.count(k), c.obs_width(k), c.n_actions(k)});
    return t;
}

// A start set by name: "ours" (eval_starts), "published" (published_starts; refused when the
// game has none), or the path of a CSV file (at most 16 MiB). episodes <= 0: all of the set
// (100 for "ours"); otherwise the first `episodes`, which the set must have.
std::vector<Start> load_starts(const Game& game, const std::string& spec, int episodes = 0);

}  // namespace hn::env
