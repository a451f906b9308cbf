// hetnet: the command-line program. Each subcommand binds its options onto
// one struct and calls a plain run_xxx(const Options&); errors become one line
// on stderr and a non-zero exit.
#include "cli/env_options.h"
#include "env/eval_set.h"
#include "env/render.h"
#include "io/file.h"
#include "rl/evaluate.h"

#include <CLI/CLI.hpp>
#include <omp.h>

#include <cstdio>
#include <exception>
#include <iostream>
#include <memory>
#include <thread>

namespace {

using namespace hn;

enum class RefPolicy { oracle, random };
const std::map<std::string, RefPolicy> kPolicies = {{"oracle", RefPolicy::oracle}, {"random", RefPolicy::random}};

std::unique_ptr<env::Policy> make_policy(RefPolicy p) {
    if (p == RefPolicy::oracle) return std::make_unique<env::OraclePolicy>();
    return std::make_unique<env::RandomPolicy>();
}

void set_threads(int threads) {
    if (threads > 0) omp_set_num_threads(threads);
}

// ---------------------------------------------------------------- info
struct InfoOptions {
    int threads = 0;
};

int run_info(const InfoOptions& opt) {
    set_threads(opt.threads);
    std::printf("hetnet %s\n", HETNET_VERSION);
    std::printf("compiler: %s\n", __VERSION__);
    std::printf("build: %s, native=%s\n", HETNET_BUILD_TYPE, HETNET_NATIVE_STR);
    std::printf("threads: %d (hardware: %u)\n", omp_get_max_threads(), std::thread::hardware_concurrency());
    return 0;
}

// ---------------------------------------------------------------- eval
struct EvalOptions {
    cli::EnvOptions env;
    RefPolicy policy = RefPolicy::oracle;
    int episodes = 100;
    uint64_t seed = 1;
    int threads = 0;
    std::string json_path;
    bool json_stdout = false;
};

int run_eval(const EvalOptions& opt) {
    set_threads(opt.threads);
    const env::EnvConfig cfg = opt.env.config();
    auto policy = make_policy(opt.policy);
    rl::EvalResult r = rl::evaluate(cfg, *policy, opt.episodes, opt.seed, rl::preset_name(cfg));
    if (opt.json_stdout)
        std::printf("%s\n", r.to_json().c_str());
    else
        std::printf("%s\n", r.summary().c_str());
    if (!opt.json_path.empty()) io::write_file_atomic(opt.json_path, r.to_json() + "\n");
    return 0;
}

// ---------------------------------------------------------------- render
struct RenderOptions {
    cli::EnvOptions env;
    RefPolicy policy = RefPolicy::oracle;
    int episode = 0;
    uint64_t seed = 1;
};

int run_render(const RenderOptions& opt) {
    const env::EnvConfig cfg = opt.env.config();
    auto policy = make_policy(opt.policy);
    const auto starts = env::eval_starts(cfg, opt.episode + 1);
    env::EpisodeRecord rec = env::record_episode(cfg, starts.back(), *policy, opt.seed);
    std::printf("%s policy, evaluation episode %d (%s)\n\n", policy->name().c_str(), opt.episode,
                rl::preset_name(cfg).c_str());
    env::render_episode(rec, std::cout);
    return 0;
}

// ---------------------------------------------------------------- eval-set
struct EvalSetOptions {
    cli::EnvOptions env;
    int episodes = env::kEvalSetSize;
    std::string out;
};

int run_eval_set(const EvalSetOptions& opt) {
    const env::EnvConfig cfg = opt.env.config();
    const std::string csv = env::eval_set_csv(cfg, env::eval_starts(cfg, opt.episodes));
    if (opt.out.empty())
        std::fputs(csv.c_str(), stdout);
    else
        io::write_file_atomic(opt.out, csv);
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"hetnet: heterogeneous graph attention networks for multi-agent communication"};
    app.require_subcommand(1);

    InfoOptions info;
    auto* info_cmd = app.add_subcommand("info", "print the version, build configuration and thread count");
    info_cmd->add_option("--threads", info.threads, "OpenMP threads (0 = default)")->check(CLI::Range(0, 256));

    EvalOptions ev;
    auto* eval_cmd = app.add_subcommand("eval", "evaluate a policy on the fixed evaluation episodes");
    ev.env.bind(eval_cmd);
    cli::add_enum(eval_cmd, "--policy", ev.policy, kPolicies, "reference policy: oracle or random");
    eval_cmd->add_option("--episodes", ev.episodes, "evaluation episodes (1..1000)")->capture_default_str()
        ->check(CLI::Range(1, env::kEvalSetSize));
    eval_cmd->add_option("--seed", ev.seed, "seed of the policy's action sampling")->capture_default_str();
    eval_cmd->add_option("--threads", ev.threads, "OpenMP threads (0 = default)")->check(CLI::Range(0, 256));
    eval_cmd->add_option("--json-out", ev.json_path, "also write the result as JSON to this file");
    eval_cmd->add_flag("--json", ev.json_stdout, "print the result as JSON instead of a line of text");

    RenderOptions rd;
    auto* render_cmd = app.add_subcommand("render", "play one evaluation episode and draw it in the terminal");
    rd.env.bind(render_cmd);
    cli::add_enum(render_cmd, "--policy", rd.policy, kPolicies, "reference policy: oracle or random");
    render_cmd->add_option("--episode", rd.episode, "which evaluation episode (0..999)")->capture_default_str()
        ->check(CLI::Range(0, env::kEvalSetSize - 1));
    render_cmd->add_option("--seed", rd.seed, "seed of the policy's action sampling")->capture_default_str();

    EvalSetOptions es;
    auto* set_cmd = app.add_subcommand("eval-set", "write the fixed evaluation start configurations as CSV");
    es.env.bind(set_cmd);
    set_cmd->add_option("--episodes", es.episodes, "how many (1..1000)")->capture_default_str()->check(CLI::Range(1, env::kEvalSetSize));
    set_cmd->add_option("--out", es.out, "file to write (default: standard output)");

    CLI11_PARSE(app, argc, argv);
    try {
        if (*info_cmd) return run_info(info);
        if (*eval_cmd) return run_eval(ev);
        if (*render_cmd) return run_render(rd);
        if (*set_cmd) return run_eval_set(es);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "hetnet: %s\n", e.what());
        return 1;
    }
    return 0;
}
