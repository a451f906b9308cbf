// cli/train.h — the `train`, `reproduce` subcommands and checkpoint-based
// evaluation: options structs and their run functions.
#pragma once

#include "io/safetensors.h"
#include "io/svg.h"
#include "rl/eval/evaluate.h"
#include "rl/train/trainer.h"

#include <string>

namespace hn::cli {

struct TrainOptions {
    rl::TrainConfig cfg;
    std::string out;         // run directory (must not exist, or be empty)
    std::string resume;      // continue the run in this directory
    bool epochs_given = false;  // with resume: --epochs was given (it may extend the run; else the run's own)
    int threads = 0;         // 0 = OpenMP's default
    int eval_episodes = 0;   // 0: 100 of ours, or all of another set
    std::string starts = "ours";  // the final evaluation's start set: ours, published or a CSV file
    bool eval_given = false;  // with resume: --starts or --eval-episodes given (else the run's own, from config.json)
    bool quiet = false;      // no progress line
    bool silent = false;     // nothing on the terminal at all (reproduce's parallel runs)
    parallel::Comm* comm = nullptr;  // the job's processes (mpirun); nullptr: this one alone
};

// Trains, writing DIR/config.json, log.csv, timing.csv, checkpoint.safetensors,
// curve.svg and eval.json. Returns the exit code; the evaluation goes to *result when given.
int run_train(const TrainOptions& opt, rl::EvalResult* result = nullptr);

// The largest run CSV (log.csv, eval_curve.csv, timing.csv) read back: a million epochs' rows.
inline constexpr std::uintmax_t kMaxCsvBytes = std::uintmax_t(256) << 20;

// Columns `xcol` and `ycol` of a CSV written by us (a header line, then numbers).
io::Series read_curve(const std::string& path, const std::string& name, int xcol, int ycol);


// `reproduce`: every method x env x seed, `jobs` runs at a time (each on
// `threads` threads), into OUT/ENV/METHOD/seedK; a re-run skips finished runs
// and resumes unfinished ones. Writes table.md, results.json, runs.csv and
// curves_ENV.svg (cli/reproduce.cpp).
// A curriculum stage: the run's grid game at another size and episode limit, for some epochs;
// each stage starts from the last one's checkpoint, the run itself from the last stage's.
struct CurriculumStage {
    int dim = 0, max_steps = 0, epochs = 0;
};
// "5:80:100,10:80:100" (DIM:STEPS:EPOCHS per stage) -> stages; throws std::invalid_argument
// saying what is allowed. curriculum_text gives the canonical text back.
std::vector<CurriculumStage> parse_curriculum(const std::string& text);
std::string curriculum_text(const std::vector<CurriculumStage>& stages);

struct ReproduceOptions {
    std::string out;
    std::vector<CurriculumStage> curriculum;  // before every run (grid games); empty: none
    std::vector<std::string> envs = {"pp", "pcp"};
    std::vector<std::string> methods;  // empty: all (see kMethods in cli/reproduce.cpp)
    int seeds = 3;
    int jobs = 1;
    bool table_only = false;  // write the table from the finished runs; train nothing
    int threads = 1;
    int eval_episodes = 100;
    double progress_every = 300;  // seconds between progress lines of the runs under way (0: none)
    rl::TrainConfig base;  // the recipe of every run (env, model and seed are set per run)
    parallel::Comm* comm = nullptr;  // under mpirun: the runs are shared out over its processes
};
int run_reproduce(const ReproduceOptions& opt);
// A run's progress from its log.csv (a header, then one row per epoch: epoch, env_steps,
// episodes, avg_steps, success, ...): "epoch E/N, S steps, P% finished" from the last complete
// row, "starting" when there is none yet (or the file cannot be read).
std::string log_progress(const std::string& log_csv, int epochs);

// A `reproduce` method: a model, its critic, communication on or off, and its messages.
struct Method {
    std::string key, name;
    rl::ModelKind kind = rl::ModelKind::hetnet;
    rl::CriticKind critic = rl::CriticKind::per_class;
    bool comm = true;
    int bits = 0;  // 0: real-valued messages
    int last_bits = -1;  // HetNet: the last layer's bits (0: real-valued there); -1: `bits`
    layers::Binarize binarize = layers::Binarize::gumbel;
    int decoder_hidden = 0;  // > 0 (HetNet's bits): MLP decoders of this hidden width (-decH); 0: --bit-decoder-hidden's
    // > 0 (binary only): the last warm_epochs epochs of the budget with bits, started from the
    // same model trained real-valued for the epochs before (train --init-from); 0: bits throughout
    int warm_epochs = 0;
    // It sends Gumbel-Softmax bits on some layer (what --bit-entropy-coef and --bit-noise act on).
    bool gumbel_bits() const { return (bits > 0 || last_bits > 0) && binarize != layers::Binarize::ste; }
};
// The method a key names: one of method_keys(), optionally with -bM, -bM-ste or -bM-relaxed
// (binary messages of M = 1..64 bits; HetNet's -bM-lastL gives its last layer L = 0..64 bits,
// 0 real-valued, and -b0-lastL bits on the last layer only), then optionally -decH (HetNet's
// receivers decode the bits through an MLP of H = 1..4096 hidden units), then -warmW (those
// bits for the last W epochs only, after real-valued ones); throws std::invalid_argument
// listing what is allowed.
Method parse_method(const std::string& key);
std::string method_keys();  // "commnet, ic3net, ..."

}  // namespace hn::cli
