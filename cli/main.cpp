// hetnet: the command-line program. Each subcommand binds its options onto
// one struct and calls a plain run_xxx(const Options&); errors become one line
// on stderr and a non-zero exit.
#include "cli/config_file.h"
#include "cli/env_options.h"
#include "cli/train.h"
#include "rl/learned_policy.h"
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
    std::string checkpoint;
    bool greedy = false;
    RefPolicy policy = RefPolicy::oracle;
    int episodes = 100;
    uint64_t seed = 1;
    int threads = 0;
    std::string json_path;
    bool json_stdout = false;
};

// The policy a subcommand plays: a trained model from its checkpoint (its
// environment comes with it), or a reference policy on the chosen environment.
struct ChosenPolicy {
    cli::LoadedModel model;
    std::unique_ptr<env::Policy> policy;
    env::EnvConfig env;
    std::string env_name;
};

ChosenPolicy choose_policy(const std::string& checkpoint, bool greedy, uint64_t seed, const cli::EnvOptions& env,
                           RefPolicy ref) {
    ChosenPolicy c;
    if (!checkpoint.empty()) {
        c.model = cli::load_model(checkpoint);
        c.env = c.model.cfg.env;
        c.env_name = c.model.cfg.env_name;
        c.policy = std::make_unique<rl::LearnedPolicy>(*c.model.model, seed, greedy);
    } else {
        c.env = env.config();
        c.env_name = rl::preset_name(c.env);
        c.policy = make_policy(ref);
    }
    return c;
}

int run_eval(const EvalOptions& opt) {
    set_threads(opt.threads);
    ChosenPolicy c = choose_policy(opt.checkpoint, opt.greedy, opt.seed, opt.env, opt.policy);
    const rl::EvalResult r = rl::evaluate(c.env, *c.policy, opt.episodes, opt.seed, c.env_name);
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
    std::string checkpoint;
    bool greedy = false;
    RefPolicy policy = RefPolicy::oracle;
    int episode = 0;
    uint64_t seed = 1;
};

int run_render(const RenderOptions& opt) {
    ChosenPolicy c = choose_policy(opt.checkpoint, opt.greedy, opt.seed, opt.env, opt.policy);
    const auto starts = env::eval_starts(c.env, opt.episode + 1);
    env::EpisodeRecord rec = env::record_episode(c.env, starts.back(), *c.policy, opt.seed);
    std::printf("%s policy, evaluation episode %d (%s)\n\n", c.policy->name().c_str(), opt.episode,
                c.env_name.c_str());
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
    auto* ev_ck = eval_cmd->add_option("--checkpoint", ev.checkpoint, "evaluate this trained model (its env is in the file)")
                      ->check(CLI::ExistingFile);
    eval_cmd->add_flag("--greedy", ev.greedy, "take each agent's most likely action instead of sampling");
    ev_ck->excludes("--policy");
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
    render_cmd->add_option("--checkpoint", rd.checkpoint, "play this trained model")->check(CLI::ExistingFile)->excludes("--policy");
    render_cmd->add_flag("--greedy", rd.greedy, "take each agent's most likely action instead of sampling");
    render_cmd->add_option("--episode", rd.episode, "which evaluation episode (0..999)")->capture_default_str()
        ->check(CLI::Range(0, env::kEvalSetSize - 1));
    render_cmd->add_option("--seed", rd.seed, "seed of the policy's action sampling")->capture_default_str();

    EvalSetOptions es;
    auto* set_cmd = app.add_subcommand("eval-set", "write the fixed evaluation start configurations as CSV");
    es.env.bind(set_cmd);
    set_cmd->add_option("--episodes", es.episodes, "how many (1..1000)")->capture_default_str()->check(CLI::Range(1, env::kEvalSetSize));
    set_cmd->add_option("--out", es.out, "file to write (default: standard output)");

    cli::TrainOptions tr;
    cli::EnvOptions tr_env;
    auto* train_cmd = app.add_subcommand("train", "train a model with MAHAC; writes config.json, log.csv, "
                                                  "checkpoint.safetensors, curve.svg and eval.json to --out");
    std::string config_file;  // already spliced into the arguments by expand_config()
    train_cmd->add_option("--config", config_file,
                          "read options from this file: 'name = value' lines with the long names; the command line wins");
    tr_env.bind(train_cmd);
    static const std::map<std::string, rl::ModelKind> models = {
        {"hetnet", rl::ModelKind::hetnet}, {"commnet", rl::ModelKind::commnet}, {"ic3net", rl::ModelKind::ic3net}};
    static const std::map<std::string, layers::CriticKind> critics = {{"centralized", layers::CriticKind::centralized},
                                                                      {"per-class", layers::CriticKind::per_class},
                                                                      {"per-agent", layers::CriticKind::per_agent}};
    static const std::map<std::string, rl::OptimizerKind> optims = {{"adam", rl::OptimizerKind::adam},
                                                                    {"rmsprop", rl::OptimizerKind::rmsprop}};
    rl::TrainConfig& tc = tr.cfg;
    cli::add_enum(train_cmd, "--model", tc.model.kind, models, "hetnet, commnet or ic3net");
    cli::add_enum(train_cmd, "--critic", tc.model.hetnet.critic, critics, "HetNet's critic: centralized, per-class or per-agent");
    train_cmd->add_option("--seed", tc.seed, "seed of everything random in the run")->capture_default_str();
    train_cmd->add_option("--out", tr.out, "run directory (must not exist or be empty)");
    train_cmd->add_option("--resume", tr.resume, "continue the run in this directory from its last checkpoint")
        ->excludes("--out");
    train_cmd->add_option("--epochs", tc.epochs, "epochs (each --updates updates)")->capture_default_str()->check(CLI::Range(1, 1000000));
    train_cmd->add_option("--updates", tc.updates_per_epoch, "updates per epoch")->capture_default_str()->check(CLI::Range(1, 100000));
    train_cmd->add_option("--batch", tc.batch, "episodes per update, played together")->capture_default_str()->check(CLI::Range(1, 100000));
    cli::add_enum(train_cmd, "--optimizer", tc.optimizer, optims, "adam or rmsprop (alpha 0.97, eps 1e-6)");
    train_cmd->add_option("--lr", tc.lr, "learning rate")->capture_default_str()->check(CLI::PositiveNumber);
    train_cmd->add_option("--gamma", tc.gamma, "discount")->capture_default_str()->check(CLI::Range(0.0, 1.0));
    train_cmd->add_option("--lambda", tc.gae_lambda, "GAE lambda (1 = Monte-Carlo; baselines default to 1)")
        ->capture_default_str()->check(CLI::Range(0.0, 1.0));
    train_cmd->add_option("--policy-coef", tc.policy_coef, "weight of the policy loss")->capture_default_str();
    train_cmd->add_option("--value-coef", tc.value_coef, "weight of the value loss (baselines default to 0.01)")->capture_default_str();
    train_cmd->add_option("--entropy-coef", tc.entropy_coef, "weight of the entropy bonus")->capture_default_str();
    train_cmd->add_option("--grad-clip", tc.grad_clip, "global gradient-norm clip")->capture_default_str()->check(CLI::PositiveNumber);
    train_cmd->add_option("--detach-every", tc.detach_every, "truncate backprop through the LSTMs every k steps")
        ->capture_default_str()->check(CLI::Range(1, 100000));
    train_cmd->add_option("--checkpoint-every", tc.checkpoint_every, "epochs between checkpoints")->capture_default_str()->check(CLI::Range(1, 1000000));
    train_cmd->add_option("--layers", tc.model.hetnet.layers, "HetGAT layers: 2 or 3")->capture_default_str()->check(CLI::Range(2, 3));
    train_cmd->add_option("--hidden", tc.model.hetnet.encoder_hidden, "encoder / LSTM width (HetNet)")->capture_default_str()->check(CLI::Range(1, 4096));
    train_cmd->add_option("--heads", tc.model.hetnet.heads, "attention heads")->capture_default_str()->check(CLI::Range(1, 64));
    train_cmd->add_option("--head-dim", tc.model.hetnet.head_dim, "width of one head in hidden layers")->capture_default_str()->check(CLI::Range(1, 1024));
    train_cmd->add_option("--comm-range", tc.model.hetnet.comm_range, "communication range in cells (< 0: everyone)")->capture_default_str();
    train_cmd->add_option("--threads", tr.threads, "OpenMP threads (0 = default)")->check(CLI::Range(0, 256));
    train_cmd->add_option("--eval-episodes", tr.eval_episodes, "evaluation episodes at the end")->capture_default_str()->check(CLI::Range(1, env::kEvalSetSize));
    train_cmd->add_flag("--quiet", tr.quiet, "no progress line");

    cli::ReproduceOptions rp;
    auto* repro_cmd = app.add_subcommand("reproduce", "train CommNet, IC3Net and HetNet (3 critics) on PP and PCP for "
                                                      "several seeds; write table.md and curves.svg");
    repro_cmd->add_option("--out", rp.out, "output directory (must not exist or be empty)")->required();
    repro_cmd->add_option("--envs", rp.envs, "environments, comma-separated")
        ->delimiter(',')
        ->check(CLI::IsMember({"pp", "pcp"}))
        ->capture_default_str();
    repro_cmd->add_option("--seeds", rp.seeds, "seeds per method and env")->capture_default_str()->check(CLI::Range(1, 100));
    repro_cmd->add_option("--epochs", rp.epochs, "epochs per run")->capture_default_str()->check(CLI::Range(1, 1000000));
    repro_cmd->add_option("--threads", rp.threads, "OpenMP threads (0 = default)")->check(CLI::Range(0, 256));
    repro_cmd->add_option("--eval-episodes", rp.eval_episodes, "evaluation episodes per run")->capture_default_str()->check(CLI::Range(1, env::kEvalSetSize));

    std::vector<std::string> args;
    try {
        args = cli::expand_config(argc, argv, "train");
    } catch (const std::exception& e) {
        std::fprintf(stderr, "hetnet: %s\n", e.what());
        return 2;
    }
    std::vector<char*> cargs;
    for (std::string& a : args) cargs.push_back(a.data());
    CLI11_PARSE(app, static_cast<int>(cargs.size()), cargs.data());
    try {
        if (*train_cmd) {
            tc.env = tr_env.config();
            tc.env_name = tr_env.preset_name();
            if (tc.model.kind != rl::ModelKind::hetnet) {  // the baselines' published loss, unless told otherwise
                if (train_cmd->count("--lambda") == 0) tc.gae_lambda = 1.0;
                if (train_cmd->count("--value-coef") == 0) tc.value_coef = 0.01;
            }
            return cli::run_train(tr);
        }
        if (*repro_cmd) return cli::run_reproduce(rp);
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
