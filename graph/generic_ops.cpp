// graph/generic_ops.cpp — gsddmm / gspmm: one edge kernel, one reduction kernel, and
// the backward passes built from them (see generic_ops.h).
#include "graph/generic_ops.h"

#include "autograd/ops.h"
#include "autograd/op_kit.h"
#include "parallel/threads.h"
#include "graph/message_passing.h"
#include "graph/relation_ops.h"

#include <algorithm>
#include <limits>
#include <string>

namespace hn::graph {
using hn::kit::fail;
using internal::check_rel;
using internal::to_given;
using internal::to_internal;

const char* to_string(EdgeOp op) {
    switch (op) {
        case EdgeOp::add: return "add";
        case EdgeOp::sub: return "sub";
        case EdgeOp::mul: return "mul";
        case EdgeOp::div: return "div";
        case EdgeOp::dot: return "dot";
    }
    return "?";
}
const char* to_string(Message m) {
    switch (m) {
        case Message::copy_u: return "copy_u";
        case Message::copy_e: return "copy_e";
        case Message::u_mul_e: return "u_mul_e";
        case Message::u_add_e: return "u_add_e";
    }
    return "?";
}
const char* to_string(Reduce r) {
    switch (r) {
        case Reduce::sum: return "sum";
        case Reduce::mean: return "mean";
        case Reduce::max: return "max";
        case Reduce::min: return "min";
    }
    return "?";
}

namespace {

// A relation seen from one side: for each center c (a destination, or a source) its edges
// p in [ptr[c], ptr[c+1]), the node across each (other[p]) and its internal edge id
// (eid[p]; none: p itself, the destination side's order).
struct Side {
    const std::vector<int>* ptr;
    const std::vector<int>* other;
    const std::vector<int>* eid;
    int centers() const { return int(ptr->size()) - 1; }
    int edge(int p) const { return eid ? (*eid)[size_t(p)] : p; }
};
Side into_destinations(const Relation& rel) { return {&rel.in_ptr, &rel.src, nullptr}; }
Side out_of_sources(const Relation& rel) { return {&rel.out_ptr, &rel.out_dst, &rel.out_eid}; }

bool uses_x(Message m) { return m != Message::copy_e; }
bool uses_e(Message m) { return m != Message::copy_u; }

// One edge's message into y (sum) or against y (max / min), as a fixed loop per message kind
// and broadcast, so each compiles to a plain vector loop.
template <Message M, bool kBcast, class T>
inline void add_message(T* __restrict y, const T* __restrict x, const T* __restrict e, Eigen::Index F) {
    if constexpr (M == Message::copy_u) {
        for (Eigen::Index f = 0; f < F; ++f) y[f] += x[f];
    } else if constexpr (M == Message::copy_e) {
        for (Eigen::Index f = 0; f < F; ++f) y[f] += e[kBcast ? 0 : f];
    } else if constexpr (M == Message::u_mul_e) {
        for (Eigen::Index f = 0; f < F; ++f) y[f] += x[f] * e[kBcast ? 0 : f];
    } else {
        for (Eigen::Index f = 0; f < F; ++f) y[f] += x[f] + e[kBcast ? 0 : f];
    }
}

template <Message M, bool kBcast, class T>
inline T message_at(const T* x, const T* e, Eigen::Index f) {
    if constexpr (M == Message::copy_u) return x[f];
    else if constexpr (M == Message::copy_e) return e[kBcast ? 0 : f];
    else if constexpr (M == Message::u_mul_e) return x[f] * e[kBcast ? 0 : f];
    else return x[f] + e[kBcast ? 0 : f];
}

// The reduction kernel: out[c] = reduce over c's edges p of msg(X[other p], E[edge p]).
// E has F columns or 1 (kBcast). arg (max / min): per (c, f) the winning p, -1 if none.
// kF > 0: the width F as a constant (a fully unrolled vector loop per edge), for the common
// widths of copy_u sums and means (R-GCN's and SAGE's aggregations).
template <Message M, Reduce R, bool kBcast, int kF = 0, class T>
void reduce_side_as(const Side& s, const Mat<T>* X, const Mat<T>* E, Eigen::Index F_, Mat<T>& out, std::vector<int>* arg) {
    constexpr bool kX = M != Message::copy_e, kE = M != Message::copy_u;
    constexpr bool kSum = R == Reduce::sum || R == Reduce::mean;
    if constexpr (kF == 0 && M == Message::copy_u && kSum) {
        switch (F_) {  // dispatched once per call
            case 8: return reduce_side_as<M, R, kBcast, 8>(s, X, E, F_, out, arg);
            case 16: return reduce_side_as<M, R, kBcast, 16>(s, X, E, F_, out, arg);
            case 32: return reduce_side_as<M, R, kBcast, 32>(s, X, E, F_, out, arg);
            case 64: return reduce_side_as<M, R, kBcast, 64>(s, X, E, F_, out, arg);
            default: break;
        }
    }
    const Eigen::Index F = kF > 0 ? kF : F_;
    const int C = s.centers();
    if constexpr (kSum) out.resize(C, F);  // each row zeroed by the thread that sums into it
    else out.setZero(C, F);
    if constexpr (R == Reduce::max || R == Reduce::min) arg->assign(size_t(C) * size_t(F), -1);
    const bool far = kX && double(X->size()) * sizeof(T) > double(1 << 20);  // beyond the L2 cache
    const int n_other = int(s.other->size());
    hn::parallel_for_dynamic(C, long(s.other->size()) * F, [&](int c) {
        T* y = out.row(c).data();
        if constexpr (kSum) std::fill(y, y + F, T(0));
        const int lo = (*s.ptr)[size_t(c)], hi = (*s.ptr)[size_t(c) + 1];
        for (int p = lo; p < hi; ++p) {
            if constexpr (kX)  // rows of a big table are random reads: ask for the one 12 entries ahead
                if (far && p + 12 < n_other) {
                    const char* ahead = reinterpret_cast<const char*>(X->row((*s.other)[size_t(p + 12)]).data());
                    for (Eigen::Index b = 0; b < F * Eigen::Index(sizeof(T)); b += 64) __builtin_prefetch(ahead + b);
                }
            const T* x = kX ? X->row((*s.other)[size_t(p)]).data() : nullptr;
            const T* e = kE ? E->row(s.edge(p)).data() : nullptr;
            if constexpr (R == Reduce::sum || R == Reduce::mean) {
                add_message<M, kBcast>(y, x, e, F);
            } else {
                int* a = arg->data() + size_t(c) * size_t(F);
                for (Eigen::Index f = 0; f < F; ++f) {
                    const T m = message_at<M, kBcast>(x, e, f);
                    if (a[f] < 0 || (R == Reduce::max ? m > y[f] : m < y[f])) y[f] = m, a[f] = p;
                }
            }
        }
        if constexpr (R == Reduce::mean)
            if (hi > lo) {
                const T deg = T(hi - lo);
                for (Eigen::Index f = 0; f < F; ++f) y[f] /= deg;
            }
    });
}

template <Message M, bool kBcast, class T>
void reduce_side_msg(const Side& s, Reduce red, const Mat<T>* X, const Mat<T>* E, Eigen::Index F, Mat<T>& out,
                     std::vector<int>* arg) {
    switch (red) {
        case Reduce::sum: return reduce_side_as<M, Reduce::sum, kBcast>(s, X, E, F, out, arg);
        case Reduce::mean: return reduce_side_as<M, Reduce::mean, kBcast>(s, X, E, F, out, arg);
        case Reduce::max: return reduce_side_as<M, Reduce::max, kBcast>(s, X, E, F, out, arg);
        case Reduce::min: return reduce_side_as<M, Reduce::min, kBcast>(s, X, E, F, out, arg);
    }
}

template <class T>
void reduce_side(const Side& s, Message msg, Reduce red, const Mat<T>* X, const Mat<T>* E, Eigen::Index F, Mat<T>& out,
                 std::vector<int>* arg) {
    const bool bcast = E && E->cols() == 1 && F > 1;
    switch (msg) {
        case Message::copy_u: return reduce_side_msg<Message::copy_u, false>(s, red, X, E, F, out, arg);
        case Message::copy_e:
            return bcast ? reduce_side_msg<Message::copy_e, true>(s, red, X, E, F, out, arg)
                         : reduce_side_msg<Message::copy_e, false>(s, red, X, E, F, out, arg);
        case Message::u_mul_e:
            return bcast ? reduce_side_msg<Message::u_mul_e, true>(s, red, X, E, F, out, arg)
                         : reduce_side_msg<Message::u_mul_e, false>(s, red, X, E, F, out, arg);
        case Message::u_add_e:
            return bcast ? reduce_side_msg<Message::u_add_e, true>(s, red, X, E, F, out, arg)
                         : reduce_side_msg<Message::u_add_e, false>(s, red, X, E, F, out, arg);
    }
}

// The edge kernel, in the internal order: out[e] = X[src e] op R[e], where R's row of edge e is
// Y[dst e] (on_edges false) or E[e] (true); dot sums over the columns into (E_r, 1).
template <class T>
void edge_side(const Relation& rel, EdgeOp op, const Mat<T>& X, const Mat<T>& R, bool on_edges, Mat<T>& out) {
    const int Ecount = rel.num_edges();
    const Eigen::Index F = X.cols();
    out.resize(Ecount, op == EdgeOp::dot ? 1 : F);
    hn::parallel_for(Ecount, long(Ecount) * F, [&](int e) {
        const T* x = X.row(rel.src[size_t(e)]).data();
        const T* y = R.row(on_edges ? e : rel.dst[size_t(e)]).data();
        T* o = out.row(e).data();
        switch (op) {
            case EdgeOp::add: for (Eigen::Index f = 0; f < F; ++f) o[f] = x[f] + y[f]; break;
            case EdgeOp::sub: for (Eigen::Index f = 0; f < F; ++f) o[f] = x[f] - y[f]; break;
            case EdgeOp::mul: for (Eigen::Index f = 0; f < F; ++f) o[f] = x[f] * y[f]; break;
            case EdgeOp::div: for (Eigen::Index f = 0; f < F; ++f) o[f] = x[f] / y[f]; break;
            case EdgeOp::dot: {
                T s = 0;
                for (Eigen::Index f = 0; f < F; ++f) s += x[f] * y[f];
                o[0] = s;
                break;
            }
        }
    });
}


template <class T>
void check_shape(const std::string& op, const Var<T>& v, Eigen::Index rows, Eigen::Index cols, const std::string& what) {
    if (!v.valid()) fail(op.c_str(), what + " is missing (an empty Var)");
    if (v.rows() != rows || (cols >= 0 && v.cols() != cols))
        fail(op.c_str(), what + " is " + shape_str(v.value()) + " but needs " + std::to_string(rows) + " rows" +
                             (cols >= 0 ? " and " + std::to_string(cols) + " columns" : ""));
}


struct EdgeOpState {
    HeteroGraph graph;
    int rel = -1;
    EdgeOp op = EdgeOp::add;
    bool on_edges = false;
};

// d/dX and d/dR of out[e] = X[src e] op R(e), per edge: (E_r, F) each.
template <class T>
void edge_partials(const Relation& rel, EdgeOp op, const Mat<T>& X, const Mat<T>& R, bool on_edges, const Mat<T>& G,
                   Mat<T>* dX, Mat<T>* dR) {
    const int Ecount = rel.num_edges();
    const Eigen::Index F = X.cols();
    if (dX) dX->resize(Ecount, F);
    if (dR) dR->resize(Ecount, F);
    hn::parallel_for(Ecount, long(Ecount) * F, [&](int e) {
        const T* x = X.row(rel.src[size_t(e)]).data();
        const T* y = R.row(on_edges ? e : rel.dst[size_t(e)]).data();
        const T* g = G.row(e).data();
        for (Eigen::Index f = 0; f < F; ++f) {
            const T gf = op == EdgeOp::dot ? g[0] : g[f];
            T ax = 0, ar = 0;
            switch (op) {
                case EdgeOp::add: ax = gf, ar = gf; break;
                case EdgeOp::sub: ax = gf, ar = -gf; break;
                case EdgeOp::mul: case EdgeOp::dot: ax = gf * y[f], ar = gf * x[f]; break;
                case EdgeOp::div: ax = gf / y[f], ar = -gf * x[f] / (y[f] * y[f]); break;
            }
            if (dX) (*dX)(e, f) = ax;
            if (dR) (*dR)(e, f) = ar;
        }
    });
}

template <class T>
Var<T> edge_op(const char* name, const HeteroGraph& g, int r, EdgeOp op, const Var<T>& X, const Var<T>& R, bool on_edges) {
    const std::string opn = std::string(name) + "(" + to_string(op) + ")";
    check_rel(opn.c_str(), g, r);
    const Relation& rel = g.relation(r);
    const std::string rs = g.schema().edge_type_str(r);
    check_shape(opn, X, g.num_nodes(rel.src_type), -1, "X (source features of " + rs + ")");
    check_shape(opn, R, on_edges ? rel.num_edges() : g.num_dst_nodes(rel.dst_type), X.cols(),
                on_edges ? "E (edge features of " + rs + ")" : "Y (destination features of " + rs + ")");
    X.tape().check_owned(R, opn.c_str());
    const Var<T> Ri = on_edges ? to_internal(rel, R) : R;
    Tape<T>& t = X.tape();
    Var<T> out = t.push(name, [](Tape<T>& t, Node<T>& n) {
        const EdgeOpState& st = n.template saved<EdgeOpState>();
        const Relation& rel = st.graph.relation(st.rel);
        const Mat<T>& X = t.value(n.in[0]);
        const Mat<T>& R = t.value(n.in[1]);
        const bool gx = t.needs_grad(n.in[0]), gr = t.needs_grad(n.in[1]);
        Mat<T> sum;
        const bool additive = st.op == EdgeOp::add || st.op == EdgeOp::sub;
        if ((!st.on_edges && st.op != EdgeOp::div) || (st.on_edges && additive)) {
            // each side's partials straight from the gradient, none materialised: d X[u] = sum
            // over u's out-edges of g[e] (add, sub) or g[e] * Y[dst e] (mul, dot: g one column,
            // broadcast); d Y[j] likewise over j's in-edges, with X[src e]; d E[e] = g[e]; -g for sub
            const Message m = additive ? Message::copy_e : Message::u_mul_e;
            const Eigen::Index F = X.cols();
            if (gx) {
                reduce_side<T>(out_of_sources(rel), m, Reduce::sum, &R, &n.grad, F, sum, nullptr);
                t.accumulate(n.in[0], sum);
            }
            if (gr && st.on_edges) {
                if (st.op == EdgeOp::sub) t.accumulate(n.in[1], (-n.grad).eval());
                else t.accumulate(n.in[1], n.grad);
            } else if (gr) {
                reduce_side<T>(into_destinations(rel), m, Reduce::sum, &X, &n.grad, F, sum, nullptr);
                if (st.op == EdgeOp::sub) sum = -sum;
                t.accumulate(n.in[1], sum);
            }
            return;
        }
        Mat<T> px, pr;
        edge_partials(rel, st.op, X, R, st.on_edges, n.grad, gx ? &px : nullptr, gr ? &pr : nullptr);
        // to the sources: each sums its outgoing edges' partials (the reversed relation)
        if (gx) {
            reduce_side<T>(out_of_sources(rel), Message::copy_e, Reduce::sum, nullptr, &px, px.cols(), sum, nullptr);
            t.accumulate(n.in[0], sum);
        }
        if (gr && st.on_edges) t.accumulate(n.in[1], pr);
        if (gr && !st.on_edges) {  // to the destinations: each sums its incoming edges' partials
            reduce_side<T>(into_destinations(rel), Message::copy_e, Reduce::sum, nullptr, &pr, pr.cols(), sum, nullptr);
            t.accumulate(n.in[1], sum);
        }
    }, {X, Ri});
    Node<T>& n = t.node(out.id());
    n.template save<EdgeOpState>() = {g, r, op, on_edges};
    edge_side(rel, op, X.value(), Ri.value(), on_edges, n.value);
    return to_given(rel, out);
}

struct SpmmState {
    HeteroGraph graph;
    int rel = -1;
    Message msg = Message::copy_u;
    Reduce red = Reduce::sum;
    std::vector<int> arg;  // max / min: (N_dst * F) the winning edge position, -1 if none
};

}  // namespace

template <class T>
Var<T> u_op_v(const HeteroGraph& g, int r, EdgeOp op, const Var<T>& X, const Var<T>& Y) {
    return edge_op("u_op_v", g, r, op, X, Y, false);
}

template <class T>
Var<T> u_op_e(const HeteroGraph& g, int r, EdgeOp op, const Var<T>& X, const Var<T>& E) {
    return edge_op("u_op_e", g, r, op, X, E, true);
}

template <class T>
Var<T> gspmm(const HeteroGraph& g, int r, Message msg, Reduce red, const Var<T>& X, const Var<T>& E) {
    const std::string opn = std::string("gspmm(") + to_string(msg) + ", " + to_string(red) + ")";
    return internal::gspmm(opn.c_str(), g, r, msg, red, X, E);
}

template <class T>
Var<T> internal::gspmm(const char* op, const HeteroGraph& g, int r, Message msg, Reduce red, const Var<T>& X,
                     const Var<T>& E) {
    const std::string opn = op;  // check_shape's and the messages' form
    check_rel(op, g, r);
    const Relation& rel = g.relation(r);
    const std::string rs = g.schema().edge_type_str(r);
    if (uses_x(msg)) check_shape(opn, X, g.num_nodes(rel.src_type), -1, "X (source features of " + rs + ")");
    if (uses_e(msg)) check_shape(opn, E, rel.num_edges(), -1, "E (edge features of " + rs + ")");
    const Eigen::Index F = uses_x(msg) ? X.cols() : E.cols();
    if (uses_x(msg) && uses_e(msg) && E.cols() != F && E.cols() != 1)
        fail(opn.c_str(), "E (edge features of " + rs + ") is " + shape_str(E.value()) + ": needs " +
                              std::to_string(F) + " columns (X's) or 1 (one weight per edge)");
    if (uses_x(msg) && uses_e(msg)) X.tape().check_owned(E, opn.c_str());
    Tape<T>& t = uses_x(msg) ? X.tape() : E.tape();
    // inputs: X (or a placeholder), E internal (or a placeholder); the placeholder gets no gradient
    const Var<T> Xi = uses_x(msg) ? X : t.constant(Mat<T>::Zero(0, 0));
    const Var<T> Ei = uses_e(msg) ? to_internal(rel, E) : t.constant(Mat<T>::Zero(0, 0));
    Var<T> out = t.push("gspmm", [](Tape<T>& t, Node<T>& n) {
        const SpmmState& st = n.template saved<SpmmState>();
        const Relation& rel = st.graph.relation(st.rel);
        const bool gx = t.needs_grad(n.in[0]), ge = t.needs_grad(n.in[1]);
        const Mat<T>& X = t.value(n.in[0]);
        const Mat<T>& E = t.value(n.in[1]);
        const Eigen::Index F = n.grad.cols();
        if (st.red == Reduce::max || st.red == Reduce::min) {  // to the winning edge of each entry
            Mat<T>& dX = gx ? t.grad_of(n.in[0]) : n.grad;  // (n.grad: unused)
            Mat<T>& dE = ge ? t.grad_of(n.in[1]) : n.grad;
            const bool bcast = E.cols() == 1 && F > 1;
            for (Eigen::Index v = 0; v < n.grad.rows(); ++v)
                for (Eigen::Index f = 0; f < F; ++f) {
                    const int p = st.arg[size_t(v * F + f)];
                    if (p < 0) continue;
                    const int u = rel.src[size_t(p)];
                    const Eigen::Index ef = bcast ? 0 : f;
                    const T g = n.grad(v, f);
                    if (gx) dX(u, f) += st.msg == Message::u_mul_e ? g * E(p, ef) : g;
                    if (ge) dE(p, ef) += st.msg == Message::u_mul_e ? g * X(u, f) : g;
                }
            return;
        }
        Mat<T> scaled;  // mean: each destination's gradient over its degree (sum: the gradient itself)
        if (st.red == Reduce::mean) {
            scaled = n.grad;
            for (Eigen::Index v = 0; v < scaled.rows(); ++v)
                if (rel.in_degree(int(v)) > 0) scaled.row(v) /= T(rel.in_degree(int(v)));
        }
        const Mat<T>& G = st.red == Reduce::mean ? scaled : n.grad;
        Mat<T> d;
        if (gx) {  // the forward kernel on the reversed relation
            const Message back = st.msg == Message::u_mul_e ? Message::u_mul_e : Message::copy_u;
            reduce_side<T>(out_of_sources(rel), back, Reduce::sum, &G, &E, F, d, nullptr);
            t.accumulate(n.in[0], d);
        }
        if (ge) {  // an edge op of the destination gradient (with the sources, for u_mul_e)
            d.resize(rel.num_edges(), E.cols());
            hn::parallel_for(rel.num_edges(), long(rel.num_edges()) * F, [&](int e) {
                const int v = rel.dst[size_t(e)];
                if (E.cols() == F) {
                    if (st.msg == Message::u_mul_e) d.row(e) = G.row(v).cwiseProduct(X.row(rel.src[size_t(e)]));
                    else d.row(e) = G.row(v);
                } else {
                    d(e, 0) = st.msg == Message::u_mul_e ? G.row(v).dot(X.row(rel.src[size_t(e)])) : G.row(v).sum();
                }
            });
            t.accumulate(n.in[1], d);
        }
    }, {Xi, Ei});
    Node<T>& n = t.node(out.id());
    SpmmState& st = n.template save<SpmmState>();
    st.graph = g;
    st.rel = r;
    st.msg = msg;
    st.red = red;
    const bool arg = red == Reduce::max || red == Reduce::min;
    reduce_side<T>(into_destinations(rel), msg, red, uses_x(msg) ? &Xi.value() : nullptr,
                   uses_e(msg) ? &Ei.value() : nullptr, F, n.value, arg ? &st.arg : nullptr);
    if (!arg) st.arg.clear();
    return out;
}

// ---------------------------------------------------------------- softmax over groups of edges
namespace {

// Groups of rows of one score tensor: group c holds rows row[p] for p in [ptr[c], ptr[c+1]).
struct SoftmaxState {
    std::vector<int> ptr, row;
};

template <class T>
Var<T> grouped_softmax(const char* op, std::vector<int> ptr, std::vector<int> row, const Var<T>& scores) {
    Tape<T>& t = scores.tape();
    Var<T> out = t.push(op, [](Tape<T>& t, Node<T>& n) {
        // per group and column: ds[e] = a[e] (g[e] - sum over the group of g a)
        const SoftmaxState& st = n.template saved<SoftmaxState>();
        Mat<T>& D = t.grad_of(n.in[0]);
        const Mat<T>& A = n.value;
        const int C = int(st.ptr.size()) - 1;
        hn::parallel_for(C, long(A.size()), [&](int c) {
            const int lo = st.ptr[size_t(c)], hi = st.ptr[size_t(c) + 1];
            for (Eigen::Index k = 0; k < A.cols(); ++k) {
                T s = 0;
                for (int p = lo; p < hi; ++p) s += n.grad(st.row[size_t(p)], k) * A(st.row[size_t(p)], k);
                for (int p = lo; p < hi; ++p) {
                    const int e = st.row[size_t(p)];
                    D(e, k) += A(e, k) * (n.grad(e, k) - s);
                }
            }
        });
    }, {scores});
    Node<T>& n = t.node(out.id());
    SoftmaxState& st = n.template save<SoftmaxState>();
    st.ptr = std::move(ptr);
    st.row = std::move(row);
    const Mat<T>& S = scores.value();
    n.value.setZero(S.rows(), S.cols());
    const int C = int(st.ptr.size()) - 1;
    hn::parallel_for(C, long(S.size()), [&](int c) {
        const int lo = st.ptr[size_t(c)], hi = st.ptr[size_t(c) + 1];
        for (Eigen::Index k = 0; k < S.cols(); ++k) {
            T m = -std::numeric_limits<T>::infinity();
            for (int p = lo; p < hi; ++p) m = std::max(m, S(st.row[size_t(p)], k));
            T sum = 0;
            for (int p = lo; p < hi; ++p) {
                const int e = st.row[size_t(p)];
                n.value(e, k) = std::exp(S(e, k) - m);
                sum += n.value(e, k);
            }
            for (int p = lo; p < hi; ++p) n.value(st.row[size_t(p)], k) /= sum;
        }
    });
    return out;
}

}  // namespace

template <class T>
Var<T> edge_softmax(const HeteroGraph& g, int r, const Var<T>& scores, GroupBy by) {
    const char* op = by == GroupBy::destination ? "edge_softmax" : "edge_softmax(by source)";
    check_rel(op, g, r);
    const Relation& rel = g.relation(r);
    check_shape(op, scores, rel.num_edges(), -1, "scores of " + g.schema().edge_type_str(r));
    // by destination: the fused kernel over the CSR by destination (message_passing.cpp)
    if (by == GroupBy::destination) return to_given(rel, sorted::edge_softmax(g, r, to_internal(rel, scores)));
    return to_given(rel, grouped_softmax(op, rel.out_ptr, rel.out_eid, to_internal(rel, scores)));
}

// gspmm's copy_u message under the names DGL gives it.
template <class T>
Var<T> copy_u_sum(const HeteroGraph& g, int r, const Var<T>& X) {
    return internal::gspmm("copy_u_sum", g, r, Message::copy_u, Reduce::sum, X, Var<T>());
}
template <class T>
Var<T> copy_u_mean(const HeteroGraph& g, int r, const Var<T>& X) {
    return internal::gspmm("copy_u_mean", g, r, Message::copy_u, Reduce::mean, X, Var<T>());
}
template <class T>
Var<T> copy_u_max(const HeteroGraph& g, int r, const Var<T>& X) {
    return internal::gspmm("copy_u_max", g, r, Message::copy_u, Reduce::max, X, Var<T>());
}

template <class T>
std::vector<Var<T>> edge_softmax(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& scores) {
    const char* op = "edge_softmax(across relations)";
    g.require_built(op);
    if (rels.empty() || rels.size() != scores.size())
        fail(op, "needs one score tensor per relation and at least one relation (got " + std::to_string(rels.size()) +
                     " relations, " + std::to_string(scores.size()) + " score tensors)");
    check_rel(op, g, rels[0]);
    const int type = g.schema().edge_type(rels[0]).dst;
    const std::vector<int>& into = g.schema().edge_types_into(type);
    // each relation's slot in the index of edges into the type, and its rows' offset in the concatenation
    std::vector<int> offset_of_slot(into.size(), -1);
    std::vector<Var<T>> internal;
    int offset = 0;
    for (size_t i = 0; i < rels.size(); ++i) {
        check_rel(op, g, rels[i]);
        const Relation& rel = g.relation(rels[i]);
        const auto it = std::find(into.begin(), into.end(), rels[i]);
        if (it == into.end())
            fail(op, "relation " + g.schema().edge_type_str(rels[i]) + " does not end at the node type of " +
                         g.schema().edge_type_str(rels[0]));
        const size_t slot = size_t(it - into.begin());
        if (offset_of_slot[slot] >= 0) fail(op, "relation " + g.schema().edge_type_str(rels[i]) + " is given twice");
        check_shape(op, scores[i], rel.num_edges(), scores[0].cols(), "scores of " + g.schema().edge_type_str(rels[i]));
        offset_of_slot[slot] = offset;
        offset += rel.num_edges();
        internal.push_back(to_internal(rel, scores[i]));
    }
    const DstIndex& idx = g.into(type);
    // the groups: every destination's edges over the given relations (the others are left out)
    std::vector<int> row, ptr(1, 0);
    for (size_t c = 0; c + 1 < idx.ptr.size(); ++c) {
        for (int p = idx.ptr[c]; p < idx.ptr[c + 1]; ++p) {
            const int off = offset_of_slot[size_t(idx.slot[size_t(p)])];
            if (off >= 0) row.push_back(off + idx.eid[size_t(p)]);
        }
        ptr.push_back(int(row.size()));
    }
    Var<T> all = grouped_softmax(op, std::move(ptr), std::move(row), concat_rows(internal));
    std::vector<Var<T>> out;
    offset = 0;
    for (size_t i = 0; i < rels.size(); ++i) {
        const Relation& rel = g.relation(rels[i]);
        out.push_back(to_given(rel, slice_rows(all, offset, rel.num_edges())));
        offset += rel.num_edges();
    }
    return out;
}

#define HN_GENERIC_OPS(T)                                                                                           \
    template Var<T> u_op_v(const HeteroGraph&, int, EdgeOp, const Var<T>&, const Var<T>&);                          \
    template Var<T> u_op_e(const HeteroGraph&, int, EdgeOp, const Var<T>&, const Var<T>&);                          \
    template Var<T> gspmm(const HeteroGraph&, int, Message, Reduce, const Var<T>&, const Var<T>&);                  \
    template Var<T> internal::gspmm(const char*, const HeteroGraph&, int, Message, Reduce, const Var<T>&, const Var<T>&); \
    template Var<T> edge_softmax(const HeteroGraph&, int, const Var<T>&, GroupBy);                                  \
    template std::vector<Var<T>> edge_softmax(const HeteroGraph&, const std::vector<int>&, const std::vector<Var<T>>&); \
    template Var<T> copy_u_sum(const HeteroGraph&, int, const Var<T>&);                                             \
    template Var<T> copy_u_mean(const HeteroGraph&, int, const Var<T>&);                                            \
    template Var<T> copy_u_max(const HeteroGraph&, int, const Var<T>&);
HN_GENERIC_OPS(float)
HN_GENERIC_OPS(double)

}  // namespace hn::graph
