#include "env/presets.h"

#include "env/fire_game.h"
#include "env/grid_game.h"

#include <stdexcept>

namespace hn::env {

namespace {

EnvConfig team(int dim, int predators, int capture, int max_steps) {
    EnvConfig c;
    c.dim = dim;
    c.n_predators = predators;
    c.n_capture = capture;
    c.max_steps = max_steps;
    return c;
}

// The files in env/eval_sets/ (the name without "published_" and ".csv") and the team each was drawn for.
constexpr PublishedSet kPublished[] = {
    {"pcp_5x5", 5, 2, 1},
    {"pp_5x5", 5, 3, 0},
    {"pcp_10x10", 10, 3, 2},
    {"pcp_20x20", 20, 6, 4},
};

}  // namespace

const std::vector<Preset>& presets() {
    static const std::vector<Preset> table = {
        {"pp", "5x5, 3 predators, 80 steps", EnvConfig::pp()},
        {"pcp", "5x5, 2 predators + 1 capture agent, 80 steps", EnvConfig::pcp()},
        {"pp10", "10x10, 5 predators, 80 steps", team(10, 5, 0, 80)},
        {"pcp10", "10x10, 3 predators + 2 capture agents, 80 steps", team(10, 3, 2, 80)},
        {"pp20", "20x20, 10 predators, 200 steps", team(20, 10, 0, 200)},
        {"pcp20", "20x20, 6 predators + 4 capture agents, 200 steps", team(20, 6, 4, 200)},
        {"fc", "FireCommander, 5x5, 2 perception + 1 action agent, one fire, vision 1, 300 steps", EnvConfig{}, "fire",
         fire::FireConfig{}},
    };
    return table;
}

const Preset* find_preset(std::string_view name) {
    for (const Preset& p : presets())
        if (name == p.name) return &p;
    return nullptr;
}

std::vector<std::string> preset_names() {
    std::vector<std::string> names;
    for (const Preset& p : presets()) names.emplace_back(p.name);
    return names;
}

std::string preset_list() {
    const auto names = preset_names();
    std::string s;
    for (size_t i = 0; i < names.size(); ++i) s += (i == 0 ? "" : i + 1 == names.size() ? " or " : ", ") + names[i];
    return s;
}

const Preset& preset(std::string_view name) {
    if (const Preset* p = find_preset(name)) return *p;
    throw std::invalid_argument("unknown environment '" + std::string(name) + "' (known: " + preset_list() + ")");
}

GamePtr Preset::game() const { return grid() ? GridGame::make(config) : FireGame::make(fire); }

std::string preset_name(const Game& game) {
    if (const auto* g = dynamic_cast<const GridGame*>(&game)) return preset_name(g->config());
    if (const auto* f = dynamic_cast<const FireGame*>(&game)) {
        const fire::FireConfig& c = f->config();
        for (const Preset& p : presets())
            if (!p.grid() && c.dim == p.fire.dim && c.n_perception == p.fire.n_perception &&
                c.n_action == p.fire.n_action && c.n_fires == p.fire.n_fires)
                return p.name;
    }
    return "custom";
}

std::string preset_name(const EnvConfig& c) {
    for (const Preset& p : presets())
        if (p.grid() && c.dim == p.config.dim && c.n_predators == p.config.n_predators && c.n_capture == p.config.n_capture)
            return p.name;
    return "custom";
}

const PublishedSet* published_set(const EnvConfig& cfg) {
    for (const PublishedSet& s : kPublished)  // the set drawn for this very team first
        if (s.dim == cfg.dim && s.n_predators == cfg.n_predators && s.n_capture == cfg.n_capture) return &s;
    for (const PublishedSet& s : kPublished)  // then a capture team's set read as all predators
        if (s.dim == cfg.dim && cfg.n_capture == 0 && s.n_predators + s.n_capture == cfg.n_predators) return &s;
    return nullptr;
}

std::string published_sets_list() {
    std::string s;
    for (const PublishedSet& p : kPublished) {
        if (p.n_capture == 0) continue;  // the same starts as the capture team's of its size
        s += (s.empty() ? "" : ", ") + std::to_string(p.dim) + "x" + std::to_string(p.dim) + " with " +
             std::to_string(p.n_predators + p.n_capture) + " agents (" + std::to_string(p.n_predators) +
             " predators + " + std::to_string(p.n_capture) + " capture agents, or all predators)";
    }
    return s;
}

}  // namespace hn::env
