// env/eval_set.h — the fixed evaluation episodes.
//
// The paper's evaluation start positions were never published, so we fix our
// own: episode k of a team is the k-th draw of sample_start() from an Rng
// seeded with kEvalSeed and the team's shape (grid size, agents per class).
// Every evaluation uses these, so methods are compared on identical episodes.
// The lists for the presets are committed as CSV in env/eval_sets/
// (pp_5x5.csv, pcp_5x5.csv, pcp_10x10.csv, ...; 1000 episodes each, written by
// `hetnet eval-set --env NAME`), and a test checks that this generator still
// produces exactly them. CSV columns: episode, prey_row, prey_col, then
// row,col per agent (predators first).
#pragma once

#include "env/grid_world.h"

#include <string>
#include <vector>

namespace hn::env {


// The first `episodes` evaluation starts for cfg's team (episodes <= kEvalSetSize).
std::vector<StartConfig> eval_starts(const EnvConfig& cfg, int episodes = kEvalSetSize);
std::string eval_set_csv(const EnvConfig& cfg, const std::vector<StartConfig>& starts);

// Start configurations in that CSV layout (a header line, then one episode
// per line), checked line by line against cfg: the column count for its team,
// whole numbers, cells inside the grid, no two entities on one cell. Errors
// throw std::invalid_argument("SOURCE: line L, column C: what is wrong").
std::vector<StartConfig> parse_starts_csv(const std::string& text, const EnvConfig& cfg, const std::string& source);

// Start sets by name (ours, published, a file) for any game: env::load_starts (env/game.h).

}  // namespace hn::env
