// rl/train/rollout.cpp — step 2 of an update: one rollout of a shard's worlds on its tape,
// and PPO's replay of it through the current parameters.
#include "autograd/ops.h"
#include "rl/train/shard.h"

#include <vector>

namespace hn::rl {

// Truncated backprop through time: the recurrent state goes on as constants.
void detach_memory(rl::PolicyMemory& mem) {
    for (auto& s : mem.lstm) s = {detach(s.h), detach(s.c)};
}

namespace {

// What the loss needs of the step's outputs: the log-probability of each action taken
// (and gate, for a gated model) and the values.
void take(Shard::Step& s, const rl::PolicyOutput& out, bool gated) {
    s.logp.clear();
    for (size_t c = 0; c < out.log_probs.size(); ++c) s.logp.push_back(pick_cols(out.log_probs[c], s.picked[c]));
    if (gated) s.gate_logp = pick_cols(out.gate_log_probs, s.gate_pick);
    s.values = out.values;
    s.log_probs = out.log_probs;  // the loss's entropy term reads them, every step at once
    s.bit_entropy = out.bit_entropy;
}

// Step 2: one rollout of the shard's worlds, on its tape.
// The message noise of step t of update `update` in shard sh (binary messages: sampled bits,
// the same in every PPO replay of the step; relaxed ones send their soft samples; the bits'
// entropy reported when the loss penalises it).
MessageNoise step_noise(const Shard& sh, const TrainConfig& cfg, long update, long t) {
    return {true, message_key(cfg.seed, update, t), sh.first, true, cfg.bit_entropy_coef != 0};
}

}  // namespace

void rollout(Shard& sh, const TrainConfig& cfg, long update, PhaseTimes& tm) {
    const env::Team& ec = cfg.game->team();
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
            for (int i = 0; i < n; ++i) s.acting.push_back(!venv.over(b) && !venv.world(b).done(i));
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
                    const int a = venv.over(b) ? 0 : sample_action(lp, row, sh.act_rng[size_t(b)]);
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
        if (cfg.reward_scale != 1.0) s.rewards *= float(cfg.reward_scale);
        s.ended.assign(size_t(B), 0);
        for (int b = 0; b < B; ++b) s.ended[size_t(b)] = venv.ended(b);
        for (const env::EpisodeStats& e : venv.finished()) {
            // statistics from each world's first episode: it began with the update, so with
            // segment >= max_steps it always ends inside it (an unbiased sample of episodes);
            // shorter segments count every episode that ends in them (biased to short ones)
            if (segments && cfg.segment >= cfg.game->max_steps() && first_over[size_t(e.env)]) continue;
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

}  // namespace hn::rl
