// autograd/ops_binary.cpp — bits from real scores (binary messages between
// agents): forward and backward side by side, as in ops.cpp.
#include "autograd/ops.h"
#include "autograd/op_kit.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace hn {
using kit::fail;
using kit::value_of;

template <class T>
Var<T> ste_bits(const Var<T>& x) {
    Tape<T>& t = x.tape();
    Var<T> out = t.push("ste_bits", [](Tape<T>& t, Node<T>& n) { t.accumulate(n.in[0], n.grad); }, {x});
    Mat<T>& y = value_of(out);
    const Mat<T>& v = x.value();
    y.resize(v.rows(), v.cols());
    for (Eigen::Index i = 0; i < v.size(); ++i) {
        const T a = v.data()[i];
        y.data()[i] = a != a ? a : T(a > T(0));  // NaN stays NaN: a fault upstream is not hidden as a bit
    }
    return out;
}

// The Linear(1 -> 2) of the two logits l_k = w_k e + b_k: w and b (1, 2) each.
template <class T>
void check_logit_unit(const char* op, const Var<T>& w, const Var<T>& b) {
    if (w.rows() != 1 || w.cols() != 2 || b.rows() != 1 || b.cols() != 2)
        fail(op, "w is " + shape_str(w.value()) + " and b " + shape_str(b.value()) +
                     " (need (1, 2) each: the Linear(1 -> 2) of the two logits)");
}

// The backward of an op of d = l1 - l0 = (w1 - w0) e + (b1 - b0) (inputs e, w, b) given
// dL/dd per entry of e.
template <class T>
void through_logits(Tape<T>& t, const Node<T>& n, const Mat<T>& dd) {
    const Mat<T>& w = t.value(n.in[1]);
    t.accumulate(n.in[0], (dd * (w(0, 1) - w(0, 0))).eval());
    const T de = (dd.array() * t.value(n.in[0]).array()).sum(), dsum = dd.sum();
    Mat<T> dw(1, 2), db(1, 2);
    dw << -de, de;
    db << -dsum, dsum;
    t.accumulate(n.in[1], dw);
    t.accumulate(n.in[2], db);
}

// gumbel_bits' state: the relaxed sample (N, F) and the temperature.
template <class T>
struct GumbelSoft {
    Mat<T> soft;
    T tau;
};

template <class T>
Var<T> gumbel_bits(const Var<T>& e, const Var<T>& w, const Var<T>& b, const Mat<T>& noise, T tau, bool hard) {
    if (!(std::isfinite(double(tau)) && tau > T(0)))
        fail("gumbel_bits", "tau = " + std::to_string(double(tau)) + " (need a positive finite temperature)");
    check_logit_unit("gumbel_bits", w, b);
    if (noise.rows() != e.rows() || noise.cols() != e.cols())
        fail("gumbel_bits", "noise is " + shape_str(noise) + ", scores " + shape_str(e.value()) + " (need the same shape)");
    Tape<T>& t = e.tape();
    Var<T> out = t.push(hard ? "gumbel_bits" : "gumbel_soft", [](Tape<T>& t, Node<T>& n) {
        const GumbelSoft<T>& s = n.template saved<GumbelSoft<T>>();
        // dL/dd = g soft (1 - soft) / tau
        through_logits(t, n, Mat<T>((n.grad.array() * s.soft.array() * (T(1) - s.soft.array()) / s.tau).matrix()));
    }, {e, w, b});
    Node<T>& n = t.node(out.id());
    GumbelSoft<T>& s = n.template save<GumbelSoft<T>>();
    s.tau = tau;
    const Mat<T>& v = e.value();
    const T slope = w.value()(0, 1) - w.value()(0, 0), shift = b.value()(0, 1) - b.value()(0, 0);
    s.soft.resize(v.rows(), v.cols());
    Mat<T>& y = n.value;
    y.resize(v.rows(), v.cols());
    for (Eigen::Index i = 0; i < v.size(); ++i) {
        const T z = slope * v.data()[i] + shift + noise.data()[i];
        s.soft.data()[i] = T(1) / (T(1) + std::exp(-z / tau));
        y.data()[i] = !hard ? s.soft.data()[i] : z != z ? z : T(z > T(0));
    }
    return out;
}

template <class T>
Var<T> bit_entropy(const Var<T>& e, const Var<T>& w, const Var<T>& b) {
    check_logit_unit("bit_entropy", w, b);
    Tape<T>& t = e.tape();
    Var<T> out = t.push("bit_entropy", [](Tape<T>& t, Node<T>& n) {
        // dL/dd = g dH/dd, dH/dd = -d p (1 - p)
        through_logits(t, n, (n.template saved<Mat<T>>() * n.grad(0, 0)).eval());
    }, {e, w, b});
    Node<T>& n = t.node(out.id());
    Mat<T>& dH = n.template save<Mat<T>>();
    const Mat<T>& v = e.value();
    const T slope = w.value()(0, 1) - w.value()(0, 0), shift = b.value()(0, 1) - b.value()(0, 0);
    dH.resize(v.rows(), v.cols());
    double total = 0;  // summed in double: a float sum of many entries drifts
    for (Eigen::Index i = 0; i < v.size(); ++i) {
        const T d = slope * v.data()[i] + shift;
        const T p = T(1) / (T(1) + std::exp(-d));
        const T softplus = std::max(d, T(0)) + std::log1p(std::exp(-std::abs(d)));
        total += double(softplus - p * d);
        dH.data()[i] = -d * p * (T(1) - p);
    }
    n.value = Mat<T>::Constant(1, 1, T(total));
    return out;
}

#define HN_INSTANTIATE_BINARY(T) \
    template Var<T> ste_bits(const Var<T>&); \
    template Var<T> gumbel_bits(const Var<T>&, const Var<T>&, const Var<T>&, const Mat<T>&, T, bool); \
    template Var<T> bit_entropy(const Var<T>&, const Var<T>&, const Var<T>&);

HN_INSTANTIATE_BINARY(float)
HN_INSTANTIATE_BINARY(double)

}  // namespace hn
