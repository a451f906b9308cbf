// autograd/gemm.h — the dense products behind matmul and affine (forward and backward).
//
// A GNN or a team policy is made of products of small or narrow matrices: 64 team rows
// x 64 x 256 for an LSTM's gates, 30 k block rows x 32 x 32 for a sampled layer. Two
// things make those fast here:
//   * libxsmm (when the build found Debian's libxsmm-dev): float products run through its
//     JIT-compiled kernels, 64 rows at a time, without packing the operands (Eigen's
//     general product packs both first; on these shapes that was 1.5-4.7x slower);
//   * tall, narrow products (rows >= 8x the widths, >= 1024 rows) split their rows over
//     the threads, one serial product per thread (Eigen split them over their few
//     columns: slower on two threads than on one).
// Everything else (double, wide products) is Eigen's product. HETNET_XSMM=0 in the
// environment turns libxsmm off at run time (to compare, or to rule it out).
#pragma once

#include "autograd/tensor.h"

namespace hn::gemm {

// y = a b, or y += a b when add; a (N x K), b (K x M); y already (N x M).
template <class T>
void nn(Mat<T>& y, const Mat<T>& a, const Mat<T>& b, bool add);
// y = g w^T, or y += g w^T; g (N x M), w (K x M); y already (N x K).
template <class T>
void nt(Mat<T>& y, const Mat<T>& g, const Mat<T>& w, bool add);
// The same with w's operand made beforehand by nt_operand (wt), so that many products with
// one w make it once (Tape::nt_operand caches a parameter's for a whole backward).
template <class T>
void nt_with(Mat<T>& y, const Mat<T>& g, const Mat<T>& w, const Mat<T>& wt, bool add);
// The operand nt_with needs for w: w^T, row-major, when float products run through libxsmm
// (its kernels take no transposed A); else wt is left empty (Eigen reads w as it is).
template <class T>
void nt_operand(Mat<T>& wt, const Mat<T>& w);
// y = a^T g, or y += a^T g; a (N x K), g (N x M); y already (K x M).
template <class T>
void tn(Mat<T>& y, const Mat<T>& a, const Mat<T>& g, bool add);

// Whether float products go through libxsmm (built with it, and HETNET_XSMM is not 0).
bool using_xsmm();

}  // namespace hn::gemm
