// layers/han.h — HAN, the heterogeneous graph attention network (Wang, Ji, Shi, Wang, Cui,
// Yu and Ye, WWW 2019): attention over each metapath's neighbours, then attention over the
// metapaths. It runs on a metapath graph (graph::metapath_graph), on the one node type t its
// metapaths start and end at:
//
//   auto mg = graph::metapath_graph(g, {{"PAP", {"written_by", "writes"}}, {"PSP", {"in", "has"}}});
//   layers::HANLayer<float> han(params, "han", mg.schema_ptr(), {.node_type = "paper", .in_dim = 64}, rng);
//   Var<float> z = han.forward(tape, mg, x_paper);   // (N_paper, heads * head_dim)
//
// Legend: K heads of width F, head k of a row its columns [k F, (k+1) F); for a metapath Phi,
// j -> i an edge of its relation (j a metapath neighbour of i, i itself included when a walk
// returns to it):
//   h'_i          = h_i M                                  (M: in x K F, the type's projection,
//                                                           shared by the metapaths, as the paper's M_phi)
//   e^{Phi,k}_ij  = leaky_relu(<a^{Phi,k}_dst, h'^k_i> + <a^{Phi,k}_src, h'^k_j>)   (a^T [h'_i || h'_j] in halves)
//   alpha^{Phi,k}_ij = softmax of e over the neighbours j of i
//   z^Phi_i       = concat_k elu(sum_j alpha^{Phi,k}_ij h'^k_j)        (0 for a node without neighbours)
//   w_Phi         = mean over the nodes i of q^T tanh(z^Phi_i W + b)   (W: K F x S, b: 1 x S, q: S x 1)
//   beta_Phi      = softmax over the metapaths of w_Phi
//   out_i         = sum_Phi beta_Phi z^Phi_i
// Parameters: NAME.proj.W, NAME.a_src.PHI and NAME.a_dst.PHI (1 x K F) per metapath, NAME.sem.W,
// NAME.sem.b, NAME.sem.q. DGL's HAN gives each metapath its own projection; this follows the paper.
// Whole graphs only (a block is refused).
#pragma once

#include "autograd/nn.h"
#include "graph/hetero_graph.h"

#include <memory>
#include <string>
#include <vector>

namespace hn::layers {

struct HANConfig {
    std::string node_type;               // t: where the metapaths start and end
    int in_dim = 0;
    int heads = 8, head_dim = 8;
    int semantic_dim = 128;              // S
    double negative_slope = 0.2;
    std::vector<std::string> metapaths = {};  // relation names of the graph (empty: every relation t -> t)
};

template <class T>
class HANLayer {
public:
    HANLayer() = default;
    HANLayer(ParamStore<T>& store, const std::string& name, std::shared_ptr<const graph::Schema> schema,
             const HANConfig& cfg, Rng& rng);
    // h: (N_t, in_dim) -> (N_t, heads * head_dim)
    Var<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, const Var<T>& h) const;
    // The metapaths' weights beta (1 x metapaths, in the order of metapath_ids()) of the last
    // forward, or empty before one.
    const Mat<T>& last_beta() const { return beta_; }
    const std::vector<int>& metapath_ids() const { return rels_; }
    const HANConfig& config() const { return cfg_; }

private:
    std::string name_;
    HANConfig cfg_;
    std::shared_ptr<const graph::Schema> schema_;
    int type_ = -1;
    std::vector<int> rels_;                     // the metapath relations
    Linear<T> proj_;
    std::vector<Parameter<T>*> a_src_, a_dst_;  // per metapath
    Parameter<T>* sem_w_ = nullptr;
    Parameter<T>* sem_b_ = nullptr;
    Parameter<T>* sem_q_ = nullptr;
    mutable Mat<T> beta_;
};

extern template class HANLayer<float>;
extern template class HANLayer<double>;

}  // namespace hn::layers
