#include "cli/train.h"

#include "io/file.h"
#include "io/json.h"
#include "io/safetensors.h"
#include "io/svg.h"
#include "rl/learned_policy.h"

#include <omp.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace fs = std::filesystem;

namespace hn::cli {
namespace {

const char* kLogHeader = "epoch,env_steps,episodes,avg_steps,success,avg_reward,policy_loss,value_loss,entropy,grad_norm";

std::string csv_row(const rl::EpochStats& e) {
    char b[512];
    std::snprintf(b, sizeof b, "%d,%ld,%d,%.6f,%.6f,%.6f,%.8g,%.8g,%.8g,%.8g", e.epoch, e.env_steps, e.mean.episodes,
                  e.mean.avg_steps, e.mean.success, e.mean.avg_reward, e.mean.policy_loss, e.mean.value_loss,
                  e.mean.entropy, e.mean.grad_norm);
    return b;
}

// Columns `xcol` and `ycol` of a CSV written by us (header line, then numbers).
io::Series read_curve(const std::string& path, const std::string& name, int xcol, int ycol) {
    io::Series s{name, {}, {}};
    std::ifstream f(path);
    std::string line;
    std::getline(f, line);
    while (std::getline(f, line)) {
        std::vector<double> v;
        std::stringstream ss(line);
        std::string cell;
        while (std::getline(ss, cell, ',')) v.push_back(std::atof(cell.c_str()));
        if (int(v.size()) > std::max(xcol, ycol)) {
            s.x.push_back(v[size_t(xcol)]);
            s.y.push_back(v[size_t(ycol)]);
        }
    }
    return s;
}

std::string duration(double s) {
    char b[32];
    if (s >= 3600) std::snprintf(b, sizeof b, "%dh%02dm", int(s / 3600), int(std::fmod(s, 3600) / 60));
    else if (s >= 60) std::snprintf(b, sizeof b, "%dm%02ds", int(s / 60), int(std::fmod(s, 60)));
    else std::snprintf(b, sizeof b, "%.0fs", s);
    return b;
}

void write_config_json(const std::string& dir, const rl::TrainConfig& cfg, int threads) {
    io::JsonObject o;
    for (auto& [k, v] : cfg.to_metadata()) o.add(k, v);
    o.add("threads", threads);
    o.add("version", HETNET_VERSION);
    o.add("build", std::string(HETNET_BUILD_TYPE) + ", native=" + HETNET_NATIVE_STR + ", " + __VERSION__);
    io::write_file_atomic(dir + "/config.json", o.str() + "\n");
}

}  // namespace

LoadedModel load_model(const std::string& checkpoint) {
    io::SafetensorsFile f = io::load_safetensors(checkpoint);
    LoadedModel m;
    m.cfg = rl::TrainConfig::from_metadata(f.metadata);
    m.model = std::make_unique<rl::Model>(m.cfg.env, m.cfg.model, m.cfg.seed);
    io::load_params(f, checkpoint, m.model->params(), "optim.");
    return m;
}

int run_train(const TrainOptions& opt, rl::EvalResult* result) {
    if (opt.threads > 0) omp_set_num_threads(opt.threads);
    const int threads = omp_get_max_threads();
    rl::TrainConfig cfg = opt.cfg;
    const bool resuming = !opt.resume.empty();
    const std::string dir = resuming ? opt.resume : opt.out;
    if (dir.empty()) throw std::invalid_argument("train: give --out DIR for a new run, or --resume DIR");
    const std::string ckpt = dir + "/checkpoint.safetensors";
    if (resuming) {
        if (!fs::exists(ckpt)) throw std::invalid_argument("train: '" + ckpt + "' does not exist: nothing to resume");
        const int epochs = cfg.epochs;
        cfg = rl::TrainConfig::from_metadata(io::load_safetensors(ckpt).metadata);
        if (epochs > cfg.epochs) cfg.epochs = epochs;  // --epochs may extend a finished run
    } else {
        if (fs::exists(dir) && !(fs::is_directory(dir) && fs::is_empty(dir)))
            throw std::invalid_argument("train: output directory '" + dir +
                                        "' already exists and is not empty; choose another --out, or --resume it");
        fs::create_directories(dir);
        write_config_json(dir, cfg, threads);
    }
    rl::Trainer trainer(cfg);
    if (resuming) trainer.load_checkpoint(ckpt);
    const std::string log_path = dir + "/log.csv", timing_path = dir + "/timing.csv";
    if (!resuming || !fs::exists(log_path)) {
        io::write_file_atomic(log_path, std::string(kLogHeader) + "\n");
        io::write_file_atomic(timing_path, "epoch,seconds,env_steps_per_s\n");
    }
    std::ofstream log(log_path, std::ios::app), timing(timing_path, std::ios::app);
    const bool tty = isatty(STDERR_FILENO) && !opt.quiet;
    std::fprintf(stderr, "training %s on %s (seed %llu, %d threads) -> %s\n", trainer.model().name().c_str(),
                 cfg.env_name.c_str(), static_cast<unsigned long long>(cfg.seed), threads, dir.c_str());
    const auto start = std::chrono::steady_clock::now();
    const int first = trainer.epochs_done();
    while (trainer.epochs_done() < cfg.epochs) {
        rl::EpochStats e;
        try {
            e = trainer.epoch();
        } catch (const std::exception& ex) {
            if (fs::exists(ckpt))
                std::fprintf(stderr, "\ntraining stopped in epoch %d: %s; the last good checkpoint is kept: %s\n",
                             trainer.epochs_done() + 1, ex.what(), ckpt.c_str());
            else
                std::fprintf(stderr, "\ntraining stopped in epoch %d: %s; no checkpoint had been written yet\n",
                             trainer.epochs_done() + 1, ex.what());
            return 1;
        }
        log << csv_row(e) << "\n" << std::flush;
        timing << e.epoch << "," << e.seconds << "," << double(e.mean.env_steps) / e.seconds << "\n" << std::flush;
        if (e.epoch % cfg.checkpoint_every == 0 || e.epoch == cfg.epochs) trainer.save_checkpoint(ckpt);
        const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        const double eta = elapsed / double(e.epoch - first) * double(cfg.epochs - e.epoch);
        if (!opt.quiet)
            std::fprintf(stderr, "%sepoch %d/%d | %.0f env-steps/s | avg steps %.2f | success %.0f%% | ETA %s%s",
                         tty ? "\r\033[K" : "", e.epoch, cfg.epochs, double(e.mean.env_steps) / e.seconds,
                         e.mean.avg_steps, 100 * e.mean.success, duration(eta).c_str(), tty ? "" : "\n");
    }
    if (tty) std::fprintf(stderr, "\n");
    log.close();
    // the learning curve and the evaluation on the fixed episodes
    io::LineChart chart{cfg.env_name + ": " + trainer.model().name(), "env-steps", "avg steps per episode", {}, {}};
    chart.series.push_back(read_curve(log_path, "training episodes", 1, 3));
    rl::LearnedPolicy policy(trainer.model(), cfg.seed);
    rl::EvalResult r = rl::evaluate(cfg.env, policy, opt.eval_episodes, cfg.seed, cfg.env_name);
    env::OraclePolicy oracle;
    chart.hlines.push_back({"oracle", rl::evaluate(cfg.env, oracle, opt.eval_episodes, 1, cfg.env_name).avg_steps});
    chart.hlines.push_back({"eval", r.avg_steps});
    io::write_file_atomic(dir + "/curve.svg", chart.svg());
    io::write_file_atomic(dir + "/eval.json", r.to_json() + "\n");
    if (result) *result = r;
    std::printf("%s\nresults in %s: config.json, log.csv, timing.csv, checkpoint.safetensors, curve.svg, eval.json\n",
                r.summary().c_str(), dir.c_str());
    return 0;
}

int run_reproduce(const ReproduceOptions& opt) {
    if (opt.seeds < 1) throw std::invalid_argument("reproduce: seeds must be at least 1");
    if (fs::exists(opt.out) && !(fs::is_directory(opt.out) && fs::is_empty(opt.out)))
        throw std::invalid_argument("reproduce: output directory '" + opt.out + "' already exists and is not empty");
    fs::create_directories(opt.out);
    struct Method {
        std::string name;
        rl::ModelKind kind;
        layers::CriticKind critic;
    };
    const std::vector<Method> methods = {{"CommNet", rl::ModelKind::commnet, layers::CriticKind::per_class},
                                         {"IC3Net", rl::ModelKind::ic3net, layers::CriticKind::per_class},
                                         {"HetNet (centralized critic)", rl::ModelKind::hetnet, layers::CriticKind::centralized},
                                         {"HetNet (per-class critic)", rl::ModelKind::hetnet, layers::CriticKind::per_class},
                                         {"HetNet (per-agent critic)", rl::ModelKind::hetnet, layers::CriticKind::per_agent}};
    struct Cell {
        std::vector<double> reward, steps;
    };
    std::map<std::string, std::map<std::string, Cell>> table;  // method -> env -> results over seeds
    io::LineChart chart{"learning curves (seed 1)", "env-steps", "avg steps per episode", {}, {}};
    for (const std::string& envname : opt.envs) {
        if (envname != "pp" && envname != "pcp")
            throw std::invalid_argument("reproduce: unknown env '" + envname + "' (allowed: pp, pcp)");
        for (const Method& m : methods)
            for (int seed = 1; seed <= opt.seeds; ++seed) {
                TrainOptions t;
                t.cfg.env_name = envname;
                t.cfg.env = envname == "pp" ? env::EnvConfig::pp() : env::EnvConfig::pcp();
                t.cfg.model.kind = m.kind;
                t.cfg.model.hetnet.critic = m.critic;
                if (m.kind != rl::ModelKind::hetnet) {  // the baselines' published loss
                    t.cfg.gae_lambda = 1.0;
                    t.cfg.value_coef = 0.01;
                }
                t.cfg.seed = uint64_t(seed);
                t.cfg.epochs = opt.epochs;
                t.threads = opt.threads;
                t.eval_episodes = opt.eval_episodes;
                std::string slug = m.name;
                for (char& ch : slug)
                    if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '-';
                t.out = opt.out + "/" + envname + "/" + slug + "/seed" + std::to_string(seed);
                rl::EvalResult r;
                if (run_train(t, &r) != 0) return 1;
                table[m.name][envname].reward.push_back(r.avg_reward);
                table[m.name][envname].steps.push_back(r.avg_steps);
                if (seed == 1) chart.series.push_back(read_curve(t.out + "/log.csv", envname + " " + m.name, 1, 3));
            }
    }
    auto ms = [](const std::vector<double>& v) {
        if (v.empty()) return std::string("(not run)");
        double mean = 0, sd = 0;
        for (double x : v) mean += x / double(v.size());
        for (double x : v) sd += (x - mean) * (x - mean);
        sd = v.size() > 1 ? std::sqrt(sd / double(v.size() - 1)) : 0.0;
        char b[64];
        std::snprintf(b, sizeof b, "%.2f +- %.2f", mean, sd);
        return std::string(b);
    };
    std::ostringstream md;
    md << "# Reproduction of the paper's Table 1 (5x5 grid, max 80 steps)\n\n"
       << "Ours: mean +- std over " << opt.seeds << " seeds of the average over " << opt.eval_episodes
       << " fixed evaluation episodes (sampled actions); " << opt.epochs << " epochs per run.\n\n"
       << "| method | PP reward | PP steps | PCP reward | PCP steps |\n|---|---|---|---|---|\n";
    for (const Method& m : methods)
        md << "| " << m.name << " (ours) | " << ms(table[m.name]["pp"].reward) << " | " << ms(table[m.name]["pp"].steps)
           << " | " << ms(table[m.name]["pcp"].reward) << " | " << ms(table[m.name]["pcp"].steps) << " |\n";
    md << "| CommNet (paper) | -0.33 +- 0.01 | 9.53 +- 0.05 | -0.40 +- 0.01 | 11.03 +- 0.08 |\n"
       << "| IC3Net (paper) | -0.33 +- 0.00 | 9.43 +- 0.12 | -0.40 +- 0.02 | 11.23 +- 0.63 |\n"
       << "| HetNet (paper, centralized critic) | -0.30 +- 0.03 | 8.10 +- 0.35 | -0.38 +- 0.01 | 10.01 +- 0.39 |\n"
       << "| HetNet (paper, per-class / per-agent critic) | | | | 9.81 |\n";
    env::OraclePolicy oracle;
    auto pp = rl::evaluate(env::EnvConfig::pp(), oracle, opt.eval_episodes, 1, "pp");
    auto pcp = rl::evaluate(env::EnvConfig::pcp(), oracle, opt.eval_episodes, 1, "pcp");
    char b[256];
    std::snprintf(b, sizeof b, "| oracle (lower bound) | %.2f | %.2f | %.2f | %.2f |\n", pp.avg_reward, pp.avg_steps,
                  pcp.avg_reward, pcp.avg_steps);
    md << b;
    io::write_file_atomic(opt.out + "/table.md", md.str());
    io::write_file_atomic(opt.out + "/curves.svg", chart.svg(900, 480));
    std::printf("%s\nwrote %s/table.md and %s/curves.svg\n", md.str().c_str(), opt.out.c_str(), opt.out.c_str());
    return 0;
}

}  // namespace hn::cli
