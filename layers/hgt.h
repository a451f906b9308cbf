// layers/hgt.h — the Heterogeneous Graph Transformer layer (Hu, Dong, Wang and Sun, WWW 2020).
//
//   layers::HGTLayer<float> hgt(params, "hgt1", g.schema_ptr(), {.in_dim = 64, .out_dim = 64, .heads = 4}, rng);
//   graph::NodeData<float> out = hgt.forward(tape, g, {{"paper", hp}, {"author", ha}});
//
// Legend: d = out_dim, K heads of width d_k = d / K; head i of a row is its columns
// [i d_k, (i+1) d_k). For an edge e = (s -> t) of relation r, s of type tau(s), t of tau(t):
//   K(s) = k_tau(s)(h_s), Q(t) = q_tau(t)(h_t), V(s) = v_tau(s)(h_s)       (Linear in -> d, per type)
//   score_i(e) = <K_i(s) W_att^{r,i}, Q_i(t)> mu_{r,i} / sqrt(d_k)        (W_att^{r,i}: d_k x d_k)
//   alpha_i(e) = softmax of score_i over every edge into t, of every relation into tau(t)
//   m_i(e)     = V_i(s) W_msg^{r,i}                                       (W_msg^{r,i}: d_k x d_k)
//   z(t)       = concat_i sum_{e into t} alpha_i(e) m_i(e)
//   out(t)     = a_tau(t)(gelu(z(t)))                                     (Linear d -> d, per type)
//   with skip (in_dim == out_dim): out(t) = beta out(t) + (1 - beta) h_t, beta = sigmoid(s_tau(t))
// Parameters: NAME.{k,q,v,a}.TYPE (Linear), NAME.skip.TYPE (1 x 1, starts at 1); per relation
// r (its id): NAME.att.r and NAME.msg.r (d x d, block-diagonal: only the K diagonal d_k x d_k
// blocks are used and learned), NAME.pri.r (1 x K, mu, starts at 1).
// A node type that no relation reaches is not in the output. On a block, the destinations are
// the leading rows of their type's input (graph/hetero_graph.h) and the output has their rows.
#pragma once

#include "autograd/nn.h"
#include "graph/hetero_graph.h"
#include "graph/node_data.h"

#include <memory>
#include <string>
#include <vector>

namespace hn::layers {

struct HGTConfig {
    int in_dim = 0, out_dim = 0;  // the same for every node type
    int heads = 1;                // out_dim must be a multiple
    bool skip = true;             // the gated residual; needs in_dim == out_dim
};

template <class T>
class HGTLayer {
public:
    HGTLayer(ParamStore<T>& store, const std::string& name, std::shared_ptr<const graph::Schema> schema,
             const HGTConfig& cfg, Rng& rng);
    graph::NodeData<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, const graph::NodeData<T>& h) const;
    const HGTConfig& config() const { return cfg_; }

private:
    std::shared_ptr<const graph::Schema> schema_;
    HGTConfig cfg_;
    std::vector<Linear<T>> k_, q_, v_, a_;  // per node type
    std::vector<Parameter<T>*> skip_;       // per node type
    std::vector<Parameter<T>*> att_, msg_, pri_;  // per relation
    Mat<T> mask_;                           // (d, d): ones on the K diagonal blocks
};

extern template class HGTLayer<float>;
extern template class HGTLayer<double>;

}  // namespace hn::layers
