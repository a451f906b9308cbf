// cli/env_options.h — the environment options every subcommand shares.
//
// --env picks a preset (env/presets.h: pp, pcp, pp10, pcp10, pp20, pcp20, fc), then any of
// --dim, --vision, ... given on the command line override it. --predators and --capture
// count the two classes of either game (FireCommander: perception and action agents);
// --reward and --capture-vision are the grid world's, --fires FireCommander's.
#pragma once

#include "cli/enum_option.h"
#include "env/fire_game.h"
#include "env/game.h"
#include "env/grid_game.h"
#include "env/presets.h"

#include <CLI/CLI.hpp>

#include <map>
#include <string>

namespace hn::cli {

struct EnvOptions {
    std::string preset = "pcp";
    env::EnvConfig overrides;  // only the fields given on the command line are used
    int fires = 1;
    CLI::App* app = nullptr;

    void bind(CLI::App* a) {
        app = a;
        std::string help = "environment preset:";
        for (const env::Preset& p : env::presets()) help += std::string(" ") + p.name + " (" + p.summary + ");";
        help.back() = '.';
        a->add_option("--env", preset, help)->check(CLI::IsMember(env::preset_names()))->capture_default_str();
        a->add_option("--dim", overrides.dim, "grid side (default: the preset's)");
        a->add_option("--vision", overrides.vision, "class P's vision radius (grid default 0, the paper's; 2 is the easy variant: a predator sees nearly all of 5x5; fc default 1)");
        a->add_option("--predators", overrides.n_predators, "number of class P agents (predators; fc: perception agents)");
        a->add_option("--capture", overrides.n_capture, "number of class A agents (capture agents; fc: action agents)");
        a->add_option("--max-steps", overrides.max_steps, "episode length limit (default: the preset's)");
        add_enum(a, "--reward", overrides.reward, env::kRewardNames, "grid reward mode: mixed, cooperative or competitive");
        a->add_option("--capture-vision", overrides.capture_vision,
                      "grid capture agents' vision radius; -1 = blind (default)");
        a->add_option("--fires", fires, "fc: fires burning at the start (default 1)");
    }

    static constexpr const char* kNames[] = {"--env",       "--dim",    "--vision",         "--predators", "--capture",
                                             "--max-steps", "--reward", "--capture-vision", "--fires"};

    // The environment comes with a checkpoint: env options given beside it are refused, not ignored.
    void exclude_with(CLI::Option* checkpoint) const {
        for (const char* n : kNames) checkpoint->excludes(n);
    }

    // The preset's name, or "custom" when the options changed its grid or team.
    std::string name() const { return env::preset_name(*game()); }

    bool given(const char* flag) const { return app && app->count(flag) > 0; }

    // The grid world's rules (std::invalid_argument when --env names another game).
    env::EnvConfig config() const {
        const env::Preset& p = env::preset(preset);
        if (!p.grid()) throw std::invalid_argument("--env " + preset + " is not a grid world (pp, pcp, ...)");
        env::EnvConfig c = p.config;
        if (given("--fires")) throw std::invalid_argument("--fires is FireCommander's (--env fc), not the grid world's");
        if (given("--dim")) c.dim = overrides.dim;
        if (given("--vision")) c.vision = overrides.vision;
        if (given("--predators")) c.n_predators = overrides.n_predators;
        if (given("--capture")) c.n_capture = overrides.n_capture;
        if (given("--max-steps")) c.max_steps = overrides.max_steps;
        if (given("--reward")) c.reward = overrides.reward;
        if (given("--capture-vision")) c.capture_vision = overrides.capture_vision;
        c.validate();
        return c;
    }

    env::GamePtr game() const {
        const env::Preset& p = env::preset(preset);
        if (p.grid()) return env::GridGame::make(config());
        for (const char* grid_only : {"--reward", "--capture-vision"})
            if (given(grid_only))
                throw std::invalid_argument(std::string(grid_only) + " is the grid world's, not FireCommander's (--env " + preset + ")");
        env::fire::FireConfig c = p.fire;
        if (given("--dim")) c.dim = overrides.dim;
        if (given("--vision")) c.vision = overrides.vision;
        if (given("--predators")) c.n_perception = overrides.n_predators;
        if (given("--capture")) c.n_action = overrides.n_capture;
        if (given("--max-steps")) c.max_steps = overrides.max_steps;
        if (given("--fires")) c.n_fires = fires;
        return env::FireGame::make(c);
    }
};

}  // namespace hn::cli
