#include "layers/hetgat.h"

#include "autograd/ops.h"
#include "graph/message_passing.h"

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
            rel.W = Linear<T>(store, rn + ".W", cfg.in_dim[size_t(et.src)], KF, rng);
            const Eigen::Index F = cfg.out_dim[size_t(t)];
            rel.a_src = &store.add(rn + ".a_src", xavier_normal<T>(1, KF, K * F, F, rng, relu_gain));
            rel.a_dst = &store.add(rn + ".a_dst", xavier_normal<T>(1, KF, K * F, F, rng, relu_gain));
            into_[size_t(t)].push_back(std::move(rel));
        }
    }
}

template <class T>
int HetGATLayer<T>::out_width(int t) const {
    return cfg_.merge == HeadMerge::concat ? cfg_.heads * cfg_.out_dim[size_t(t)] : cfg_.out_dim[size_t(t)];
}

template <class T>
std::vector<Var<T>> HetGATLayer<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g,
                                            const std::vector<Var<T>>& h) const {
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
                Var<T> Wh = rel.W.forward(tape, graph::used_rows(g, rel.r, h[size_t(s)]));  // (N_s or U_r, K*F)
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

template Var<float> activate(Activation, const Var<float>&);
template Var<double> activate(Activation, const Var<double>&);
template class HetGATLayer<float>;
template class HetGATLayer<double>;

}  // namespace hn::layers
