#include "rl/mahac.h"

#include "autograd/ops.h"
#include "autograd/parallel.h"
#include "graph/message_passing.h"
#include "io/checksum.h"
#include "rl/shard.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <limits>
#include <ctime>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace hn::rl {

int sample_action(const Matf& lp, Eigen::Index row, Rng& rng, bool greedy) {
    Eigen::Index best = 0;
    if (greedy) {
        lp.row(row).maxCoeff(&best);
        return int(best);
    }
    double u = rng.uniform(), acc = 0;
    for (Eigen::Index a = 0; a < lp.cols(); ++a) {
        acc += std::exp(double(lp(row, a)));
        if (u < acc) return int(a);
    }
    return int(lp.cols() - 1);  // rounding: the last action
}

PhaseTimes& PhaseTimes::operator+=(const PhaseTimes& o) {
    act += o.act;
    env += o.env;
    loss += o.loss;
    backward += o.backward;
    optim += o.optim;
    total += o.total;
    cpu += o.cpu;
    return *this;
}

Trainer::Trainer(const TrainConfig& cfg, int threads, dist::Comm& comm)
    : cfg_(cfg), comm_(&comm), model_((cfg.validate(threads, comm.size()), cfg.env), cfg.model, cfg.seed) {
    if (cfg_.segment == 0) cfg_.segment = cfg.env.max_steps;
    const int R = comm.size(), r = comm.rank();
    // this process's worlds [lo, hi), then one shard per thread
    const int lo = cfg.batch * r / R, hi = cfg.batch * (r + 1) / R, L = hi - lo;
    const int S = std::max(1, std::min(threads, L));
    for (int k = 0; k < S; ++k) {
        const int first = lo + L * k / S, last = lo + L * (k + 1) / S;
        shards_.push_back(std::make_unique<Shard>(cfg, first, last - first));
    }
    if (S > 1) pool_ = std::make_unique<WorkerPool>(S);
    adam_.lr = rmsprop_.lr = cfg.lr;
}

Trainer::~Trainer() = default;

Tape<float>& Trainer::shard_tape(int k) { return shards_.at(size_t(k))->tape; }

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// CPU seconds this thread has run.
double thread_cpu_seconds() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

// Truncated backprop through time: the recurrent state goes on as constants.
void detach_memory(rl::PolicyMemory& mem) {
    for (auto& s : mem.lstm) s = {detach(s.h), detach(s.c)};
}

// Runs fn(k) for every shard k: on the pool's threads, or, with one shard (no pool), on
// this thread outside any pool (every kernel may then use OpenMP itself).
// `worker_cpu` gains the CPU seconds of the tasks run on other threads than this one.
template <class F>
void for_each_shard(int S, WorkerPool* pool, double& worker_cpu, F&& fn) {
    if (!pool) {
        for (int k = 0; k < S; ++k) fn(k);
        return;
    }
    const std::thread::id caller = std::this_thread::get_id();
    std::vector<double> cpu(static_cast<size_t>(S), 0.0);
    pool->run(S, [&](int k) {
        const double c0 = thread_cpu_seconds();
        fn(k);
        if (std::this_thread::get_id() != caller) cpu[size_t(k)] = thread_cpu_seconds() - c0;
    });
    for (double c : cpu) worker_cpu += c;
}

// What the loss needs of the step's outputs: the log-probability of each action taken
// (and gate, for a gated model) and the values.
void take(Shard::Step& s, const rl::PolicyOutput& out, bool gated) {
    s.logp.clear();
    for (size_t c = 0; c < out.log_probs.size(); ++c) s.logp.push_back(pick_cols(out.log_probs[c], s.picked[c]));
    if (gated) s.gate_logp = pick_cols(out.gate_log_probs, s.gate_pick);
    s.values = out.values;
    s.log_probs = out.log_probs;  // the loss's entropy term reads them, every step at once
}

// Step 2: one rollout of the shard's worlds, on its tape.
// The message noise of step t of update `update` in shard sh (binary messages: sampled bits,
// the same in every PPO replay of the step).
MessageNoise step_noise(const Shard& sh, const TrainConfig& cfg, long update, long t) {
    return {true, message_key(cfg.seed, update, t), sh.first};
}

void rollout(Shard& sh, const TrainConfig& cfg, long update, PhaseTimes& tm) {
    const env::EnvConfig& ec = cfg.env;
    Model& model = sh.model;
    env::VecEnv& venv = sh.venv;
    const int B = venv.batch(), C = ec.n_classes(), n = ec.n_agents();
    const bool segments = cfg.rollout == RolloutKind::segments;
    venv.reset();
    sh.tape.clear();
    sh.steps.clear();
    sh.snapshots.clear();
    sh.st = UpdateStats{};
    sh.steps_sum = sh.success_sum = sh.reward_sum = 0;
    model.params().zero_grad();
    rl::PolicyMemory mem = model.initial_memory(sh.tape, B);
    std::vector<int> actions(static_cast<size_t>(B * n));
    std::vector<unsigned char> first_over(size_t(B), 0);
    for (int t = 0; segments ? t < cfg.segment : !venv.all_over(); ++t) {
        if (t > 0 && t % cfg.detach_every == 0)
            detach_memory(mem);
        Shard::Step s;
        for (int b = 0; b < B; ++b) s.running.push_back(venv.over(b) ? 0 : 1);
        for (int b = 0; b < B; ++b)
            for (int i = 0; i < n; ++i) s.acting.push_back(!venv.over(b) && !venv.world(b).done[size_t(i)]);
        auto t0 = Clock::now();
        if (cfg.ppo_epochs > 1) sh.snapshots.push_back(venv);
        rl::PolicyOutput out = model.forward(sh.tape, venv, mem, step_noise(sh, cfg, update, t));
        tm.act += since(t0);
        t0 = Clock::now();
        std::vector<std::vector<int>> picked(static_cast<size_t>(C));
        for (int c = 0; c < C; ++c) {
            const Matf& lp = out.log_probs[size_t(c)].value();
            picked[size_t(c)].resize(size_t(lp.rows()));
            for (int b = 0; b < B; ++b)
                for (int j = 0; j < ec.count(c); ++j) {
                    const int row = b * ec.count(c) + j, agent = ec.first_agent(c) + j;
                    const int a = venv.over(b) ? int(env::STAY) : sample_action(lp, row, sh.act_rng[size_t(b)]);
                    picked[size_t(c)][size_t(row)] = a;
                    actions[size_t(b * n + agent)] = a;
                }
        }
        std::vector<int> gate_pick;
        if (model.gated()) {
            const Matf& g = out.gate_log_probs.value();
            gate_pick.resize(size_t(g.rows()));
            // gate rows are class-major: class c's agent j of team b
            int row = 0;
            for (int c = 0; c < C; ++c)
                for (int b = 0; b < B; ++b)
                    for (int j = 0; j < ec.count(c); ++j, ++row) {
                        gate_pick[size_t(row)] = sample_action(g, row, sh.act_rng[size_t(b)]);
                        mem.gates[size_t(row)] = float(gate_pick[size_t(row)]);
                    }
        }
        venv.step(actions);
        s.rewards = venv.rewards();
        s.ended.assign(size_t(B), 0);
        for (int b = 0; b < B; ++b) s.ended[size_t(b)] = venv.ended(b);
        for (const env::EpisodeStats& e : venv.finished()) {
            // statistics from each world's first episode: it began with the update, so with
            // segment >= max_steps it always ends inside it (an unbiased sample of episodes);
            // shorter segments count every episode that ends in them (biased to short ones)
            if (segments && cfg.segment >= cfg.env.max_steps && first_over[size_t(e.env)]) continue;
            first_over[size_t(e.env)] = 1;
            ++sh.st.episodes;
            sh.steps_sum += e.steps;
            sh.success_sum += e.success;
            sh.reward_sum += e.mean_reward;
        }
        for (int b = 0; b < B; ++b) sh.st.env_steps += s.running[size_t(b)];
        tm.env += since(t0);
        t0 = Clock::now();
        s.picked = std::move(picked);
        s.gate_pick = std::move(gate_pick);
        take(s, out, model.gated());
        if (cfg.ppo_epochs > 1) {
            for (const Var<float>& lp : s.logp) s.logp_old.push_back(lp.value());
            if (model.gated()) s.gate_logp_old = s.gate_logp.value();
        }
        if (segments) model.restart(sh.tape, mem, s.ended);
        sh.steps.push_back(std::move(s));
        tm.act += since(t0);
    }
    // the critic's value after the last step: the bootstrap of episodes the segment cut
    sh.bootstrap.clear();
    auto t0 = Clock::now();
    if (segments) {
        rl::PolicyOutput last = model.forward(sh.tape, venv, mem, step_noise(sh, cfg, update, long(sh.steps.size())));
        for (const auto& v : last.values) sh.bootstrap.push_back(v.value());
    } else {
        for (const auto& v : sh.steps[0].values) sh.bootstrap.push_back(Matf::Zero(v.rows(), 1));
    }
    tm.act += since(t0);
}

// PPO: the rollout again, on a fresh tape, through the current parameters: each step's
// forward sees the worlds as they were (the snapshots), the memory restarts and is
// detached where the rollout's was, and the gates are the ones taken. The steps' taken
// actions, rewards and flags stay; their outputs on the tape are replaced.
void replay(Shard& sh, const TrainConfig& cfg, long update, PhaseTimes& tm) {
    const auto t0 = Clock::now();
    Model& model = sh.model;
    sh.tape.clear();
    model.params().zero_grad();
    rl::PolicyMemory mem = model.initial_memory(sh.tape, sh.venv.batch());
    for (size_t t = 0; t < sh.steps.size(); ++t) {
        if (t > 0 && t % size_t(cfg.detach_every) == 0)
            detach_memory(mem);
        Shard::Step& s = sh.steps[t];
        rl::PolicyOutput out = model.forward(sh.tape, sh.snapshots[t], mem, step_noise(sh, cfg, update, long(t)));
        for (size_t row = 0; row < s.gate_pick.size(); ++row) mem.gates[row] = float(s.gate_pick[row]);
        take(s, out, model.gated());
        if (cfg.rollout == RolloutKind::segments) model.restart(sh.tape, mem, s.ended);
    }
    tm.act += since(t0);
}

// Step 3: returns and advantages of the shard's rows, and its sums for the
// batch-wide normalisation.
void advantages(Shard& sh, const TrainConfig& cfg) {
    const env::EnvConfig& ec = cfg.env;
    const Model& model = sh.model;
    const int B = sh.venv.batch(), C = ec.n_classes(), n = ec.n_agents(), T = int(sh.steps.size());
    const auto& steps = sh.steps;
    const ValueTarget target = model.value_target();
    auto signal = [&](const Shard::Step& s, int b, int c, int j) -> double {
        double sum = 0;
        int cnt = 0;
        for (int i = 0; i < n; ++i) {
            const int ci = ec.class_of(i);
            const bool in = target == ValueTarget::team_mean || (target == ValueTarget::class_mean && ci == c) ||
                            (target == ValueTarget::own && i == ec.first_agent(c) + j);
            if (in) sum += s.rewards(b, i), ++cnt;
        }
        return cnt ? sum / cnt : 0.0;
    };
    const size_t Q = steps[0].values.size();
    sh.V.assign(Q, Matf());
    sh.R.assign(Q, Matf());
    sh.A.assign(Q, Matf());
    sh.owner.assign(Q, {});
    for (size_t q = 0; q < Q; ++q) {
        const Eigen::Index rows = steps[0].values[q].rows();
        sh.V[q].resize(rows, T);
        for (int t = 0; t < T; ++t) sh.V[q].col(t) = steps[size_t(t)].values[q].value().col(0);
        sh.owner[q].assign(size_t(rows), {-1, -1, -1});
    }
    for (int b = 0; b < B; ++b)
        for (int c = 0; c < C; ++c)
            for (int j = 0; j < ec.count(c); ++j) {
                auto [q, row] = model.value_of(b, c, j);
                sh.owner[size_t(q)][size_t(row)] = {b, c, j};
            }
    for (size_t q = 0; q < Q; ++q) {
        sh.R[q].setZero(sh.V[q].rows(), T);
        sh.A[q].setZero(sh.V[q].rows(), T);
        for (Eigen::Index row = 0; row < sh.V[q].rows(); ++row) {
            const auto [b, c, j] = sh.owner[q][size_t(row)];
            if (b < 0) continue;  // a value row no agent uses (a class without agents)
            double next_adv = 0, next_v = sh.bootstrap[q](row, 0);
            for (int t = T - 1; t >= 0; --t) {
                const Shard::Step& s = steps[size_t(t)];
                if (!s.running[size_t(b)]) {
                    next_adv = next_v = 0;
                    continue;
                }
                const bool terminal = s.ended[size_t(b)];
                const double v = sh.V[q](row, t);
                const double delta = signal(s, b, c, j) + cfg.gamma * (terminal ? 0.0 : next_v) - v;
                const double a = delta + cfg.gamma * cfg.gae_lambda * (terminal ? 0.0 : next_adv);
                sh.A[q](row, t) = float(a);
                sh.R[q](row, t) = float(a + v);
                next_adv = a;
                next_v = v;
            }
        }
    }
    sh.adv.assign(size_t(C), Matf());
    sh.adv_s1.assign(size_t(C), 0.0);
    sh.adv_s2.assign(size_t(C), 0.0);
    sh.adv_n.assign(size_t(C), 0.0);
    for (int c = 0; c < C; ++c) {
        sh.adv[size_t(c)].setZero(B * ec.count(c), T);
        for (int t = 0; t < T; ++t)
            for (int b = 0; b < B; ++b)
                for (int j = 0; j < ec.count(c); ++j) {
                    if (!steps[size_t(t)].acting[size_t(b * n + ec.first_agent(c) + j)]) continue;
                    auto [q, row] = model.value_of(b, c, j);
                    const double a = sh.A[size_t(q)](row, t);
                    sh.adv[size_t(c)](b * ec.count(c) + j, t) = float(a);
                    sh.adv_s1[size_t(c)] += a;
                    sh.adv_s2[size_t(c)] += a * a;
                    sh.adv_n[size_t(c)] += 1;
                }
    }
    sh.n_act = sh.n_val = 0;
    for (const Shard::Step& s : steps) {
        for (unsigned char a : s.acting) sh.n_act += a;
        for (size_t q = 0; q < Q; ++q)
            for (Eigen::Index row = 0; row < sh.V[q].rows(); ++row)
                sh.n_val += sh.owner[q][size_t(row)][0] >= 0 && s.running[size_t(sh.owner[q][size_t(row)][0])];
    }
}

// Steps 3-4: normalise with the batch's statistics, build the shard's share of
// the loss, run backward (gradients land in the replica's parameters).
// The loss is built once, from its three parts on the tape (policy, entropy,
// value, each already divided by its count); their values are the statistics.
// Returns the shard's share of the loss, and stores its parts in sh.st.
// Pass 0 is the rollout's own tape (the first or only pass: the ratio pi/pi_old is 1, the
// plain policy gradient); a later pass (PPO) weights each taken action's log-probability
// by its ratio, and by 0 where the clipped surrogate is the smaller (it is then constant:
// d/dlogp of r A is r A, so sum(logp * w) has the surrogate's gradient).
float loss_and_backward(Shard& sh, const TrainConfig& cfg, int pass, double entropy_coef,
                        const std::vector<double>& mean, const std::vector<double>& sd, double n_act, double n_val,
                        PhaseTimes& tm) {
    auto t0 = Clock::now();
    const env::EnvConfig& ec = cfg.env;
    const Model& model = sh.model;
    const int B = sh.venv.batch(), C = ec.n_classes(), n = ec.n_agents(), T = int(sh.steps.size());
    Tape<float>& tape = sh.tape;
    if (pass == 0)
        for (int c = 0; c < C; ++c)
            if (sd[size_t(c)] >= 0) sh.adv[size_t(c)].array() = (sh.adv[size_t(c)].array() - float(mean[size_t(c)])) / float(sd[size_t(c)] + 1e-8);
    const double lo = 1.0 - cfg.ppo_clip, hi = 1.0 + cfg.ppo_clip;
    sh.clipped = 0;
    // a later pass's policy weight of an acting row with advantage a whose taken action has
    // log-probability logp now and logp_old in the rollout: -a r / n_act with r = pi / pi_old,
    // or 0 where the clip holds (counted in sh.clipped when it is an action's, not a gate's)
    auto clipped_weight = [&](double a, float logp, float logp_old, bool action) -> float {
        const double r = std::exp(double(logp) - double(logp_old));
        if (a >= 0 ? r > hi : r < lo) {
            sh.clipped += action;
            return 0.0f;
        }
        return float(-a * r / n_act);
    };
    // Each term is built over the whole rollout at once: the steps' columns side by side (or
    // their rows stacked) and one weighted sum, a handful of ops per update where a term per
    // step took some 2 k (a fixed cost per update that a shard of fewer worlds pays in full).
    const size_t Q = sh.V.size();
    std::vector<Var<float>> policy_terms, entropy_terms, value_terms;
    auto per_step = [&](auto&& of) {  // of(step) for every step, in order
        std::vector<Var<float>> parts;
        for (const Shard::Step& s : sh.steps) parts.push_back(of(s));
        return parts;
    };
    Matf gate_w;  // (gate rows, T)
    if (model.gated()) gate_w = Matf::Zero(sh.steps[0].gate_logp.rows(), T);
    int gate_row = 0;
    for (int c = 0; c < C; ++c) {
        const int rows = B * ec.count(c);
        // wp (rows, T): each acting row's policy weight; we (T * rows, 1): its entropy weight,
        // in the stacked order of the steps' log-probability rows
        Matf wp = Matf::Zero(rows, T), we = Matf::Zero(Eigen::Index(T) * rows, 1);
        for (int t = 0; t < T; ++t) {
            const Shard::Step& s = sh.steps[size_t(t)];
            for (int b = 0; b < B; ++b)
                for (int j = 0; j < ec.count(c); ++j) {
                    const int row = b * ec.count(c) + j;
                    if (!s.acting[size_t(b * n + ec.first_agent(c) + j)]) continue;
                    const double a = sh.adv[size_t(c)](row, t);
                    we(Eigen::Index(t) * rows + row, 0) = float(-1.0 / n_act);  // entropy = -sum p log p
                    if (pass == 0) {  // the rollout's own policy: every ratio is 1
                        wp(row, t) = float(-a / n_act);
                        if (model.gated()) gate_w(gate_row + row, t) = wp(row, t);
                    } else {
                        wp(row, t) = clipped_weight(a, s.logp[size_t(c)].value()(row, 0), s.logp_old[size_t(c)](row, 0), true);
                        if (model.gated())
                            gate_w(gate_row + row, t) = clipped_weight(a, s.gate_logp.value()(gate_row + row, 0),
                                                                       s.gate_logp_old(gate_row + row, 0), false);
                    }
                }
        }
        gate_row += rows;
        if (rows == 0) continue;
        // (rows, T): step t's taken-action log-probabilities in column t
        const Var<float> logp = concat_cols(per_step([&](const Shard::Step& s) { return s.logp[size_t(c)]; }));
        policy_terms.push_back(sum(mul(logp, tape.constant(wp))));
        // (T * rows, A): every step's log-probabilities, stacked
        const Var<float> lp = concat_rows(per_step([&](const Shard::Step& s) { return s.log_probs[size_t(c)]; }));
        entropy_terms.push_back(sum(mul(sum_rows(mul(exp(lp), lp)), tape.constant(we))));
    }
    if (model.gated())
        policy_terms.push_back(sum(mul(concat_cols(per_step([](const Shard::Step& s) { return s.gate_logp; })), tape.constant(gate_w))));
    for (size_t q = 0; q < Q; ++q) {
        const Eigen::Index rows = sh.V[q].rows();
        if (rows == 0) continue;
        Matf wv = Matf::Zero(rows, T);
        for (int t = 0; t < T; ++t)
            for (Eigen::Index row = 0; row < rows; ++row) {
                const int b = sh.owner[q][size_t(row)][0];
                if (b >= 0 && sh.steps[size_t(t)].running[size_t(b)]) wv(row, t) = float(1.0 / n_val);
            }
        // (rows, T) of V - R: R[q] holds each row's return signal in step t's column
        Var<float> d = sub(concat_cols(per_step([&](const Shard::Step& s) { return s.values[q]; })), tape.constant(sh.R[q]));
        value_terms.push_back(sum(mul(mul(d, d), tape.constant(wv))));
    }
    // each part: the sum of its terms, or a constant 0 when it has none
    auto total = [&](const std::vector<Var<float>>& parts) {
        return parts.empty() ? tape.constant(Matf::Zero(1, 1)) : sum(concat_cols(parts));
    };
    const Var<float> policy = total(policy_terms), entropy = total(entropy_terms), value = total(value_terms);
    std::vector<Var<float>> weighted = {scale(policy, float(cfg.policy_coef)), scale(value, float(cfg.value_coef))};
    if (entropy_coef != 0) weighted.push_back(scale(entropy, float(-entropy_coef)));  // else no gradient to send
    Var<float> loss = add_n(weighted);
    const float lv = loss.value()(0, 0);
    tm.loss += since(t0);
    t0 = Clock::now();
    if (std::isfinite(lv)) tape.backward(loss);
    tm.backward += since(t0);
    sh.st.policy_loss = policy.value()(0, 0);
    sh.st.value_loss = value.value()(0, 0);
    sh.st.entropy = entropy.value()(0, 0);
    return lv;
}

}  // namespace

UpdateStats Trainer::update() {
    const auto t_update = Clock::now();
    const double cpu_update = thread_cpu_seconds();
    double worker_cpu = 0;
    const int C = cfg_.env.n_classes(), S = int(shards_.size());
    std::vector<PhaseTimes> tm(static_cast<size_t>(S));
    // phase 1 (parallel): rollouts and each shard's advantages
    auto phase1 = [&](int k) {
        rollout(*shards_[size_t(k)], cfg_, updates_done_, tm[size_t(k)]);
        auto t0 = Clock::now();
        advantages(*shards_[size_t(k)], cfg_);
        tm[size_t(k)].loss += since(t0);
    };
    for_each_shard(S, pool_.get(), worker_cpu, phase1);
    // the batch's statistics: per class the advantages' sum, sum of squares and count;
    // the acting agent-steps and the value rows (over the shards, then the processes)
    std::vector<double> sums(size_t(3 * C + 2), 0.0);
    for (const auto& sh : shards_) {
        for (int c = 0; c < C; ++c) {
            sums[size_t(c)] += sh->adv_s1[size_t(c)];
            sums[size_t(C + c)] += sh->adv_s2[size_t(c)];
            sums[size_t(2 * C + c)] += sh->adv_n[size_t(c)];
        }
        sums[size_t(3 * C)] += sh->n_act;
        sums[size_t(3 * C + 1)] += sh->n_val;
    }
    if (comm_->size() > 1) comm_->sum(sums.data(), sums.size(), "the advantage statistics");
    const double* s1 = sums.data();
    const double* s2 = s1 + C;
    const double* cnt = s2 + C;
    double n_act = sums[size_t(3 * C)], n_val = sums[size_t(3 * C + 1)];
    std::vector<double> mean(size_t(C), 0.0), sd(size_t(C), -1.0);
    for (int c = 0; c < C; ++c)
        if (cnt[size_t(c)] > 1) {
            mean[size_t(c)] = s1[size_t(c)] / cnt[size_t(c)];
            sd[size_t(c)] = std::sqrt(std::max(0.0, s2[size_t(c)] / cnt[size_t(c)] - mean[size_t(c)] * mean[size_t(c)]));
        }
    n_act = std::max(n_act, 1.0);
    n_val = std::max(n_val, 1.0);
    // the schedule: lr and entropy weight decay linearly to 0 over the run, when asked
    const long total_updates = long(cfg_.epochs) * cfg_.updates_per_epoch;
    const double left = total_updates > 0 ? std::max(0.0, 1.0 - double(updates_done_) / double(total_updates)) : 1.0;
    const double entropy_coef = cfg_.entropy_coef * (cfg_.entropy_decay ? left : 1.0);
    const double lr = cfg_.lr * (cfg_.lr_decay ? left : 1.0);
    // phase 2 (parallel): each shard's loss and backward (after a replay in a later PPO
    // pass); phase 3: one optimizer step. Once per pass.
    enum { kBad, kEnvSteps, kEpisodes, kPolicy, kValue, kEntropy, kSteps, kSuccess, kReward, kClipped, kStats };
    std::array<double, kStats> tot{};
    UpdateStats st;
    for (int pass = 0; pass < cfg_.ppo_epochs; ++pass) {
        std::vector<float> losses(static_cast<size_t>(S), 0.0f);
        auto phase2 = [&](int k) {
            Shard& sh = *shards_[size_t(k)];
            if (pass > 0) replay(sh, cfg_, updates_done_, tm[size_t(k)]);
            losses[size_t(k)] = loss_and_backward(sh, cfg_, pass, entropy_coef, mean, sd, n_act, n_val, tm[size_t(k)]);
        };
        for_each_shard(S, pool_.get(), worker_cpu, phase2);
        // the update's statistics (the first pass's: the rollout's policy), summed over the
        // shards and the processes, with the count of non-finite losses (every pass's, so
        // that every process stops at the same update) and the last pass's clipped rows
        tot[kBad] = tot[kClipped] = 0;
        for (int k = 0; k < S; ++k) {
            const Shard& sh = *shards_[size_t(k)];
            tot[kBad] += !std::isfinite(losses[size_t(k)]);
            tot[kClipped] += sh.clipped;
            if (pass > 0) continue;
            tot[kEnvSteps] += double(sh.st.env_steps);
            tot[kEpisodes] += sh.st.episodes;
            tot[kPolicy] += sh.st.policy_loss;
            tot[kValue] += sh.st.value_loss;
            tot[kEntropy] += sh.st.entropy;
            tot[kSteps] += sh.steps_sum;
            tot[kSuccess] += sh.success_sum;
            tot[kReward] += sh.reward_sum;
        }
        if (comm_->size() > 1) {
            if (pass == 0) comm_->sum(tot.data(), tot.size(), "the update's statistics");
            else {
                double check[2] = {tot[kBad], tot[kClipped]};
                comm_->sum(check, 2, "the pass's loss check");
                tot[kBad] = check[0];
                tot[kClipped] = check[1];
            }
        }
        if (tot[kBad] > 0) throw dist::JobError("training: the loss became NaN or infinite (not finite)");
        auto t0 = Clock::now();
        const double norm = step_parameters(lr);
        if (pass == 0) st.grad_norm = norm;
        tm[0].optim += since(t0);
    }
    ++updates_done_;
    st.clip_fraction = tot[kClipped] / n_act;

    // ---- statistics
    for (const auto& sh : shards_) sh->tape.clear();
    st.env_steps = long(tot[kEnvSteps]);
    st.episodes = int(tot[kEpisodes]);
    st.policy_loss = tot[kPolicy];
    st.value_loss = tot[kValue];
    st.entropy = tot[kEntropy];
    st.avg_steps = st.episodes ? tot[kSteps] / st.episodes : 0;
    st.success = st.episodes ? tot[kSuccess] / st.episodes : 0;
    st.avg_reward = st.episodes ? tot[kReward] / st.episodes : 0;
    env_steps_ += st.env_steps;
    st.time = tm[0];
    st.time.total = since(t_update);
    st.time.cpu = thread_cpu_seconds() - cpu_update + worker_cpu;
    return st;
}

double Trainer::step_parameters(double lr) {
    const int S = int(shards_.size());
    ParamStore<float>& ps = model_.params();
    for (size_t i = 0; i < ps.size(); ++i) {
        ps[i].grad = shards_[0]->model.params()[i].grad;
        for (int k = 1; k < S; ++k) ps[i].grad += shards_[size_t(k)]->model.params()[i].grad;
    }
    if (comm_->size() > 1) {  // over the processes: one flat buffer
        flat_.resize(ps.num_scalars());
        size_t at = 0;
        for (const Parameter<float>& p : ps) {
            std::copy(p.grad.data(), p.grad.data() + p.grad.size(), flat_.data() + at);
            at += size_t(p.grad.size());
        }
        comm_->sum(flat_.data(), flat_.size(), "the gradient sum");
        at = 0;
        for (Parameter<float>& p : ps) {
            std::copy(flat_.data() + at, flat_.data() + at + p.grad.size(), p.grad.data());
            at += size_t(p.grad.size());
        }
    }
    const double norm = clip_grad_norm(ps, cfg_.grad_clip);
    if (!std::isfinite(norm)) throw std::runtime_error("training: the gradient norm is not finite");
    adam_.lr = rmsprop_.lr = lr;
    if (cfg_.optimizer == OptimizerKind::adam) adam_.step(ps);
    else rmsprop_.step(ps);
    for (size_t i = 0; i < ps.size(); ++i)  // thrown before any checkpoint holds it
        if (!ps[i].value.allFinite())
            throw std::runtime_error("training: parameter '" + ps[i].name +
                                     "' became non-finite after the optimizer step (is --lr too large?)");
    for (auto& sh : shards_)
        for (size_t i = 0; i < ps.size(); ++i) sh->model.params()[i].value = ps[i].value;
    return norm;
}

uint64_t Trainer::parameter_hash() const {
    uint64_t h = io::kFnv1a64Start;  // over every parameter's bytes, in order
    for (const Parameter<float>& p : model_.params()) h = io::fnv1a64(p.value.data(), size_t(p.value.size()) * sizeof(float), h);
    return h;
}

void Trainer::check_same_parameters() {
    const std::vector<std::string> all = comm_->gather(std::to_string(parameter_hash()), "the parameter check");
    std::string verdict;
    for (size_t k = 1; k < all.size(); ++k)
        if (all[k] != all[0]) {
            verdict = "training: after epoch " + std::to_string(epochs_done_) + " the parameters of rank " +
                      std::to_string(k) + " (hash " + all[k] + ") differ from rank 0's (hash " + all[0] +
                      "): the processes no longer train one model; stopping (the last checkpoint is kept)";
            break;
        }
    dist::agree(*comm_, verdict, "the parameter check's verdict");
}

EpochStats Trainer::epoch() {
    auto t0 = std::chrono::steady_clock::now();
    EpochStats e;
    for (int u = 0; u < cfg_.updates_per_epoch; ++u) {
        UpdateStats s = update();
        const double k = 1.0 / cfg_.updates_per_epoch;
        e.mean.env_steps += s.env_steps;
        e.mean.episodes += s.episodes;
        e.mean.avg_steps += k * s.avg_steps;
        e.mean.success += k * s.success;
        e.mean.avg_reward += k * s.avg_reward;
        e.mean.policy_loss += k * s.policy_loss;
        e.mean.value_loss += k * s.value_loss;
        e.mean.entropy += k * s.entropy;
        e.mean.grad_norm += k * s.grad_norm;
        e.mean.clip_fraction += k * s.clip_fraction;
        e.mean.time += s.time;
    }
    e.epoch = ++epochs_done_;
    e.env_steps = env_steps_;
    if (comm_->size() > 1) check_same_parameters();
    e.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return e;
}

}  // namespace hn::rl
