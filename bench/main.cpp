// hetnet-bench: the benchmark suites. `hetnet-bench --help` lists them.
#include "parallel/threads.h"
#include "bench/suites.h"
#include "cli/validators.h"

#include <algorithm>
#include <CLI/CLI.hpp>

#include <malloc.h>

#include <cstdio>
#include <exception>
#include <thread>

int main(int argc, char** argv) {
    // Keep freed memory in the process: training frees and reallocates the same buffers every
    // update, and handing them back to the kernel (heap trimming, per-thread arenas shrinking
    // with mprotect) made every update fault its pages in again.
    mallopt(M_TRIM_THRESHOLD, 1 << 30);
    mallopt(M_MMAP_THRESHOLD, 1 << 30);
    using namespace hn::bench;
    CLI::App app{"hetnet-bench: throughput of the HetNet framework's kernels, layers and environments.\n"
                 "Every case is checked against its reference before it is timed; figures are medians of\n"
                 "warm runs (the cold first run is reported separately)."};
    hn::cli::one_line_errors(app, "hetnet-bench");
    BenchOptions opt;
    std::vector<std::string> suites;
    std::string json_path;
    std::string suite_help = "suites to run (default: all):";
    for (const Suite& s : all_suites()) suite_help += std::string("\n  ") + s.name + ": " + s.what;
    app.add_option("suites", suites, suite_help);
    app.add_option("--threads", opt.threads, "thread counts to run every case at, e.g. 1,2")
        ->delimiter(',')
        ->check(CLI::Range(1, 256));
    app.add_option("--filter", opt.filter, "only cases whose name contains this text");
    app.add_option("--json", json_path, "also write all results as JSON to this file");
    app.add_option("--min-runs", opt.timing.min_runs, "at least this many warm runs per case")
        ->check(CLI::Range(1, 100000));
    app.add_option("--min-seconds", opt.timing.min_seconds, "and at least this much warm time per case")
        ->check(CLI::Range(0.0, 600.0));
    app.add_option("--dump", opt.dump_dir, "write the layer, minibatch and fullgraph cases' inputs to this folder (for bench/compare_torch*.py)")
        ->check(CLI::ExistingDirectory);
    app.add_flag("--quick", opt.quick, "small sizes and few runs: a smoke run, not a measurement");
    app.add_option("--train-batch", opt.train_batch, "worlds per update in the train suite (training's default: 32)")
        ->capture_default_str()->check(CLI::Range(1, 4096));
    int busy = 0;
    app.add_option("--busy", busy,
                   "run N threads of other load (each spinning on arithmetic) for the whole run: a machine shared "
                   "with N busy processes")
        ->capture_default_str()->check(CLI::Range(0, 64));
    hn::cli::decimal_integers(app);
    CLI11_PARSE(app, argc, argv);
    if (opt.quick) {
        opt.timing.min_runs = 3;
        opt.timing.min_seconds = 0.0;
    }
    std::vector<const Suite*> chosen;
    for (const std::string& name : suites) {
        const Suite* found = nullptr;
        for (const Suite& s : all_suites())
            if (name == s.name) found = &s;
        if (!found) {
            std::string names;
            for (const Suite& s : all_suites()) names += std::string(names.empty() ? "" : ", ") + s.name;
            std::fprintf(stderr, "hetnet-bench: unknown suite '%s' (available: %s)\n", name.c_str(), names.c_str());
            return 2;
        }
        chosen.push_back(found);
    }
    if (chosen.empty())
        for (const Suite& s : all_suites()) chosen.push_back(&s);
    BusyLoad load(busy);
    try {
        Report report;
        for (const Suite* s : chosen) {
            std::fprintf(stderr, "running suite %s ...\n", s->name);
            const size_t before = report.rows().size();
            s->run(report, opt);
            std::vector<std::string> tables{s->name};  // the suite's tables: NAME, then the others (NAME_profile, ...)
            for (size_t i = before; i < report.rows().size(); ++i) {
                const std::string& t = report.rows()[i].suite;
                if (std::find(tables.begin(), tables.end(), t) == tables.end()) tables.push_back(t);
            }
            for (const std::string& t : tables) report.print_table(t);
        }
        if (!json_path.empty()) {
            std::string threads;
            for (int t : opt.threads) threads += (threads.empty() ? "" : ",") + std::to_string(t);
            report.write_json(json_path, {{"threads", threads},
                                          {"hardware_concurrency", std::to_string(std::thread::hardware_concurrency())},
                                          {"quick", opt.quick ? "true" : "false"},
                                          {"min_runs", std::to_string(opt.timing.min_runs)},
                                          {"filter", opt.filter},
                                          {"busy_threads", std::to_string(busy)},
                                          {"train_batch", std::to_string(opt.train_batch)},
                                          {"shard_wait", hn::WorkerPool::wait_policy()},
                                          {"compiler", __VERSION__}});
            std::fprintf(stderr, "wrote %s\n", json_path.c_str());
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "hetnet-bench: %s\n", e.what());
        return 1;
    }
    return 0;
}
