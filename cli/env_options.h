// cli/env_options.h — the environment options every subcommand shares.
//
// --env picks a preset (env/presets.h: pp, pcp, pp10, pcp10, pp20, pcp20), then any
// of --dim, --vision, ... given on the command line override it.
#pragma once

#include "cli/enum_option.h"
#include "env/grid_world.h"
#include "env/presets.h"

#include <CLI/CLI.hpp>

#include <map>
#include <string>

namespace hn::cli {

struct EnvOptions {
    std::string preset = "pcp";
    env::EnvConfig overrides;  // only the fields given on the command line are used
    CLI::App* app = nullptr;

    void bind(CLI::App* a) {
        app = a;
        std::string help = "environment preset:";
        for (const env::Preset& p : env::presets()) help += std::string(" ") + p.name + " (" + p.summary + ");";
        help.back() = '.';
        a->add_option("--env", preset, help)->check(CLI::IsMember(env::preset_names()))->capture_default_str();
        a->add_option("--dim", overrides.dim, "grid side (default: the preset's)");
        a->add_option("--vision", overrides.vision, "predators' vision radius (default 0, the paper's; 2 is the easy variant: a predator sees nearly all of 5x5)");
        a->add_option("--predators", overrides.n_predators, "number of predators (class P)");
        a->add_option("--capture", overrides.n_capture, "number of capture agents (class A)");
        a->add_option("--max-steps", overrides.max_steps, "episode length limit (default: the preset's)");
        add_enum(a, "--reward", overrides.reward, env::kRewardNames, "reward mode: mixed, cooperative or competitive");
        a->add_option("--capture-vision", overrides.capture_vision,
                      "capture agents' vision radius; -1 = blind (default)");
    }

    static constexpr const char* kNames[] = {"--env", "--dim", "--vision", "--predators",
                                             "--capture", "--max-steps", "--reward", "--capture-vision"};

    // The environment comes with a checkpoint: env options given beside it are refused, not ignored.
    void exclude_with(CLI::Option* checkpoint) const {
        for (const char* n : kNames) checkpoint->excludes(n);
    }

    // The preset's name, or "custom" when the options changed its grid or team.
    std::string name() const { return env::preset_name(config()); }

    env::EnvConfig config() const {
        env::EnvConfig c = env::preset(preset).config;
        auto given = [&](const char* flag) { return app && app->count(flag) > 0; };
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
};

}  // namespace hn::cli
