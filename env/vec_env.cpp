#include "env/vec_env.h"

#include "parallel/threads.h"

#include <stdexcept>

namespace hn::env {

VecEnv::VecEnv(const Game& game, int batch, uint64_t seed, bool auto_reset, int first)
    : team_(game.team()), batch_(batch), auto_reset_(auto_reset) {
    team_.validate();
    if (batch < 1) throw std::invalid_argument("environment: batch = " + std::to_string(batch) + " (need at least 1)");
    const size_t B = static_cast<size_t>(batch), n = static_cast<size_t>(team_.n_agents());
    for (size_t b = 0; b < B; ++b) worlds_.push_back(game.clone());
    for (size_t b = 0; b < B; ++b) rngs_.emplace_back(seed * 0x9E3779B97F4A7C15ULL + static_cast<uint64_t>(first) + b + 1);
    for (int c = 0; c < team_.n_classes(); ++c) obs_.emplace_back(Matf::Zero(batch * team_.count(c), team_.obs_width(c)));
    rewards_ = Matf::Zero(batch, team_.n_agents());
    done_.assign(B * n, 0);
    ended_.assign(B, 0);
    episode_reward_.assign(B * n, 0.0f);
    last_stats_.resize(B);
    reset();
}

VecEnv::VecEnv(const VecEnv& o)
    : team_(o.team_), batch_(o.batch_), auto_reset_(o.auto_reset_), rngs_(o.rngs_), obs_(o.obs_), rewards_(o.rewards_),
      done_(o.done_), ended_(o.ended_), episode_reward_(o.episode_reward_), finished_(o.finished_),
      last_stats_(o.last_stats_) {
    for (const auto& w : o.worlds_) worlds_.push_back(w->clone());
}

VecEnv& VecEnv::operator=(const VecEnv& o) {
    if (this != &o) *this = VecEnv(o);
    return *this;
}

void VecEnv::reset() {
    std::vector<Start> starts;
    for (int b = 0; b < batch_; ++b) starts.push_back(world(b).draw_start(rngs_[static_cast<size_t>(b)]));
    reset(starts);
}

void VecEnv::reset(const std::vector<Start>& starts) {
    if (static_cast<int>(starts.size()) != batch_)
        throw std::invalid_argument("environment: " + std::to_string(starts.size()) + " start configurations for " +
                                    std::to_string(batch_) + " environments");
    for (int b = 0; b < batch_; ++b) worlds_[static_cast<size_t>(b)]->reset(starts[static_cast<size_t>(b)]);
    rewards_.setZero();
    std::fill(done_.begin(), done_.end(), 0);
    std::fill(ended_.begin(), ended_.end(), 0);
    std::fill(episode_reward_.begin(), episode_reward_.end(), 0.0f);
    finished_.clear();
    hn::parallel_for(batch_, long(batch_) * 256, [&](int b) { encode(b); });
}

void VecEnv::encode(int b) {
    const Game& w = world(b);
    for (int c = 0; c < team_.n_classes(); ++c) {
        Matf& o = obs_[static_cast<size_t>(c)];
        for (int j = 0; j < team_.count(c); ++j) w.observe(team_.first_agent(c) + j, o.row(b * team_.count(c) + j).data());
    }
}

Cell VecEnv::position(int b, int agent) const {
    Cell c{};
    if (!world(b).position(agent, c))
        throw std::invalid_argument("environment: the " + world(b).kind() + " game has no agent positions");
    return c;
}

void VecEnv::step(const std::vector<int>& actions) {
    const int n = team_.n_agents();
    if (static_cast<int>(actions.size()) != batch_ * n)
        throw std::invalid_argument("environment: got " + std::to_string(actions.size()) + " actions for " +
                                    std::to_string(batch_) + " environments x " + std::to_string(n) + " agents");
    for (int b = 0; b < batch_; ++b) team_.check_actions(actions.data() + static_cast<size_t>(b * n));
    hn::parallel_for(batch_, long(batch_) * 256, [&](int b) {
        Game& w = *worlds_[static_cast<size_t>(b)];
        float* r = rewards_.row(b).data();
        float* ep = episode_reward_.data() + static_cast<size_t>(b * n);
        ended_[static_cast<size_t>(b)] = 0;
        if (w.over()) {  // only without auto-reset: frozen until reset()
            for (int i = 0; i < n; ++i) r[i] = 0.0f;
            return;
        }
        w.step(actions.data() + static_cast<size_t>(b * n), r);
        for (int i = 0; i < n; ++i) {
            done_[static_cast<size_t>(b * n + i)] = w.done(i);
            ep[i] += r[i];
        }
        if (w.over()) {
            ended_[static_cast<size_t>(b)] = 1;
            EpisodeStats& s = last_stats_[static_cast<size_t>(b)];  // read before an auto-reset wipes them
            s.env = b;
            s.steps = w.steps();
            s.success = w.success();
            float total = 0;
            for (int i = 0; i < n; ++i) total += ep[i];
            s.mean_reward = total / static_cast<float>(n);
            if (auto_reset_) {
                w.reset(w.draw_start(rngs_[static_cast<size_t>(b)]));
                for (int i = 0; i < n; ++i) ep[i] = 0.0f;
            }
        }
        encode(b);
    });
    finished_.clear();
    for (int b = 0; b < batch_; ++b)
        if (ended_[static_cast<size_t>(b)]) finished_.push_back(last_stats_[static_cast<size_t>(b)]);
}

bool VecEnv::all_over() const {
    for (const auto& w : worlds_)
        if (!w->over()) return false;
    return true;
}

}  // namespace hn::env
