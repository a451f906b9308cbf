// hetnet: the command-line program. Each subcommand binds its options onto
// one struct and calls a plain run_xxx(const Options&); errors become one line
// on stderr and a non-zero exit.
#include "autograd/gemm.h"
#include "cli/config_file.h"
#include "cli/env_options.h"
#include "cli/train.h"
#include "cli/validators.h"
#include "io/parse.h"
#include "parallel/mpi_comm.h"
#include "rl/policy/learned_policy.h"
#include "env/eval_set.h"
#include "env/presets.h"
#include "env/render.h"
#include "io/file.h"
#include "io/metadata.h"
#include "rl/eval/evaluate.h"

#include <CLI/CLI.hpp>
#include <omp.h>

#include <malloc.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <iostream>
#include <memory>
#include <set>
#include <thread>

namespace {

using namespace hn;

// A reference policy's name; "" = the game's first (grid: oracle, fc: search).
using RefPolicy = std::string;
const char* const kPolicyHelp =
    "reference policy: oracle (knows the prey's cell; the default on the grid), search (perfect communication, a "
    "simple plan; the default on fc) or random";

std::unique_ptr<env::Policy> make_policy(const RefPolicy& p, const env::Game& game) {
    return env::reference_policy(p.empty() ? env::reference_policies(game).front() : p, game);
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
    std::printf("build: %s, native=%s, xsmm=%s\n", HETNET_BUILD_TYPE, HETNET_NATIVE_STR,
                gemm::using_xsmm() ? "on (float products through libxsmm)" : "off (Eigen's products)");
    std::printf("sanitizers: %s\n", HETNET_SANITIZED ? "address and undefined behaviour (a test build)" : "off");
    std::printf("threads: %d (hardware: %u)\n", omp_get_max_threads(), std::thread::hardware_concurrency());
    std::printf("mpi: %s\n", parallel::mpi_built() ? "built in (mpirun -np N hetnet train|reproduce)" : "not built in");
    return 0;
}

// ---------------------------------------------------------------- eval
struct EvalOptions {
    cli::EnvOptions env;
    std::string checkpoint;
    bool greedy = false;
    bool greedy_bits = false;
    RefPolicy policy;
    int episodes = 0;  // 0: 100 of ours, or all of another set
    std::string starts = "ours";
    uint64_t seed = 1;
    int threads = 0;
    std::string json_path;
    bool json_stdout = false;
};

// The policy a subcommand plays: a trained model from its checkpoint (its
// environment comes with it), or a reference policy on the chosen environment.
struct ChosenPolicy {
    rl::LoadedModel model;
    std::unique_ptr<env::Policy> policy;
    env::GamePtr game;
    std::string env_name;
};

ChosenPolicy choose_policy(const std::string& checkpoint, bool greedy, bool greedy_bits, uint64_t seed,
                           const cli::EnvOptions& env, RefPolicy ref) {
    ChosenPolicy c;
    if (!checkpoint.empty()) {
        c.model = rl::load_model(checkpoint);
        c.game = c.model.cfg.game;
        c.env_name = c.model.cfg.env_name;
        c.policy = std::make_unique<rl::LearnedPolicy>(*c.model.model, seed, greedy, greedy_bits);
    } else {
        c.game = env.game();
        c.env_name = env::preset_name(*c.game);
        c.policy = make_policy(ref, *c.game);
    }
    return c;
}

int run_eval(const EvalOptions& opt) {
    set_threads(opt.threads);
    std::unique_ptr<io::DirLock> lock;  // writing into a run directory: not while a run holds it
    if (!opt.json_path.empty()) {  // refuse before the work, not after it
        io::check_replaceable(opt.json_path);
        lock = io::lock_if_run_dir(opt.json_path);
        if (!opt.checkpoint.empty()) io::check_distinct(opt.json_path, "--json-out", opt.checkpoint, "--checkpoint");
        io::check_distinct(opt.json_path, "--json-out", opt.starts, "--starts");
    }
    ChosenPolicy c = choose_policy(opt.checkpoint, opt.greedy, opt.greedy_bits, opt.seed, opt.env, opt.policy);
    const auto starts = env::load_starts(*c.game, opt.starts, opt.episodes);
    const rl::EvalResult r = rl::evaluate(*c.game, *c.policy, starts, opt.seed, c.env_name, opt.starts);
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
    bool greedy_bits = false;
    RefPolicy policy;
    int episode = 0;
    std::string starts = "ours";
    uint64_t seed = 1;
};

int run_render(const RenderOptions& opt) {
    ChosenPolicy c = choose_policy(opt.checkpoint, opt.greedy, opt.greedy_bits, opt.seed, opt.env, opt.policy);
    std::vector<env::Start> starts;
    try {
        starts = env::load_starts(*c.game, opt.starts, opt.episode + 1);
    } catch (const std::invalid_argument& e) {  // a set shorter than the episode asked for
        throw std::invalid_argument("render --episode " + std::to_string(opt.episode) + ": " + e.what());
    }
    env::EpisodeRecord rec = env::record_episode(*c.game, starts.back(), *c.policy, opt.seed);
    std::printf("%s policy, evaluation episode %d of %s starts (%s)\n\n", c.policy->name().c_str(), opt.episode,
                io::printable(opt.starts).c_str(), c.env_name.c_str());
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
    const env::GamePtr game = opt.env.game();
    const std::string csv = game->starts_csv(game->eval_starts(opt.episodes));
    if (opt.out.empty()) {
        if (std::fputs(csv.c_str(), stdout) < 0 || std::fflush(stdout) != 0)
            throw std::runtime_error(std::string("eval-set: cannot write to standard output: ") + std::strerror(errno));
    } else {
        const auto lock = io::lock_if_run_dir(opt.out);  // a run directory: not while a run holds it
        io::write_file_atomic(opt.out, csv);
    }
    return 0;
}

const CLI::Validator kPositive = cli::positive();
const CLI::Validator kFinite = cli::finite();
using cli::finite_in;

// The training recipe's options, shared by train and reproduce.
void bind_recipe(CLI::App* app, rl::TrainConfig& cfg) {
    app->add_option("--epochs", cfg.epochs, "epochs (each --updates updates)")->capture_default_str()->check(CLI::Range(1, 1000000));
    app->add_option("--updates", cfg.updates_per_epoch, "updates per epoch")->capture_default_str()->check(CLI::Range(1, 100000));
    app->add_option("--batch", cfg.batch, "worlds per update, played together")->capture_default_str()->check(CLI::Range(1, 100000));
    cli::add_enum(app, "--rollout", cfg.rollout, rl::kRolloutNames,
                  "segments (--segment steps per world, finished worlds restart at once) or episodes (one whole "
                  "episode per world; the batch waits for its longest)");
    app->add_option("--segment", cfg.segment, "steps per world per update (segments rollouts; 0 = the episode limit, which makes every update hold each world's whole first episode)")->capture_default_str()->check(CLI::Range(0, 100000));
    app->add_flag("--entropy-decay,!--no-entropy-decay", cfg.entropy_decay,
                  "decay the entropy weight linearly to 0 over the run (default), or keep it constant");
    app->add_flag("--lr-decay,!--no-lr-decay", cfg.lr_decay, "decay the learning rate linearly to 0 over the run (default), or keep it constant");
    // a flag and its negation given together (on the command line or in a config file) are a
    // contradiction, not "the last one wins"
    for (const char* name : {"--entropy-decay", "--lr-decay"}) app->get_option(name)->multi_option_policy(CLI::MultiOptionPolicy::Throw);
    cli::add_enum(app, "--optimizer", cfg.optimizer, rl::kOptimizerNames, "adam or rmsprop (alpha 0.97, eps 1e-6)");
    app->add_option("--lr", cfg.lr, "learning rate")->capture_default_str()->check(kPositive);
    app->add_option("--gamma", cfg.gamma, "discount")->capture_default_str()->check(finite_in(0.0, 1.0));
    app->add_option("--lambda", cfg.gae_lambda, "GAE lambda (1 = Monte-Carlo returns; CommNet and IC3Net default to 1, their published loss)")
        ->capture_default_str()->check(finite_in(0.0, 1.0));
    app->add_option("--policy-coef", cfg.policy_coef, "weight of the policy loss")->capture_default_str()->check(kFinite);
    app->add_option("--value-coef", cfg.value_coef, "weight of the value loss (CommNet and IC3Net default to 0.01, their published loss)")->capture_default_str()->check(kFinite);
    app->add_option("--entropy-coef", cfg.entropy_coef, "weight of the entropy bonus")->capture_default_str()->check(kFinite);
    app->add_option("--grad-clip", cfg.grad_clip, "global gradient-norm clip")->capture_default_str()->check(kPositive);
    app->add_option("--detach-every", cfg.detach_every, "truncate backprop through the LSTMs every k steps")
        ->capture_default_str()->check(CLI::Range(1, 100000));
    app->add_option("--ppo-epochs", cfg.ppo_epochs,
                    "passes over each rollout: 1 = one actor-critic step (the paper's MAHAC); K > 1 = PPO, K clipped "
                    "steps per rollout, each replaying it through the current policy (the authors' HetNet-PPO: 5)")
        ->capture_default_str()->check(CLI::Range(1, 100));
    app->add_option("--ppo-clip", cfg.ppo_clip, "PPO: the ratio pi/pi_old of a taken action is clipped to 1 +- this")
        ->capture_default_str()->check(finite_in(1e-6, 10.0));
    app->add_option("--reward-scale", cfg.reward_scale,
                    "rewards are multiplied by this for learning (statistics and evaluations report the game's own); "
                    "fc: 0.01 keeps its returns near PP's scale")
        ->capture_default_str()->check(finite_in(1e-9, 1e9));
    app->add_option("--checkpoint-every", cfg.checkpoint_every, "epochs between checkpoints")->capture_default_str()->check(CLI::Range(1, 1000000));
    app->add_option("--layers", cfg.model.hetnet.layers, "HetGAT layers: 2 or 3")->capture_default_str()->check(CLI::Range(2, 3));
    app->add_option_function<int>(
           "--hidden",
           [&cfg](int h) {
               cfg.model.hetnet.encoder_hidden = h;  // one width for every model: the baselines get the same care
               cfg.model.commnet.hidden = h;
           },
           "encoder / LSTM width (HetNet's per class; CommNet's and IC3Net's shared)")
        ->default_str(std::to_string(cfg.model.hetnet.encoder_hidden))
        ->check(CLI::Range(1, 4096));
    app->add_option("--heads", cfg.model.hetnet.heads, "attention heads")->capture_default_str()->check(CLI::Range(1, 64));
    app->add_option("--gumbel-tau", cfg.model.hetnet.gumbel_tau,
                    "binary messages: the Gumbel-Softmax temperature of the relaxed sample whose gradient the bits take")
        ->capture_default_str()->check(kPositive);
    app->add_option("--bit-noise", cfg.model.hetnet.bit_noise,
                    "binary messages (Gumbel-Softmax bits): the scale of the bits' logistic noise, in training and in "
                    "evaluations that sample them (1 = the published sample; 0 = bit 1 iff its probability > 1/2, "
                    "the relaxed sample's gradient kept)")
        ->capture_default_str()->check(finite_in(0.0, 1.0));
    app->add_option("--bit-decoder-hidden", cfg.model.hetnet.bit_decoder_hidden,
                    "binary messages, HetNet: each receiver decodes the bits through an MLP of this hidden width "
                    "(Linear, ReLU, Linear) instead of one Linear (0 = the published Linear decoder)")
        ->capture_default_str()->check(CLI::Range(0, 4096));
    app->add_flag("--bit-stop-gradient", cfg.model.hetnet.bit_stop_gradient,
                  "binary messages, HetNet: the bits of every HetGAT layer after the first send no estimated gradient "
                  "back into the layer before (their encoders still learn), so the first layer's bits are learned "
                  "only from what their receivers do with them");
    app->add_option("--bit-entropy-coef", cfg.bit_entropy_coef,
                    "binary messages (Gumbel-Softmax bits): weight of a penalty on the sampled bits' mean entropy, "
                    "which makes them decisive, rising linearly from 0 at the first update to this at the last "
                    "(0 = none, the published loss)")
        ->capture_default_str()->check(kFinite);
    app->add_option("--head-dim", cfg.model.hetnet.head_dim, "width of one head in hidden layers")->capture_default_str()->check(CLI::Range(1, 1024));
}

}  // namespace

// Every option that takes a value refuses an empty one (CLI11 would read '' as 0), and every
// --seed a number that does not fit 64 bits (CLI11 would saturate it).
void strict_values(CLI::App& app) {
    const CLI::Validator not_empty(
        [](std::string& v) { return v.empty() ? std::string("an empty value is not allowed") : std::string(); }, "", "");
    const CLI::Validator seed = cli::seed_value();
    for (CLI::App* sub : app.get_subcommands({}))
        for (CLI::Option* o : sub->get_options()) {
            if (o->get_type_size() == 0) continue;  // a flag
            o->check(not_empty);
            if (o->get_name() == "--seed") o->check(seed);
        }
}

int main(int argc, char** argv) {
    // Keep freed memory in the process: training frees and reallocates the same buffers every
    // update, and handing them back to the kernel (heap trimming, per-thread arenas shrinking
    // with mprotect) made every update fault its pages in again.
    mallopt(M_TRIM_THRESHOLD, 1 << 30);
    mallopt(M_MMAP_THRESHOLD, 1 << 30);
    CLI::App app{"hetnet: heterogeneous graph attention networks for multi-agent communication"};
    cli::one_line_errors(app, "hetnet");
    app.require_subcommand(1);

    InfoOptions info;
    auto* info_cmd = app.add_subcommand("info", "print the version, build configuration and thread count");
    info_cmd->add_option("--threads", info.threads, "OpenMP threads (0 = default)")->check(CLI::Range(0, 256));

    EvalOptions ev;
    auto* eval_cmd = app.add_subcommand("eval", "evaluate a policy on the fixed evaluation episodes");
    ev.env.bind(eval_cmd);
    eval_cmd->add_option("--policy", ev.policy, kPolicyHelp)->check(CLI::IsMember({"oracle", "search", "random"}));
    auto* ev_ck = eval_cmd->add_option("--checkpoint", ev.checkpoint, "evaluate this trained model (its env is in the file)")
                      ->check(CLI::ExistingFile);
    eval_cmd->add_flag("--greedy", ev.greedy, "take each agent's most likely action instead of sampling");
    const char* greedy_bits_help = "binary messages: send bit = 1 iff its probability > 1/2 instead of sampling the bits "
                                   "(the published behaviour); the result line says which";
    eval_cmd->add_flag("--greedy-bits", ev.greedy_bits, greedy_bits_help)->needs(ev_ck);
    ev_ck->excludes("--policy");
    ev.env.exclude_with(ev_ck);
    eval_cmd->add_option("--episodes", ev.episodes, "evaluation episodes (default: 100 of ours, or all of another set)")
        ->check(CLI::Range(1, 1000000));
    eval_cmd->add_option("--starts", ev.starts, "start set: ours, published (the official code's 100 5x5 starts) or a CSV file "
                                                "in the layout of env/eval_sets/")->capture_default_str();
    eval_cmd->add_option("--seed", ev.seed, "seed of the policy's action sampling")->capture_default_str();
    eval_cmd->add_option("--threads", ev.threads, "OpenMP threads (0 = default)")->check(CLI::Range(0, 256));
    eval_cmd->add_option("--json-out", ev.json_path, "also write the result as JSON to this file");
    eval_cmd->add_flag("--json", ev.json_stdout, "print the result as JSON instead of a line of text");

    RenderOptions rd;
    auto* render_cmd = app.add_subcommand("render", "play one evaluation episode and draw it in the terminal");
    rd.env.bind(render_cmd);
    render_cmd->add_option("--policy", rd.policy, kPolicyHelp)->check(CLI::IsMember({"oracle", "search", "random"}));
    auto* rd_ck = render_cmd->add_option("--checkpoint", rd.checkpoint, "play this trained model (its env is in the file)")
                      ->check(CLI::ExistingFile)->excludes("--policy");
    rd.env.exclude_with(rd_ck);
    render_cmd->add_flag("--greedy", rd.greedy, "take each agent's most likely action instead of sampling");
    render_cmd->add_flag("--greedy-bits", rd.greedy_bits, greedy_bits_help)->needs(rd_ck);
    render_cmd->add_option("--episode", rd.episode, "which episode of the start set (from 0; a set holds at most " +
                                                        std::to_string(env::kEvalSetSize) + ")")
        ->capture_default_str()
        ->check(CLI::Range(0, env::kEvalSetSize - 1));
    render_cmd->add_option("--starts", rd.starts, "start set: ours, published or a CSV file")->capture_default_str();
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
    rl::TrainConfig& tc = tr.cfg;
    cli::add_enum(train_cmd, "--model", tc.model.kind, rl::kModelNames, "hetnet, commnet or ic3net");
    cli::add_enum(train_cmd, "--critic", tc.model.hetnet.critic, rl::kCriticNames, "HetNet's critic: centralized, per-class or per-agent");
    train_cmd->add_option("--seed", tc.seed, "seed of everything random in the run")->capture_default_str();
    train_cmd->add_option("--out", tr.out, "run directory (must not exist or be empty)");
    train_cmd->add_option("--resume", tr.resume,
                          "continue the run in this directory from its last checkpoint, bit for bit; with --epochs N, "
                          "extend it to N epochs (the linear decays of the learning rate and the entropy weight then "
                          "follow an N-epoch schedule, so both step up at the resume)")
        ->excludes("--out");
    bind_recipe(train_cmd, tc);
    train_cmd->add_option("--comm-range", tc.model.hetnet.comm_range, "communication range in cells (< 0: everyone)")->capture_default_str()->check(kFinite);
    train_cmd->add_flag("--no-comm{false}", tc.model.hetnet.comm,
                        "HetNet without agent-to-agent edges (the ablation: each agent hears only itself)");
    train_cmd->add_option("--message-bits", tc.model.hetnet.message_bits,
                          "binary messages: M bits per agent and layer (HetNet) or step (CommNet, IC3Net) instead of "
                          "real-valued ones; 0 = real-valued (32-bit floats)")
        ->capture_default_str()->check(CLI::Range(0, 64));
    train_cmd->add_option("--last-layer-bits", tc.model.hetnet.last_layer_bits,
                          "HetNet: the last HetGAT layer's message width in bits, 0 = real-valued there (default: "
                          "--message-bits, every layer alike); e.g. --message-bits 16 --last-layer-bits 8")
        ->check(CLI::Range(0, 64));
    cli::add_enum(train_cmd, "--binarize", tc.model.hetnet.binarize, rl::kBinarizeNames,
                  "how messages become bits (with --message-bits): gumbel (a hard Gumbel-Softmax sample, the soft "
                  "sample's gradient), ste (bit = [x > 0], the gradient passed straight through) or relaxed "
                  "(training sends the soft Gumbel-Softmax sample, evaluation the hard bits)");
    train_cmd->add_option("--init-from", tc.init_from,
                          "start from this checkpoint's parameters wherever they match the model's by name and shape "
                          "(fine-tuning a related model: another message kind or critic; the rest from --seed, the "
                          "optimizer fresh)");
    train_cmd->add_option("--threads", tr.threads, "threads: the batch is split into this many slices, one per thread (0 = every core, or with --resume in one process the run's own count of slices; under mpirun, the machine's cores shared among its ranks)")->check(CLI::Range(0, 256));
    train_cmd->add_option("--eval-episodes", tr.eval_episodes, "evaluation episodes at the end (0: 100 of ours, or all of another set)")->capture_default_str()->check(CLI::Range(0, 1000000));
    train_cmd->add_option("--starts", tr.starts, "start set of the evaluation at the end: ours, published or a CSV file")->capture_default_str();
    train_cmd->add_flag("--quiet", tr.quiet, "no progress line");
    double mpi_timeout = 300;
    const char* timeout_help = "under mpirun: seconds a process waits for the slowest one before the job is stopped "
                               "(a dead or hung process is then named)";
    train_cmd->add_option("--mpi-timeout", mpi_timeout, timeout_help)->capture_default_str()->check(finite_in(1.0, 1e6));

    cli::ReproduceOptions rp;
    auto* repro_cmd = app.add_subcommand("reproduce", "train CommNet, IC3Net, HetNet (3 critics) and HetNet without "
                                                      "communication on PP and PCP (or the larger presets) for several seeds; evaluate each on "
                                                      "both start sets; write table.md, results.json, runs.csv and curves");
    repro_cmd->add_option("--out", rp.out, "output directory (new, or one this command wrote before: finished runs are kept, unfinished ones resumed)")->required();
    repro_cmd->add_option("--envs", rp.envs, "environments, comma-separated")
        ->delimiter(',')
        ->check(CLI::IsMember(env::preset_names()))
        ->capture_default_str();
    repro_cmd->add_option("--seeds", rp.seeds, "seeds per method and env")->capture_default_str()->check(CLI::Range(1, 100));
    repro_cmd->add_option("--methods", rp.methods,
                          "methods, comma-separated (default: the six real-valued ones): " + cli::method_keys() +
                          "; each may end in -bM (M = 1..64: binary messages of M bits, Gumbel-Softmax), -bM-ste "
                          "(the straight-through threshold) or -bM-relaxed (the soft sample in training); HetNet's "
                          "-bM-lastL gives its last layer L bits (0: real-valued there) and -decH MLP decoders of H "
                          "hidden units (as --bit-decoder-hidden, for this method only); then -warmW: the bits for "
                          "the last W epochs only, after real-valued ones; e.g. hetnet-per-class-b16, commnet-b16-ste, "
                          "hetnet-per-class-b16-last8, hetnet-per-class-b8-dec64")
        ->delimiter(',')
        ->check(CLI::Validator(
            [](std::string& v) {
                try {
                    cli::parse_method(v);
                    return std::string();
                } catch (const std::exception& e) {
                    return std::string(e.what());
                }
            },
            "METHOD", "METHOD"));
    repro_cmd->add_flag("--table-only", rp.table_only, "train nothing: write the table from the runs already finished");
    repro_cmd->add_option_function<std::string>(
        "--curriculum",
        [&rp](const std::string& v) {
            try {
                rp.curriculum = cli::parse_curriculum(v);
            } catch (const std::invalid_argument& e) {
                throw CLI::ValidationError(e.what());  // CLI11 reports it as a usage error
            }
        },
        "stages before every run, DIM:STEPS:EPOCHS each, comma-separated: the run's grid at that side and episode "
        "limit for that many epochs, each stage starting from the last one's checkpoint (observation encoders mapped "
        "across sizes) and the run from the last stage's; e.g. --envs pcp20 --curriculum 5:80:100,10:80:100");
    repro_cmd->add_option("--jobs", rp.jobs, "runs trained at the same time")->capture_default_str()->check(CLI::Range(1, 256));
    repro_cmd->add_option("--threads", rp.threads, "threads of each run")->capture_default_str()->check(CLI::Range(1, 256));
    bind_recipe(repro_cmd, rp.base);
    repro_cmd->add_option("--mpi-timeout", mpi_timeout, timeout_help)->capture_default_str()->check(finite_in(1.0, 1e6));
    repro_cmd->add_option("--progress-every", rp.progress_every, "seconds between the progress lines of the runs under way (their epoch, steps and finished episodes; 0: none)")
        ->capture_default_str()->check(finite_in(0.0, 86400.0));
    repro_cmd->add_option("--eval-episodes", rp.eval_episodes, "evaluation episodes per run on our set (the published set: all 100)")->capture_default_str()->check(CLI::Range(1, env::kEvalSetSize));

    strict_values(app);

    std::vector<std::string> args;
    try {
        args = cli::expand_config(argc, argv, "train");
    } catch (const std::exception& e) {
        std::fprintf(stderr, "hetnet: %s\n", io::printable(e.what(), 2000).c_str());
        return 2;
    }
    std::vector<char*> cargs;
    for (std::string& a : args) cargs.push_back(a.data());
    // under mpirun every process parses the same arguments: rank 0 alone says what was wrong
    const bool first_rank = parallel::launcher_rank() <= 0;
    cli::decimal_integers(app);
    try {
        app.parse(static_cast<int>(cargs.size()), cargs.data());
    } catch (const CLI::ParseError& e) {
        return first_rank ? app.exit(e) : e.get_exit_code();
    }
    std::unique_ptr<parallel::Comm> comm;  // the job's processes, when mpirun started this one
    try {
        if (*train_cmd || *repro_cmd) {
            comm = parallel::launch(mpi_timeout);
        } else if (!first_rank) {
            return 0;  // eval, render, info, eval-set run once: rank 0 does it
        }
        if (*train_cmd) {
            if (!tr.resume.empty()) {  // a resumed run keeps its recipe, model and environment
                static const std::set<std::string> allowed = {"--resume", "--epochs", "--threads", "--quiet",
                                                              "--eval-episodes", "--starts", "--config",
                                                              "--mpi-timeout"};
                for (const CLI::Option* o : train_cmd->get_options())
                    if (o->count() > 0 && !allowed.count(o->get_name()))
                        throw std::invalid_argument("train --resume: " + o->get_name() +
                                                    " is fixed by the run's checkpoint and cannot change "
                                                    "(allowed with --resume: --epochs, --threads, --eval-episodes, "
                                                    "--starts, --quiet, --mpi-timeout)");
            }
            if (tc.model.kind != rl::ModelKind::hetnet && train_cmd->count("--last-layer-bits") > 0)
                throw std::invalid_argument(std::string("train: --last-layer-bits is HetNet's (its HetGAT layers); ") +
                                            rl::to_string(tc.model.kind) +
                                            " broadcasts one message per step: give its width with --message-bits");
            if (!tc.model.hetnet.binary() && train_cmd->count("--binarize") > 0)
                throw std::invalid_argument("train: --binarize needs --message-bits M (1..64); without it the messages "
                                            "are real-valued");
            if (!tc.model.hetnet.binary() && train_cmd->count("--gumbel-tau") > 0)
                throw std::invalid_argument("train: --gumbel-tau needs --message-bits M (1..64) with --binarize gumbel or relaxed");
            if (tc.model.hetnet.binarize == layers::Binarize::ste && train_cmd->count("--gumbel-tau") > 0)
                throw std::invalid_argument("train: --gumbel-tau is the Gumbel-Softmax temperature; --binarize ste has none");
            if ((!tc.model.hetnet.binary() || tc.model.hetnet.binarize == layers::Binarize::ste) &&
                train_cmd->count("--bit-noise") > 0)
                throw std::invalid_argument("train: --bit-noise scales the noise of Gumbel-Softmax bits: it needs "
                                            "--message-bits M (1..64) with --binarize gumbel or relaxed");
            if (train_cmd->count("--bit-decoder-hidden") > 0 &&
                (tc.model.kind != rl::ModelKind::hetnet || !tc.model.hetnet.binary()))
                throw std::invalid_argument(std::string("train: --bit-decoder-hidden shapes the decoder of HetNet's "
                                                        "bits: it needs --model hetnet with --message-bits M (1..64)") +
                                            (tc.model.kind != rl::ModelKind::hetnet
                                                 ? std::string("; ") + rl::to_string(tc.model.kind) + " has none"
                                                 : std::string()));
            if (train_cmd->count("--bit-stop-gradient") > 0 &&
                (tc.model.kind != rl::ModelKind::hetnet || !tc.model.hetnet.binary(1)))
                throw std::invalid_argument("train: --bit-stop-gradient acts on the bits of HetNet's layers after the "
                                            "first: it needs --model hetnet with bits there (--message-bits M, "
                                            "1..64, without --last-layer-bits 0; or --last-layer-bits L > 0)");
            tc.model.set_messages(tc.model.hetnet.message_bits, tc.model.hetnet.binarize, tc.model.hetnet.gumbel_tau,
                                  tc.model.hetnet.bit_noise);
            tr.epochs_given = train_cmd->count("--epochs") > 0;
            tr.eval_given = train_cmd->count("--starts") + train_cmd->count("--eval-episodes") > 0;
            tc.game = tr_env.game();
            tc.env_name = tr_env.name();
            if (tc.model.kind != rl::ModelKind::hetnet) {  // the baselines' published loss, unless told otherwise
                if (train_cmd->count("--lambda") == 0) tc.gae_lambda = 1.0;
                if (train_cmd->count("--value-coef") == 0) tc.value_coef = 0.01;
            }
            tr.comm = comm.get();
            return cli::run_train(tr);
        }
        if (*repro_cmd) {
            rp.comm = comm.get();
            return cli::run_reproduce(rp);
        }
        if (*info_cmd) return run_info(info);
        if (*eval_cmd) return run_eval(ev);
        if (*render_cmd) return run_render(rd);
        if (*set_cmd) return run_eval_set(es);
    } catch (const parallel::JobError& e) {  // raised on every rank alike: said once
        if (comm ? comm->root() : first_rank) std::fprintf(stderr, "hetnet: %s\n", io::printable(e.what(), 2000).c_str());
        return 1;
    } catch (const std::exception& e) {
        if (comm && comm->size() > 1)
            std::fprintf(stderr, "hetnet: rank %d: %s\n", comm->rank(), io::printable(e.what(), 2000).c_str());
        else std::fprintf(stderr, "hetnet: %s\n", io::printable(e.what(), 2000).c_str());
        return 1;
    }
    return 0;
}
