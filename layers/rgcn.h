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
// has the input width in_dim and the output width out_dim unless in_dims /
// out_dims name another for it (W_r is then (in of s_r, out of t_r); the bases
// need one width for all). `only` computes just the destination types it names:
// the relations into other types are skipped, and the inputs of types that
// neither those relations read nor `only` names may be missing.
// Each W_r is formed on the tape (B small (in, out) products), then one GEMM
// per relation: cheaper than mixing the (N_s, out) products h_s V_b. Per
// relation the layer multiplies before or after the mean, whichever costs less:
// after, the means of every such relation and the self term go through one
// GEMM (affine_sum); before, only the rows of the sources the relation uses
// are multiplied (when under 3/4 of the type's), and the messages of every such
// relation into a type are summed in one weighted aggregation (u_mul_e_sum,
// weights 1 / in-degree) on top of that GEMM's result, with no sum of terms.
#pragma once

#include "autograd/nn.h"
#include "graph/hetero_graph.h"
#include "graph/node_data.h"
#include "layers/hetgat.h"

#include <map>
#include <memory>
#include <string>
#include <vector>

namespace hn::layers {

struct RGCNConfig {
    int in_dim = 0, out_dim = 0;  // every node type's, unless named below
    int num_bases = 0;            // 0: a full W_r per relation
    bool self_loop = true;        // the h_j W_0 + b term
    Activation activation = Activation::relu;
    std::map<std::string, int> in_dims = {}, out_dims = {};  // per node type name: its own widths
    std::vector<std::string> only = {};                      // the output types (empty: every type)
};

template <class T>
class RGCNLayer {
public:
    RGCNLayer() = default;
    RGCNLayer(ParamStore<T>& store, const std::string& name, std::shared_ptr<const graph::Schema> schema,
              const RGCNConfig& cfg, Rng& rng);
    // h[t]: (N_t, in_dim(t)) for every node type (an empty Var for a type not needed);
    // returns (D_t, out_dim(t)) per type computed (an empty Var for the others), D_t =
    // g.num_dst_nodes(t) (N_t but on a block, where only the destinations are computed).
    std::vector<Var<T>> forward(Tape<T>& tape, const graph::HeteroGraph& g, const std::vector<Var<T>>& h) const;
    graph::NodeData<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, const graph::NodeData<T>& h) const;
    const RGCNConfig& config() const { return cfg_; }
    int in_dim(int type) const { return in_[size_t(type)]; }
    int out_dim(int type) const { return out_[size_t(type)]; }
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
    std::vector<int> in_, out_;         // per node type: the widths
    std::vector<unsigned char> computed_;  // per node type: in the output
};

extern template class RGCNLayer<float>;
extern template class RGCNLayer<double>;

}  // namespace hn::layers
