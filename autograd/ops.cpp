// autograd/ops.cpp — every op: checks, forward, and its backward beside it.
#include "autograd/ops.h"
#include "autograd/gemm.h"
#include "autograd/op_kit.h"
#include "parallel/threads.h"

#include <cmath>
#include <string>

namespace hn {
using kit::fail;
using kit::value_of;

namespace {


template <class T>
void check_broadcast(const char* op, const Var<T>& a, const Var<T>& b) {
    const Mat<T>& A = a.value();
    const Mat<T>& B = b.value();
    bool rows_ok = B.rows() == A.rows() || B.rows() == 1;
    bool cols_ok = B.cols() == A.cols() || B.cols() == 1;
    if (!rows_ok || !cols_ok)
        fail(op, shape_str(A) + " and " + shape_str(B) +
                     ": the second operand must be (N,F), (1,F), (N,1) or (1,1) for a first of (N,F)");
}

// dst (=|+=) op(A, B) with B broadcast to A's shape (B is (N,F), (1,F),
// (N,1) or (1,1)). Each case is written out so every row stays vectorised;
// Eigen's replicate() would pay a modulo per packet. `op` combines two array
// expressions, or an array expression and a scalar.
template <bool Accumulate, class T, class Op>
void apply_broadcast(Mat<T>& dst, const Mat<T>& A, const Mat<T>& B, Op op) {
    if constexpr (!Accumulate) dst.resize(A.rows(), A.cols());
    auto put = [](auto&& d, auto&& expr) {
        if constexpr (Accumulate) d += expr;
        else d = expr;
    };
    if (B.rows() == A.rows() && B.cols() == A.cols()) {
        put(dst.array(), op(A.array(), B.array()));
    } else if (B.rows() == 1 && B.cols() == A.cols()) {
        for (Eigen::Index r = 0; r < A.rows(); ++r) put(dst.row(r).array(), op(A.row(r).array(), B.row(0).array()));
    } else if (B.cols() == 1 && B.rows() == A.rows()) {
        for (Eigen::Index r = 0; r < A.rows(); ++r) put(dst.row(r).array(), op(A.row(r).array(), B(r, 0)));
    } else {
        put(dst.array(), op(A.array(), B(0, 0)));
    }
}

const auto plus = [](auto x, auto y) { return x + y; };
const auto minus = [](auto x, auto y) { return x - y; };
const auto times = [](auto x, auto y) { return x * y; };

// dst += G summed down to dst's shape (the adjoint of broadcast).
template <class T, class G>
void acc_reduced(Mat<T>& dst, const G& g) {
    if (dst.rows() == g.rows() && dst.cols() == g.cols())
        dst += g;
    else if (dst.rows() == 1 && dst.cols() == g.cols())
        dst += g.colwise().sum();
    else if (dst.cols() == 1 && dst.rows() == g.rows())
        dst += g.rowwise().sum();
    else
        dst(0, 0) += g.sum();
}

// Throws if some idx[e] is outside [0, n); `where` describes n for the message
// (built only on failure, so the hot path allocates nothing).
template <class Where>
void check_indices(const char* op, const std::vector<int>& idx, Eigen::Index n, Where where) {
    for (size_t e = 0; e < idx.size(); ++e)
        if (idx[e] < 0 || idx[e] >= n)
            fail(op, "index " + std::to_string(idx[e]) + " at position " + std::to_string(e) +
                         " is outside [0, " + std::to_string(n) + ") " + where());
}

// The backward of one product y = x w (given dL/dy = g), shared by matmul, affine and each
// term of affine_sum: dx = g w^T, dw = x^T g, for the nodes x and w on the tape.
template <class T>
void product_backward(Tape<T>& t, const Mat<T>& g, int x, int w) {
    bool fresh;
    if (t.needs_grad(x)) {
        Mat<T>& gx = t.grad_slot(x, fresh);
        gemm::nt_with(gx, g, t.value(w), t.nt_operand(w), !fresh);  // a parameter's w^T made once per backward
    }
    if (t.needs_grad(w)) {
        Mat<T>& gw = t.grad_slot(w, fresh);
        gemm::tn(gw, t.value(x), g, !fresh);
    }
}

}  // namespace

// ---------------------------------------------------------------- matmul
template <class T>
Var<T> matmul(const Var<T>& a, const Var<T>& b) {
    Tape<T>& t = a.tape();
    if (a.cols() != b.rows())
        fail("matmul", shape_str(a.value()) + " * " + shape_str(b.value()) + ": inner sizes differ");
    Var<T> out = t.push("matmul", [](Tape<T>& t, Node<T>& n) { product_backward(t, n.grad, n.in[0], n.in[1]); }, {a, b});
    Mat<T>& y = value_of(out);
    y.resize(a.rows(), b.cols());
    gemm::nn(y, a.value(), b.value(), false);
    return out;
}

template <class T>
Var<T> affine(const Var<T>& x, const Var<T>& W, const Var<T>& b) {
    Tape<T>& t = x.tape();
    if (x.cols() != W.rows() || b.rows() != 1 || b.cols() != W.cols())
        fail("affine", shape_str(x.value()) + " * " + shape_str(W.value()) + " + " + shape_str(b.value()) +
                           ": need x (N,K), W (K,M), b (1,M)");
    Var<T> out = t.push("affine", [](Tape<T>& t, Node<T>& n) {
        product_backward(t, n.grad, n.in[0], n.in[1]);
        if (t.needs_grad(n.in[2])) t.accumulate(n.in[2], n.grad.colwise().sum());
    }, {x, W, b});
    Mat<T>& y = value_of(out);
    y.resize(x.rows(), W.cols());
    y.rowwise() = b.value().row(0);                // the bias first: the product then accumulates onto it,
    gemm::nn(y, x.value(), W.value(), true);      // with no zeroing pass and no second pass for the bias
    return out;
}

template <class T>
Var<T> affine_sum(const std::vector<Var<T>>& xs, const std::vector<Var<T>>& Ws, const Var<T>& b) {
    const size_t n = xs.size();
    if (n == 0 || Ws.size() != n)
        fail("affine_sum", std::to_string(n) + " inputs and " + std::to_string(Ws.size()) +
                               " weights: need as many of each, at least one");
    const Eigen::Index N = xs[0].rows(), M = Ws[0].cols();
    for (size_t i = 0; i < n; ++i)
        if (xs[i].rows() != N || xs[i].cols() != Ws[i].rows() || Ws[i].cols() != M)
            fail("affine_sum", "term " + std::to_string(i) + ": " + shape_str(xs[i].value()) + " * " +
                                   shape_str(Ws[i].value()) + ", term 0: " + shape_str(xs[0].value()) + " * " +
                                   shape_str(Ws[0].value()) + ": need every x_i (N,K_i), W_i (K_i,M)");
    if (b.valid() && (b.rows() != 1 || b.cols() != M))
        fail("affine_sum", "bias " + shape_str(b.value()) + ": need (1," + std::to_string(M) + ")");
    std::vector<Var<T>> inputs = xs;  // x_0..x_{n-1}, W_0..W_{n-1}, then b if given
    inputs.insert(inputs.end(), Ws.begin(), Ws.end());
    if (b.valid()) inputs.push_back(b);
    Tape<T>& t = xs[0].tape();
    Var<T> out = t.push_n("affine_sum", [](Tape<T>& t, Node<T>& n) {
        const std::vector<int>& in = n.in_list;
        const size_t terms = in.size() / 2;
        for (size_t i = 0; i < terms; ++i) product_backward(t, n.grad, in[i], in[terms + i]);
        if (in.size() % 2 == 1 && t.needs_grad(in.back())) t.accumulate(in.back(), n.grad.colwise().sum());
    }, inputs);
    Mat<T>& y = value_of(out);
    y.resize(N, M);
    if (b.valid()) y.rowwise() = b.value().row(0);  // then every product accumulates onto it
    for (size_t i = 0; i < n; ++i) gemm::nn(y, xs[i].value(), Ws[i].value(), b.valid() || i > 0);
    return out;
}

// x's non-zeros, found by the forward: row i's column indices are cols[ptr[i] .. ptr[i+1])
struct SparseRows {
    std::vector<int> ptr, cols;
};

template <class T>
Var<T> sparse_affine(const Var<T>& x, const Var<T>& W, const Var<T>& b) {
    Tape<T>& t = x.tape();
    if (x.cols() != W.rows() || b.rows() != 1 || b.cols() != W.cols())
        fail("sparse_affine", shape_str(x.value()) + " * " + shape_str(W.value()) + " + " + shape_str(b.value()) +
                                  ": need x (N,K), W (K,M), b (1,M)");
    Var<T> out = t.push("sparse_affine", [](Tape<T>& t, Node<T>& n) {
        const SparseRows& nz = n.template saved<SparseRows>();
        const Mat<T>& X = t.value(n.in[0]);
        if (t.needs_grad(n.in[0])) t.accumulate(n.in[0], n.grad * t.value(n.in[1]).transpose());
        if (t.needs_grad(n.in[1])) {
            Mat<T>& dW = t.grad_of(n.in[1]);
            const Eigen::Index M = dW.cols();
            for (Eigen::Index i = 0; i < X.rows(); ++i) {
                const T* gi = n.grad.row(i).data();
                for (int p = nz.ptr[size_t(i)]; p < nz.ptr[size_t(i) + 1]; ++p) {
                    const int k = nz.cols[size_t(p)];
                    const T v = X(i, k);
                    T* dk = dW.row(k).data();
#pragma omp simd
                    for (Eigen::Index m = 0; m < M; ++m) dk[m] += v * gi[m];
                }
            }
        }
        if (t.needs_grad(n.in[2])) t.accumulate(n.in[2], n.grad.colwise().sum());
    }, {x, W, b});
    Node<T>& n = t.node(out.id());
    const Mat<T>& X = x.value();
    const Mat<T>& Wv = W.value();
    const Eigen::Index M = Wv.cols();
    Mat<T>& y = n.value;
    y.resize(X.rows(), M);
    y.rowwise() = b.value().row(0);
    SparseRows& nz = n.template save<SparseRows>();
    nz.ptr.assign(size_t(X.rows()) + 1, 0);
    nz.cols.clear();
    for (Eigen::Index i = 0; i < X.rows(); ++i) {  // one pass: find row i's non-zeros and add their W rows
        const T* xi = X.row(i).data();
        T* yi = y.row(i).data();
        for (Eigen::Index k = 0; k < X.cols(); ++k) {
            const T v = xi[k];
            if (v == T(0)) continue;
            nz.cols.push_back(int(k));
            const T* wk = Wv.row(k).data();
#pragma omp simd
            for (Eigen::Index m = 0; m < M; ++m) yi[m] += v * wk[m];
        }
        nz.ptr[size_t(i) + 1] = int(nz.cols.size());
    }
    return out;
}

// ---------------------------------------------------------------- add / sub / mul
template <class T>
Var<T> add(const Var<T>& a, const Var<T>& b) {
    Tape<T>& t = a.tape();
    check_broadcast("add", a, b);
    Var<T> out = t.push("add", [](Tape<T>& t, Node<T>& n) {
        if (t.needs_grad(n.in[0])) t.accumulate(n.in[0], n.grad);
        if (t.needs_grad(n.in[1])) acc_reduced(t.grad_of(n.in[1]), n.grad);
    }, {a, b});
    apply_broadcast<false>(value_of(out), a.value(), b.value(), plus);
    return out;
}

template <class T>
Var<T> sub(const Var<T>& a, const Var<T>& b) {
    Tape<T>& t = a.tape();
    check_broadcast("sub", a, b);
    Var<T> out = t.push("sub", [](Tape<T>& t, Node<T>& n) {
        if (t.needs_grad(n.in[0])) t.accumulate(n.in[0], n.grad);
        if (t.needs_grad(n.in[1])) acc_reduced(t.grad_of(n.in[1]), -n.grad);
    }, {a, b});
    apply_broadcast<false>(value_of(out), a.value(), b.value(), minus);
    return out;
}

template <class T>
Var<T> mul(const Var<T>& a, const Var<T>& b) {
    Tape<T>& t = a.tape();
    check_broadcast("mul", a, b);
    Var<T> out = t.push("mul", [](Tape<T>& t, Node<T>& n) {
        const Mat<T>& A = t.value(n.in[0]);
        const Mat<T>& B = t.value(n.in[1]);
        if (t.needs_grad(n.in[0])) {
            bool fresh;
            Mat<T>& ga = t.grad_slot(n.in[0], fresh);
            if (fresh) apply_broadcast<false>(ga, n.grad, B, times);
            else apply_broadcast<true>(ga, n.grad, B, times);
        }
        if (t.needs_grad(n.in[1])) acc_reduced(t.grad_of(n.in[1]), n.grad.cwiseProduct(A));
    }, {a, b});
    apply_broadcast<false>(value_of(out), a.value(), b.value(), times);
    return out;
}

template <class T>
struct ScaleState {
    T factor;
};

template <class T>
Var<T> scale(const Var<T>& a, T s) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("scale", [](Tape<T>& t, Node<T>& n) {
        t.accumulate(n.in[0], n.template saved<ScaleState<T>>().factor * n.grad);
    }, {a});
    t.node(out.id()).template save<ScaleState<T>>().factor = s;
    value_of(out) = s * a.value();
    return out;
}

template <class T>
Var<T> add_scalar(const Var<T>& a, T s) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("add_scalar", [](Tape<T>& t, Node<T>& n) { t.accumulate(n.in[0], n.grad); }, {a});
    value_of(out) = a.value().array() + s;
    return out;
}

// ---------------------------------------------------------------- reductions
template <class T>
Var<T> sum(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("sum", [](Tape<T>& t, Node<T>& n) { t.grad_of(n.in[0]).array() += n.grad(0, 0); }, {a});
    value_of(out).setConstant(1, 1, a.value().sum());
    return out;
}

template <class T>
Var<T> mean(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("mean", [](Tape<T>& t, Node<T>& n) {
        Mat<T>& g = t.grad_of(n.in[0]);
        if (g.size() > 0) g.array() += n.grad(0, 0) / T(g.size());
    }, {a});
    const Mat<T>& A = a.value();
    value_of(out).setConstant(1, 1, A.size() > 0 ? A.mean() : T(0));
    return out;
}

template <class T>
Var<T> sum_rows(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("sum_rows", [](Tape<T>& t, Node<T>& n) {
        t.grad_of(n.in[0]).colwise() += n.grad.col(0);
    }, {a});
    value_of(out) = a.value().rowwise().sum();
    return out;
}

template <class T>
Var<T> mean_rows(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("mean_rows", [](Tape<T>& t, Node<T>& n) {
        Mat<T>& g = t.grad_of(n.in[0]);
        if (g.cols() > 0) g.colwise() += n.grad.col(0) / T(g.cols());
    }, {a});
    const Mat<T>& A = a.value();
    if (A.cols() > 0)
        value_of(out) = A.rowwise().mean();
    else
        value_of(out).setZero(A.rows(), 1);
    return out;
}

// ---------------------------------------------------------------- column blocks
namespace {
// Joins parts side by side (by_rows = false: same N, columns add up) or one
// under another (by_rows = true: same F, rows add up); backward hands each
// part its block of the gradient.
template <class T>
Var<T> concat(const std::vector<Var<T>>& parts, bool by_rows) {
    const char* op = by_rows ? "concat_rows" : "concat_cols";
    if (parts.empty()) fail(op, "needs at least one input");
    Tape<T>& t = parts[0].tape();
    auto kept = [by_rows](const Var<T>& v) { return by_rows ? v.cols() : v.rows(); };
    auto joined = [by_rows](const Var<T>& v) { return by_rows ? v.rows() : v.cols(); };
    Eigen::Index total = 0;
    for (const Var<T>& p : parts) {
        t.check_owned(p, op);
        if (kept(p) != kept(parts[0]))
            fail(op, "input " + shape_str(p.value()) + " has a different " + (by_rows ? "column" : "row") +
                         " count from the first " + shape_str(parts[0].value()));
        total += joined(p);
    }
    BackwardFn<T> bw = by_rows ? BackwardFn<T>([](Tape<T>& t, Node<T>& n) {
        Eigen::Index off = 0;
        for (int id : n.in_list) {
            const Eigen::Index h = t.value(id).rows();
            if (t.needs_grad(id)) t.accumulate(id, n.grad.middleRows(off, h));
            off += h;
        }
    })
                               : BackwardFn<T>([](Tape<T>& t, Node<T>& n) {
        Eigen::Index off = 0;
        for (int id : n.in_list) {
            const Eigen::Index w = t.value(id).cols();
            if (t.needs_grad(id)) t.accumulate(id, n.grad.middleCols(off, w));
            off += w;
        }
    });
    Var<T> out = t.push_n(op, bw, parts);
    Mat<T>& y = value_of(out);
    if (by_rows) y.resize(total, kept(parts[0]));
    else y.resize(kept(parts[0]), total);
    Eigen::Index off = 0;
    for (const Var<T>& p : parts) {
        if (by_rows) y.middleRows(off, p.rows()) = p.value();
        else y.middleCols(off, p.cols()) = p.value();
        off += joined(p);
    }
    return out;
}
}  // namespace

template <class T>
Var<T> concat_cols(const std::vector<Var<T>>& parts) {
    return concat(parts, false);
}

template <class T>
Var<T> concat_rows(const std::vector<Var<T>>& parts) {
    return concat(parts, true);
}

template <class T>
Var<T> slice_cols(const Var<T>& a, Eigen::Index start, Eigen::Index width) {
    Tape<T>& t = a.tape();
    if (start < 0 || width < 0 || start + width > a.cols())
        fail("slice_cols", "columns [" + std::to_string(start) + ", " + std::to_string(start + width) +
                               ") do not fit in " + shape_str(a.value()));
    struct Columns {
        Eigen::Index start;
    };
    Var<T> out = t.push("slice_cols", [](Tape<T>& t, Node<T>& n) {
        t.grad_of(n.in[0]).middleCols(n.template saved<Columns>().start, n.grad.cols()) += n.grad;
    }, {a});
    t.node(out.id()).template save<Columns>().start = start;
    value_of(out) = a.value().middleCols(start, width);
    return out;
}

template <class T>
Var<T> slice_rows(const Var<T>& a, Eigen::Index start, Eigen::Index count) {
    Tape<T>& t = a.tape();
    if (start < 0 || count < 0 || start + count > a.rows())
        fail("slice_rows", "rows [" + std::to_string(start) + ", " + std::to_string(start + count) +
                               ") do not fit in " + shape_str(a.value()));
    if (start == 0 && count == a.rows()) return a;  // all of it: nothing to record
    struct Rows {
        Eigen::Index start;
    };
    Var<T> out = t.push("slice_rows", [](Tape<T>& t, Node<T>& n) {
        t.grad_of(n.in[0]).middleRows(n.template saved<Rows>().start, n.grad.rows()) += n.grad;
    }, {a});
    t.node(out.id()).template save<Rows>().start = start;
    value_of(out) = a.value().middleRows(start, count);
    return out;
}

// ---------------------------------------------------------------- row indexing
// The index list an indexing op was given (rows for gather / scatter, one column per row for pick).
struct IndexList {
    std::vector<int> idx;
};

template <class T>
Var<T> gather_rows(const Var<T>& x, const std::vector<int>& idx) {
    Tape<T>& t = x.tape();
    check_indices("gather_rows", idx, x.rows(), [&] { return "of the source " + shape_str(x.value()); });
    Var<T> out = t.push("gather_rows", [](Tape<T>& t, Node<T>& n) {
        const std::vector<int>& rows = n.template saved<IndexList>().idx;
        Mat<T>& gx = t.grad_of(n.in[0]);
        const long work = long(rows.size()) * long(gx.cols());
        if (!hn::parallel_pays(work)) {
            for (size_t e = 0; e < rows.size(); ++e) gx.row(rows[e]) += n.grad.row(static_cast<Eigen::Index>(e));
            return;
        }
        // rows may repeat: each thread owns a range of gx's rows and adds, in index order, the
        // entries that land there (every thread reads the index list; the rows are the work),
        // so each row sums its entries in the same order as the serial loop
#pragma omp parallel
        {
            const Eigen::Index nt = omp_get_num_threads(), me = omp_get_thread_num();
            const Eigen::Index lo = gx.rows() * me / nt, hi = gx.rows() * (me + 1) / nt;
            for (size_t e = 0; e < rows.size(); ++e)
                if (rows[e] >= lo && rows[e] < hi) gx.row(rows[e]) += n.grad.row(static_cast<Eigen::Index>(e));
        }
    }, {x});
    Node<T>& n = t.node(out.id());
    n.template save<IndexList>().idx = idx;
    const Mat<T>& X = x.value();
    n.value.resize(static_cast<Eigen::Index>(idx.size()), X.cols());
    const size_t row_bytes = size_t(X.cols()) * sizeof(T);
    hn::parallel_for(static_cast<int>(idx.size()), long(idx.size()) * long(X.cols()), [&](int e) {
        if (size_t(e) + 8 < idx.size()) {  // rows picked at random from a large tensor: ask for later ones meanwhile
            const char* ahead = reinterpret_cast<const char*>(X.data() + Eigen::Index(idx[size_t(e) + 8]) * X.cols());
            for (size_t b = 0; b < row_bytes; b += 64) __builtin_prefetch(ahead + b);
        }
        n.value.row(static_cast<Eigen::Index>(e)) = X.row(idx[size_t(e)]);
    });
    return out;
}

template <class T>
Var<T> scatter_add_rows(const Var<T>& m, const std::vector<int>& idx, Eigen::Index rows) {
    Tape<T>& t = m.tape();
    if (static_cast<Eigen::Index>(idx.size()) != m.rows())
        fail("scatter_add_rows", "got " + std::to_string(idx.size()) + " indices for " + shape_str(m.value()) +
                                     " messages; need one per row");
    if (rows < 0) fail("scatter_add_rows", "negative output row count " + std::to_string(rows));
    check_indices("scatter_add_rows", idx, rows, [] { return std::string("of the output rows"); });
    Var<T> out = t.push("scatter_add_rows", [](Tape<T>& t, Node<T>& n) {
        const std::vector<int>& rows = n.template saved<IndexList>().idx;
        bool fresh;  // every row of the messages' gradient is written exactly once
        Mat<T>& gm = t.grad_slot(n.in[0], fresh);
        for (size_t e = 0; e < rows.size(); ++e) {
            auto row = gm.row(static_cast<Eigen::Index>(e));
            if (fresh) row = n.grad.row(rows[e]);
            else row += n.grad.row(rows[e]);
        }
    }, {m});
    Node<T>& n = t.node(out.id());
    n.template save<IndexList>().idx = idx;
    const Mat<T>& M = m.value();
    n.value.setZero(rows, M.cols());
    for (size_t e = 0; e < idx.size(); ++e) n.value.row(idx[e]) += M.row(static_cast<Eigen::Index>(e));
    return out;
}

template <class T>
Var<T> pick_cols(const Var<T>& a, const std::vector<int>& col) {
    Tape<T>& t = a.tape();
    if (static_cast<Eigen::Index>(col.size()) != a.rows())
        fail("pick_cols", "got " + std::to_string(col.size()) + " column indices for " + shape_str(a.value()) +
                              "; need one per row");
    check_indices("pick_cols", col, a.cols(), [&] { return "of the columns of " + shape_str(a.value()); });
    Var<T> out = t.push("pick_cols", [](Tape<T>& t, Node<T>& n) {
        const std::vector<int>& cols = n.template saved<IndexList>().idx;
        Mat<T>& g = t.grad_of(n.in[0]);
        for (size_t i = 0; i < cols.size(); ++i) g(static_cast<Eigen::Index>(i), cols[i]) += n.grad(static_cast<Eigen::Index>(i), 0);
    }, {a});
    Node<T>& n = t.node(out.id());
    n.template save<IndexList>().idx = col;
    n.value.resize(a.rows(), 1);
    for (size_t i = 0; i < col.size(); ++i)
        n.value(static_cast<Eigen::Index>(i), 0) = a.value()(static_cast<Eigen::Index>(i), col[i]);
    return out;
}

// ---------------------------------------------------------------- head_dot
namespace {
// w (1, K*F) as the block-diagonal (K*F, K) matrix A whose column k holds head k's F weights:
// head_dot is then one product, x A, run by the GEMM kernels (K times the useful FLOPs, but
// one pass at the kernels' speed, where K matrix-vector products each stream x again).
// transposed: A^T (K, K*F) instead, row k holding head k's weights (the backward's dx = g A^T).
template <class T>
void head_blocks(Mat<T>& A, const Mat<T>& w, Eigen::Index K, bool transposed) {
    const Eigen::Index F = w.cols() / K;
    if (transposed) A.setZero(K, w.cols());
    else A.setZero(w.cols(), K);
    for (Eigen::Index k = 0; k < K; ++k) {
        if (transposed) A.block(k, k * F, 1, F) = w.middleCols(k * F, F);
        else A.block(k * F, k, F, 1) = w.middleCols(k * F, F).transpose();
    }
}

// Buffers kept in the node from step to step (a reused node allocates nothing).
template <class T>
struct HeadDotState {
    Mat<T> blocks;   // A^T in the backward, A in the forward
    Mat<T> product;  // (K*F, K): x^T g, whose diagonal blocks are dw
};
}  // namespace

namespace kit {
template <class T>
void head_dot_forward(Mat<T>& y, const Mat<T>& x, const Mat<T>& w, Eigen::Index K, Mat<T>& blocks) {
    head_blocks(blocks, w, K, false);
    y.resize(x.rows(), K);
    gemm::nn(y, x, blocks, false);
}

template <class T>
void head_dot_backward(const Mat<T>& g, const Mat<T>& x, const Mat<T>& w, Eigen::Index K, Mat<T>* dx, bool dx_fresh,
                       Mat<T>* dw, Mat<T>& blocks, Mat<T>& product) {
    // dx = g A^T; dw(kF+f) += (x^T g)(kF+f, k), head k's block of the full product
    const Eigen::Index F = x.cols() / K;
    if (dx) {
        head_blocks(blocks, w, K, true);
        gemm::nn(*dx, g, blocks, !dx_fresh);
    }
    if (dw) {
        product.resize(x.cols(), K);
        gemm::tn(product, x, g, false);
        for (Eigen::Index k = 0; k < K; ++k) dw->middleCols(k * F, F) += product.block(k * F, k, F, 1).transpose();
    }
}

template void head_dot_forward<float>(Matf&, const Matf&, const Matf&, Eigen::Index, Matf&);
template void head_dot_forward<double>(Matd&, const Matd&, const Matd&, Eigen::Index, Matd&);
template void head_dot_backward<float>(const Matf&, const Matf&, const Matf&, Eigen::Index, Matf*, bool, Matf*, Matf&, Matf&);
template void head_dot_backward<double>(const Matd&, const Matd&, const Matd&, Eigen::Index, Matd*, bool, Matd*, Matd&, Matd&);
}  // namespace kit

template <class T>
Var<T> head_dot(const Var<T>& x, const Var<T>& w, Eigen::Index heads) {
    Tape<T>& t = x.tape();
    if (!kit::head_dot_shapes_fit(x.value(), w.value(), heads))
        fail("head_dot", shape_str(x.value()) + " and " + shape_str(w.value()) + " with " + std::to_string(heads) +
                             " heads: need x (N, K*F), w (1, K*F), K >= 1");
    Var<T> out = t.push("head_dot", [](Tape<T>& t, Node<T>& n) {
        HeadDotState<T>& st = n.template save<HeadDotState<T>>();  // the forward's: buffers only
        bool fresh = false;
        Mat<T>* dx = t.needs_grad(n.in[0]) ? &t.grad_slot(n.in[0], fresh) : nullptr;
        Mat<T>* dw = t.needs_grad(n.in[1]) ? &t.grad_of(n.in[1]) : nullptr;
        kit::head_dot_backward(n.grad, t.value(n.in[0]), t.value(n.in[1]), n.grad.cols(), dx, fresh, dw, st.blocks,
                                  st.product);
    }, {x, w});
    Node<T>& n = t.node(out.id());
    kit::head_dot_forward(n.value, x.value(), w.value(), heads, n.template save<HeadDotState<T>>().blocks);
    return out;
}

// ---------------------------------------------------------------- head_mean
template <class T>
Var<T> head_mean(const Var<T>& x, Eigen::Index heads) {
    Tape<T>& t = x.tape();
    if (heads < 1 || x.cols() % heads != 0)
        fail("head_mean", shape_str(x.value()) + " with " + std::to_string(heads) + " heads: need x (N, K*F), K >= 1");
    Var<T> out = t.push("head_mean", [](Tape<T>& t, Node<T>& n) {
        // dx(n, kF+f) = g(n, f) / K for every head k
        bool fresh;
        Mat<T>& dx = t.grad_slot(n.in[0], fresh);
        const Eigen::Index F = n.grad.cols(), K = dx.cols() / F;
        const T inv = T(1) / T(K);
        for (Eigen::Index k = 0; k < K; ++k) {
            if (fresh) dx.middleCols(k * F, F) = n.grad * inv;
            else dx.middleCols(k * F, F) += n.grad * inv;
        }
    }, {x});
    const Mat<T>& X = x.value();
    const Eigen::Index F = X.cols() / heads;
    Mat<T>& y = value_of(out);
    y = X.leftCols(F);
    for (Eigen::Index k = 1; k < heads; ++k) y += X.middleCols(k * F, F);
    y *= T(1) / T(heads);
    return out;
}

// ---------------------------------------------------------------- add_n
template <class T>
Var<T> add_n(const std::vector<Var<T>>& parts) {
    if (parts.empty()) fail("add_n", "needs at least one input");
    Tape<T>& t = parts[0].tape();
    for (const Var<T>& p : parts)
        if (p.rows() != parts[0].rows() || p.cols() != parts[0].cols())
            fail("add_n", "input " + shape_str(p.value()) + " differs from the first " + shape_str(parts[0].value()));
    Var<T> out = t.push_n("add_n", [](Tape<T>& t, Node<T>& n) {
        for (int id : n.in_list)
            if (t.needs_grad(id)) t.accumulate(id, n.grad);
    }, parts);
    Mat<T>& y = t.node(out.id()).value;
    y = parts[0].value();
    for (size_t i = 1; i < parts.size(); ++i) y += parts[i].value();
    return out;
}

// ---------------------------------------------------------------- max_n
// Which input won each output entry (ties: the first), for the backward.
struct Winners {
    std::vector<unsigned char> input;
};

template <class T>
Var<T> max_n(const std::vector<Var<T>>& parts) {
    if (parts.empty()) fail("max_n", "needs at least one input");
    if (parts.size() > 255) fail("max_n", "takes at most 255 inputs, got " + std::to_string(parts.size()));
    Tape<T>& t = parts[0].tape();
    for (const Var<T>& p : parts)
        if (p.rows() != parts[0].rows() || p.cols() != parts[0].cols())
            fail("max_n", "input " + shape_str(p.value()) + " differs from the first " + shape_str(parts[0].value()));
    Var<T> out = t.push_n("max_n", [](Tape<T>& t, Node<T>& n) {
        const std::vector<unsigned char>& win = n.template saved<Winners>().input;
        for (size_t k = 0; k < n.in_list.size(); ++k) {
            const int id = n.in_list[k];
            if (!t.needs_grad(id)) continue;
            Mat<T>& g = t.grad_of(id);
            for (Eigen::Index i = 0; i < g.size(); ++i)
                if (win[size_t(i)] == k) g.data()[i] += n.grad.data()[i];
        }
    }, parts);
    Node<T>& n = t.node(out.id());
    std::vector<unsigned char>& win = n.template save<Winners>().input;
    n.value = parts[0].value();
    win.assign(size_t(n.value.size()), 0);
    for (size_t k = 1; k < parts.size(); ++k) {
        const T* x = parts[k].value().data();
        T* y = n.value.data();
        for (Eigen::Index i = 0; i < n.value.size(); ++i)
            if (x[i] > y[i] || (x[i] != x[i] && y[i] == y[i])) {  // NaN wins: a fault is not hidden
                y[i] = x[i];
                win[size_t(i)] = static_cast<unsigned char>(k);
            }
    }
    return out;
}

// ---------------------------------------------------------------- detach
template <class T>
Var<T> detach(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("detach", nullptr, {a});
    Node<T>& n = t.node(out.id());
    n.requires_grad = false;
    n.value = a.value();
    return out;
}

// ---------------------------------------------------------------- instantiation
#define HN_INSTANTIATE_OPS(T)                                                                     \
    template Var<T> matmul(const Var<T>&, const Var<T>&);                                         \
    template Var<T> affine(const Var<T>&, const Var<T>&, const Var<T>&);                          \
    template Var<T> sparse_affine(const Var<T>&, const Var<T>&, const Var<T>&);                   \
    template Var<T> affine_sum(const std::vector<Var<T>>&, const std::vector<Var<T>>&, const Var<T>&); \
    template Var<T> add(const Var<T>&, const Var<T>&);                                            \
    template Var<T> sub(const Var<T>&, const Var<T>&);                                            \
    template Var<T> mul(const Var<T>&, const Var<T>&);                                            \
    template Var<T> scale(const Var<T>&, T);                                                      \
    template Var<T> head_dot(const Var<T>&, const Var<T>&, Eigen::Index);                         \
    template Var<T> head_mean(const Var<T>&, Eigen::Index);                                       \
    template Var<T> add_scalar(const Var<T>&, T);                                                 \
    template Var<T> sum(const Var<T>&);                                                           \
    template Var<T> mean(const Var<T>&);                                                          \
    template Var<T> sum_rows(const Var<T>&);                                                      \
    template Var<T> mean_rows(const Var<T>&);                                                     \
    template Var<T> concat_cols(const std::vector<Var<T>>&);                                      \
    template Var<T> concat_rows(const std::vector<Var<T>>&);                                      \
    template Var<T> slice_cols(const Var<T>&, Eigen::Index, Eigen::Index);                        \
    template Var<T> slice_rows(const Var<T>&, Eigen::Index, Eigen::Index);                        \
    template Var<T> gather_rows(const Var<T>&, const std::vector<int>&);                          \
    template Var<T> scatter_add_rows(const Var<T>&, const std::vector<int>&, Eigen::Index);       \
    template Var<T> pick_cols(const Var<T>&, const std::vector<int>&);                            \
    template Var<T> add_n(const std::vector<Var<T>>&);                                            \
    template Var<T> max_n(const std::vector<Var<T>>&);                                            \
    template Var<T> detach(const Var<T>&);

HN_INSTANTIATE_OPS(float)
HN_INSTANTIATE_OPS(double)

}  // namespace hn
