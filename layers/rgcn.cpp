#include "layers/rgcn.h"

#include "autograd/ops.h"
#include "graph/message_passing.h"

#include <cmath>
#include <stdexcept>

namespace hn::layers {

template <class T>
RGCNLayer<T>::RGCNLayer(ParamStore<T>& store, const std::string& name, std::shared_ptr<const graph::Schema> schema,
                        const RGCNConfig& cfg, Rng& rng)
    : cfg_(cfg), name_(name), schema_(std::move(schema)) {
    if (!schema_) throw std::invalid_argument("R-GCN '" + name + "': no schema");
    if (cfg.num_bases < 0) throw std::invalid_argument("R-GCN '" + name + "': num_bases must be 0 (none) or more");
    schema_->freeze();
    const int R = schema_->num_edge_types(), NT = schema_->num_node_types();
    auto widths = [&](const std::map<std::string, int>& named, int all, const char* what) {
        std::vector<int> w(size_t(NT), all);
        for (const auto& [type, width] : named) {
            const int t = schema_->find_node_type(type);
            if (t < 0) throw std::invalid_argument("R-GCN '" + name + "': " + what + " names '" + type + "', no node type of the schema");
            if (width <= 0)
                throw std::invalid_argument("R-GCN '" + name + "': " + what + "['" + type + "'] = " + std::to_string(width) +
                                            " must be positive");
            w[size_t(t)] = width;
        }
        return w;
    };
    in_ = widths(cfg.in_dims, cfg.in_dim, "in_dims");
    out_ = widths(cfg.out_dims, cfg.out_dim, "out_dims");
    for (int t = 0; t < NT; ++t)
        if (in_[size_t(t)] <= 0 || out_[size_t(t)] <= 0)
            throw std::invalid_argument("R-GCN '" + name + "': in_dim and out_dim must be positive (or node type '" +
                                        schema_->node_type_name(t) + "' given its own in in_dims and out_dims)");
    computed_.assign(size_t(NT), cfg.only.empty() ? 1 : 0);
    for (const std::string& type : cfg.only) {
        const int t = schema_->find_node_type(type);
        if (t < 0) throw std::invalid_argument("R-GCN '" + name + "': only names '" + type + "', no node type of the schema");
        computed_[size_t(t)] = 1;
    }
    if (cfg.num_bases > 0)
        for (int t = 0; t < NT; ++t)
            if (in_[size_t(t)] != cfg.in_dim || out_[size_t(t)] != cfg.out_dim)
                throw std::invalid_argument("R-GCN '" + name + "': num_bases needs one width for every node type ('" +
                                            schema_->node_type_name(t) + "' has its own); use num_bases = 0");
    if (cfg.num_bases == 0) {
        for (int r = 0; r < R; ++r) {
            const graph::EdgeType& et = schema_->edge_type(r);
            W_.push_back(&store.add(name + ".W." + schema_->node_type_name(et.src) + "-" + et.name + "-" +
                                        schema_->node_type_name(et.dst),
                                    xavier_uniform<T>(in_[size_t(et.src)], out_[size_t(et.dst)], rng)));
        }
    } else {
        for (int b = 0; b < cfg.num_bases; ++b)
            V_.push_back(&store.add(name + ".V" + std::to_string(b), xavier_uniform<T>(cfg.in_dim, cfg.out_dim, rng)));
        coef_ = &store.add(name + ".coef", xavier_uniform<T>(R, cfg.num_bases, rng));
    }
    if (cfg.self_loop)
        for (int t = 0; t < NT; ++t)
            self_.emplace_back(store, name + ".self." + schema_->node_type_name(t), in_[size_t(t)], out_[size_t(t)], rng);
}

template <class T>
Mat<T> RGCNLayer<T>::relation_weight(int r) const {
    if (cfg_.num_bases == 0) return W_.at(size_t(r))->value;
    Mat<T> w = Mat<T>::Zero(cfg_.in_dim, cfg_.out_dim);  // one width for all with bases
    for (int b = 0; b < cfg_.num_bases; ++b) w += coef_->value(r, b) * V_[size_t(b)]->value;
    return w;
}

template <class T>
std::vector<Var<T>> RGCNLayer<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g, const std::vector<Var<T>>& h) const {
    if (!schema_) throw std::invalid_argument("R-GCN: a default-constructed layer (build it from a schema first)");
    graph::require_schema(g, schema_, "R-GCN '" + name_ + "'");
    const int NT = g.schema().num_node_types(), R = g.schema().num_edge_types();
    if (static_cast<int>(h.size()) != NT)
        throw std::invalid_argument("R-GCN '" + name_ + "': got inputs for " + std::to_string(h.size()) +
                                    " node types, the graph has " + std::to_string(NT));
    // the inputs needed: every computed type's (its self term) and its relations' sources
    std::vector<unsigned char> needed(size_t(NT), 0);
    for (int r = 0; r < R; ++r)
        if (computed_[size_t(g.schema().edge_type(r).dst)] && g.num_edges(r) > 0) needed[size_t(g.schema().edge_type(r).src)] = 1;
    for (int t = 0; t < NT; ++t) {
        if (cfg_.self_loop && computed_[size_t(t)]) needed[size_t(t)] = 1;
        if (!needed[size_t(t)] && !h[size_t(t)].valid()) continue;
        if (!h[size_t(t)].valid() || h[size_t(t)].rows() != g.num_nodes(t) || h[size_t(t)].cols() != in_[size_t(t)])
            throw std::invalid_argument("R-GCN '" + name_ + "': the input of node type '" + g.schema().node_type_name(t) +
                                        "' is " + (h[size_t(t)].valid() ? shape_str(h[size_t(t)].value()) : "missing") +
                                        ", need " + shape_str(g.num_nodes(t), in_[size_t(t)]));
    }
    // W_r on the tape: the relation's own, or sum_b a_{r,b} V_b (small (in, out) products:
    // cheaper than mixing the (N_s, out) products h_s V_b per relation)
    std::vector<Var<T>> bases;
    Var<T> coef;
    if (cfg_.num_bases > 0) {
        coef = tape.param(*coef_);
        for (int b = 0; b < cfg_.num_bases; ++b) bases.push_back(tape.param(*V_[size_t(b)]));
    }
    // per destination type: the products sum_r mean_r(h) W_r (+ the self term) for one
    // affine_sum, and the terms already transformed (relations multiplied before the mean)
    std::vector<std::vector<Var<T>>> xs(static_cast<size_t>(NT)), ws(static_cast<size_t>(NT)), into(static_cast<size_t>(NT));
    for (int r = 0; r < R; ++r) {
        const int s = g.schema().edge_type(r).src, t = g.schema().edge_type(r).dst;
        if (g.num_edges(r) == 0 || !computed_[size_t(t)]) continue;
        Var<T> W;
        if (cfg_.num_bases == 0) {
            W = tape.param(*W_[size_t(r)]);
        } else {
            const Var<T> row = gather_rows(coef, {r});  // (1, B)
            std::vector<Var<T>> parts;
            for (int b = 0; b < cfg_.num_bases; ++b) parts.push_back(mul(bases[size_t(b)], slice_cols(row, b, 1)));
            W = add_n(parts);  // (in, out)
        }
        // mean_e(h_u) W = mean_e(h_u W): multiply before or after the mean, whichever does less
        // work (on a block the destinations are fewer than the sources, so after, unless the
        // layer narrows the features: the edges then carry the narrower rows)
        const double E = g.num_edges(r), Ns = g.num_nodes(s), Nd = g.num_dst_nodes(t);
        const double in = in_[size_t(s)], outw = out_[size_t(t)];
        if (E * in + Nd * in * outw < Ns * in * outw + E * outw) {
            xs[size_t(t)].push_back(graph::copy_u_mean(g, r, h[size_t(s)]));
            ws[size_t(t)].push_back(W);
        } else {
            into[size_t(t)].push_back(graph::copy_u_mean(g, r, matmul(h[size_t(s)], W)));
        }
    }
    std::vector<Var<T>> out(static_cast<size_t>(NT));
    for (int t = 0; t < NT; ++t) {
        if (!computed_[size_t(t)]) continue;
        Var<T> bias;
        if (cfg_.self_loop) {
            xs[size_t(t)].push_back(slice_rows(h[size_t(t)], 0, g.num_dst_nodes(t)));
            ws[size_t(t)].push_back(tape.param(self_[size_t(t)].weight()));
            if (self_[size_t(t)].has_bias()) bias = tape.param(self_[size_t(t)].bias());
        }
        std::vector<Var<T>> terms = into[size_t(t)];
        if (!xs[size_t(t)].empty()) terms.push_back(affine_sum(xs[size_t(t)], ws[size_t(t)], bias));
        Var<T> z = terms.empty() ? tape.constant(Mat<T>::Zero(g.num_dst_nodes(t), out_[size_t(t)]))
                                 : terms.size() == 1 ? terms[0] : add_n(terms);
        out[size_t(t)] = activate(cfg_.activation, z);
    }
    return out;
}

template <class T>
graph::NodeData<T> RGCNLayer<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g, const graph::NodeData<T>& h) const {
    return graph::by_name(g.schema(), forward(tape, g, graph::by_type(g, h, "R-GCN '" + name_ + "'")));
}

template class RGCNLayer<float>;
template class RGCNLayer<double>;

}  // namespace hn::layers
