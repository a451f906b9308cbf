#include "layers/rgcn.h"

#include "autograd/ops.h"
#include "graph/message_passing.h"

#include <cmath>
#include <stdexcept>

namespace hn::layers {
namespace {

// What gathering one element of an edge's message costs against one multiply-add of a
// GEMM, by where the rows it reads live: in cache (the tensor fits in 1 MiB) or beyond it,
// where each row is a random read from memory (on the 2-core EPYC VM, one thread: ~70 G
// multiply-adds/s, ~10 G gathered elements/s in cache, ~3 G from memory).
template <class T>
double edge_cost(double rows, double width) {
    return rows * width * double(sizeof(T)) <= double(1 << 20) ? 6.0 : 20.0;
}

}  // namespace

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
    // affine_sum, and the relations multiplied before the mean (h_u W_r, for one u_mean_sum)
    const size_t nt = static_cast<size_t>(NT);
    std::vector<std::vector<Var<T>>> xs(nt), ws(nt), pre_x(nt);
    std::vector<std::vector<int>> pre_rels(nt);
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
        // mean_e(h_u) W = mean_e(h_u W): the mean first or the product first, whichever costs
        // less. Product first multiplies only the rows of the sources the relation uses (when
        // they are under 3/4 of the type's: on a block, or where few nodes start such an edge),
        // and every such relation into t is summed in one weighted aggregation (below).
        const double E = g.num_edges(r), Ns = g.num_nodes(s), Nd = g.num_dst_nodes(t);
        const graph::UsedSources& used = g.used_sources(r);
        const bool gather = 4L * used.size() < 3L * g.num_nodes(s);
        const double U = gather ? used.size() : Ns;
        const double in = in_[size_t(s)], outw = out_[size_t(t)];
        // mean first: the edges gather rows of h (N_s x in), then a GEMM of N_d rows (merged with
        // the others' into one); product first: the used rows gathered, a GEMM of U rows, and the
        // edges gather rows of its (U x out) result
        const double mean_first = edge_cost<T>(Ns, in) * E * in + Nd * in * outw;
        const double product_first = (gather ? edge_cost<T>(Ns, in) * U * in : 0.0) + U * in * outw + edge_cost<T>(U, outw) * E * outw;
        if (mean_first <= product_first) {
            xs[size_t(t)].push_back(graph::copy_u_mean(g, r, h[size_t(s)]));
            ws[size_t(t)].push_back(W);
        } else {
            pre_rels[size_t(t)].push_back(r);
            pre_x[size_t(t)].push_back(matmul(gather ? gather_rows(h[size_t(s)], used.ids) : h[size_t(s)], W));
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
        Var<T> z;  // the self term and the relations multiplied after their mean
        if (!xs[size_t(t)].empty()) z = affine_sum(xs[size_t(t)], ws[size_t(t)], bias);
        // plus those multiplied before: each edge's message h_u W_r weighted 1 / deg_r(j), in the kernel
        if (!pre_rels[size_t(t)].empty())
            z = graph::sorted::u_mean_sum(g, pre_rels[size_t(t)], pre_x[size_t(t)], z);
        if (!z.valid()) z = tape.constant(Mat<T>::Zero(g.num_dst_nodes(t), out_[size_t(t)]));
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
