// cli/env_options.h — the environment options every subcommand shares.
//
// --env picks a preset (pp: 3 predators; pcp: 2 predators + 1 capture agent),
// then any of --dim, --vision, ... given on the command line override it.
#pragma once

#include "cli/enum_option.h"
#include "env/grid_world.h"

#include <CLI/CLI.hpp>

#include <map>
#include <string>

namespace hn::cli {

enum class Preset { pp, pcp };

struct EnvOptions {
    Preset preset = Preset::pcp;
    env::EnvConfig overrides;  // only the fields given on the command line are used
    CLI::App* app = nullptr;

    void bind(CLI::App* a) {
        app = a;
        static const std::map<std::string, Preset> presets = {{"pp", Preset::pp}, {"pcp", Preset::pcp}};
        add_enum(a, "--env", preset, presets, "environment preset: pp (3 predators) or pcp (2 predators + 1 capture agent)");
        a->add_option("--dim", overrides.dim, "grid side (default 5)");
        a->add_option("--vision", overrides.vision, "predators' vision radius (default 0, the paper's; 2 is the easy variant: a predator sees nearly all of 5x5)");
        a->add_option("--predators", overrides.n_predators, "number of predators (class P)");
        a->add_option("--capture", overrides.n_capture, "number of capture agents (class A)");
        a->add_option("--max-steps", overrides.max_steps, "episode length limit (default 80)");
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

    std::string preset_name() const { return preset == Preset::pp ? "pp" : "pcp"; }

    env::EnvConfig config() const {
        env::EnvConfig c = preset == Preset::pp ? env::EnvConfig::pp() : env::EnvConfig::pcp();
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
