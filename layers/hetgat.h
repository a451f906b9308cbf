// layers/hetgat.h — the heterogeneous graph attention layer (paper eqs. 5-8).
//
// For any schema. Per node type t a self transform W_t; per edge type r
// (s -> t) a transform W_r and attention vectors a_src^r, a_dst^r. With K
// heads of width F_t, for destination j of type t and head k:
//
//   z_j   = W_t h_j + sum_{r into t} sum_{u in N_r(j)} alpha^r_ju W_r h_u
//   alpha^r_ju = softmax over u in N_r(j) of LeakyReLU_0.2(a_dst^r . (W_t h_j) + a_src^r . (W_r h_u))
//   h'_j  = act(concat_k z_j^k)         (merge = concat: (N_t, K*F_t))
//         = act(mean_k z_j^k)           (merge = mean:   (N_t, F_t))
//
// The softmax runs per relation and per head over that relation's incoming
// edges only; a node without incoming edges of a relation gets nothing from
// it. Everything per relation is a loop over the schema built from the
// graph store's ops (gat_attention, u_mul_e_sum): no relation is
// special. W_t and W_r are Linear (with bias); attention vectors are
// xavier-normal with ReLU gain. On a block, W_r runs only on the source rows
// relation r uses (graph::used_rows: HeteroGraph::used_sources, when they are
// under 3/4 of the type's sources). A node type with in_dim 0 has no features:
// it takes no part as a source, and it cannot be a destination.
#pragma once

#include "autograd/nn.h"
#include "graph/hetero_graph.h"
#include "graph/node_data.h"

#include <memory>
#include <string>
#include <vector>

namespace hn::layers {

enum class Activation { none, relu, elu, leaky_relu, tanh };
enum class HeadMerge { concat, mean };

template <class T>
Var<T> activate(Activation a, const Var<T>& x);

struct HetGATConfig {
    std::vector<int> in_dim;    // per node type: input width (0 = the type has no features)
    std::vector<int> out_dim;   // per node type: F_t, the width of one head
    int heads = 4;              // K
    HeadMerge merge = HeadMerge::concat;
    Activation activation = Activation::relu;
    double negative_slope = 0.2;  // of the LeakyReLU on attention scores
};

template <class T>
class HetGATLayer {
public:
    HetGATLayer() = default;
    // Built for the schema the graphs will share: the layer holds it, and a
    // graph on the same schema object is recognised by one pointer compare.
    HetGATLayer(ParamStore<T>& store, const std::string& name, std::shared_ptr<const graph::Schema> schema,
                const HetGATConfig& cfg, Rng& rng);
    // The same for a schema held elsewhere: the layer keeps a copy, and checks
    // each graph's schema against it by names.
    HetGATLayer(ParamStore<T>& store, const std::string& name, const graph::Schema& schema, const HetGATConfig& cfg,
                Rng& rng);

    // h[t]: (N_t, in_dim[t]) per node type t (ignored for in_dim 0), rows
    // checked against the graph's node counts. Returns one tensor per node
    // type, (D_t, K*F_t) or (D_t, F_t), D_t = g.num_dst_nodes(t) (N_t but on a
    // block: only the destinations' rows are computed); invalid Vars for types
    // with in_dim 0.
    std::vector<Var<T>> forward(Tape<T>& tape, const graph::HeteroGraph& g, const std::vector<Var<T>>& h) const;
    // The same with the inputs and outputs named by node type (graph/node_data.h).
    graph::NodeData<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, const graph::NodeData<T>& h) const;

    // The width of type t's output row.
    int out_width(int t) const;
    const HetGATConfig& config() const { return cfg_; }

private:
    struct Rel {
        int r = -1;
        Linear<T> W;              // (in_src) -> (K*F_dst)
        Parameter<T>* a_src = nullptr;  // (1, K*F_dst)
        Parameter<T>* a_dst = nullptr;  // (1, K*F_dst)
    };
    HetGATConfig cfg_;
    std::string name_;
    std::shared_ptr<const graph::Schema> schema_;  // a copy of the one it was built for
    std::vector<Linear<T>> self_;           // per node type (unused for in_dim 0)
    std::vector<std::vector<Rel>> into_;    // per destination type: its relations
};

extern template class HetGATLayer<float>;
extern template class HetGATLayer<double>;

}  // namespace hn::layers
