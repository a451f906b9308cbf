// rl/train/loss.cpp — steps 3 and 4 of an update: returns and advantages of a shard's
// rows, and the loss on its tape with its backward.
#include "autograd/ops.h"
#include "rl/train/shard.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

namespace hn::rl {

// Step 3: returns and advantages of the shard's rows, and its sums for the
// batch-wide normalisation.
void advantages(Shard& sh, const TrainConfig& cfg) {
    const env::Team& ec = cfg.game->team();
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
float loss_and_backward(Shard& sh, const TrainConfig& cfg, int pass, double entropy_coef, double bit_entropy_coef,
                        const std::vector<double>& mean, const std::vector<double>& sd, double n_act, double n_val,
                        PhaseTimes& tm) {
    auto t0 = Clock::now();
    const env::Team& ec = cfg.game->team();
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
    // the bits' entropy penalty: the mean over the rollout's steps of each step's mean entropy per
    // bit (a step reports one only when the run penalises it: rollout.cpp's step_noise)
    std::vector<Var<float>> bit_terms;
    for (const Shard::Step& s : sh.steps)
        if (s.bit_entropy.valid()) bit_terms.push_back(s.bit_entropy);
    if (!bit_terms.empty()) {  // the shard's share of the batch's mean, as the other parts
        const double share = double(B) / double(cfg.batch);
        const Var<float> bits = scale(add_n(bit_terms), float(share / double(bit_terms.size())));
        if (bit_entropy_coef != 0) weighted.push_back(scale(bits, float(bit_entropy_coef)));
        sh.st.bit_entropy = bits.value()(0, 0);
    }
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

}  // namespace hn::rl
