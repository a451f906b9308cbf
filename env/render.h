// env/render.h — draw episodes in the terminal.
//
// A frame is the game's own text picture (Game::render). The grid world's has one
// 4-character cell each: '.' empty, 'X' the prey, 'P' a predator, 'A' a capture agent, '*' a
// capture agent that has captured; letters stack ("XP" = a predator on the prey; "XPA+" =
// more than fit). record_episode() plays one episode of any game with any Policy and keeps
// every frame.
#pragma once

#include "env/policies.h"

#include <ostream>
#include <string>
#include <vector>

namespace hn::env {

struct EpisodeRecord {
    std::vector<std::string> frames;                // frames[0] = start, frames[t] = after step t
    std::vector<std::vector<std::string>> actions;  // actions[t] = the named actions of step t+1
    bool success = false;
    int steps = 0;
};

std::string render_frame(const World& w, const EnvConfig& cfg);  // the grid world's frame

// All frames, each headed by its step number and the actions that led to it.
void render_episode(const EpisodeRecord& rec, std::ostream& os);

EpisodeRecord record_episode(const Game& game, const Start& start, Policy& policy, uint64_t seed);

}  // namespace hn::env
