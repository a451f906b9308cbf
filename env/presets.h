// env/presets.h — the named environments, in one table read by the command line,
// evaluation, reproduce and the benchmarks.
//
//   name    grid   team                          episode limit
//   pp      5x5    3 predators                   80
//   pcp     5x5    2 predators + 1 capture agent 80
//   pp10    10x10  5 predators                   80
//   pcp10   10x10  3 predators + 2 capture       80
//   pp20    20x20  10 predators                  200
//   pcp20   20x20  6 predators + 4 capture       200
//   fc      5x5    FireCommander: 2 perception + 1 action agent, one fire, vision 1, 300
// The grid presets are at vision 0 with blind capture agents (the paper's setting).
//
// The published start sets (the official code's fixed evaluation starts, compiled in
// from env/eval_sets/published_*.csv) exist for the 5x5 team of 3, the 10x10 team of 5
// and the 20x20 team of 10; a PP team reads a set's capture agents as predators, as
// the official code does when there are no capture agents.
#pragma once

#include "env/fire_commander.h"
#include "env/game.h"
#include "env/grid_world.h"

#include <string>
#include <string_view>
#include <vector>

namespace hn::env {

struct Preset {
    const char* name;
    const char* summary;  // "10x10, 3 predators + 2 capture agents, 80 steps"
    EnvConfig config;     // a grid preset's rules
    const char* kind = "grid";
    fire::FireConfig fire{};  // FireCommander's, when kind is "fire"
    GamePtr game() const;
    bool grid() const { return std::string_view(kind) == "grid"; }
};

const std::vector<Preset>& presets();
// The preset called `name`, or nullptr.
const Preset* find_preset(std::string_view name);
// The preset called `name`; std::invalid_argument naming the known ones otherwise.
const Preset& preset(std::string_view name);
// "pp, pcp, pp10, pcp10, pp20 or pcp20"
std::string preset_list();
std::vector<std::string> preset_names();
// The preset with cfg's grid and team (any episode limit or vision), else "custom".
std::string preset_name(const EnvConfig& cfg);
// The same for any game: a grid by its grid and team, FireCommander by its grid, team and
// fires; "custom" otherwise.
std::string preset_name(const Game& game);

// The published start set for cfg's grid and team, as CSV text in env/eval_set.h's layout,
// and its name ("pcp_10x10", the file env/eval_sets/published_pcp_10x10.csv); nullptr when there is none.
struct PublishedSet {
    const char* name;
    int dim, n_predators, n_capture;
};
const PublishedSet* published_set(const EnvConfig& cfg);
// The text of a published set by name (generated from env/eval_sets/published_*.csv).
const char* published_starts_csv(std::string_view name);
// "5x5 with 3 agents, 10x10 with 5, 20x20 with 10": for errors.
std::string published_sets_list();

}  // namespace hn::env
