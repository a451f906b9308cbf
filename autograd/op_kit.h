// autograd/op_kit.h — what a file that defines fused ops uses beside tape.h: the output
// buffer of the node an op pushed, its error, and the arithmetic of leaky ReLU and head_dot
// that fused kernels share with the plain ops. autograd's own op files and graph/'s kernels
// use it, and so may a user's op (tape.h's push() says how an op is written).
#pragma once

#include "autograd/tape.h"

#include <algorithm>
#include <string>

namespace hn::kit {

// The output buffer of the node behind v (the op writes its forward result here).
template <class T>
Mat<T>& value_of(const Var<T>& v) {
    return v.tape().node(v.id()).value;
}

// Leaky ReLU's value as max(x, 0) + slope min(x, 0): exactly x or slope x (NaN for NaN), and
// unlike `x > 0 ? x : slope x`, which GCC 12 compiles to a branch (mispredicted on random
// signs), vectorised without AVX-512's masks.
template <class T>
inline T leaky_relu_value(T x, T slope) {
    return std::max(x, T(0)) + slope * std::min(x, T(0));
}

// head_dot's shapes, for ops that fuse it: x (N, K*F) and w (1, K*F) with K >= 1 heads.
template <class T>
bool head_dot_shapes_fit(const Mat<T>& x, const Mat<T>& w, Eigen::Index K) {
    return K >= 1 && x.cols() % K == 0 && w.rows() == 1 && w.cols() == x.cols();
}

// head_dot's arithmetic, for ops that fuse it (graph::sorted::gat_attention_from_features).
// Forward: y = x A, A the (K*F, K) block-diagonal matrix of w (1, K*F), built into `blocks`.
template <class T>
void head_dot_forward(Mat<T>& y, const Mat<T>& x, const Mat<T>& w, Eigen::Index K, Mat<T>& blocks);
// Backward, given g = dL/dy (N, K): dx = g A^T (assigned when dx_fresh, else added) when dx is
// given; dw += the diagonal blocks of x^T g when dw is given. blocks, product: scratch buffers.
template <class T>
void head_dot_backward(const Mat<T>& g, const Mat<T>& x, const Mat<T>& w, Eigen::Index K, Mat<T>* dx, bool dx_fresh,
                       Mat<T>* dw, Mat<T>& blocks, Mat<T>& product);

// Throws ShapeError "op: what".
[[noreturn]] inline void fail(const char* op, const std::string& what) {
    throw ShapeError(std::string(op) + ": " + what);
}

}  // namespace hn::kit
