#include "layers/hgt.h"

#include "autograd/ops.h"
#include "graph/generic_ops.h"
#include "graph/message_passing.h"

#include <cmath>
#include <stdexcept>

namespace hn::layers {

template <class T>
HGTLayer<T>::HGTLayer(ParamStore<T>& store, const std::string& name, std::shared_ptr<const graph::Schema> schema,
                      const HGTConfig& cfg, Rng& rng)
    : schema_(std::move(schema)), cfg_(cfg) {
    const std::string who = "HGTLayer '" + name + "'";
    if (!schema_) throw std::invalid_argument(who + ": no schema");
    if (cfg.in_dim < 1 || cfg.out_dim < 1 || cfg.heads < 1)
        throw std::invalid_argument(who + ": in_dim, out_dim and heads must be positive");
    if (cfg.out_dim % cfg.heads != 0)
        throw std::invalid_argument(who + ": out_dim " + std::to_string(cfg.out_dim) + " is not a multiple of heads " +
                                    std::to_string(cfg.heads));
    if (cfg.skip && cfg.in_dim != cfg.out_dim)
        throw std::invalid_argument(who + ": the skip connection needs in_dim == out_dim (got " +
                                    std::to_string(cfg.in_dim) + " and " + std::to_string(cfg.out_dim) +
                                    "); set skip = false");
    schema_->freeze();
    const int d = cfg.out_dim, dk = d / cfg.heads;
    mask_ = Mat<T>::Zero(d, d);
    for (int i = 0; i < cfg.heads; ++i) mask_.block(i * dk, i * dk, dk, dk).setOnes();
    for (int t = 0; t < schema_->num_node_types(); ++t) {
        const std::string ty = schema_->node_type_name(t);
        k_.emplace_back(store, name + ".k." + ty, cfg.in_dim, d, rng);
        q_.emplace_back(store, name + ".q." + ty, cfg.in_dim, d, rng);
        v_.emplace_back(store, name + ".v." + ty, cfg.in_dim, d, rng);
        a_.emplace_back(store, name + ".a." + ty, d, d, rng);
        skip_.push_back(cfg.skip ? &store.add(name + ".skip." + ty, Mat<T>::Ones(1, 1)) : nullptr);
    }
    for (int r = 0; r < schema_->num_edge_types(); ++r) {
        const std::string rel = std::to_string(r);
        att_.push_back(&store.add(name + ".att." + rel, Mat<T>(xavier_normal<T>(d, d, dk, dk, rng).cwiseProduct(mask_))));
        msg_.push_back(&store.add(name + ".msg." + rel, Mat<T>(xavier_normal<T>(d, d, dk, dk, rng).cwiseProduct(mask_))));
        pri_.push_back(&store.add(name + ".pri." + rel, Mat<T>::Ones(1, cfg.heads)));
    }
}

template <class T>
graph::NodeData<T> HGTLayer<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g, const graph::NodeData<T>& h) const {
    graph::require_schema(g, schema_, "HGTLayer");
    const graph::Schema& s = g.schema();
    const std::vector<Var<T>> x = graph::by_type(g, h, "HGTLayer");
    const int d = cfg_.out_dim, K = cfg_.heads;
    const T inv_sqrt_dk = T(1) / std::sqrt(T(d / K));
    const Var<T> mask = tape.constant(mask_), ones = tape.constant(Mat<T>::Ones(1, d));
    std::vector<Var<T>> keys(size_t(s.num_node_types())), values(size_t(s.num_node_types()));
    auto input = [&](int t, int r) -> const Var<T>& {
        if (!x[size_t(t)].valid())
            throw std::invalid_argument("HGTLayer: " + s.edge_type_str(r) + " needs the input of node type '" +
                                        s.node_type_name(t) + "'");
        if (x[size_t(t)].cols() != cfg_.in_dim)
            throw std::invalid_argument("HGTLayer: the input of '" + s.node_type_name(t) + "' is " +
                                        std::to_string(x[size_t(t)].cols()) + " wide, the layer takes " +
                                        std::to_string(cfg_.in_dim));
        return x[size_t(t)];
    };
    graph::NodeData<T> out;
    for (int t = 0; t < s.num_node_types(); ++t) {
        const std::vector<int>& rels = s.edge_types_into(t);
        if (rels.empty()) continue;
        const Var<T> x_dst = slice_rows(input(t, rels[0]), 0, g.num_dst_nodes(t));
        const Var<T> Q = q_[size_t(t)].forward(tape, x_dst);  // (D_t, d)
        std::vector<Var<T>> scores, messages;
        for (int r : rels) {
            const int src = s.edge_type(r).src;
            if (!keys[size_t(src)].valid()) {
                keys[size_t(src)] = k_[size_t(src)].forward(tape, input(src, r));
                values[size_t(src)] = v_[size_t(src)].forward(tape, input(src, r));
            }
            // each head's K_i W_att^{r,i}: one product with the block-diagonal matrix
            const Var<T> Kr = matmul(keys[size_t(src)], mul(tape.param(*att_[size_t(r)]), mask));
            const Var<T> dots = head_dot(graph::u_op_v(g, r, graph::EdgeOp::mul, Kr, Q), ones, K);  // (E_r, K)
            scores.push_back(scale(mul(dots, tape.param(*pri_[size_t(r)])), inv_sqrt_dk));
            messages.push_back(matmul(values[size_t(src)], mul(tape.param(*msg_[size_t(r)]), mask)));
        }
        const std::vector<Var<T>> alpha = graph::edge_softmax(g, rels, scores);  // across the relations
        const Var<T> z = graph::u_mul_e_sum<T>(g, rels, messages, alpha);         // (D_t, d)
        Var<T> o = a_[size_t(t)].forward(tape, gelu(z));
        if (cfg_.skip) {
            const Var<T> beta = sigmoid(tape.param(*skip_[size_t(t)]));  // (1, 1), broadcast
            o = add(mul(o, beta), mul(x_dst, add_scalar(scale(beta, T(-1)), T(1))));
        }
        out[s.node_type_name(t)] = o;
    }
    return out;
}

template class HGTLayer<float>;
template class HGTLayer<double>;

}  // namespace hn::layers
