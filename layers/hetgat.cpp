#include "layers/hetgat.h"

#include "autograd/ops.h"
#include "graph/message_passing.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace hn::layers {

template <class T>
Var<T> activate(Activation a, const Var<T>& x) {
    switch (a) {
        case Activation::none: return x;
        case Activation::relu: return relu(x);
        case Activation::elu: return elu(x, T(1));
        case Activation::leaky_relu: return leaky_relu(x, T(0.01));
        case Activation::tanh: return tanh(x);
    }
    return x;
}

template <class T>
Var<T> binarize(Tape<T>& tape, const Var<T>& e, Binarize method, double tau, const Linear<T>& gumbel, const Mat<T>& noise,
                bool training) {
    if (method == Binarize::ste) return ste_bits(e);
    const bool hard = !(training && method == Binarize::relaxed);
    return gumbel_bits(e, tape.param(gumbel.weight()), tape.param(gumbel.bias()), noise, static_cast<T>(tau), hard);
}

template <class T>
HetGATLayer<T>::HetGATLayer(ParamStore<T>& store, const std::string& name, const graph::Schema& schema,
                            const HetGATConfig& cfg, Rng& rng)
    : HetGATLayer(store, name, std::make_shared<const graph::Schema>((schema.freeze(), schema)), cfg, rng) {}

template <class T>
HetGATLayer<T>::HetGATLayer(ParamStore<T>& store, const std::string& name, std::shared_ptr<const graph::Schema> sp,
                            const HetGATConfig& cfg, Rng& rng)
    : cfg_(cfg), name_(name), schema_(std::move(sp)) {
    if (!schema_) throw std::invalid_argument("HetGAT '" + name + "': no schema");
    const graph::Schema& schema = *schema_;
    schema.freeze();  // the parameters below are shaped by it
    const int NT = schema.num_node_types();
    if (static_cast<int>(cfg.in_dim.size()) != NT || static_cast<int>(cfg.out_dim.size()) != NT)
        throw std::invalid_argument("HetGAT '" + name + "': need in_dim and out_dim for each of the " +
                                    std::to_string(NT) + " node types");
    if (cfg.heads < 1) throw std::invalid_argument("HetGAT '" + name + "': heads must be at least 1");
    const int K = cfg.heads;
    const double relu_gain = std::sqrt(2.0);
    // binary messages: which relations carry bits (checked before any parameter is made)
    const BinaryMessages& bm = cfg.binary;
    const int M = bm.bits;
    if (M < 0 || M > 64)
        throw std::invalid_argument("HetGAT '" + name + "': binary.bits = " + std::to_string(M) +
                                    " is outside 0..64 (0 = real-valued messages)");
    binary_rel_.assign(size_t(schema.num_edge_types()), 0);
    if (M > 0) {
        if (!(std::isfinite(bm.tau) && bm.tau > 0))
            throw std::invalid_argument("HetGAT '" + name + "': binary.tau = " + std::to_string(bm.tau) +
                                        " (need a positive finite Gumbel-Softmax temperature)");
        for (int r : bm.relations) {
            if (r < 0 || r >= schema.num_edge_types())
                throw std::invalid_argument("HetGAT '" + name + "': binary relation " + std::to_string(r) +
                                            " is not an edge type of the schema (0.." +
                                            std::to_string(schema.num_edge_types() - 1) + ")");
            binary_rel_[size_t(r)] = 1;
        }
        if (bm.decoder_hidden < 0 || bm.decoder_hidden > 4096)
            throw std::invalid_argument("HetGAT '" + name + "': binary.decoder_hidden = " +
                                        std::to_string(bm.decoder_hidden) +
                                        " is outside 0..4096 (0 = a Linear decoder, D > 0 = an MLP with D hidden units)");
    }
    self_.resize(static_cast<size_t>(NT));
    into_.resize(static_cast<size_t>(NT));
    for (int t = 0; t < NT; ++t) {
        if (cfg.in_dim[size_t(t)] <= 0) continue;
        const std::string tn = name + "." + schema.node_type_name(t);
        self_[size_t(t)] = Linear<T>(store, tn + ".self", cfg.in_dim[size_t(t)], K * cfg.out_dim[size_t(t)], rng);
        for (int r : schema.edge_types_into(t)) {
            const graph::EdgeType& et = schema.edge_type(r);
            if (cfg.in_dim[size_t(et.src)] <= 0) continue;  // a featureless type sends nothing
            const int KF = K * cfg.out_dim[size_t(t)];
            const std::string rn = name + "." + schema.node_type_name(et.src) + "-" + et.name + "-" +
                                   schema.node_type_name(t);
            Rel rel;
            rel.r = r;
            rel.binary = binary_rel_[size_t(r)] != 0;  // a binary relation's source term is the decoder's
            if (!rel.binary) rel.W = Linear<T>(store, rn + ".W", cfg.in_dim[size_t(et.src)], KF, rng);
            const Eigen::Index F = cfg.out_dim[size_t(t)];
            rel.a_src = &store.add(rn + ".a_src", xavier_normal<T>(1, KF, K * F, F, rng, relu_gain));
            rel.a_dst = &store.add(rn + ".a_dst", xavier_normal<T>(1, KF, K * F, F, rng, relu_gain));
            into_[size_t(t)].push_back(std::move(rel));
        }
    }
    // the binary parameters come after the real-valued ones: a layer without bits draws
    // exactly the initial weights it drew before they existed
    if (M == 0) return;
    encoder_.resize(size_t(NT));
    decoder_.resize(size_t(NT));
    decoder_hidden_.resize(size_t(NT));
    sends_.assign(size_t(NT), 0);
    std::vector<unsigned char> hears(size_t(NT), 0);
    for (int t = 0; t < NT; ++t)
        for (const Rel& rel : into_[size_t(t)])
            if (rel.binary) {
                sends_[size_t(schema.edge_type(rel.r).src)] = 1;
                hears[size_t(t)] = 1;
            }
    for (int t = 0; t < NT; ++t) {
        const std::string tn = name + "." + schema.node_type_name(t);
        if (sends_[size_t(t)]) encoder_[size_t(t)] = Linear<T>(store, tn + ".bits.encoder", cfg.in_dim[size_t(t)], M, rng);
        if (!hears[size_t(t)]) continue;
        const int D = bm.decoder_hidden;
        if (D > 0) decoder_hidden_[size_t(t)] = Linear<T>(store, tn + ".bits.decoder_hidden", M, D, rng);
        decoder_[size_t(t)] = Linear<T>(store, tn + ".bits.decoder", D > 0 ? D : M, K * cfg.out_dim[size_t(t)], rng);
    }
    if (bm.method != Binarize::ste) gumbel_ = Linear<T>(store, name + ".bits.gumbel", 1, 2, rng);
}

template <class T>
int HetGATLayer<T>::out_width(int t) const {
    return cfg_.merge == HeadMerge::concat ? cfg_.heads * cfg_.out_dim[size_t(t)] : cfg_.out_dim[size_t(t)];
}

template <class T>
std::vector<std::vector<double>> HetGATLayer<T>::sent_bits(const graph::HeteroGraph& g, const std::vector<int>& relations,
                                                           bool as_real) const {
    graph::require_schema(g, schema_, "HetGAT '" + name_ + "'");
    const int NT = g.schema().num_node_types();
    std::vector<std::vector<double>> bits(static_cast<size_t>(NT));
    for (int t = 0; t < NT; ++t) bits[size_t(t)].assign(size_t(g.num_nodes(t)), 0.0);
    std::vector<std::vector<unsigned char>> on_binary(static_cast<size_t>(NT));  // a node has an edge on a binary relation
    for (int t = 0; t < NT; ++t)
        for (const Rel& rel : into_[size_t(t)]) {
            if (std::find(relations.begin(), relations.end(), rel.r) == relations.end()) continue;
            const int s = g.schema().edge_type(rel.r).src;
            const graph::Relation& R = g.relation(rel.r);
            std::vector<unsigned char> has(size_t(g.num_nodes(s)), 0);
            for (int u : R.src) has[size_t(u)] = 1;
            if (rel.binary && !as_real) {
                on_binary[size_t(s)].resize(size_t(g.num_nodes(s)), 0);
                for (size_t u = 0; u < has.size(); ++u) on_binary[size_t(s)][u] |= has[u];
            } else {
                const double width = 32.0 * cfg_.heads * cfg_.out_dim[size_t(t)];  // K*F_t float32
                for (size_t u = 0; u < has.size(); ++u) bits[size_t(s)][u] += has[u] * width;
            }
        }
    for (int s = 0; s < NT; ++s)
        for (size_t u = 0; u < on_binary[size_t(s)].size(); ++u) bits[size_t(s)][u] += on_binary[size_t(s)][u] * cfg_.binary.bits;
    return bits;
}

template <class T>
Var<T> HetGATLayer<T>::decode(Tape<T>& tape, int t, const Var<T>& bits) const {
    if (cfg_.binary.decoder_hidden <= 0) return decoder_[size_t(t)].forward(tape, bits);
    return decoder_[size_t(t)].forward(tape, relu(decoder_hidden_[size_t(t)].forward(tape, bits)));
}

template <class T>
std::vector<Var<T>> HetGATLayer<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g, const std::vector<Var<T>>& h,
                                            const BitNoise<T>* noise, std::vector<Var<T>>* sent,
                                            bool training, Var<T>* entropy) const {
    if (!schema_) throw std::invalid_argument("HetGAT: a default-constructed layer (build it from a schema first)");
    graph::require_schema(g, schema_, "HetGAT '" + name_ + "'");
    const int NT = g.schema().num_node_types();
    if (static_cast<int>(h.size()) != NT)
        throw std::invalid_argument("HetGAT: got inputs for " + std::to_string(h.size()) + " node types, the graph has " +
                                    std::to_string(NT));
    for (int t = 0; t < NT; ++t) {
        if (cfg_.in_dim[size_t(t)] <= 0) continue;
        const Var<T>& x = h[size_t(t)];
        const std::string what = "HetGAT '" + name_ + "': the input of node type '" + g.schema().node_type_name(t) + "'";
        if (!x.valid()) throw std::invalid_argument(what + " is missing (it has in_dim " + std::to_string(cfg_.in_dim[size_t(t)]) + ")");
        if (x.rows() != g.num_nodes(t) || x.cols() != cfg_.in_dim[size_t(t)])
            throw std::invalid_argument(what + " is " + shape_str(x.value()) + ", need " +
                                        shape_str(g.num_nodes(t), cfg_.in_dim[size_t(t)]) + " (the graph's " +
                                        std::to_string(g.num_nodes(t)) + " nodes x in_dim)");
    }
    const Eigen::Index K = cfg_.heads;
    const T slope = static_cast<T>(cfg_.negative_slope);
    // binary messages: each sender type's bits, once for all its binary relations
    std::vector<Var<T>> bits(static_cast<size_t>(NT));
    if (entropy) *entropy = Var<T>();
    for (int s = 0; s < NT && !sends_.empty(); ++s) {
        if (!sends_[size_t(s)]) continue;
        const Var<T>& in = h[size_t(s)];
        Var<T> e = encoder_[size_t(s)].forward(tape, cfg_.binary.detach_input ? detach(in) : in);  // (N_s, M)
        Mat<T> L = Mat<T>::Zero(e.rows(), e.cols());
        if (cfg_.binary.method != Binarize::ste && noise && *noise) {
            (*noise)(s, L);
            if (L.rows() != e.rows() || L.cols() != e.cols())
                throw std::invalid_argument("HetGAT '" + name_ + "': the bit noise of type '" +
                                            g.schema().node_type_name(s) + "' is " + shape_str(L) + ", need " +
                                            shape_str(e.value()));
        }
        bits[size_t(s)] = binarize(tape, e, cfg_.binary.method, cfg_.binary.tau, gumbel_, L, training);
        if (entropy && cfg_.binary.method != Binarize::ste) {
            Var<T> H = bit_entropy(e, tape.param(gumbel_.weight()), tape.param(gumbel_.bias()));
            *entropy = entropy->valid() ? add(*entropy, H) : H;
        }
    }
    if (sent) *sent = bits;
    // W_r h_u per relation and the self terms, computed once each
    std::vector<Var<T>> out(static_cast<size_t>(NT));
    for (int t = 0; t < NT; ++t) {
        if (cfg_.in_dim[size_t(t)] <= 0) continue;
        Var<T> self = self_[size_t(t)].forward(tape, slice_rows(h[size_t(t)], 0, g.num_dst_nodes(t)));  // (D_t, K*F)
        Var<T> z = self;
        if (!into_[size_t(t)].empty()) {
            std::vector<int> rels;
            std::vector<Var<T>> msgs, alphas;
            for (const Rel& rel : into_[size_t(t)]) {
                if (g.num_edges(rel.r) == 0) continue;  // contributes nothing: skip its transform too
                const int s = g.schema().edge_type(rel.r).src;
                Var<T> Wh = rel.binary  // (N_s or U_r, K*F)
                                ? decode(tape, t, graph::used_rows(g, rel.r, bits[size_t(s)]))
                                : rel.W.forward(tape, graph::used_rows(g, rel.r, h[size_t(s)]));
                rels.push_back(rel.r);
                msgs.push_back(Wh);
                // softmax over j's edges of leaky(a_src . Wh[u] + a_dst . self[j]), head by head
                alphas.push_back(graph::sorted::gat_attention_from_features(
                    g, rel.r, Wh, tape.param(*rel.a_src), self, tape.param(*rel.a_dst), K, slope));  // (E_r, K)
            }
            if (!rels.empty()) z = graph::sorted::u_mul_e_sum(g, rels, msgs, alphas, self);  // self + messages: (D_t, K*F)
        }
        if (cfg_.merge == HeadMerge::mean && K > 1) z = head_mean(z, K);  // (D_t, F)
        out[size_t(t)] = activate(cfg_.activation, z);
    }
    return out;
}

template <class T>
graph::NodeData<T> HetGATLayer<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g, const graph::NodeData<T>& h) const {
    const std::string who = "HetGAT '" + name_ + "'";
    return graph::by_name(g.schema(), forward(tape, g, graph::by_type(g, h, who)));
}

template Var<float> binarize(Tape<float>&, const Var<float>&, Binarize, double, const Linear<float>&, const Matf&, bool);
template Var<double> binarize(Tape<double>&, const Var<double>&, Binarize, double, const Linear<double>&, const Matd&, bool);
template Var<float> activate(Activation, const Var<float>&);
template Var<double> activate(Activation, const Var<double>&);
template class HetGATLayer<float>;
template class HetGATLayer<double>;

}  // namespace hn::layers
