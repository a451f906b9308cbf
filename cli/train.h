// cli/train.h — the `train`, `reproduce` subcommands and checkpoint-based
// evaluation: options structs and their run functions.
#pragma once

#include "rl/evaluate.h"
#include "rl/mahac.h"

#include <string>

namespace hn::cli {

struct TrainOptions {
    rl::TrainConfig cfg;
    std::string out;         // run directory (must not exist, or be empty)
    std::string resume;      // continue the run in this directory
    int threads = 0;         // 0 = OpenMP's default
    int eval_episodes = 100;
    bool quiet = false;      // no progress line
};

// Trains, writing DIR/config.json, log.csv, timing.csv, checkpoint.safetensors,
// curve.svg and eval.json. Returns the exit code; the evaluation goes to *result when given.
int run_train(const TrainOptions& opt, rl::EvalResult* result = nullptr);

// A model restored from a checkpoint file (its configuration is in the file).
struct LoadedModel {
    rl::TrainConfig cfg;
    std::unique_ptr<rl::Model> model;
};
LoadedModel load_model(const std::string& checkpoint);

struct ReproduceOptions {
    std::string out;
    std::vector<std::string> envs = {"pp", "pcp"};
    int seeds = 3;
    int epochs = 100;
    int threads = 0;
    int eval_episodes = 100;
};
int run_reproduce(const ReproduceOptions& opt);

}  // namespace hn::cli
