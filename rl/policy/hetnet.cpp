#include "rl/policy/hetnet.h"

#include "autograd/ops.h"

#include <stdexcept>

namespace hn::rl {

HetNetPolicy::HetNetPolicy(ParamStore<float>& store, const env::Team& env, const HetNetConfig& cfg, Rng& rng)
    : env_(env), cfg_(cfg) {
    env_.validate();
    if (cfg.layers < 2 || cfg.layers > 3)
        throw std::invalid_argument("HetNet: layers = " + std::to_string(cfg.layers) + " is not allowed (2 or 3)");
    const int C = env_.n_classes();
    for (int c = 0; c < C; ++c) {
        layout_.classes.push_back(env_.class_name(c));
        layout_.agents_per_class.push_back(env_.count(c));
    }
    layout_.state_node = true;
    layout_.state_per_class = cfg.critic == CriticKind::per_class;
    schema_ = rl::team_schema(layout_);
    const int S = schema_->node_type("S");
    const int H = cfg.encoder_hidden, KF = cfg.heads * cfg.head_dim;
    for (int r = 0; r < schema_->num_edge_types(); ++r)
        if (schema_->edge_type(r).dst != S && schema_->edge_type(r).src != S) channels_.push_back(r);
    if (cfg.message_bits < 0 || cfg.message_bits > 64)
        throw std::invalid_argument("HetNet: message_bits = " + std::to_string(cfg.message_bits) +
                                    " is outside 0..64 (0 = real-valued messages)");
    if (!(cfg.bit_noise >= 0 && cfg.bit_noise <= 1))
        throw std::invalid_argument("HetNet: bit_noise = " + std::to_string(cfg.bit_noise) +
                                    " is outside [0, 1] (the scale of the bits' logistic noise: 1 the published sample, "
                                    "0 deterministic bits)");
    if (cfg.last_layer_bits < -1 || cfg.last_layer_bits > 64)
        throw std::invalid_argument("HetNet: last_layer_bits = " + std::to_string(cfg.last_layer_bits) +
                                    " is outside -1..64 (0 = real-valued messages on the last layer, -1 = message_bits)");
    if (cfg.bit_decoder_hidden < 0 || cfg.bit_decoder_hidden > 4096)
        throw std::invalid_argument("HetNet: bit_decoder_hidden = " + std::to_string(cfg.bit_decoder_hidden) +
                                    " is outside 0..4096 (0 = a Linear decoder of the bits, D > 0 = an MLP with D "
                                    "hidden units)");
    for (int c = 0; c < C; ++c) {
        const std::string n = std::string("hetnet.") + env_.class_name(c);
        encoder_.emplace_back(store, n + ".encoder", env_.obs_width(c), H, rng);
        lstm_.emplace_back(store, n + ".lstm", H, H, rng);
    }
    for (int l = 0; l < cfg.layers; ++l) {
        const bool last = l + 1 == cfg.layers;
        layers::HetGATConfig g;
        g.heads = cfg.heads;
        for (int t = 0; t < schema_->num_node_types(); ++t) {
            g.in_dim.push_back(l == 0 ? (t == S ? C + 2 : H) : KF);
            g.out_dim.push_back(!last ? cfg.head_dim : (t == S ? cfg.state_out : env_.n_actions(t)));
        }
        g.merge = last ? layers::HeadMerge::mean : layers::HeadMerge::concat;
        g.activation = last ? layers::Activation::none : layers::Activation::relu;
        g.binary = {cfg.layer_bits(l), cfg.binarize, cfg.gumbel_tau, channels_, cfg.bit_decoder_hidden,
                    cfg.bit_stop_gradient && l > 0};
        gat_.emplace_back(store, "hetnet.gat" + std::to_string(l), schema_, g, rng);
    }
    if (cfg.critic == CriticKind::centralized) {
        critic_.emplace_back(store, "hetnet.critic", cfg.state_out, 1, rng);
    } else {
        for (int c = 0; c < C; ++c) {
            const int in = cfg.critic == CriticKind::per_class ? cfg.state_out : env_.n_actions(c) + cfg.state_out;
            critic_.emplace_back(store, std::string("hetnet.critic.") + env_.class_name(c), in, 1, rng);
        }
    }
}

std::vector<std::pair<std::string, int>> HetNetPolicy::observation_inputs() const {
    std::vector<std::pair<std::string, int>> out;
    for (int c = 0; c < env_.n_classes(); ++c) out.emplace_back(encoder_[size_t(c)].weight().name, c);
    return out;
}

std::string HetNetPolicy::name() const {
    return std::string("hetnet (") + to_string(cfg_.critic) + " critic" + (cfg_.comm ? "" : ", no communication") + ")";
}

ValueTarget HetNetPolicy::value_target() const {
    switch (cfg_.critic) {
        case CriticKind::centralized: return ValueTarget::team_mean;
        case CriticKind::per_class: return ValueTarget::class_mean;
        case CriticKind::per_agent: return ValueTarget::own;
    }
    return ValueTarget::own;
}

std::pair<int, int> HetNetPolicy::value_of(int b, int c, int j) const {
    switch (cfg_.critic) {
        case CriticKind::centralized: return {0, b};
        case CriticKind::per_class: return {c, b};
        case CriticKind::per_agent: break;
    }
    return {c, b * env_.count(c) + j};  // one value per agent
}

PolicyMemory HetNetPolicy::initial_memory(Tape<float>& tape, int batch) {
    PolicyMemory m;
    for (int c = 0; c < env_.n_classes(); ++c) m.lstm.push_back(lstm_[size_t(c)].zero_state(tape, batch * env_.count(c)));
    return m;
}

namespace {

// g without the relations `drop` says no to, and without the nodes of type `empty_type` (-1: none).
template <class Drop>
graph::HeteroGraph subgraph(const std::shared_ptr<graph::Schema>& schema, const graph::HeteroGraph& g, Drop drop,
                            int empty_type = -1) {
    std::vector<int> counts = g.num_nodes();
    if (empty_type >= 0) counts[size_t(empty_type)] = 0;
    std::vector<graph::EdgeList> edges;
    for (int r = 0; r < schema->num_edge_types(); ++r)
        if (!drop(schema->edge_type(r))) edges.push_back({r, g.relation(r).src, g.relation(r).dst});
    return graph::HeteroGraph(schema, counts, std::move(edges));
}

}  // namespace

const graph::HeteroGraph& HetNetPolicy::graph_for(const env::VecEnv& env, bool with_state_node) {
    const int B = env.batch();
    if (cfg_.comm_range >= 0 || graph_batch_ != B) {
        std::vector<std::array<int, 2>> pos;
        if (cfg_.comm_range >= 0)
            for (int b = 0; b < B; ++b)
                for (int i = 0; i < env_.n_agents(); ++i) pos.push_back(env.position(b, i));
        const int S = schema_->node_type("S");
        graph::HeteroGraph full = rl::team_graphs(schema_, layout_, B, pos, cfg_.comm_range);
        // the ablation keeps only the agent -> S edges
        graph_ = cfg_.comm ? std::move(full)
                           : subgraph(schema_, full, [&](const graph::EdgeType& e) { return e.dst != S; });
        // the same graph without S: no S nodes, no edges into S
        graph_no_state_ = subgraph(schema_, graph_, [&](const graph::EdgeType& e) { return e.dst == S; }, S);
        graph_batch_ = B;
        // the bandwidth of this graph, per team: what every layer's senders put on the channels
        sent_bits_.assign(size_t(B), 0.0);
        real_bits_.assign(size_t(B), 0.0);
        for (const layers::HetGATLayer<float>& layer : gat_)
            for (int as_real = 0; as_real < 2; ++as_real) {
                const auto bits = layer.sent_bits(graph_, channels_, as_real != 0);
                for (int c = 0; c < env_.n_classes(); ++c)
                    for (size_t row = 0; row < bits[size_t(c)].size(); ++row)
                        (as_real ? real_bits_ : sent_bits_)[row / size_t(env_.count(c))] += bits[size_t(c)][row];
            }
    }
    return with_state_node ? graph_ : graph_no_state_;
}

PolicyOutput HetNetPolicy::forward(Tape<float>& tape, const env::VecEnv& env, PolicyMemory& memory,
                                   bool with_state_node, const MessageNoise& noise) {
    if (!(env_ == env.team()))
        throw std::invalid_argument("HetNet: the environment's team or observation size differs from the model's");
    const int B = env.batch(), C = env_.n_classes();
    const graph::HeteroGraph& g = graph_for(env, with_state_node);
    const int S = schema_->node_type("S");
    std::vector<Var<float>> h(size_t(schema_->num_node_types()));
    for (int c = 0; c < C; ++c) {
        // a copy: the env overwrites its observations every step, and backward needs this step's
        Var<float> x = relu(encoder_[size_t(c)].forward_sparse(tape, tape.constant(env.obs(c))));  // one-hot rows
        memory.lstm[size_t(c)] = lstm_[size_t(c)].forward(tape, x, memory.lstm[size_t(c)]);
        h[size_t(c)] = memory.lstm[size_t(c)].h;
    }
    const int n_state = g.num_nodes(S);
    Matf desc(n_state, C + 2);  // [n per class..., size, t / max_steps] of each S node's team
    const int per_team = B > 0 ? n_state / B : 0;
    for (int k = 0; k < n_state; ++k) {
        const int b = per_team > 0 ? k / per_team : 0;
        for (int c = 0; c < C; ++c) desc(k, c) = float(env_.count(c));
        desc(k, C) = env.world(b).size();
        desc(k, C + 1) = float(env.time_step(b)) / float(env.max_steps());
    }
    h[size_t(S)] = tape.constant(desc);
    last_bits_.clear();
    std::vector<Var<float>> entropies;  // per binary layer, when asked: the summed entropy of its bits
    double n_bits = 0;
    if (!cfg_.binary()) {
        for (layers::HetGATLayer<float>& layer : gat_) h = layer.forward(tape, g, h);
    } else {
        // the Gumbel draws of layer l, class c: (key, world, agent, bit), so a replay sees the same bits
        for (size_t l = 0; l < gat_.size(); ++l) {
            layers::BitNoise<float> draw = [&](int c, Matf& L) {
                const int n = env_.count(c);
                const uint64_t source = (l + 1) * 1000 + uint64_t(c);
                L = noise_cache_.draws(noise, source, L.rows(), L.cols(), [&](Matf& D) {
                    for (Eigen::Index row = 0; row < D.rows(); ++row)
                        for (Eigen::Index m = 0; m < D.cols(); ++m)
                            D(row, m) = message_odds(noise, source, int(row / n), int(row % n), int(m));
                    logistic_draws(D);
                });
                if (cfg_.bit_noise != 1.0) L *= float(cfg_.bit_noise);
            };
            std::vector<Var<float>> sent;
            Var<float> H;
            h = gat_[l].forward(tape, g, h, noise.sample && cfg_.bit_noise > 0 ? &draw : nullptr, &sent, noise.train,
                                noise.entropy ? &H : nullptr);
            sent.resize(size_t(C));  // the agent classes' bits (S sends none)
            if (H.valid()) {
                entropies.push_back(H);
                for (const Var<float>& b : sent) n_bits += b.valid() ? double(b.value().size()) : 0.0;
            }
            last_bits_.push_back(std::move(sent));
        }
    }

    PolicyOutput out;
    if (!entropies.empty() && n_bits > 0) out.bit_entropy = scale(add_n(entropies), float(1.0 / n_bits));
    for (int c = 0; c < C; ++c) out.log_probs.push_back(log_softmax_rows(h[size_t(c)]));
    if (!with_state_node) return out;
    Var<float> hs = relu(h[size_t(S)]);  // (n_state, state_out)
    switch (cfg_.critic) {
        case CriticKind::centralized: out.values.push_back(critic_[0].forward(tape, hs)); break;
        case CriticKind::per_class:
            for (int c = 0; c < C; ++c) {
                std::vector<int> rows;
                for (int b = 0; b < B; ++b) rows.push_back(b * C + c);
                out.values.push_back(critic_[size_t(c)].forward(tape, gather_rows(hs, rows)));
            }
            break;
        case CriticKind::per_agent:
            for (int c = 0; c < C; ++c) {
                std::vector<int> team;
                for (int b = 0; b < B; ++b)
                    for (int j = 0; j < env_.count(c); ++j) team.push_back(b);
                out.values.push_back(
                    critic_[size_t(c)].forward(tape, concat_cols<float>({h[size_t(c)], gather_rows(hs, team)})));
            }
            break;
    }
    return out;
}

}  // namespace hn::rl
