#include "env/vec_env.h"

#include "autograd/parallel.h"

#include <stdexcept>

namespace hn::env {

VecEnv::VecEnv(const EnvConfig& cfg, int batch, uint64_t seed, bool auto_reset, int first)
    : cfg_(cfg), batch_(batch), auto_reset_(auto_reset) {
    cfg_.validate();
    if (batch < 1) throw std::invalid_argument("environment: batch = " + std::to_string(batch) + " (need at least 1)");
    const size_t B = static_cast<size_t>(batch);
    worlds_.resize(B);
    counts_.resize(B);
    for (size_t b = 0; b < B; ++b) rngs_.emplace_back(seed * 0x9E3779B97F4A7C15ULL + static_cast<uint64_t>(first) + b + 1);
    for (int c = 0; c < cfg_.n_classes(); ++c) obs_.emplace_back(Matf::Zero(batch * cfg_.count(c), cfg_.obs_width(c)));
    rewards_ = Matf::Zero(batch, cfg_.n_agents());
    done_.assign(B * static_cast<size_t>(cfg_.n_agents()), 0);
    ended_.assign(B, 0);
    last_stats_.resize(B);
    reset();
}

void VecEnv::reset() {
    std::vector<StartConfig> starts;
    for (int b = 0; b < batch_; ++b) starts.push_back(sample_start(cfg_, rngs_[static_cast<size_t>(b)]));
    reset(starts);
}

void VecEnv::reset(const std::vector<StartConfig>& starts) {
    if (static_cast<int>(starts.size()) != batch_)
        throw std::invalid_argument("environment: " + std::to_string(starts.size()) + " start configurations for " +
                                    std::to_string(batch_) + " environments");
    for (int b = 0; b < batch_; ++b) reset_world(worlds_[static_cast<size_t>(b)], cfg_, starts[static_cast<size_t>(b)]);
    rewards_.setZero();
    std::fill(done_.begin(), done_.end(), 0);
    std::fill(ended_.begin(), ended_.end(), 0);
    finished_.clear();
    hn::parallel_for(batch_, long(batch_) * 256, [&](int b) { encode(b); });
}

void VecEnv::encode(int b) {
    const World& w = worlds_[static_cast<size_t>(b)];
    auto& counts = counts_[static_cast<size_t>(b)];
    count_agents(w, cfg_, counts);
    for (int c = 0; c < cfg_.n_classes(); ++c) {
        Matf& o = obs_[static_cast<size_t>(c)];
        for (int j = 0; j < cfg_.count(c); ++j)
            encode_obs(w, cfg_, counts, cfg_.first_agent(c) + j, o.row(b * cfg_.count(c) + j).data());
    }
}

void VecEnv::step(const std::vector<int>& actions) {
    const int n = cfg_.n_agents();
    if (static_cast<int>(actions.size()) != batch_ * n)
        throw std::invalid_argument("environment: got " + std::to_string(actions.size()) + " actions for " +
                                    std::to_string(batch_) + " environments x " + std::to_string(n) + " agents");
    for (int b = 0; b < batch_; ++b) check_actions(cfg_, actions.data() + static_cast<size_t>(b * n));
    hn::parallel_for(batch_, long(batch_) * 256, [&](int b) {
        World& w = worlds_[static_cast<size_t>(b)];
        float* r = rewards_.row(b).data();
        ended_[static_cast<size_t>(b)] = 0;
        if (w.over) {  // only without auto-reset: frozen until reset()
            for (int i = 0; i < n; ++i) r[i] = 0.0f;
            return;
        }
        step_world(w, cfg_, actions.data() + static_cast<size_t>(b * n), r);
        for (int i = 0; i < n; ++i) done_[static_cast<size_t>(b * n + i)] = w.done[static_cast<size_t>(i)];
        if (w.over) {
            ended_[static_cast<size_t>(b)] = 1;
            EpisodeStats& s = last_stats_[static_cast<size_t>(b)];  // read before an auto-reset wipes them
            s.env = b;
            s.steps = w.t;
            s.success = success(w);
            float total = 0;
            for (float x : w.episode_reward) total += x;
            s.mean_reward = total / static_cast<float>(n);
            if (auto_reset_) reset_world(w, cfg_, sample_start(cfg_, rngs_[static_cast<size_t>(b)]));
        }
        encode(b);
    });
    finished_.clear();
    for (int b = 0; b < batch_; ++b)
        if (ended_[static_cast<size_t>(b)]) finished_.push_back(last_stats_[static_cast<size_t>(b)]);
}

bool VecEnv::all_over() const {
    for (const World& w : worlds_)
        if (!w.over) return false;
    return true;
}

}  // namespace hn::env
