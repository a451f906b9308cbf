// env/render.h — draw episodes in the terminal.
//
// A frame is the grid with one 4-character cell each: '.' empty, 'X' the prey,
// 'P' a predator, 'A' a capture agent, '*' a capture agent that has captured;
// letters stack ("XP" = a predator on the prey; "XPA+" = more than fit). Works on any recorded
// episode: record_episode() plays one with any Policy and keeps every frame.
#pragma once

#include "env/policies.h"

#include <ostream>
#include <string>
#include <vector>

namespace hn::env {

struct EpisodeRecord {
    EnvConfig cfg;
    std::vector<World> frames;               // frames[0] = start, frames[t] = after step t
    std::vector<std::vector<int>> actions;   // actions[t] = the actions of step t+1
};

std::string render_frame(const World& w, const EnvConfig& cfg);
// All frames, each headed by its step number and the actions that led to it.
void render_episode(const EpisodeRecord& rec, std::ostream& os);
EpisodeRecord record_episode(const EnvConfig& cfg, const StartConfig& start, Policy& policy, uint64_t seed);

}  // namespace hn::env
