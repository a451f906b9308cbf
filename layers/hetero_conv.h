// layers/hetero_conv.h — any per-relation layer on a typed graph, aggregated
// across the relations into each node type (DGL's HeteroGraphConv, PyG's HeteroConv).
//
//   layers::HeteroConv<float> conv(schema, layers::Aggregate::sum);
//   conv.add("user", "buys", "item", std::make_shared<layers::SAGEConv<float>>(ps, "buys", 16, 16, 32, rng));
//   conv.add("item", "bought_by", "user", std::make_shared<layers::GATConv<float>>(ps, "by", 16, 16, 4, 8, rng));
//   graph::NodeData<float> out = conv.forward(tape, g, {{"user", hu}, {"item", hi}});
//
// For each destination type, the results of its relations (each (D_t, out), D_t =
// g.num_dst_nodes(t): N_t, or on a block its destinations; h_dst is the leading
// D_t rows of the type's input) are
// combined by sum, mean or elementwise max. Every relation of the schema needs a layer
// or an explicit skip() (a type that only skipped relations reach gets no output); a
// relation with no edges in the graph still runs its layer (its messages are zero, so a
// SAGEConv still contributes its self term). Every relation of one destination
// type must produce the same width.
//
// The relation layers provided:
//   SAGEConv  out = h_dst W_self + mean_{u -> j} h_u W_neigh + b          (GraphSAGE, mean aggregator)
//             pool: out = h_dst W_self + (max_{u -> j} relu(h_u W_pool + b_pool)) W_neigh + b
//             (GraphSAGE's pooling aggregator, elementwise max; DGL's aggregator_type='pool')
//   GCNConv   out = sum_{u -> j} h_u W / sqrt(d_out(u) d_in(j)) + b      (GCN's symmetric
//             normalisation on one relation, degrees of that relation in the graph given, a
//             degree 0 counted as 1; DGL's GraphConv(norm='both'))
//   GINConv   out = MLP((1 + eps) h_j + sum_{u -> j} h_u), MLP = Linear -> ReLU -> Linear,
//             eps learned (or fixed at 0) (Xu et al. 2019; sources and destinations of one width)
//   GATConv   out = concat_k sum_{u -> j} alpha^k_{uj} (h_u W_src)^k + b, alpha = softmax_j of
//             leaky_relu(<a_src^k, (h_u W_src)^k> + <a_dst^k, (h_j W_dst)^k>)   (GAT on one relation;
//             on a block W_src runs on the sources the relation reads, graph::used_rows)
//   GINEConv  out = MLP((1 + eps) h_j + sum_{u -> j} relu(h_u + e_uj W_e)), e_uj the edge's features
//             (Hu et al. 2020, "Strategies for pre-training graph neural networks"; PyG's GINEConv)
//   GATConv with edge_dim > 0: the score also has <a_edge^k, (e_uj W_edge)^k> (PyG's edge_dim)
//   GATv2Conv out = concat_k sum_{u -> j} alpha^k_{uj} (h_u W_src)^k + b, alpha = softmax_j of
//             <a^k, leaky_relu((h_u W_src)^k + (h_j W_dst)^k)>: the attention after the
//             nonlinearity, so its ranking of neighbours can depend on the destination
//             (Brody et al. 2022, "How attentive are graph attention networks?"; DGL's GATv2Conv)
#pragma once

#include "autograd/nn.h"
#include "graph/hetero_graph.h"
#include "graph/node_data.h"

#include <map>
#include <memory>
#include <string>
#include <vector>

namespace hn::layers {

// One relation's layer: the messages of relation r from its sources to its destinations.
template <class T>
class RelationLayer {
public:
    virtual ~RelationLayer() = default;
    // h_src (N_src, in_src), h_dst (N_dst, in_dst) -> (N_dst, out)
    virtual Var<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                           const Var<T>& h_dst) const = 0;
    // The width of the edge features the layer reads: 0 (the default) for none. A layer that
    // reads them is run with forward_with_edges, never with forward.
    virtual int edge_dim() const { return 0; }
    // e: relation r's edge features (E_r, edge_dim()), in the order its edges were given.
    virtual Var<T> forward_with_edges(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                                      const Var<T>& h_dst, const Var<T>& e) const;
};

// Edge features by edge type id, for the relation layers that read them.
template <class T>
using EdgeFeatures = std::map<int, Var<T>>;

enum class SAGEAggregate { mean, pool };

template <class T>
class SAGEConv : public RelationLayer<T> {
public:
    SAGEConv(ParamStore<T>& store, const std::string& name, int in_src, int in_dst, int out, Rng& rng,
             SAGEAggregate aggregate = SAGEAggregate::mean);
    Var<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                   const Var<T>& h_dst) const override;

private:
    SAGEAggregate aggregate_;
    Linear<T> self_;   // in_dst -> out, with the bias
    Linear<T> neigh_;  // in_src (pool: in_src) -> out, no bias
    std::unique_ptr<Linear<T>> pool_;  // pool: in_src -> in_src, with its bias
};

template <class T>
class GCNConv : public RelationLayer<T> {
public:
    GCNConv(ParamStore<T>& store, const std::string& name, int in_src, int out, Rng& rng);
    Var<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                   const Var<T>& h_dst) const override;

private:
    Linear<T> lin_;  // in_src -> out, no bias
    Parameter<T>* bias_ = nullptr;
};

template <class T>
class GINConv : public RelationLayer<T> {
public:
    // in: the width of sources and destinations; hidden, out: the MLP's.
    GINConv(ParamStore<T>& store, const std::string& name, int in, int hidden, int out, Rng& rng, bool learn_eps = true);
    Var<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                   const Var<T>& h_dst) const override;

private:
    std::string name_;
    int in_;
    Linear<T> fc1_, fc2_;
    Parameter<T>* eps_ = nullptr;  // (1, 1); null: eps = 0
};

template <class T>
class GINEConv : public RelationLayer<T> {
public:
    // in: the width of sources and destinations; edge_dim: the edge features'; hidden, out: the MLP's.
    GINEConv(ParamStore<T>& store, const std::string& name, int in, int edge_dim, int hidden, int out, Rng& rng,
             bool learn_eps = true);
    Var<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                   const Var<T>& h_dst) const override;  // refuses: GINE needs edge features
    int edge_dim() const override { return edge_dim_; }
    Var<T> forward_with_edges(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                              const Var<T>& h_dst, const Var<T>& e) const override;

private:
    std::string name_;
    int in_, edge_dim_;
    Linear<T> edge_, fc1_, fc2_;   // edge: edge_dim -> in
    Parameter<T>* eps_ = nullptr;  // (1, 1); null: eps = 0
};

template <class T>
class GATConv : public RelationLayer<T> {
public:
    // edge_dim > 0: the score also has <a_edge^k, (e_uj W_edge)^k>, from edge features e
    // (E_r, edge_dim), and the layer runs with them only (forward_with_edges)
    GATConv(ParamStore<T>& store, const std::string& name, int in_src, int in_dst, int heads, int head_dim, Rng& rng,
            double negative_slope = 0.2, int edge_dim = 0);
    Var<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                   const Var<T>& h_dst) const override;
    int edge_dim() const override { return edge_dim_; }
    Var<T> forward_with_edges(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                              const Var<T>& h_dst, const Var<T>& e) const override;

private:
    std::string name_;
    Linear<T> src_, dst_;  // in -> heads * head_dim, no bias
    Parameter<T>* a_src_ = nullptr;
    Parameter<T>* a_dst_ = nullptr;
    Parameter<T>* bias_ = nullptr;
    int heads_ = 1;
    T slope_ = T(0.2);
    int edge_dim_ = 0;
    std::unique_ptr<Linear<T>> edge_;  // edge_dim > 0: edge_dim -> heads * head_dim, no bias
    Parameter<T>* a_edge_ = nullptr;
};

template <class T>
class GATv2Conv : public RelationLayer<T> {
public:
    GATv2Conv(ParamStore<T>& store, const std::string& name, int in_src, int in_dst, int heads, int head_dim, Rng& rng,
              double negative_slope = 0.2);
    Var<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                   const Var<T>& h_dst) const override;

private:
    Linear<T> src_, dst_;  // in -> heads * head_dim, no bias
    Parameter<T>* a_ = nullptr;
    Parameter<T>* bias_ = nullptr;
    int heads_ = 1;
    T slope_ = T(0.2);
};

enum class Aggregate { sum, mean, max };

template <class T>
class HeteroConv {
public:
    HeteroConv(std::shared_ptr<const graph::Schema> schema, Aggregate how);
    // The layer of relation (src, relation, dst); the relation must be in the schema, once.
    void add(const std::string& src, const std::string& relation, const std::string& dst,
             std::shared_ptr<const RelationLayer<T>> layer);
    // Leaves the relation out on purpose: its edges carry nothing, and a node type that only
    // such relations reach is not in the output.
    void skip(const std::string& src, const std::string& relation, const std::string& dst);
    // Every relation of the schema needs a layer or a skip(): forward() refuses a relation
    // with neither, naming it (a forgotten relation would otherwise drop its messages, and
    // perhaps its destination type, without a word).
    // e: the edge features of the relations whose layers read them (edge_dim() > 0), by edge
    // type id; refused for a relation whose layer reads none, and required for one whose does.
    graph::NodeData<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, const graph::NodeData<T>& h,
                               const EdgeFeatures<T>& e = {}) const;

private:
    std::shared_ptr<const graph::Schema> schema_;
    Aggregate how_;
    std::vector<std::shared_ptr<const RelationLayer<T>>> layers_;  // per edge type; null: none
    std::vector<unsigned char> skipped_;                           // per edge type: left out on purpose
};

extern template class RelationLayer<float>;
extern template class RelationLayer<double>;
extern template class SAGEConv<float>;
extern template class SAGEConv<double>;
extern template class GCNConv<float>;
extern template class GCNConv<double>;
extern template class GINConv<float>;
extern template class GINConv<double>;
extern template class GINEConv<float>;
extern template class GINEConv<double>;
extern template class GATConv<float>;
extern template class GATConv<double>;
extern template class GATv2Conv<float>;
extern template class GATv2Conv<double>;
extern template class HeteroConv<float>;
extern template class HeteroConv<double>;

}  // namespace hn::layers
