#include "layers/han.h"

#include "autograd/ops.h"
#include "graph/message_passing.h"

#include <cmath>
#include <stdexcept>

namespace hn::layers {

template <class T>
HANLayer<T>::HANLayer(ParamStore<T>& store, const std::string& name, std::shared_ptr<const graph::Schema> schema,
                      const HANConfig& cfg, Rng& rng)
    : name_(name), cfg_(cfg), schema_(std::move(schema)) {
    auto bad = [&](const std::string& what) { throw std::invalid_argument("HAN '" + name + "': " + what); };
    if (!schema_) bad("no schema");
    schema_->freeze();
    if (cfg.in_dim <= 0 || cfg.heads <= 0 || cfg.head_dim <= 0 || cfg.semantic_dim <= 0)
        bad("in_dim, heads, head_dim and semantic_dim must be positive");
    if (!(cfg.negative_slope >= 0) || !std::isfinite(cfg.negative_slope)) bad("negative_slope must be finite and >= 0");
    type_ = schema_->find_node_type(cfg.node_type);
    if (type_ < 0) bad("node_type '" + cfg.node_type + "' is not a node type of the schema (" + schema_->str() + ")");
    for (int r = 0; r < schema_->num_edge_types(); ++r) {
        const graph::EdgeType& et = schema_->edge_type(r);
        bool wanted = cfg.metapaths.empty() && et.src == type_ && et.dst == type_;
        for (const std::string& m : cfg.metapaths) wanted = wanted || et.name == m;
        if (!wanted) continue;
        if (et.src != type_ || et.dst != type_)
            bad("metapath " + schema_->edge_type_str(r) + " does not start and end at " + cfg.node_type);
        rels_.push_back(r);
    }
    for (const std::string& m : cfg.metapaths) {
        bool found = false;
        for (int r : rels_) found = found || schema_->edge_type(r).name == m;
        if (!found) bad("metapath '" + m + "' is not a relation of the schema (" + schema_->str() + ")");
    }
    if (rels_.empty()) bad("no relation of the schema goes from " + cfg.node_type + " to " + cfg.node_type);
    const int KF = cfg.heads * cfg.head_dim;
    proj_ = Linear<T>(store, name + ".proj", cfg.in_dim, KF, rng, false);
    for (int r : rels_) {
        const std::string& m = schema_->edge_type(r).name;
        a_src_.push_back(&store.add(name + ".a_src." + m, xavier_normal<T>(1, KF, KF, cfg.head_dim, rng, std::sqrt(2.0))));
        a_dst_.push_back(&store.add(name + ".a_dst." + m, xavier_normal<T>(1, KF, KF, cfg.head_dim, rng, std::sqrt(2.0))));
    }
    sem_w_ = &store.add(name + ".sem.W", xavier_uniform<T>(KF, cfg.semantic_dim, rng));
    sem_b_ = &store.add(name + ".sem.b", Mat<T>::Zero(1, cfg.semantic_dim));
    sem_q_ = &store.add(name + ".sem.q", xavier_uniform<T>(cfg.semantic_dim, 1, rng));
}

template <class T>
Var<T> HANLayer<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g, const Var<T>& h) const {
    if (!schema_) throw std::invalid_argument("HAN: a default-constructed layer (build it from a schema first)");
    graph::require_schema(g, schema_, "HAN '" + name_ + "'");
    graph::require_graph(g, ("HAN '" + name_ + "'").c_str());
    const int N = g.num_nodes(type_);
    if (!h.valid() || h.rows() != N || h.cols() != cfg_.in_dim)
        throw std::invalid_argument("HAN '" + name_ + "': the input is " + (h.valid() ? shape_str(h.value()) : "missing") +
                                    ", need " + shape_str(N, cfg_.in_dim) + " (the " + cfg_.node_type + " nodes)");
    const Var<T> hp = proj_.forward(tape, h);  // (N, K F)
    const T slope = static_cast<T>(cfg_.negative_slope);
    const Var<T> W = tape.param(*sem_w_), b = tape.param(*sem_b_), q = tape.param(*sem_q_);
    std::vector<Var<T>> z, w;
    for (size_t m = 0; m < rels_.size(); ++m) {
        const int r = rels_[m];
        const Var<T> alpha = graph::sorted::gat_attention_from_features(g, r, hp, tape.param(*a_src_[m]), hp,
                                                                        tape.param(*a_dst_[m]), cfg_.heads, slope);
        z.push_back(elu(graph::sorted::u_mul_e_sum<T>(g, {r}, {hp}, {alpha})));  // (N, K F)
        w.push_back(mean(matmul(tanh(add(matmul(z.back(), W), b)), q)));        // (1, 1)
    }
    const Var<T> beta = softmax_rows(concat_cols(w));  // (1, metapaths)
    beta_ = beta.value();
    std::vector<Var<T>> parts;
    for (size_t m = 0; m < z.size(); ++m) parts.push_back(mul(z[m], slice_cols(beta, Eigen::Index(m), 1)));
    return parts.size() == 1 ? parts[0] : add_n(parts);
}

template class HANLayer<float>;
template class HANLayer<double>;

}  // namespace hn::layers
