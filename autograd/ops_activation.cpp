// autograd/ops_activation.cpp — elementwise activations and the row-wise
// softmaxes: forward and backward side by side, as in ops.cpp.
#include "autograd/ops.h"
#include "autograd/op_kit.h"
#include "parallel/threads.h"

#include <unsupported/Eigen/SpecialFunctions>  // the arrays' erf()

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace hn {
using kit::fail;
using kit::value_of;

// ---------------------------------------------------------------- activations
namespace {
// body(lo, hi) over [0, n) in blocks of 4096 elements, shared by the threads when the tensor is
// large enough to pay for it (each element is computed by one thread, as it would be serially).
template <class B>
void for_blocks(Eigen::Index n, B&& body) {
    constexpr Eigen::Index kBlock = 4096;
    const int blocks = static_cast<int>((n + kBlock - 1) / kBlock);
    hn::parallel_for(blocks, long(n) * 4, [&](int b) {
        const Eigen::Index lo = Eigen::Index(b) * kBlock;
        body(lo, std::min(n, lo + kBlock));
    });
}

// out[i] = f(in[i]), a plain loop the compiler vectorises (Eigen's select()
// with a comparison does not, and branches on random signs mispredict).
template <class T, class F>
void map_into(Mat<T>& out, const Mat<T>& in, F f) {
    out.resize(in.rows(), in.cols());
    const T* x = in.data();
    T* y = out.data();
    for_blocks(in.size(), [&](Eigen::Index lo, Eigen::Index hi) {
#pragma omp simd
        for (Eigen::Index i = lo; i < hi; ++i) y[i] = f(x[i]);
    });
}

// x > 0 ? a : b for finite a and b, as arithmetic: GCC 12 turns the select of two computed
// values into a branch (not vectorised; mispredicted on random signs: 20x slower on a
// portable build), but vectorises this.
template <class T>
inline T select_positive(T x, T a, T b) {
    const T h = T(x > T(0));
    return h * a + (T(1) - h) * b;
}

// dL/d(input) (=|+=) f(g[i], x[i], y[i]) for an elementwise op.
template <class T, class F>
void accumulate_map(Tape<T>& t, Node<T>& n, F f) {
    bool fresh;
    Mat<T>& d = t.grad_slot(n.in[0], fresh);
    const T* g = n.grad.data();
    const T* x = t.value(n.in[0]).data();
    const T* y = n.value.data();
    T* o = d.data();
    for_blocks(d.size(), [&](Eigen::Index lo, Eigen::Index hi) {
        if (fresh) {
#pragma omp simd
            for (Eigen::Index i = lo; i < hi; ++i) o[i] = f(g[i], x[i], y[i]);
        } else {
#pragma omp simd
            for (Eigen::Index i = lo; i < hi; ++i) o[i] += f(g[i], x[i], y[i]);
        }
    });
}
}  // namespace

template <class T>
Var<T> relu(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("relu", [](Tape<T>& t, Node<T>& n) {
        accumulate_map(t, n, [](T g, T x, T) { return x > T(0) ? g : T(0); });
    }, {a});
    // NaN in, NaN out (x != x only for NaN): a fault upstream must not be hidden as 0
    map_into(value_of(out), a.value(), [](T x) { return x > T(0) || x != x ? x : T(0); });
    return out;
}

// The one constant of a parametrised activation (leaky_relu's slope, elu's alpha).
template <class T>
struct Coefficient {
    T value;
};

template <class T>
Var<T> leaky_relu(const Var<T>& a, T slope) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("leaky_relu", [](Tape<T>& t, Node<T>& n) {
        const T s = n.template saved<Coefficient<T>>().value;
        accumulate_map(t, n, [s](T g, T x, T) { return select_positive(x, g, s * g); });
    }, {a});
    t.node(out.id()).template save<Coefficient<T>>().value = slope;
    map_into(value_of(out), a.value(), [slope](T x) { return kit::leaky_relu_value(x, slope); });
    return out;
}

template <class T>
Var<T> elu(const Var<T>& a, T alpha) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("elu", [](Tape<T>& t, Node<T>& n) {
        // d/dx = 1 for x > 0, alpha * e^x = y + alpha otherwise
        const T al = n.template saved<Coefficient<T>>().value;
        accumulate_map(t, n, [al](T g, T x, T y) { return select_positive(x, g, g * (y + al)); });
    }, {a});
    t.node(out.id()).template save<Coefficient<T>>().value = alpha;
    value_of(out) = a.value().array().exp();  // vectorised exp, then the select in a plain loop
    Mat<T>& y = value_of(out);
    const T* x = a.value().data();
    T* o = y.data();
    for (Eigen::Index i = 0; i < y.size(); ++i) o[i] = x[i] > T(0) ? x[i] : alpha * (o[i] - T(1));
    return out;
}

template <class T>
Var<T> tanh(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("tanh", [](Tape<T>& t, Node<T>& n) {
        t.accumulate(n.in[0], n.grad.array() * (T(1) - n.value.array().square()));
    }, {a});
    value_of(out) = a.value().array().tanh();
    return out;
}

template <class T>
Var<T> sigmoid(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("sigmoid", [](Tape<T>& t, Node<T>& n) {
        t.accumulate(n.in[0], n.grad.array() * n.value.array() * (T(1) - n.value.array()));
    }, {a});
    value_of(out) = (T(1) + (-a.value().array()).exp()).inverse();
    return out;
}

template <class T>
Var<T> softplus(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("softplus", [](Tape<T>& t, Node<T>& n) {  // d/dx = sigmoid(x)
        t.accumulate(n.in[0], n.grad.array() * (T(1) + (-t.value(n.in[0]).array()).exp()).inverse());
    }, {a});
    const auto x = a.value().array();
    value_of(out) = x.max(T(0)) + (-x.abs()).exp().log1p();
    return out;
}

template <class T>
Var<T> gelu(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("gelu", [](Tape<T>& t, Node<T>& n) {
        const auto x = t.value(n.in[0]).array();
        const T inv_sqrt2 = T(0.70710678118654752440), inv_sqrt_2pi = T(0.39894228040143267794);
        t.accumulate(n.in[0], n.grad.array() * (T(0.5) * (T(1) + (x * inv_sqrt2).erf()) +
                                                x * inv_sqrt_2pi * (T(-0.5) * x.square()).exp()));
    }, {a});
    const auto x = a.value().array();
    value_of(out) = T(0.5) * x * (T(1) + (x * T(0.70710678118654752440)).erf());
    return out;
}

template <class T>
Var<T> bce_with_logits(const Var<T>& x, const Var<T>& y) {
    Tape<T>& t = x.tape();
    if (x.rows() != y.rows() || x.cols() != y.cols())
        fail("bce_with_logits", "logits " + shape_str(x.value()) + " and targets " + shape_str(y.value()) + " differ in shape");
    Var<T> out = t.push("bce_with_logits", [](Tape<T>& t, Node<T>& n) {
        const auto X = t.value(n.in[0]).array();
        if (t.needs_grad(n.in[0]))  // sigmoid(x) - y
            t.accumulate(n.in[0], n.grad.array() * ((T(1) + (-X).exp()).inverse() - t.value(n.in[1]).array()));
        if (t.needs_grad(n.in[1])) t.accumulate(n.in[1], -n.grad.array() * X);
    }, {x, y});
    const auto X = x.value().array();
    value_of(out) = X.max(T(0)) - X * y.value().array() + (-X.abs()).exp().log1p();
    return out;
}

namespace {

template <class Expr>
auto sigm(const Expr& x) {  // the logistic function of an Eigen array expression
    return (1 + (-x).exp()).inverse();
}

template <class T>
void check_lstm(const char* op, const Var<T>& z, const Var<T>& c) {
    if (z.rows() != c.rows() || z.cols() != 4 * c.cols())
        fail(op, shape_str(z.value()) + " and " + shape_str(c.value()) + ": need z (N, 4H) and c (N, H)");
}

}  // namespace

// The gates' activations, computed once by the forward and kept in the node for the backward
// (which would otherwise evaluate every exp and tanh again, into fresh temporaries): lstm_c
// keeps [sigmoid(i), sigmoid(f), tanh(g)] as (N, 3H), lstm_h [sigmoid(o), tanh(c)] as (N, 2H).
// The buffer survives tape.clear(), so a step of the same shapes allocates nothing.
namespace {
template <class T>
struct GateActivations {
    Mat<T> act;
};
}  // namespace

template <class T>
Var<T> lstm_c(const Var<T>& z, const Var<T>& c_prev) {
    check_lstm("lstm_c", z, c_prev);
    Tape<T>& t = z.tape();
    Var<T> out = t.push("lstm_c", [](Tape<T>& t, Node<T>& n) {
        const Eigen::Index H = n.grad.cols();
        const Mat<T>& act = n.template saved<GateActivations<T>>().act;
        const auto i = act.leftCols(H).array(), f = act.middleCols(H, H).array(), g = act.rightCols(H).array();
        const auto dc = n.grad.array();
        if (t.needs_grad(n.in[0])) {  // the i, f, g blocks; lstm_h writes the o block
            Mat<T>& GZ = t.grad_of(n.in[0]);
            GZ.leftCols(H).array() += dc * g * i * (T(1) - i);
            GZ.middleCols(H, H).array() += dc * t.value(n.in[1]).array() * f * (T(1) - f);
            GZ.middleCols(2 * H, H).array() += dc * i * (T(1) - g.square());
        }
        if (t.needs_grad(n.in[1])) t.accumulate(n.in[1], dc * f);
    }, {z, c_prev});
    Node<T>& n = t.node(out.id());
    const Mat<T>& Z = z.value();
    const Eigen::Index N = Z.rows(), H = c_prev.cols();
    Mat<T>& act = n.template save<GateActivations<T>>().act;
    act.resize(N, 3 * H);
    act.leftCols(2 * H).array() = sigm(Z.leftCols(2 * H).array());
    act.rightCols(H).array() = Z.middleCols(2 * H, H).array().tanh();
    n.value.resize(N, H);
    n.value.array() = act.middleCols(H, H).array() * c_prev.value().array() + act.leftCols(H).array() * act.rightCols(H).array();
    return out;
}

template <class T>
Var<T> lstm_h(const Var<T>& z, const Var<T>& c) {
    check_lstm("lstm_h", z, c);
    Tape<T>& t = z.tape();
    Var<T> out = t.push("lstm_h", [](Tape<T>& t, Node<T>& n) {
        const Eigen::Index H = n.grad.cols();
        const Mat<T>& act = n.template saved<GateActivations<T>>().act;
        const auto o = act.leftCols(H).array(), tc = act.rightCols(H).array();
        const auto dh = n.grad.array();
        if (t.needs_grad(n.in[0])) t.grad_of(n.in[0]).rightCols(H).array() += dh * tc * o * (T(1) - o);
        if (t.needs_grad(n.in[1])) t.accumulate(n.in[1], dh * o * (T(1) - tc.square()));
    }, {z, c});
    Node<T>& n = t.node(out.id());
    const Eigen::Index N = c.rows(), H = c.cols();
    Mat<T>& act = n.template save<GateActivations<T>>().act;
    act.resize(N, 2 * H);
    act.leftCols(H).array() = sigm(z.value().rightCols(H).array());
    act.rightCols(H).array() = c.value().array().tanh();
    n.value.resize(N, H);
    n.value.array() = act.leftCols(H).array() * act.rightCols(H).array();
    return out;
}

template <class T>
Var<T> exp(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("exp", [](Tape<T>& t, Node<T>& n) {
        t.accumulate(n.in[0], n.grad.array() * n.value.array());
    }, {a});
    value_of(out) = a.value().array().exp();
    return out;
}

template <class T>
Var<T> log(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("log", [](Tape<T>& t, Node<T>& n) {
        t.accumulate(n.in[0], n.grad.array() / t.value(n.in[0]).array());
    }, {a});
    value_of(out) = a.value().array().log();
    return out;
}

// ---------------------------------------------------------------- row-wise softmax
template <class T>
Var<T> softmax_rows(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("softmax_rows", [](Tape<T>& t, Node<T>& n) {
        // dx = y .* (g - <g, y>_row)
        const Mat<T>& y = n.value;
        t.accumulate(n.in[0], y.array() * (n.grad.colwise() - n.grad.cwiseProduct(y).rowwise().sum()).array());
    }, {a});
    Mat<T>& y = value_of(out);
    y = a.value();
    if (y.cols() > 0)
        for (Eigen::Index r = 0; r < y.rows(); ++r) {
            auto row = y.row(r).array();
            row = (row - row.maxCoeff()).exp();
            row /= row.sum();
        }
    return out;
}

template <class T>
Var<T> log_softmax_rows(const Var<T>& a) {
    Tape<T>& t = a.tape();
    Var<T> out = t.push("log_softmax_rows", [](Tape<T>& t, Node<T>& n) {
        // dx = g - softmax(x) * sum_row(g)
        t.accumulate(n.in[0], n.grad.array() - n.value.array().exp().colwise() * n.grad.rowwise().sum().array());
    }, {a});
    Mat<T>& y = value_of(out);
    y = a.value();
    if (y.cols() > 0)
        for (Eigen::Index r = 0; r < y.rows(); ++r) {
            auto row = y.row(r).array();
            T m = row.maxCoeff();
            row -= m + std::log((row - m).exp().sum());
        }
    return out;
}

// ---------------------------------------------------------------- cross-entropy
template <class T>
struct RowProbs {
    Mat<T> p;                 // (N, C): softmax of each row
    std::vector<int> labels;  // (N)
};

template <class T>
Var<T> cross_entropy_rows(const Var<T>& logits, const std::vector<int>& labels) {
    const char* op = "cross_entropy_rows";
    const Mat<T>& x = logits.value();
    if (x.rows() == 0 || x.cols() == 0) fail(op, "logits " + shape_str(x) + " have no rows or no classes");
    if (Eigen::Index(labels.size()) != x.rows())
        fail(op, std::to_string(labels.size()) + " labels for logits " + shape_str(x) + ": need one per row");
    for (size_t i = 0; i < labels.size(); ++i)
        if (labels[i] < 0 || labels[i] >= x.cols())
            fail(op, "label " + std::to_string(labels[i]) + " of row " + std::to_string(i) + " is outside [0, " +
                         std::to_string(x.cols()) + ") (the logits' classes)");
    Tape<T>& t = logits.tape();
    Var<T> out = t.push(op, [](Tape<T>& t, Node<T>& n) {
        // d logits = g / N * (softmax - onehot(label)), row by row
        const RowProbs<T>& st = n.template saved<RowProbs<T>>();
        const T scale = n.grad(0, 0) / T(st.p.rows());
        Mat<T>& d = t.grad_of(n.in[0]);
        hn::parallel_for(int(d.rows()), long(d.size()) * 2, [&](int r) {
            d.row(r).noalias() += scale * st.p.row(r);
            d(r, st.labels[size_t(r)]) -= scale;
        });
    }, {logits});
    Node<T>& n = t.node(out.id());
    RowProbs<T>& st = n.template save<RowProbs<T>>();
    st.labels = labels;
    st.p.resize(x.rows(), x.cols());
    // rows on the threads, each row's -log softmax(x)[label] kept; summed in row order after
    std::vector<double> terms(size_t(x.rows()));
    hn::parallel_for(int(x.rows()), long(x.size()) * 8, [&](int r) {
        const T m = x.row(r).maxCoeff();
        auto p = st.p.row(r).array();
        p = (x.row(r).array() - m).exp();
        const T z = p.sum();
        p /= z;
        terms[size_t(r)] = double(m + std::log(z) - x(r, labels[size_t(r)]));
    });
    double loss = 0;
    for (const double v : terms) loss += v;
    n.value.resize(1, 1);
    n.value(0, 0) = T(loss / double(x.rows()));
    return out;
}

// ---------------------------------------------------------------- layer norm
template <class T>
struct RowScale {
    std::vector<T> inv_std;  // (N): 1 / sqrt(var_row + eps)
};

template <class T>
Var<T> layer_norm_rows(const Var<T>& a, T eps) {
    if (a.cols() == 0) fail("layer_norm_rows", "input " + shape_str(a.value()) + " has no columns to normalise");
    if (!(eps > T(0))) fail("layer_norm_rows", "eps must be positive");
    Tape<T>& t = a.tape();
    Var<T> out = t.push("layer_norm_rows", [](Tape<T>& t, Node<T>& n) {
        // per row, with y = (x - mean) * s: dx = s * (g - mean(g) - y * mean(g .* y))
        const std::vector<T>& s = n.template saved<RowScale<T>>().inv_std;
        const Mat<T>& y = n.value;
        const T F = T(y.cols());
        Mat<T>& d = t.grad_of(n.in[0]);
        for (Eigen::Index r = 0; r < y.rows(); ++r) {
            const auto g = n.grad.row(r).array();
            const T mg = g.sum() / F, mgy = (g * y.row(r).array()).sum() / F;
            d.row(r).array() += s[size_t(r)] * (g - mg - y.row(r).array() * mgy);
        }
    }, {a});
    Node<T>& n = t.node(out.id());
    std::vector<T>& s = n.template save<RowScale<T>>().inv_std;
    const Mat<T>& x = a.value();
    s.resize(size_t(x.rows()));
    n.value.resize(x.rows(), x.cols());
    for (Eigen::Index r = 0; r < x.rows(); ++r) {
        const T mu = x.row(r).mean();
        const T var = (x.row(r).array() - mu).square().mean();  // biased, as PyTorch's LayerNorm
        s[size_t(r)] = T(1) / std::sqrt(var + eps);
        n.value.row(r) = (x.row(r).array() - mu) * s[size_t(r)];
    }
    return out;
}

// ---------------------------------------------------------------- dropout
template <class T>
struct DropMask {
    Mat<T> keep;  // (N, F): 0 for a dropped entry, 1 / (1 - p) for a kept one
};

template <class T>
Var<T> dropout(const Var<T>& a, double p, Rng& rng, bool training) {
    if (!(p >= 0.0 && p < 1.0)) fail("dropout", "p = " + std::to_string(p) + " is outside [0, 1)");
    Tape<T>& t = a.tape();
    t.check_owned(a, "dropout");
    if (!training || p == 0.0) return a;  // evaluation: the identity, nothing recorded
    Var<T> out = t.push("dropout", [](Tape<T>& t, Node<T>& n) {
        t.accumulate(n.in[0], n.grad.cwiseProduct(n.template saved<DropMask<T>>().keep));
    }, {a});
    Node<T>& n = t.node(out.id());
    Mat<T>& keep = n.template save<DropMask<T>>().keep;
    keep.resize(a.rows(), a.cols());
    const T scale = T(1.0 / (1.0 - p));
    for (Eigen::Index i = 0; i < keep.size(); ++i) keep.data()[i] = rng.uniform() < p ? T(0) : scale;
    n.value = a.value().cwiseProduct(keep);
    return out;
}

#define HN_INSTANTIATE_ACTIVATIONS(T) \
    template Var<T> layer_norm_rows(const Var<T>&, T); \
    template Var<T> dropout(const Var<T>&, double, Rng&, bool); \
    template Var<T> relu(const Var<T>&); \
    template Var<T> leaky_relu(const Var<T>&, T); \
    template Var<T> elu(const Var<T>&, T); \
    template Var<T> tanh(const Var<T>&); \
    template Var<T> sigmoid(const Var<T>&); \
    template Var<T> softplus(const Var<T>&); \
    template Var<T> gelu(const Var<T>&); \
    template Var<T> bce_with_logits(const Var<T>&, const Var<T>&); \
    template Var<T> lstm_c(const Var<T>&, const Var<T>&); \
    template Var<T> lstm_h(const Var<T>&, const Var<T>&); \
    template Var<T> exp(const Var<T>&); \
    template Var<T> log(const Var<T>&); \
    template Var<T> softmax_rows(const Var<T>&); \
    template Var<T> log_softmax_rows(const Var<T>&);                                              \
    template Var<T> cross_entropy_rows(const Var<T>&, const std::vector<int>&);

HN_INSTANTIATE_ACTIVATIONS(float)
HN_INSTANTIATE_ACTIVATIONS(double)

}  // namespace hn
