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

// Reading that layout back (checked line by line: the column count for the team, whole
// numbers, cells inside the grid, no two entities on one cell) is env::Game::parse_starts
// (env/game.h, GridGame's check_start); start sets by name (ours, published, a file):
// env::load_starts.

}  // namespace hn::env
