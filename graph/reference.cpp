#include "graph/reference.h"

#include "autograd/ops.h"

#include <limits>

namespace hn::graph::reference {
namespace {
// A relation's edge ends in the order its edges were given (the order of
// per-edge tensors at the API), straight from the lists, not via the kernels' helpers.
struct GivenEdges {
    std::vector<int> src, dst;
    explicit GivenEdges(const Relation& rel) : src(rel.src.size()), dst(rel.dst.size()) {
        for (size_t e = 0; e < rel.src.size(); ++e) {
            src[size_t(rel.input_order[e])] = rel.src[e];
            dst[size_t(rel.input_order[e])] = rel.dst[e];
        }
    }
};
}  // namespace

template <class T>
Var<T> u_add_v(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er) {
    const GivenEdges rel(g.relation(r));
    return add(gather_rows(el, rel.src), gather_rows(er, rel.dst));
}

template <class T>
Var<T> edge_softmax(const HeteroGraph& g, int r, const Var<T>& scores) {
    const GivenEdges rel(g.relation(r));
    Tape<T>& t = scores.tape();
    const Mat<T>& S = scores.value();
    const int N = g.num_dst_nodes(g.relation(r).dst_type);
    // a per-destination constant shift (the max) changes neither the softmax nor its gradient
    Mat<T> m = Mat<T>::Constant(N, S.cols(), -std::numeric_limits<T>::infinity());
    for (size_t e = 0; e < rel.dst.size(); ++e)
        m.row(rel.dst[e]) = m.row(rel.dst[e]).cwiseMax(S.row(Eigen::Index(e)));
    m = m.array().isFinite().select(m, T(0));
    Var<T> ex = exp(sub(scores, gather_rows(t.constant(m), rel.dst)));                 // (E, K)
    Var<T> denom = gather_rows(scatter_add_rows(ex, rel.dst, N), rel.dst);             // (E, K)
    return mul(ex, exp(scale(log(denom), T(-1))));                                      // ex / denom
}

template <class T>
Var<T> gat_attention(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er, T slope) {
    return reference::edge_softmax(g, r, leaky_relu(reference::u_add_v(g, r, el, er), slope));
}

template <class T>
Var<T> u_mul_e_sum(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& X,
                   const std::vector<Var<T>>& a) {
    Tape<T>& t = X[0].tape();
    const Eigen::Index K = a[0].cols(), F = X[0].cols() / K;
    Mat<T> expand = Mat<T>::Zero(K, K * F);  // (K, K*F): head k's weight onto its F columns
    for (Eigen::Index k = 0; k < K; ++k) expand.block(k, k * F, 1, F).setOnes();
    Var<T> ex = t.constant(expand);
    std::vector<Var<T>> parts;
    for (size_t i = 0; i < rels.size(); ++i) {
        const GivenEdges rel(g.relation(rels[i]));
        Var<T> msgs = mul(gather_rows(X[i], rel.src), matmul(a[i], ex));  // (E, K*F): materialised
        parts.push_back(scatter_add_rows(msgs, rel.dst, g.num_dst_nodes(g.relation(rels[i]).dst_type)));
    }
    Var<T> total = parts[0];
    for (size_t i = 1; i < parts.size(); ++i) total = add(total, parts[i]);
    return total;
}

template <class T>
Var<T> copy_u_sum(const HeteroGraph& g, int r, const Var<T>& X) {
    const Relation& rel = g.relation(r);
    return scatter_add_rows(gather_rows(X, rel.src), rel.dst, g.num_dst_nodes(rel.dst_type));
}

template <class T>
Var<T> copy_u_mean(const HeteroGraph& g, int r, const Var<T>& X) {
    const Relation& rel = g.relation(r);
    const int N = g.num_dst_nodes(rel.dst_type);
    Mat<T> inv = Mat<T>::Zero(N, 1);
    for (int j = 0; j < N; ++j)
        if (rel.in_degree(j) > 0) inv(j, 0) = T(1) / T(rel.in_degree(j));
    return mul(reference::copy_u_sum(g, r, X), X.tape().constant(inv));
}

template <class T>
Var<T> copy_u_max(const HeteroGraph& g, int r, const Var<T>& X) {
    Tape<T>& t = X.tape();
    struct Argmax {
        std::vector<int> src;  // (N_dst * F): the source that won each output entry, -1 if none
    };
    Var<T> out = t.push("copy_u_max_ref", [](Tape<T>& t, Node<T>& n) {
        const std::vector<int>& am = n.template saved<Argmax>().src;
        Mat<T>& d = t.grad_of(n.in[0]);
        const Eigen::Index F = n.grad.cols();
        for (Eigen::Index j = 0; j < n.grad.rows(); ++j)
            for (Eigen::Index f = 0; f < F; ++f)
                if (am[size_t(j * F + f)] >= 0) d(am[size_t(j * F + f)], f) += n.grad(j, f);
    }, {X});
    const Relation& rel = g.relation(r);
    Node<T>& n = t.node(out.id());
    const Mat<T>& Xv = X.value();
    const int N = g.num_dst_nodes(rel.dst_type);
    const Eigen::Index F = Xv.cols();
    n.value.setZero(N, F);
    std::vector<int>& winner = n.template save<Argmax>().src;
    winner.assign(size_t(N) * size_t(F), -1);
    for (int e = 0; e < rel.num_edges(); ++e) {
        const int j = rel.dst[size_t(e)], u = rel.src[size_t(e)];
        for (Eigen::Index f = 0; f < F; ++f) {
            int& am = winner[size_t(j * F + f)];
            if (am < 0 || Xv(u, f) > n.value(j, f)) {
                n.value(j, f) = Xv(u, f);
                am = u;
            }
        }
    }
    return out;
}

#define HN_INSTANTIATE_REF(T)                                                                                    \
    template Var<T> u_add_v(const HeteroGraph&, int, const Var<T>&, const Var<T>&);                              \
    template Var<T> edge_softmax(const HeteroGraph&, int, const Var<T>&);                                        \
    template Var<T> gat_attention(const HeteroGraph&, int, const Var<T>&, const Var<T>&, T);                    \
    template Var<T> u_mul_e_sum(const HeteroGraph&, const std::vector<int>&, const std::vector<Var<T>>&,         \
                                const std::vector<Var<T>>&);                                                     \
    template Var<T> copy_u_sum(const HeteroGraph&, int, const Var<T>&);                                          \
    template Var<T> copy_u_mean(const HeteroGraph&, int, const Var<T>&);                                         \
    template Var<T> copy_u_max(const HeteroGraph&, int, const Var<T>&);

HN_INSTANTIATE_REF(float)
HN_INSTANTIATE_REF(double)

}  // namespace hn::graph::reference
