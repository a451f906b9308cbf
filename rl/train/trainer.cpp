#include "rl/train/trainer.h"

#include "autograd/ops.h"
#include "parallel/threads.h"
#include "graph/message_passing.h"
#include "io/checksum.h"
#include "rl/train/shard.h"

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

Trainer::Trainer(const TrainConfig& cfg, int threads, parallel::Comm& comm)
    : cfg_(cfg), comm_(&comm), model_((cfg.validate(threads, comm.size()), cfg.game->team()), cfg.model, cfg.seed) {
    if (cfg_.segment == 0) cfg_.segment = cfg.game->max_steps();
    const int R = comm.size(), r = comm.rank();
    // this process's worlds [lo, hi), then one shard per thread
    const int lo = cfg.batch * r / R, hi = cfg.batch * (r + 1) / R, L = hi - lo;
    const int S = std::max(1, std::min(threads, L));
    for (int k = 0; k < S; ++k) {
        const int first = lo + L * k / S, last = lo + L * (k + 1) / S;
        shards_.push_back(std::make_unique<Shard>(cfg, first, last - first));
    }
    if (S > 1) pool_ = std::make_unique<WorkerPool>(S);
    optimizer_ = make_optimizer(cfg.optimizer);
}

Trainer::~Trainer() = default;

Tape<float>& Trainer::shard_tape(int k) { return shards_.at(size_t(k))->tape; }

namespace {

// CPU seconds this thread has run.
double thread_cpu_seconds() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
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

}  // namespace

UpdateStats Trainer::update() {
    const auto t_update = Clock::now();
    const double cpu_update = thread_cpu_seconds();
    double worker_cpu = 0;
    const int C = cfg_.game->team().n_classes(), S = int(shards_.size());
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
    // the bits' entropy penalty rises linearly from 0: bits pushed to be decisive from the
    // start freeze before they carry anything (docs/results/bits_entropy/)
    const double bit_entropy_coef = cfg_.bit_entropy_coef * (1.0 - left);
    const double lr = cfg_.lr * (cfg_.lr_decay ? left : 1.0);
    // phase 2 (parallel): each shard's loss and backward (after a replay in a later PPO
    // pass); phase 3: one optimizer step. Once per pass.
    enum { kBad, kEnvSteps, kEpisodes, kPolicy, kValue, kEntropy, kBitEntropy, kSteps, kSuccess, kReward, kClipped, kStats };
    std::array<double, kStats> tot{};
    UpdateStats st;
    for (int pass = 0; pass < cfg_.ppo_epochs; ++pass) {
        std::vector<float> losses(static_cast<size_t>(S), 0.0f);
        auto phase2 = [&](int k) {
            Shard& sh = *shards_[size_t(k)];
            if (pass > 0) replay(sh, cfg_, updates_done_, tm[size_t(k)]);
            losses[size_t(k)] = loss_and_backward(sh, cfg_, pass, entropy_coef, bit_entropy_coef, mean, sd, n_act, n_val,
                                                  tm[size_t(k)]);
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
            tot[kBitEntropy] += sh.st.bit_entropy;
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
        if (tot[kBad] > 0) throw parallel::JobError("training: the loss became NaN or infinite (not finite)");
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
    st.bit_entropy = tot[kBitEntropy];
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
    optimizer_->step(ps, lr);
    for (size_t i = 0; i < ps.size(); ++i)  // thrown before any checkpoint holds it
        if (!ps[i].value.allFinite())
            throw std::runtime_error("training: parameter '" + ps[i].name +
                                     "' became non-finite after the optimizer step (is --lr too large?)");
    copy_parameters_to_shards();
    return norm;
}

void Trainer::copy_parameters_to_shards() {
    const ParamStore<float>& ps = model_.params();
    for (auto& sh : shards_)
        for (size_t i = 0; i < ps.size(); ++i) sh->model.params()[i].value = ps[i].value;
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
    parallel::agree(*comm_, verdict, "the parameter check's verdict");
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
        e.mean.bit_entropy += k * s.bit_entropy;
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
