#include "cli/train.h"

#include "autograd/gemm.h"
#include "parallel/threads.h"
#include "io/file.h"
#include "io/json.h"
#include "io/metadata.h"
#include "io/parse.h"
#include "io/safetensors.h"
#include "io/svg.h"
#include "parallel/comm.h"
#include "env/eval_set.h"
#include "rl/policy/learned_policy.h"

#include <nlohmann/json.hpp>
#include <omp.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace fs = std::filesystem;

namespace hn::cli {
namespace {

const char* kLogHeader =
    "epoch,env_steps,episodes,avg_steps,success,avg_reward,policy_loss,value_loss,entropy,grad_norm,clip_fraction";

std::string csv_row(const rl::EpochStats& e) {
    char b[512];
    std::snprintf(b, sizeof b, "%d,%ld,%d,%.6f,%.6f,%.6f,%.8g,%.8g,%.8g,%.8g,%.6f", e.epoch, e.env_steps,
                  e.mean.episodes, e.mean.avg_steps, e.mean.success, e.mean.avg_reward, e.mean.policy_loss,
                  e.mean.value_loss, e.mean.entropy, e.mean.grad_norm, e.mean.clip_fraction);
    return b;
}

const char* kTimingHeader = "epoch,seconds,env_steps_per_s,act_s,env_s,loss_s,backward_s,optim_s";
const char* kCurveHeader = "epoch,env_steps,avg_steps,se_steps,success_rate";

// A run's CSV (read as the run's own file: regular, not through a link) made to match its
// checkpoint before a resume appends to it: `header` first (restored if a full disk or an
// old build lost it; a log of the build before the clip_fraction column gains it, as 0: those
// runs took one step per rollout), then the rows whose epoch is <= last (the ones written
// after the checkpoint are played again). A missing file is written with its header alone.
// What cannot be this run's file is refused, naming the fault: another header, a row cut short
// or with a cell that is not a number, epochs out of order, and (`every_epoch`: log.csv and
// timing.csv) an epoch up to the checkpoint's without its row.
void match_checkpoint(const std::string& path, const std::string& header, int last, bool every_epoch) {
    std::error_code ec;
    if (!fs::exists(fs::symlink_status(path, ec))) {
        io::write_file_atomic(path, header + "\n");
        return;
    }
    std::istringstream in(io::read_file(path, kMaxCsvBytes, io::Links::refuse));
    const std::string old_log = header.substr(0, header.rfind(','));
    const bool is_log = header == kLogHeader;
    const auto columns = [](const std::string& l) { return 1 + std::count(l.begin(), l.end(), ','); };
    const std::string fix = "; restore it, or move it away to resume without its rows up to the checkpoint";
    auto refuse = [&](const std::string& why) { throw std::runtime_error(io::quote(path) + " " + why + fix); };
    std::string line, text = header + "\n", was;
    bool first = true, old_columns = false;
    long long previous = 0;
    while (std::getline(in, line)) {
        was += line + "\n";
        if (first) {
            first = false;
            if (line == header) continue;
            if (is_log && line == old_log) {
                old_columns = true;
                continue;
            }
            if (line.rfind("epoch", 0) == 0)
                throw std::runtime_error("'" + path + "' has the header '" + line.substr(0, 200) + "', not this build's '" +
                                         header + "'; it is not this run's file");
        }
        if (line.empty()) continue;
        long long epoch = 0;
        if (!io::parse_long(line.substr(0, line.find(',')), epoch))
            throw std::runtime_error("'" + path + "' has a row that does not start with an epoch: " + io::quote(line) +
                                     "; it is not this run's file");
        if (epoch > last) continue;
        const std::string where = "row of epoch " + std::to_string(epoch);
        if (columns(line) != columns(old_columns ? old_log : header))
            refuse("has " + std::to_string(columns(line)) + " cells in its " + where + ", not " +
                   std::to_string(columns(old_columns ? old_log : header)) + ": it was cut or edited");
        std::stringstream cells(line);
        for (std::string cell; std::getline(cells, cell, ',');) {
            double x = 0;
            if (!io::parse_number(cell, x)) refuse("has " + io::quote(cell) + " in its " + where + ", not a number");
        }
        if (epoch <= previous || (every_epoch && epoch != previous + 1))
            refuse("has its " + where + " after the row of epoch " + std::to_string(previous) +
                   (every_epoch ? " (one row per epoch, in order)" : " (epochs in order)"));
        previous = epoch;
        text += line + (old_columns ? ",0" : "") + "\n";
    }
    if (every_epoch && previous != last)
        refuse("has rows up to epoch " + std::to_string(previous) + " but the checkpoint is at epoch " +
               std::to_string(last) + ": it was cut or edited");
    if (text != was) io::write_file_atomic(path, text);
}

std::string duration(double s) {
    char b[32];
    if (s >= 3600) std::snprintf(b, sizeof b, "%dh%02dm", int(s / 3600), int(std::fmod(s, 3600) / 60));
    else if (s >= 60) std::snprintf(b, sizeof b, "%dm%02ds", int(s / 60), int(std::fmod(s, 60)));
    else std::snprintf(b, sizeof b, "%.0fs", s);
    return b;
}

// A run's config.json, parsed; an empty object when there is none. One that is there but is not
// a JSON object is refused (a resume would otherwise forget the run's evaluation settings).
nlohmann::json read_config_json(const std::string& path) {
    if (!fs::exists(path)) return nlohmann::json::object();
    const std::string fix = "; restore it, or move it away to resume from the checkpoint alone";
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(io::read_file(path, 1 << 20));
    } catch (const nlohmann::json::parse_error& e) {
        throw std::invalid_argument("train: " + io::quote(path) + " is not valid JSON (at byte " + std::to_string(e.byte) + ")" + fix);
    }
    if (!j.is_object()) throw std::invalid_argument("train: " + io::quote(path) + " is not a JSON object" + fix);
    return j;
}

// The recipe recorded in a config.json (every setting is a string there, as in a
// checkpoint's metadata), validated like a checkpoint's.
rl::TrainConfig recipe_of(const nlohmann::json& config) {
    std::map<std::string, std::string> m;
    for (auto it = config.begin(); it != config.end(); ++it)
        if (it.value().is_string()) m[it.key()] = it.value().get<std::string>();
    return rl::TrainConfig::from_metadata(m);
}

// The run's settings; a resume rewrites it with what may change (epochs, threads, starts)
// and the epoch it resumed from.
void write_config_json(const std::string& dir, const rl::TrainConfig& cfg, int threads, int processes,
                       const std::string& starts, int eval_episodes, int resumed_from = -1) {
    io::JsonObject o;
    for (auto& [k, v] : cfg.to_metadata()) o.add(k, v);
    o.add("threads", threads);
    o.add("processes", processes);  // mpirun -np; each with `threads` threads
    const char* wait = std::getenv("OMP_WAIT_POLICY");
    o.add("omp_wait_policy", wait ? wait : "(default)");  // OpenMP's, for kernels run outside the shards
    o.add("shard_wait", threads > 1 ? WorkerPool::wait_policy() + " (rl: one pool thread per shard)"
                                    : std::string("(one shard)"));
    o.add("memory_estimate_gib", cfg.memory_estimate(threads) / double(1 << 30));  // the bound a run is refused by
    o.add("eval_starts", starts);
    o.add("eval_episodes", eval_episodes);
    if (resumed_from >= 0) o.add("resumed_from_epoch", resumed_from);
    o.add("version", HETNET_VERSION);
    o.add("build", std::string(HETNET_BUILD_TYPE) + ", native=" + HETNET_NATIVE_STR + ", xsmm=" +
                       (gemm::using_xsmm() ? "on" : "off") + ", " + __VERSION__);
    io::write_file_atomic(dir + "/config.json", o.str() + "\n");
}

}  // namespace

// Columns `xcol` and `ycol` of a CSV written by us (header line, then numbers).
io::Series read_curve(const std::string& path, const std::string& name, int xcol, int ycol) {
    io::Series s{name, {}, {}};
    std::error_code ec;
    if (!fs::exists(fs::symlink_status(path, ec))) return s;  // no curve (yet)
    std::istringstream f(io::read_file(path, kMaxCsvBytes, io::Links::refuse));
    std::string line;
    std::getline(f, line);
    while (std::getline(f, line)) {
        std::vector<double> v;
        std::stringstream ss(line);
        std::string cell;
        double x = 0;
        while (std::getline(ss, cell, ',')) v.push_back(io::parse_finite(cell, x) ? x : std::nan(""));
        if (int(v.size()) > std::max(xcol, ycol) && std::isfinite(v[size_t(xcol)]) && std::isfinite(v[size_t(ycol)])) {
            s.x.push_back(v[size_t(xcol)]);
            s.y.push_back(v[size_t(ycol)]);
        }
    }
    return s;
}

// --init-from's checkpoint, read and matched against the run's model before anything is
// written: a file that is not a checkpoint, or shares no parameter with the model, is refused.
io::SafetensorsFile read_init_from(const rl::TrainConfig& cfg) {
    try {
        io::SafetensorsFile f = rl::read_checkpoint(cfg.init_from);
        rl::Model probe(cfg.game->team(), cfg.model, cfg.seed);
        io::load_matching_params(f, cfg.init_from, probe.params(), rl::observation_row_maps(f, *cfg.game, probe));
        return f;
    } catch (const std::exception& e) {
        throw std::invalid_argument(std::string("train: --init-from: ") + e.what());
    }
}

int run_train(const TrainOptions& opt, rl::EvalResult* result) {
    // Under mpirun the root alone touches the run directory; the others get the
    // configuration from it and (resuming) read the checkpoint themselves.
    parallel::Comm& comm = opt.comm ? *opt.comm : parallel::single_process();
    const bool root = comm.root(), job = comm.size() > 1;
    if (opt.threads > 0) omp_set_num_threads(opt.threads);
    else if (job)  // every core of the machine, shared among the job's ranks on it (not each rank all of them)
        omp_set_num_threads(std::max(1, int(std::thread::hardware_concurrency()) / comm.local_size()));
    int threads = omp_get_max_threads();
    rl::TrainConfig cfg = opt.cfg;
    const bool resuming = !opt.resume.empty();
    const std::string dir = resuming ? opt.resume : opt.out;
    if (dir.empty()) throw parallel::JobError("train: give --out DIR for a new run, or --resume DIR");
    const std::string ckpt = dir + "/checkpoint.safetensors";
    std::unique_ptr<io::DirLock> lock;  // one writer per run directory, for the whole run
    bool fresh_start = false;           // resuming a run that never reached a checkpoint
    io::SafetensorsFile checkpoint;     // the run's last checkpoint, when resuming one
    io::SafetensorsFile init_file;      // --init-from's checkpoint, when the run starts from one
    std::string starts_spec = opt.starts;  // the evaluation: a resume keeps the run's own unless told
    int eval_episodes = opt.eval_episodes;
    std::vector<env::Start> starts;  // the evaluation's (the root's only)
    std::string setup_error;
    if (root) try {
        if (!resuming) {  // refused before the run directory exists
            cfg.validate(threads, comm.size());
            starts = env::load_starts(*cfg.game, starts_spec, eval_episodes);
            if (!cfg.init_from.empty()) {
                std::error_code ec;
                const fs::path abs = fs::absolute(cfg.init_from, ec);
                if (!ec) cfg.init_from = abs.lexically_normal().string();  // a resume may run from another folder
                init_file = read_init_from(cfg);
            }
        }
        if (resuming) {
            if (!fs::is_directory(dir)) throw std::invalid_argument("train: '" + dir + "' is not a run directory: nothing to resume");
            lock = std::make_unique<io::DirLock>(dir);
            io::remove_stale_temps(dir);  // a write killed half-way; with the lock held no one else is writing
            const nlohmann::json config = read_config_json(dir + "/config.json");
            // the batch is split one slice per thread of each process: unless told, a resume in one
            // process takes as many threads as the run had slices, which keeps the bits
            auto count = [&](const char* key) {
                return config.contains(key) && config[key].is_number_integer() ? config[key].get<long>() : 1L;
            };
            const long slices = count("threads") * count("processes");
            if (opt.threads == 0 && !job && slices >= 1 && slices <= 256) {
                omp_set_num_threads(int(slices));
                threads = int(slices);
            }
            if (!opt.eval_given) {
                if (config.contains("eval_starts") && config["eval_starts"].is_string())
                    starts_spec = config["eval_starts"].get<std::string>();
                if (config.contains("eval_episodes") && config["eval_episodes"].is_number_integer())
                    eval_episodes = config["eval_episodes"].get<int>();
            }
            const int epochs = cfg.epochs;
            if (fs::exists(ckpt)) {
                checkpoint = rl::read_checkpoint(ckpt);  // read once: the configuration now, the state below
                cfg = rl::TrainConfig::from_metadata(checkpoint.metadata);
            } else if (!config.empty()) {  // killed before its first checkpoint: start it over
                cfg = recipe_of(config);
                fresh_start = true;
                if (!cfg.init_from.empty()) init_file = read_init_from(cfg);
                if (!opt.silent)
                    std::fprintf(stderr, "%s has no checkpoint yet: starting the run over from its config.json\n",
                                 io::printable(dir).c_str());
            } else {
                throw std::invalid_argument("train: '" + ckpt + "' does not exist: nothing to resume");
            }
            if (opt.epochs_given) {  // --epochs may extend a run, never shorten it
                if (epochs < cfg.epochs)
                    throw std::invalid_argument("train: --epochs " + std::to_string(epochs) + " is less than the run's " +
                                                std::to_string(cfg.epochs) + " epochs; give more, or leave --epochs out");
                cfg.epochs = epochs;
            }
            cfg.validate(threads, comm.size());  // the checkpoint's batch against this job's processes
            starts = env::load_starts(*cfg.game, starts_spec, eval_episodes);
        } else {
            std::error_code ec;
            const fs::file_status st = io::output_dir_status(dir, "train: --out");
            if (fs::is_symlink(st) && !fs::exists(dir, ec))
                throw std::invalid_argument("train: --out '" + io::printable(dir) +
                                            "' is a symbolic link to nothing; choose another --out");
            if (fs::exists(st) && !(fs::is_directory(dir, ec) && io::holds_nothing_but_lock(dir)))
                throw std::invalid_argument("train: output directory '" + io::printable(dir) +
                                            "' already exists and is not empty; choose another --out, or --resume it");
            io::make_output_dir(dir, "train");
            lock = std::make_unique<io::DirLock>(dir);
            // a second `train --out` on the same new directory may have passed the check above first
            if (!io::holds_nothing_but_lock(dir))
                throw std::invalid_argument("train: output directory '" + dir +
                                            "' was filled by another process meanwhile; choose another --out");
            write_config_json(dir, cfg, threads, comm.size(), starts_spec, eval_episodes);
        }
    } catch (const std::exception& e) {
        if (!job) throw;
        setup_error = e.what();
    }
    bool load = resuming && !fresh_start;
    if (job) {
        parallel::agree(comm, setup_error, "the run's set-up");
        std::map<std::string, std::string> m = cfg.to_metadata();
        m["job.load_checkpoint"] = load ? "1" : "0";
        const std::string text = comm.broadcast(root ? io::metadata_lines(m) : "", "the run's configuration");
        m.clear();
        io::read_metadata_lines(text, m);
        if (!root) {
            cfg = rl::TrainConfig::from_metadata(m);
            load = m["job.load_checkpoint"] == "1";
            if (load) checkpoint = rl::read_checkpoint(ckpt);
            else if (!cfg.init_from.empty()) init_file = read_init_from(cfg);
        }
    }
    rl::Trainer trainer(cfg, threads, comm);
    if (!load && !cfg.init_from.empty()) {
        const io::MatchedParams matched = trainer.init_parameters(init_file, cfg.init_from);
        if (root && !opt.silent)
            std::fprintf(stderr, "initialised %s from %s\n", io::printable(matched.summary()).c_str(),
                         io::printable(cfg.init_from).c_str());
    }
    if (resuming) {
        if (load) trainer.load_checkpoint(checkpoint, ckpt);
        if (root) {
            // rows written after the last checkpoint (a run killed between two) are played again: drop them
            match_checkpoint(dir + "/log.csv", kLogHeader, trainer.epochs_done(), true);
            match_checkpoint(dir + "/timing.csv", kTimingHeader, trainer.epochs_done(), true);
            match_checkpoint(dir + "/eval_curve.csv", kCurveHeader, trainer.epochs_done(), false);
            write_config_json(dir, cfg, threads, comm.size(), starts_spec, eval_episodes, trainer.epochs_done());
        }
    }
    const std::string log_path = dir + "/log.csv", timing_path = dir + "/timing.csv";
    const std::string curve_path = dir + "/eval_curve.csv";
    io::AppendFile log, timing, curve;
    if (root) {
        if (!resuming) {
            io::write_file_atomic(log_path, std::string(kLogHeader) + "\n");
            io::write_file_atomic(timing_path, std::string(kTimingHeader) + "\n");
            io::write_file_atomic(curve_path, std::string(kCurveHeader) + "\n");
        }
        log = io::AppendFile(log_path);
        timing = io::AppendFile(timing_path);
        curve = io::AppendFile(curve_path);
    }
    // the learning curve: the policy on the evaluation starts at every checkpoint
    auto evaluate_now = [&]() {
        rl::LearnedPolicy p(trainer.model(), cfg.seed);
        return rl::evaluate(*cfg.game, p, starts, cfg.seed, cfg.env_name, starts_spec);
    };
    const bool tty = isatty(STDERR_FILENO) && !opt.quiet;
    if (!opt.silent && root) {
        const int t = trainer.shards();
        const std::string per = std::to_string(t) + (t == 1 ? " thread" : " threads");
        const std::string where = job ? std::to_string(comm.size()) + " processes x " + per : per;
        const auto settings = cfg.game->settings();
        const std::string vision = settings.count("vision") ? "vision " + settings.at("vision") + ", " : "";
        std::fprintf(stderr, "training %s on %s (%sseed %llu, %s, %zu parameters, memory at most about %.2f GiB) -> %s\n",
                     trainer.model().name().c_str(), cfg.env_name.c_str(), vision.c_str(),
                     static_cast<unsigned long long>(cfg.seed), where.c_str(), trainer.model().params().num_scalars(),
                     cfg.memory_estimate(threads) / double(1 << 30), io::printable(dir).c_str());
    }
    const auto start = std::chrono::steady_clock::now();
    const int first = trainer.epochs_done();
    while (trainer.epochs_done() < cfg.epochs) {
        rl::EpochStats e;
        const int epoch = trainer.epochs_done() + 1;
        // a failed write (a full disk) stops the run: the rows after the last checkpoint are
        // derived state, trimmed and played again on resume
        auto stop = [&](const std::string& what, bool everywhere) {
            if (root || !everywhere)
                std::fprintf(stderr, "\n%straining stopped in epoch %d: %s; %s\n",
                             root ? "" : ("rank " + std::to_string(comm.rank()) + ": ").c_str(), epoch, what.c_str(),
                             fs::exists(ckpt) ? ("the last good checkpoint is kept: " + ckpt).c_str()
                                              : "no checkpoint had been written yet");
            return 1;
        };
        try {
            e = trainer.epoch();
        } catch (const parallel::JobError& ex) {
            return stop(ex.what(), true);
        } catch (const std::exception& ex) {
            return stop(ex.what(), !job);  // in a job: a fault of this process alone (the others time out)
        }
        std::string error;
        const bool checkpoint_now = e.epoch % cfg.checkpoint_every == 0 || e.epoch == cfg.epochs;
        if (root) try {
            std::ostringstream t;
            const rl::PhaseTimes& pt = e.mean.time;
            t << e.epoch << "," << e.seconds << "," << double(e.mean.env_steps) / e.seconds << "," << pt.act << ","
              << pt.env << "," << pt.loss << "," << pt.backward << "," << pt.optim << "\n";
            log.append(csv_row(e) + "\n");
            timing.append(t.str());
            if (checkpoint_now) {
                // the curve's row before the checkpoint: a kill between the two leaves a row past the
                // checkpoint, which the resume trims and plays again (never a checkpoint without its row)
                const rl::EvalResult r = evaluate_now();
                std::ostringstream c;
                c << e.epoch << "," << e.env_steps << "," << r.avg_steps << "," << r.se_steps << "," << r.success_rate << "\n";
                curve.append(c.str());
            }
        } catch (const std::exception& ex) {
            error = ex.what();
        }
        if (checkpoint_now) {
            // the root's trouble with its files, made every process's: the job stops together
            if (!(error = parallel::shared_error(comm, error, "the epoch's log")).empty()) return stop(error, true);
            try {
                trainer.save_checkpoint(ckpt);  // every process: the root gathers the worlds' generators
            } catch (const std::exception& ex) {
                return stop(ex.what(), true);
            }
        }
        if (!(error = parallel::shared_error(comm, error, "the epoch's files")).empty()) return stop(error, true);
        const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        const double eta = elapsed / double(e.epoch - first) * double(cfg.epochs - e.epoch);
        if (!opt.quiet && root) {
            char bits[64] = "";  // with the bits' entropy penalty: how decisive the bits are
            if (cfg.bit_entropy_coef != 0) std::snprintf(bits, sizeof bits, " | bit entropy %.3f", e.mean.bit_entropy);
            std::fprintf(stderr, "%sepoch %d/%d | %.0f env-steps/s | avg steps %.2f | success %.0f%%%s | ETA %s%s",
                         tty ? "\r\033[K" : "", e.epoch, cfg.epochs, double(e.mean.env_steps) / e.seconds,
                         e.mean.avg_steps, 100 * e.mean.success, bits, duration(eta).c_str(), tty ? "" : "\n");
        }
    }
    if (!root) return 0;  // the root evaluates and writes the results
    if (tty) std::fprintf(stderr, "\n");
    // the learning curve and the evaluation on the fixed episodes
    io::LineChart chart{cfg.env_name + ": " + trainer.model().name(), "env-steps", "avg steps per episode", {}, {}};
    chart.series.push_back(read_curve(log_path, "training episodes", 1, 3));
    chart.series.push_back(read_curve(curve_path, "evaluation starts (" + starts_spec + ")", 1, 2));
    rl::EvalResult r = evaluate_now();
    for (const std::string& name : env::reference_policies(*cfg.game)) {  // the reference teams' levels
        if (name == "random") continue;
        const auto ref = env::reference_policy(name, *cfg.game);
        const double level = rl::evaluate(*cfg.game, *ref, starts, 1, cfg.env_name, starts_spec).avg_steps;
        chart.hlines.push_back({name == "search" ? "search team" : name, level});
    }
    chart.hlines.push_back({"eval", r.avg_steps});
    io::write_file_atomic(dir + "/curve.svg", chart.svg());
    io::write_file_atomic(dir + "/eval.json", r.to_json() + "\n");
    if (result) *result = r;
    if (!opt.silent)
        std::printf("%s\nresults in %s: config.json, log.csv, timing.csv, eval_curve.csv, checkpoint.safetensors, curve.svg, eval.json\n",
                    r.summary().c_str(), io::printable(dir).c_str());
    return 0;
}

}  // namespace hn::cli
