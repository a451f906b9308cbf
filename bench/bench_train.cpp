// Suite "train": the whole MAHAC update (rollout with learning included:
// forward passes, action sampling, env steps, returns, loss, backward,
// gradient reduction, optimizer), as `hetnet train` runs it.
//
// Cases: PCP at the paper's vision 0 and at vision 2, every model, both
// rollout kinds (segments: fixed cost per env-step; episodes: the batch waits
// for its longest episode), at each thread count, with a fresh policy; and a
// HetNet policy trained until its episodes are short (vision 2, where that
// takes seconds), to show the cost per env-step does not depend on how good
// the policy is; teams of 5, 10, 20 and 50 agents on a 10x10 grid (HetNet per-class on the
// complete graph and on a range-3 graph, CommNet), with the cost per agent-step, the
// tape's nodes and bytes per world against the run's memory estimate; and PPO's 5 passes per rollout (HetNet per-class and CommNet: what that
// recipe costs per env-step); and 16-bit binary messages (HetNet per-class, with
// and without PPO; CommNet and IC3Net), beside their real-valued twins. Each timed run is one update; the figure is the median
// update, split into phases (rl::PhaseTimes); a case's thread counts are timed
// in turn, one update each (on a machine whose load changes, every thread count
// sees the same load, so their ratio holds). Before timing, a case checks
// that an update played exactly the env-steps its rollout kind implies.
//
// FLOPs: the dense GEMM work of one rollout, counted from the tape (matmul,
// affine, sparse_affine nodes: 2 N K M forward, and the backward products
// each node needs), per env-step; against an Eigen float GEMM measured in
// the same run at the same thread count, as the fraction of that peak. The
// GEMM floor: the rollout's dense products alone, timed serially (gemm::nn),
// as the most env-steps/s one thread could reach with them.
#include "autograd/tape.h"
#include "bench/suites.h"
#include "rl/train/trainer.h"

#include <Eigen/Dense>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <memory>
#include <stdexcept>

namespace hn::bench {
namespace {

struct ModelCase {
    const char* name;
    rl::ModelKind kind;
    rl::CriticKind critic;
};

const ModelCase kModels[] = {
    {"hetnet_centralized", rl::ModelKind::hetnet, rl::CriticKind::centralized},
    {"hetnet_per_class", rl::ModelKind::hetnet, rl::CriticKind::per_class},
    {"hetnet_per_agent", rl::ModelKind::hetnet, rl::CriticKind::per_agent},
    {"commnet", rl::ModelKind::commnet, rl::CriticKind::per_class},
    {"ic3net", rl::ModelKind::ic3net, rl::CriticKind::per_class},
};

// The GEMM work of one rollout of `steps` steps, per env-step: FLOPs of its dense products
// (forward, and the backward each product needs: dW always, dX when X needs a gradient; the
// sparse_affine encoders by their non-zeros) and the floor: the dense products alone, timed as
// the library's products on fresh matrices (tape_gemms, time_gemms), in seconds per env-step.
struct GemmWork {
    double flops = 0, floor_s = 0;
    double nodes = 0;      // tape nodes per rollout step (the whole batch)
    double bytes = 0;      // tape bytes (values and gradients) per world per step
};

GemmWork gemm_work_per_env_step(const rl::TrainConfig& cfg, int steps, const TimingOptions& timing) {
    rl::Model model(cfg.game->team(), cfg.model, cfg.seed);
    env::VecEnv venv(*cfg.game, cfg.batch, 1, true);
    Tape<float> tape;
    rl::PolicyMemory mem = model.initial_memory(tape, cfg.batch);
    std::vector<int> stay(size_t(cfg.batch * cfg.game->team().n_agents()), env::STAY);
    for (int t = 0; t < steps; ++t) {
        model.forward(tape, venv, mem);
        venv.step(stay);
    }
    const std::vector<Gemm> dense = tape_gemms(tape);
    double sparse = 0;
    for (int id = 0; id < int(tape.size()); ++id) {
        const Node<float>& n = tape.node(id);
        if (std::strcmp(n.op, "sparse_affine") != 0) continue;
        const Node<float>& x = tape.node(n.in[0]);
        const double work = 2.0 * double((x.val().array() != 0.0f).count()) * double(tape.node(n.in[1]).val().cols());
        sparse += x.requires_grad ? 3 * work : 2 * work;  // forward, dW, and dX when X needs it
    }
    double floats = 0;
    for (int id = 0; id < int(tape.size()); ++id) {
        const Node<float>& n = tape.node(id);
        floats += double(n.val().size()) * (n.requires_grad ? 2 : 1);  // a gradient of the same shape in backward
    }
    const double env_steps = double(cfg.batch) * steps;
    return {(gemm_gflop(dense) * 1e9 + sparse) / env_steps, time_gemms(dense, timing).median_s / env_steps,
            double(tape.size()) / steps, 4.0 * floats / env_steps};
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty() ? 0.0 : v[v.size() / 2];
}

// One row per CPU: a HetNet (per-class) update of half the batch, the shard each of two
// threads gets, on one thread pinned to that CPU (harness.h), before the suite's cases
// ("start") and after them ("end"). Two threads finish together only if their cores run
// alike: of_fastest is the ceiling the slower core puts on them today.
void cpu_speed_rows(Report& report, const BenchOptions& opt, const char* when) {
    rl::TrainConfig cfg;
    cfg.batch = std::max(1, opt.train_batch / 2);
    cfg.game = env::GridGame::make(env::EnvConfig::pcp());
    cfg.model.kind = rl::ModelKind::hetnet;
    cfg.model.hetnet.critic = rl::CriticKind::per_class;
    cfg.epochs = 1000000;  // no decay, no end
    set_threads(1);
    rl::Trainer trainer(cfg, 1);
    trainer.update();  // first-touch allocations, off every CPU's clock
    TimingOptions to = opt.timing;
    to.min_runs = opt.quick ? 2 : 8;
    to.min_seconds = 0;
    const auto times = per_cpu_times([&] { trainer.update(); }, to);
    double fastest = 0;
    for (const auto& t : times) fastest = fastest == 0 ? t.second : std::min(fastest, t.second);
    for (const auto& t : times)
        report.add({"train_cpus", "pcp_v0_hetnet_per_class_half_batch",
                    {{"when", when}, {"cpu", std::to_string(t.first)}, {"batch", std::to_string(cfg.batch)}},
                    {{"ms_per_update", t.second * 1e3}, {"of_fastest", fastest / t.second}}});
}

// Times one case: `threads` trainers' updates interleaved, then its rows (train, train_profile,
// train_ops; with team_rows, a train_team row of the figures per agent and per world).
void time_case(Report& report, const BenchOptions& opt, const std::string& name, const rl::TrainConfig& cfg,
               int pretrain_epochs, std::map<int, double>& peak, bool team_rows) {
    set_threads(1);  // the floor's products serially, as a shard runs them
    const GemmWork work = gemm_work_per_env_step(cfg, 20, opt.timing);
    const double flops = work.flops * cfg.ppo_epochs;  // a forward and backward per pass
    // one trainer per thread count, their updates interleaved (1, 2, 1, 2, ...): on a
    // machine whose load changes, every thread count sees the same load, so the
    // ratios between them hold even when the absolute figures do not
    std::vector<std::unique_ptr<rl::Trainer>> trainers;
    for (int threads : opt.threads) {
        set_threads(threads);
        trainers.push_back(std::make_unique<rl::Trainer>(cfg, threads));
        rl::Trainer& trainer = *trainers.back();
        for (int e = 0; e < pretrain_epochs; ++e) trainer.epoch();
        // the check: an update plays what its rollout kind implies
        const rl::UpdateStats first = trainer.update();
        const long expect = cfg.rollout == rl::RolloutKind::segments ? long(cfg.batch) * cfg.game->max_steps()
                                                                   : std::lround(first.avg_steps * first.episodes);
        if (first.env_steps != expect || first.episodes < 1)
            throw std::runtime_error("train bench: " + name + " played " + std::to_string(first.env_steps) +
                                     " env-steps, expected " + std::to_string(expect));
    }
    const size_t nt = opt.threads.size();
    std::vector<std::vector<rl::UpdateStats>> runs(nt);
    TimingOptions to = opt.timing;
    // (a team of 20 or more agents: each update takes seconds, and 3 of them hold still)
    to.min_runs = std::max(to.min_runs, opt.quick || cfg.game->team().n_agents() >= 20 ? 3 : 8);
    to.min_seconds = std::max(to.min_seconds, opt.quick ? 0.0 : 1.5) * double(nt);
    time_runs(
        [&] {
            for (size_t i = 0; i < nt; ++i) {
                set_threads(opt.threads[i]);
                runs[i].push_back(trainers[i]->update());
            }
        },
        to);
    for (size_t i = 0; i < nt; ++i)  // which ops the update's time goes to (one shard: one thread)
        if (opt.threads[i] == 1) {
            set_threads(1);
            op_profile(report, "train_ops", name, 1, trainers[i]->shard_tape(0), [&] { trainers[i]->update(); });
        }
    for (size_t i = 0; i < nt; ++i) {
        const int threads = opt.threads[i];
        std::vector<double> total, act, envt, loss, bwd, optim, per_step, ep_len, cores;
        for (const rl::UpdateStats& s : runs[i]) {
            total.push_back(s.time.total);
            act.push_back(s.time.act);
            envt.push_back(s.time.env);
            loss.push_back(s.time.loss);
            bwd.push_back(s.time.backward);
            optim.push_back(s.time.optim);
            per_step.push_back(s.time.total / double(s.env_steps));
            ep_len.push_back(s.avg_steps);
            cores.push_back(s.time.cpu / s.time.total);
        }
        const double sps = 1.0 / median(per_step);
        report.add({"train", name,
                    {{"threads", std::to_string(threads)}, {"batch", std::to_string(cfg.batch)}},
                    {{"env_steps_per_s", sps},
                     {"ms_per_update", median(total) * 1e3},
                     {"avg_episode", median(ep_len)},
                     {"gemm_mflop_per_step", flops * 1e-6},
                     {"of_gemm_peak", flops * sps / (peak[threads] * 1e9)},
                     // the most env-steps/s one thread could reach with the library's products,
                     // everything else free (the same in every thread count's row)
                     {"gemm_floor_1t_steps_per_s", 1.0 / (work.floor_s * cfg.ppo_epochs)}}});
        report.add({"train_profile", name,
                    {{"threads", std::to_string(threads)}},
                    {{"act_ms", median(act) * 1e3},
                     {"env_ms", median(envt) * 1e3},
                     {"loss_ms", median(loss) * 1e3},
                     {"backward_ms", median(bwd) * 1e3},
                     {"optim_ms", median(optim) * 1e3},
                     {"total_ms", median(total) * 1e3},
                     {"cores_used", median(cores)}}});
        if (!team_rows) continue;
        const double n = cfg.game->team().n_agents(), T = cfg.game->max_steps();
        report.add({"train_team", name,
                    {{"threads", std::to_string(threads)},
                     {"batch", std::to_string(cfg.batch)},
                     {"agents", std::to_string(cfg.game->team().n_agents())},
                     {"graph", cfg.model.hetnet.comm_range < 0 || cfg.model.kind != rl::ModelKind::hetnet ? "complete" : "range3"}},
                    {{"env_steps_per_s", sps},
                     {"agent_steps_per_s", sps * n},
                     {"us_per_agent_step", 1e6 / (sps * n)},
                     {"tape_nodes_per_step", work.nodes},
                     {"gemm_kflop_per_agent_step", flops / n * 1e-3},
                     // one update's tape for one world (T steps), measured; and the run's estimate per world
                     {"tape_kib_per_world", work.bytes * T / 1024},
                     {"estimate_kib_per_world", cfg.memory_estimate(threads) / cfg.batch / 1024}}});
    }
}

}  // namespace

void run_train_suite(Report& report, const BenchOptions& opt) {
    cpu_speed_rows(report, opt, "start");
    std::map<int, double> peak;
    for (int threads : opt.threads) {
        set_threads(threads);
        peak[threads] = gemm_peak_gflops(threads, opt.quick ? 128 : 512);
        report.add({"train_profile", "gemm_peak", {{"threads", std::to_string(threads)}},
                    {{"gflops", peak[threads]}}});
    }
    struct Variant {
        int vision;
        rl::RolloutKind rollout;
        int pretrain_epochs;  // > 0: train this long first, so that episodes are short
        int ppo_epochs = 1;   // > 1: PPO's passes per rollout (HetNet per-class and CommNet only)
        int bits = 0;         // > 0: binary messages of this many bits, Gumbel-Softmax (HetNet per-class, CommNet, IC3Net)
        int decoder = 0;      // > 0: HetNet's bits decoded through an MLP of this hidden width (HetNet per-class only)
    };
    std::vector<Variant> variants = {{0, rl::RolloutKind::segments, 0}, {0, rl::RolloutKind::episodes, 0},
                                     {2, rl::RolloutKind::segments, 0}, {0, rl::RolloutKind::segments, 0, 5},
                                     {0, rl::RolloutKind::segments, 0, 1, 16}, {0, rl::RolloutKind::segments, 0, 5, 16},
                                     {0, rl::RolloutKind::segments, 0, 5, 8}, {0, rl::RolloutKind::segments, 0, 5, 8, 64}};
    if (!opt.quick) {
        variants.push_back({2, rl::RolloutKind::segments, 25});
        variants.push_back({2, rl::RolloutKind::episodes, 25});
    }
    for (const Variant& v : variants)
        for (const ModelCase& m : kModels) {
            const bool one_per_family = m.kind == rl::ModelKind::commnet ||
                                        (m.kind == rl::ModelKind::hetnet && m.critic == rl::CriticKind::per_class);
            if (v.pretrain_epochs > 0 && m.critic != rl::CriticKind::per_class) continue;
            if (v.pretrain_epochs > 0 && m.kind != rl::ModelKind::hetnet) continue;
            if (v.ppo_epochs > 1 && !one_per_family) continue;
            if (v.bits > 0 && !one_per_family && m.kind != rl::ModelKind::ic3net) continue;
            if (v.bits > 0 && v.ppo_epochs > 1 && m.kind != rl::ModelKind::hetnet) continue;
            if (v.bits > 0 && v.bits != 16 && m.kind != rl::ModelKind::hetnet) continue;  // 8 bits: the decoders' pair
            if (v.decoder > 0 && m.kind != rl::ModelKind::hetnet) continue;
            const std::string name = std::string("pcp_v") + std::to_string(v.vision) + "_" + m.name + "_" +
                                     (v.bits > 0 ? "b" + std::to_string(v.bits) + "_" : "") +
                                     (v.decoder > 0 ? "dec" + std::to_string(v.decoder) + "_" : "") +
                                     rl::to_string(v.rollout) +
                                     (v.ppo_epochs > 1 ? "_ppo" + std::to_string(v.ppo_epochs) : "") +
                                     (v.pretrain_epochs > 0 ? "_trained" : "_fresh");
            if (!opt.selected(name)) continue;
            rl::TrainConfig cfg;
            cfg.batch = opt.train_batch;
            env::EnvConfig grid = env::EnvConfig::pcp();
            grid.vision = v.vision;
            cfg.game = env::GridGame::make(grid);
            cfg.model.kind = m.kind;
            cfg.model.hetnet.critic = m.critic;
            cfg.rollout = v.rollout;
            cfg.ppo_epochs = v.ppo_epochs;
            cfg.model.set_messages(v.bits, layers::Binarize::gumbel, 1.0);
            cfg.model.hetnet.bit_decoder_hidden = v.decoder;
            cfg.epochs = 1000000;  // no decay, no end
            time_case(report, opt, name, cfg, v.pretrain_epochs, peak, false);
        }
    // the cost as the team grows: a 10x10 grid (vision 0, 80 steps) with 5, 10, 20 and 50
    // agents, three fifths predators; HetNet (per-class critic) on the complete communication
    // graph and on a range-3 graph, CommNet (always complete)
    for (const int n : {5, 10, 20, 50})
        for (const ModelCase& m : kModels) {
            if (m.critic != rl::CriticKind::per_class || m.kind == rl::ModelKind::ic3net) continue;
            for (const double range : {-1.0, 3.0}) {
                if (range >= 0 && m.kind != rl::ModelKind::hetnet) continue;
                const std::string name = "team" + std::to_string(n) + "_10x10_" + m.name +
                                         (range < 0 ? "_complete" : "_range3");
                if (!opt.selected(name)) continue;
                rl::TrainConfig cfg;
                cfg.batch = opt.train_batch;
                env::EnvConfig grid;
                grid.dim = 10;
                grid.n_predators = n * 3 / 5;
                grid.n_capture = n - grid.n_predators;
                cfg.game = env::GridGame::make(grid);
                cfg.model.kind = m.kind;
                cfg.model.hetnet.critic = m.critic;
                cfg.model.hetnet.comm_range = range;
                cfg.epochs = 1000000;
                time_case(report, opt, name, cfg, 0, peak, true);
            }
        }
    cpu_speed_rows(report, opt, "end");
}

}  // namespace hn::bench
