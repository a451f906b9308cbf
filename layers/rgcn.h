// layers/rgcn.h — R-GCN (Schlichtkrull et al. 2018, "Modeling Relational Data
// with Graph Convolutional Networks"), the relational graph convolution, on a
// typed graph, with basis decomposition.
//
// For a node j of type t, over the relations r into t (source type s_r):
//
//   h'_j = act( h_j W_0 + b + sum_r  mean_{u -> j in r}  h_u W_r )
//
// the mean being over j's incoming edges of r (the paper's c_{j,r} = |N_r(j)|;
// a node with none gets nothing from r). With num_bases = B > 0 the relation
// weights share B bases, W_r = sum_b a_{r,b} V_b (a: (R, B), V_b: (in, out)),
// which is what keeps the parameter count small on graphs with many
// relations; num_bases = 0 gives each relation its own W_r. Every node type
// has the same input and output width (project them first when they differ).
// Each W_r is formed on the tape (B small (in, out) products), then one GEMM
// per relation: cheaper than mixing the (N_s, out) products h_s V_b.
#pragma once

#include "autograd/nn.h"
#include "graph/hetero_graph.h"
#include "graph/node_data.h"
#include "layers/hetgat.h"

#include <memory>
#include <string>
#include <vector>

namespace hn::layers {

struct RGCNConfig {
    int in_dim = 0, out_dim = 0;  // the same for every node type
    int num_bases = 0;            // 0: a full W_r per relation
    bool self_loop = true;        // the h_j W_0 + b term
    Activation activation = Activation::relu;
};

template <class T>
class RGCNLayer {
public:
    RGCNLayer() = default;
    RGCNLayer(ParamStore<T>& store, const std::string& name, std::shared_ptr<const graph::Schema> schema,
              const RGCNConfig& cfg, Rng& rng);
    // h[t]: (N_t, in_dim) for every node type; returns (D_t, out_dim) per type, D_t =
    // g.num_dst_nodes(t) (N_t but on a block, where only the destinations are computed).
    std::vector<Var<T>> forward(Tape<T>& tape, const graph::HeteroGraph& g, const std::vector<Var<T>>& h) const;
    graph::NodeData<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, const graph::NodeData<T>& h) const;
    const RGCNConfig& config() const { return cfg_; }
    // W_r as a value (for inspection and tests): sum_b a_{r,b} V_b, or the relation's own W_r.
    Mat<T> relation_weight(int r) const;

private:
    RGCNConfig cfg_;
    std::string name_;
    std::shared_ptr<const graph::Schema> schema_;
    std::vector<Parameter<T>*> W_;      // num_bases = 0: (in, out) per relation
    std::vector<Parameter<T>*> V_;      // num_bases > 0: (in, out) per basis
    Parameter<T>* coef_ = nullptr;      // num_bases > 0: (R, B)
    std::vector<Linear<T>> self_;       // per node type, when self_loop
};

extern template class RGCNLayer<float>;
extern template class RGCNLayer<double>;

}  // namespace hn::layers
