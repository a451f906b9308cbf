#include "layers/hetero_conv.h"

#include "autograd/ops.h"
#include "graph/message_passing.h"

#include <cmath>
#include <stdexcept>

namespace hn::layers {

// ---------------------------------------------------------------- SAGEConv
template <class T>
SAGEConv<T>::SAGEConv(ParamStore<T>& store, const std::string& name, int in_src, int in_dst, int out, Rng& rng,
                      SAGEAggregate aggregate)
    : aggregate_(aggregate), self_(store, name + ".self", in_dst, out, rng), neigh_(store, name + ".neigh", in_src, out, rng, false) {
    if (aggregate == SAGEAggregate::pool) pool_ = std::make_unique<Linear<T>>(store, name + ".pool", in_src, in_src, rng);
}

template <class T>
Var<T> SAGEConv<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                            const Var<T>& h_dst) const {
    if (aggregate_ == SAGEAggregate::mean)
        return add(self_.forward(tape, h_dst), graph::copy_u_mean(g, r, neigh_.forward(tape, h_src)));
    // pool: the elementwise max of the transformed sources (0 for a destination without edges)
    const Var<T> pooled = graph::copy_u_max(g, r, relu(pool_->forward(tape, h_src)));
    return add(self_.forward(tape, h_dst), neigh_.forward(tape, pooled));
}

// ---------------------------------------------------------------- GCNConv
template <class T>
GCNConv<T>::GCNConv(ParamStore<T>& store, const std::string& name, int in_src, int out, Rng& rng)
    : lin_(store, name + ".lin", in_src, out, rng, false) {
    bias_ = &store.add(name + ".b", Mat<T>::Zero(1, out));
}

template <class T>
Var<T> GCNConv<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                           const Var<T>& h_dst) const {
    (void)h_dst;
    const graph::Relation& rel = g.relation(r);
    // the edge weights 1 / sqrt(d_out(u) d_in(j)), in the order the edges were given
    const int E = rel.num_edges();
    Mat<T> w(E, 1);
    for (int i = 0; i < E; ++i) {
        const int e = rel.given_sorted ? i : rel.position[size_t(i)];  // its internal id
        const int u = rel.src[size_t(e)], j = rel.dst[size_t(e)];
        const int d_out = std::max(1, rel.out_ptr[size_t(u) + 1] - rel.out_ptr[size_t(u)]);
        const int d_in = std::max(1, rel.in_degree(j));
        w(i, 0) = T(1) / std::sqrt(T(d_out) * T(d_in));
    }
    const Var<T> x = lin_.forward(tape, h_src);
    return add(graph::gspmm(g, r, graph::Message::u_mul_e, graph::Reduce::sum, x, tape.constant(w)), tape.param(*bias_));
}

// ---------------------------------------------------------------- GINConv
template <class T>
GINConv<T>::GINConv(ParamStore<T>& store, const std::string& name, int in, int hidden, int out, Rng& rng, bool learn_eps)
    : name_(name), in_(in), fc1_(store, name + ".fc1", in, hidden, rng), fc2_(store, name + ".fc2", hidden, out, rng) {
    if (learn_eps) eps_ = &store.add(name + ".eps", Mat<T>::Zero(1, 1));
}

template <class T>
Var<T> GINConv<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                           const Var<T>& h_dst) const {
    if (h_src.cols() != in_ || h_dst.cols() != in_)
        throw std::invalid_argument("GINConv '" + name_ + "': sources and destinations must both be " + std::to_string(in_) +
                                    " wide, got " + std::to_string(h_src.cols()) + " and " + std::to_string(h_dst.cols()));
    const Var<T> neighbours = graph::copy_u_sum(g, r, h_src);
    // (1 + eps) h_j = h_j + eps h_j, eps a (1, 1) parameter broadcast over every entry
    Var<T> self = h_dst;
    if (eps_) self = add(h_dst, mul(h_dst, tape.param(*eps_)));
    return fc2_.forward(tape, relu(fc1_.forward(tape, add(self, neighbours))));
}

// ---------------------------------------------------------------- GINEConv
namespace {
int positive_edge_dim(const std::string& name, int edge_dim) {  // before any parameter is added
    if (edge_dim <= 0)
        throw std::invalid_argument("GINEConv '" + name + "': edge_dim must be positive (GINConv takes no edge features)");
    return edge_dim;
}
}  // namespace

template <class T>
GINEConv<T>::GINEConv(ParamStore<T>& store, const std::string& name, int in, int edge_dim, int hidden, int out, Rng& rng,
                      bool learn_eps)
    : name_(name),
      in_(in),
      edge_dim_(positive_edge_dim(name, edge_dim)),
      edge_(store, name + ".edge", edge_dim, in, rng),
      fc1_(store, name + ".fc1", in, hidden, rng),
      fc2_(store, name + ".fc2", hidden, out, rng) {
    if (learn_eps) eps_ = &store.add(name + ".eps", Mat<T>::Zero(1, 1));
}

template <class T>
Var<T> GINEConv<T>::forward(Tape<T>&, const graph::HeteroGraph& g, int r, const Var<T>&, const Var<T>&) const {
    throw std::invalid_argument("GINEConv '" + name_ + "': needs relation " + g.schema().edge_type_str(r) +
                                "'s edge features (HeteroConv::forward's edge features, or forward_with_edges)");
}

template <class T>
Var<T> GINEConv<T>::forward_with_edges(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                                       const Var<T>& h_dst, const Var<T>& e) const {
    if (h_src.cols() != in_ || h_dst.cols() != in_)
        throw std::invalid_argument("GINEConv '" + name_ + "': sources and destinations must both be " + std::to_string(in_) +
                                    " wide, got " + std::to_string(h_src.cols()) + " and " + std::to_string(h_dst.cols()));
    // per edge (given order): relu(h_u + e W_e + b_e), then their sum into each destination
    const Var<T> msg = relu(graph::u_op_e(g, r, graph::EdgeOp::add, h_src, edge_.forward(tape, e)));
    const Var<T> neighbours = graph::gspmm(g, r, graph::Message::copy_e, graph::Reduce::sum, Var<T>(), msg);
    Var<T> self = h_dst;
    if (eps_) self = add(h_dst, mul(h_dst, tape.param(*eps_)));
    return fc2_.forward(tape, relu(fc1_.forward(tape, add(self, neighbours))));
}

// ---------------------------------------------------------------- GATConv
template <class T>
GATConv<T>::GATConv(ParamStore<T>& store, const std::string& name, int in_src, int in_dst, int heads, int head_dim,
                    Rng& rng, double negative_slope, int edge_dim)
    : name_(name),
      src_(store, name + ".src", in_src, heads * head_dim, rng, false),
      dst_(store, name + ".dst", in_dst, heads * head_dim, rng, false),
      heads_(heads),
      slope_(static_cast<T>(negative_slope)),
      edge_dim_(edge_dim) {
    if (heads < 1 || head_dim < 1) throw std::invalid_argument("GATConv '" + name + "': heads and head_dim must be positive");
    if (edge_dim < 0) throw std::invalid_argument("GATConv '" + name + "': edge_dim must be 0 (no edge features) or more");
    const int KF = heads * head_dim;
    a_src_ = &store.add(name + ".a_src", xavier_normal<T>(1, KF, KF, head_dim, rng, std::sqrt(2.0)));
    a_dst_ = &store.add(name + ".a_dst", xavier_normal<T>(1, KF, KF, head_dim, rng, std::sqrt(2.0)));
    bias_ = &store.add(name + ".b", Mat<T>::Zero(1, KF));
    if (edge_dim > 0) {
        edge_ = std::make_unique<Linear<T>>(store, name + ".edge", edge_dim, KF, rng, false);
        a_edge_ = &store.add(name + ".a_edge", xavier_normal<T>(1, KF, KF, head_dim, rng, std::sqrt(2.0)));
    }
}

template <class T>
Var<T> GATConv<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                           const Var<T>& h_dst) const {
    if (edge_dim_ > 0)
        throw std::invalid_argument("GATConv '" + name_ + "': built with edge_dim " + std::to_string(edge_dim_) +
                                    ", it needs relation " + g.schema().edge_type_str(r) + "'s edge features");
    const Var<T> ws = src_.forward(tape, graph::used_rows(g, r, h_src));  // (N_s or U_r, KF)
    const Var<T> wd = dst_.forward(tape, h_dst);                          // (N_d, KF)
    const Var<T> alpha = graph::sorted::gat_attention_from_features(g, r, ws, tape.param(*a_src_), wd,
                                                                    tape.param(*a_dst_), heads_, slope_);
    return add(graph::sorted::u_mul_e_sum<T>(g, {r}, {ws}, {alpha}), tape.param(*bias_));
}

template <class T>
Var<T> GATConv<T>::forward_with_edges(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                                      const Var<T>& h_dst, const Var<T>& e) const {
    if (edge_dim_ == 0) return RelationLayer<T>::forward_with_edges(tape, g, r, h_src, h_dst, e);
    const Var<T> ws = src_.forward(tape, h_src), wd = dst_.forward(tape, h_dst);  // (N_s, KF), (N_d, KF)
    // per edge, in the given order: <a_src, ws[u]> + <a_dst, wd[j]> + <a_edge, e W_edge>, per head
    const Var<T> score = add(graph::u_add_v(g, r, head_dot(ws, tape.param(*a_src_), heads_), head_dot(wd, tape.param(*a_dst_), heads_)),
                             head_dot(edge_->forward(tape, e), tape.param(*a_edge_), heads_));
    const Var<T> alpha = graph::edge_softmax(g, r, leaky_relu(score, slope_));  // (E, K)
    return add(graph::u_mul_e_sum<T>(g, {r}, {ws}, {alpha}), tape.param(*bias_));
}

template <class T>
GATv2Conv<T>::GATv2Conv(ParamStore<T>& store, const std::string& name, int in_src, int in_dst, int heads, int head_dim,
                        Rng& rng, double negative_slope)
    : src_(store, name + ".src", in_src, heads * head_dim, rng, false),
      dst_(store, name + ".dst", in_dst, heads * head_dim, rng, false),
      heads_(heads),
      slope_(static_cast<T>(negative_slope)) {
    if (heads < 1 || head_dim < 1) throw std::invalid_argument("GATv2Conv '" + name + "': heads and head_dim must be positive");
    const int KF = heads * head_dim;
    a_ = &store.add(name + ".a", xavier_normal<T>(1, KF, KF, head_dim, rng, std::sqrt(2.0)));
    bias_ = &store.add(name + ".b", Mat<T>::Zero(1, KF));
}

template <class T>
Var<T> GATv2Conv<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g, int r, const Var<T>& h_src,
                             const Var<T>& h_dst) const {
    const Var<T> ws = src_.forward(tape, h_src);  // (N_s, KF)
    const Var<T> wd = dst_.forward(tape, h_dst);  // (N_d, KF)
    if (ws.cols() % heads_ != 0 || wd.rows() != g.num_dst_nodes(g.relation(r).dst_type))
        throw std::invalid_argument("GATv2Conv: the inputs do not match relation " + g.schema().edge_type_str(r));
    // per edge: <a^k, leaky_relu(ws[u]^k + wd[j]^k)>, then softmax over each destination's edges,
    // one fused op in the internal edge order (the tests hold it to the equation edge by edge)
    const Var<T> alpha = graph::sorted::gatv2_attention(g, r, ws, wd, tape.param(*a_), heads_, slope_);  // (E, K)
    return add(graph::sorted::u_mul_e_sum<T>(g, {r}, {ws}, {alpha}), tape.param(*bias_));
}

// ---------------------------------------------------------------- HeteroConv
template <class T>
HeteroConv<T>::HeteroConv(std::shared_ptr<const graph::Schema> schema, Aggregate how)
    : schema_(std::move(schema)), how_(how) {
    if (!schema_) throw std::invalid_argument("HeteroConv: no schema");
    schema_->freeze();
    layers_.resize(static_cast<size_t>(schema_->num_edge_types()));
    skipped_.assign(static_cast<size_t>(schema_->num_edge_types()), 0);
}

template <class T>
void HeteroConv<T>::add(const std::string& src, const std::string& relation, const std::string& dst,
                        std::shared_ptr<const RelationLayer<T>> layer) {
    const int r = schema_->edge_type(src, relation, dst);  // throws naming the known ones
    if (!layer) throw std::invalid_argument("HeteroConv: no layer given for " + schema_->edge_type_str(r));
    if (layers_[size_t(r)]) throw std::invalid_argument("HeteroConv: " + schema_->edge_type_str(r) + " has a layer already");
    if (skipped_[size_t(r)]) throw std::invalid_argument("HeteroConv: " + schema_->edge_type_str(r) + " was skipped; it cannot also have a layer");
    layers_[size_t(r)] = std::move(layer);
}

template <class T>
void HeteroConv<T>::skip(const std::string& src, const std::string& relation, const std::string& dst) {
    const int r = schema_->edge_type(src, relation, dst);  // throws naming the known ones
    if (layers_[size_t(r)]) throw std::invalid_argument("HeteroConv: " + schema_->edge_type_str(r) + " has a layer; it cannot also be skipped");
    skipped_[size_t(r)] = 1;
}

template <class T>
Var<T> RelationLayer<T>::forward_with_edges(Tape<T>&, const graph::HeteroGraph& g, int r, const Var<T>&, const Var<T>&,
                                            const Var<T>&) const {
    throw std::invalid_argument("relation layer of " + g.schema().edge_type_str(r) + ": it reads no edge features");
}

template <class T>
graph::NodeData<T> HeteroConv<T>::forward(Tape<T>& tape, const graph::HeteroGraph& g, const graph::NodeData<T>& h,
                                          const EdgeFeatures<T>& e) const {
    graph::require_schema(g, schema_, "HeteroConv");
    const graph::Schema& s = g.schema();
    for (const auto& [r, v] : e) {
        if (r < 0 || r >= s.num_edge_types())
            throw std::invalid_argument("HeteroConv: edge features given for edge type id " + std::to_string(r) +
                                        ", outside [0, " + std::to_string(s.num_edge_types()) + ")");
        const RelationLayer<T>* layer = layers_[size_t(r)].get();
        if (!layer || layer->edge_dim() == 0)
            throw std::invalid_argument("HeteroConv: edge features given for " + s.edge_type_str(r) + ", whose " +
                                        (layer ? "layer reads none" : "relation has no layer"));
        if (!v.valid() || v.rows() != g.num_edges(r) || v.cols() != layer->edge_dim())
            throw std::invalid_argument("HeteroConv: the edge features of " + s.edge_type_str(r) + " are " +
                                        (v.valid() ? shape_str(v.value()) : "missing") + ", need " +
                                        shape_str(g.num_edges(r), layer->edge_dim()) + " (one row per edge, as given)");
    }
    for (int r = 0; r < s.num_edge_types(); ++r)
        if (layers_[size_t(r)] && layers_[size_t(r)]->edge_dim() > 0 && !e.count(r))
            throw std::invalid_argument("HeteroConv: the layer of " + s.edge_type_str(r) + " reads " +
                                        std::to_string(layers_[size_t(r)]->edge_dim()) + " edge features per edge; none given");
    for (int r = 0; r < s.num_edge_types(); ++r) {
        if (layers_[size_t(r)] || skipped_[size_t(r)]) continue;
        const int dst = s.edge_type(r).dst;
        bool reached = false;  // does another relation with a layer reach the destination type?
        for (int q : s.edge_types_into(dst)) reached = reached || layers_[size_t(q)];
        throw std::invalid_argument("HeteroConv: " + s.edge_type_str(r) + " has no layer" +
                                    (reached ? "" : " (and no other relation into '" + s.node_type_name(dst) +
                                                        "' has one: it would be missing from the output)") +
                                    "; add() a layer for it, or skip() it to leave it out on purpose");
    }
    const std::vector<Var<T>> x = graph::by_type(g, h, "HeteroConv");
    graph::NodeData<T> out;
    for (int t = 0; t < s.num_node_types(); ++t) {
        std::vector<Var<T>> parts;
        Var<T> x_dst;  // the destinations' rows (in a block, the leading rows of the type's input)
        for (int r : s.edge_types_into(t)) {
            if (!layers_[size_t(r)]) continue;
            const graph::EdgeType& et = s.edge_type(r);
            for (int end : {et.src, et.dst})
                if (!x[size_t(end)].valid())
                    throw std::invalid_argument("HeteroConv: " + s.edge_type_str(r) + " needs the input of node type '" +
                                                s.node_type_name(end) + "'");
            if (!x_dst.valid()) x_dst = slice_rows(x[size_t(t)], 0, g.num_dst_nodes(t));
            const RelationLayer<T>& layer = *layers_[size_t(r)];
            parts.push_back(layer.edge_dim() > 0 ? layer.forward_with_edges(tape, g, r, x[size_t(et.src)], x_dst, e.at(r))
                                                 : layer.forward(tape, g, r, x[size_t(et.src)], x_dst));
            if (parts.back().cols() != parts[0].cols())
                throw std::invalid_argument("HeteroConv: the relations into '" + s.node_type_name(t) +
                                            "' give different widths (" + std::to_string(parts[0].cols()) + " and " +
                                            std::to_string(parts.back().cols()) + ")");
        }
        if (parts.empty()) continue;
        Var<T> z = parts.size() == 1 ? parts[0] : how_ == Aggregate::max ? max_n(parts) : add_n(parts);
        if (how_ == Aggregate::mean && parts.size() > 1) z = scale(z, T(1) / T(parts.size()));
        out[s.node_type_name(t)] = z;
    }
    return out;
}

template class SAGEConv<float>;
template class SAGEConv<double>;
template class GCNConv<float>;
template class GCNConv<double>;
template class GINConv<float>;
template class GINConv<double>;
template class RelationLayer<float>;
template class RelationLayer<double>;
template class GINEConv<float>;
template class GINEConv<double>;
template class GATConv<float>;
template class GATConv<double>;
template class GATv2Conv<float>;
template class GATv2Conv<double>;
template class HeteroConv<float>;
template class HeteroConv<double>;

}  // namespace hn::layers
