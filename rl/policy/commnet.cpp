#include "rl/policy/commnet.h"

#include "autograd/ops.h"
#include "graph/message_passing.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace hn::rl {

CommNetPolicy::CommNetPolicy(ParamStore<float>& store, const env::Team& env, const CommNetConfig& cfg, Rng& rng)
    : env_(env), cfg_(cfg) {
    env_.validate();
    for (int c = 0; c < env_.n_classes(); ++c) width_ = std::max(width_, env_.obs_width(c));
    const std::string n = cfg.gated ? "ic3net" : "commnet";
    int max_actions = 0;
    for (int c = 0; c < env_.n_classes(); ++c)
        if (env_.count(c) > 0) max_actions = std::max(max_actions, env_.n_actions(c));
    encoder_ = Linear<float>(store, n + ".encoder", width_, cfg.hidden, rng);
    lstm_ = LSTMCell<float>(store, n + ".lstm", cfg.hidden, cfg.hidden, rng);
    action_head_ = Linear<float>(store, n + ".action", cfg.hidden, max_actions, rng);
    value_head_ = Linear<float>(store, n + ".value", cfg.hidden, 1, rng);
    if (cfg.gated) gate_head_ = Linear<float>(store, n + ".gate", cfg.hidden, 2, rng);
    if (cfg.message_bits < 0 || cfg.message_bits > 64)
        throw std::invalid_argument(n + ": message_bits = " + std::to_string(cfg.message_bits) +
                                    " is outside 0..64 (0 = real-valued messages)");
    if (cfg.message_bits > 0) {
        if (!(std::isfinite(cfg.gumbel_tau) && cfg.gumbel_tau > 0))
            throw std::invalid_argument(n + ": gumbel_tau must be a positive finite number");
        if (!(cfg.bit_noise >= 0 && cfg.bit_noise <= 1))
            throw std::invalid_argument(n + ": bit_noise = " + std::to_string(cfg.bit_noise) +
                                        " is outside [0, 1] (the scale of the bits' logistic noise)");
        bit_encoder_ = Linear<float>(store, n + ".bits.encoder", cfg.hidden, cfg.message_bits, rng);
        if (cfg.binarize != layers::Binarize::ste) bit_gumbel_ = Linear<float>(store, n + ".bits.gumbel", 1, 2, rng);
        bit_decoder_ = Linear<float>(store, n + ".bits.decoder", cfg.message_bits, cfg.hidden, rng);
    }
    schema_ = std::make_shared<graph::Schema>();
    schema_->add_node_type("agent");
    schema_->add_edge_type("agent", "comm", "agent");
}

std::pair<int, int> CommNetPolicy::memory_row(int B, int c, int b, int j) const {
    int offset = 0;
    for (int k = 0; k < c; ++k) offset += B * env_.count(k);
    return {0, offset + b * env_.count(c) + j};
}

PolicyMemory CommNetPolicy::initial_memory(Tape<float>& tape, int batch) {
    PolicyMemory m;
    m.lstm.push_back(lstm_.zero_state(tape, batch * env_.n_agents()));
    m.gates.assign(size_t(batch * env_.n_agents()), 1.0f);
    return m;
}

const graph::HeteroGraph& CommNetPolicy::graph_for(int B) {
    if (graph_batch_ == B) return graph_;
    // node of (class c, team b, agent j): its memory row; edges between distinct teammates
    const int C = env_.n_classes();
    graph::EdgeList el{0, {}, {}};
    for (int b = 0; b < B; ++b) {
        std::vector<int> team;
        for (int c = 0; c < C; ++c)
            for (int j = 0; j < env_.count(c); ++j) team.push_back(memory_row(B, c, b, j).second);
        for (int u : team)
            for (int v : team)
                if (u != v) {
                    el.src.push_back(u);
                    el.dst.push_back(v);
                }
    }
    graph_ = graph::HeteroGraph(schema_, {B * env_.n_agents()}, {el});
    graph_batch_ = B;
    return graph_;
}

PolicyOutput CommNetPolicy::forward(Tape<float>& tape, const env::VecEnv& env, PolicyMemory& memory,
                                    const MessageNoise& noise) {
    if (!(env_ == env.team()))
        throw std::invalid_argument("CommNet: the environment's team or observation size differs from the model's");
    const int B = env.batch(), C = env_.n_classes(), n = env_.n_agents();
    const graph::HeteroGraph& g = graph_for(B);
    const graph::Relation& rel = g.relation(0);
    // observation rows of all classes, zero-padded to one width, stacked class-major
    std::vector<Var<float>> rows;
    for (int c = 0; c < C; ++c) {
        if (env_.count(c) == 0) continue;
        Var<float> o = tape.constant(env.obs(c));  // a copy: the env overwrites it every step
        if (o.cols() < width_) o = concat_cols<float>({o, tape.constant(Matf::Zero(o.rows(), width_ - o.cols()))});
        rows.push_back(o);
    }
    Var<float> obs = concat_rows(rows);  // (N, width)
    Var<float> x = encoder_.forward_sparse(tape, obs);  // (N, H); observations are one-hot rows
    // messages from the previous hidden states, weighted per edge
    Matf w(rel.num_edges(), 1);
    const float base = n > 1 ? float(cfg_.comm_coef) / float(n - 1) : 0.0f;
    for (int e = 0; e < rel.num_edges(); ++e)
        w(e, 0) = base * (cfg_.gated ? memory.gates[size_t(rel.src[size_t(e)])] * memory.gates[size_t(rel.dst[size_t(e)])] : 1.0f);
    // what each agent broadcasts: its hidden state, or that state's bits decoded
    Var<float> said = memory.lstm[0].h;
    last_bits_ = Var<float>();
    Var<float> bit_entropy;
    if (cfg_.message_bits > 0) {
        Var<float> e = bit_encoder_.forward(tape, said);  // (N, M)
        Matf L = Matf::Zero(e.rows(), e.cols());
        if (noise.sample && cfg_.binarize != layers::Binarize::ste && cfg_.bit_noise > 0) {
            L = noise_cache_.draws(noise, 0, L.rows(), L.cols(), [&](Matf& D) {
                int row = 0;  // class-major: class c's agent j of team b
                for (int c = 0; c < C; ++c)
                    for (int b = 0; b < B; ++b)
                        for (int j = 0; j < env_.count(c); ++j, ++row)
                            for (Eigen::Index m = 0; m < D.cols(); ++m)
                                D(row, m) = message_odds(noise, 0, b, env_.first_agent(c) + j, int(m));
                logistic_draws(D);
            });
            if (cfg_.bit_noise != 1.0) L *= float(cfg_.bit_noise);
        }
        last_bits_ = layers::binarize(tape, e, cfg_.binarize, cfg_.gumbel_tau, bit_gumbel_, L, noise.train);
        said = bit_decoder_.forward(tape, last_bits_);
        if (noise.entropy && cfg_.binarize != layers::Binarize::ste && e.value().size() > 0)
            bit_entropy = scale(hn::bit_entropy(e, tape.param(bit_gumbel_.weight()), tape.param(bit_gumbel_.bias())),
                                1.0f / float(e.value().size()));
    }
    // the bandwidth: every agent that speaks (IC3Net: its gate is on) to teammates who exist
    sent_bits_.assign(size_t(B), 0.0);
    real_bits_.assign(size_t(B), 0.0);
    if (n > 1) {
        int row = 0;
        for (int c = 0; c < C; ++c)
            for (int b = 0; b < B; ++b)
                for (int j = 0; j < env_.count(c); ++j, ++row) {
                    const double on = cfg_.gated ? double(memory.gates[size_t(row)] != 0.0f) : 1.0;
                    sent_bits_[size_t(b)] += on * (cfg_.message_bits > 0 ? cfg_.message_bits : 32.0 * cfg_.hidden);
                    real_bits_[size_t(b)] += on * 32.0 * cfg_.hidden;
                }
    }
    Var<float> msg = graph::u_mul_e_sum<float>(g, {0}, {said}, {tape.constant(w)});
    memory.lstm[0] = lstm_.forward(tape, add(x, msg), memory.lstm[0]);
    Var<float> h = memory.lstm[0].h;
    Var<float> logits = action_head_.forward(tape, h);
    // mask the actions a class does not have
    Matf mask = Matf::Zero(logits.rows(), logits.cols());
    PolicyOutput out;
    out.bit_entropy = bit_entropy;
    int off = 0;
    std::vector<std::pair<int, int>> blocks;  // (first row, rows) per class
    for (int c = 0; c < C; ++c) {
        const int rows_c = B * env_.count(c);
        for (int r = off; r < off + rows_c; ++r)
            for (int a = env_.n_actions(c); a < logits.cols(); ++a) mask(r, a) = -1e9f;
        blocks.push_back({off, rows_c});
        off += rows_c;
    }
    Var<float> lp = log_softmax_rows(add(logits, tape.constant(mask)));
    Var<float> v = value_head_.forward(tape, h);
    for (int c = 0; c < C; ++c) {
        std::vector<int> idx(size_t(blocks[size_t(c)].second));
        for (size_t i = 0; i < idx.size(); ++i) idx[i] = blocks[size_t(c)].first + int(i);
        const int na = std::min<int>(env_.n_actions(c), int(lp.cols()));
        out.log_probs.push_back(slice_cols(gather_rows(lp, idx), 0, na));
        out.values.push_back(gather_rows(v, idx));
    }
    if (cfg_.gated) out.gate_log_probs = log_softmax_rows(gate_head_.forward(tape, h));
    return out;
}

}  // namespace hn::rl
