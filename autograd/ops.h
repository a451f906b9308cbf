// autograd/ops.h — the differentiable ops. Each op's forward, what it saves
// and its backward live together in ops.cpp (or graph/ for message passing).
//
// Shapes: (N, F) means N rows, F columns. "b broadcasts" means b may be
// (N, F), (1, F) (one row, repeated down), (N, 1) (one column, repeated
// across) or (1, 1); the gradient of b is reduced back to b's shape.
// Every op checks its shapes and throws ShapeError naming itself and the
// shapes; none relies on Eigen's (Release-disabled) assertions.
#pragma once

#include "autograd/random.h"
#include "autograd/tape.h"

#include <vector>

namespace hn {

// ---- linear algebra and elementwise arithmetic ----
template <class T> Var<T> matmul(const Var<T>& a, const Var<T>& b);  // (N,K)*(K,M) -> (N,M)
// x W + b in one node (the fused form of add(matmul(x, W), b), which stays
// its reference in the tests): x (N,K), W (K,M), b (1,M) -> (N,M)
template <class T> Var<T> affine(const Var<T>& x, const Var<T>& W, const Var<T>& b);
// The same for an x that is mostly zeros (one-hot observations): the cost is
// proportional to x's non-zeros, not to N*K. affine is its reference in the tests.
template <class T> Var<T> sparse_affine(const Var<T>& x, const Var<T>& W, const Var<T>& b);
// sum_i x_i W_i (+ b) in one node: an LSTM's gates from its input and its state, an R-GCN
// layer's relations and self term. One output written once, no sum node. b is optional (an
// empty Var: none). Its reference in the tests is add_n of matmuls and an affine.
// x_i (N,K_i), W_i (K_i,M), b (1,M) -> (N,M)
template <class T>
Var<T> affine_sum(const std::vector<Var<T>>& xs, const std::vector<Var<T>>& Ws, const Var<T>& b = Var<T>());
template <class T> Var<T> add(const Var<T>& a, const Var<T>& b);     // (N,F) + b, b broadcasts
template <class T> Var<T> sub(const Var<T>& a, const Var<T>& b);     // (N,F) - b, b broadcasts
template <class T> Var<T> mul(const Var<T>& a, const Var<T>& b);     // (N,F) .* b, b broadcasts
template <class T> Var<T> scale(const Var<T>& a, T s);               // s * a
// Per-head dot products with one weight row (a GAT layer's attention scores):
// x (N, K*F), w (1, K*F) -> (N, K), out(n, k) = sum_f x(n, kF+f) w(kF+f).
// One node; its reference in the tests is matmul(mul(x, w), head-sum matrix).
template <class T> Var<T> head_dot(const Var<T>& x, const Var<T>& w, Eigen::Index heads);
// The mean over heads (a GAT layer's last-layer merge): x (N, K*F) -> (N, F),
// out(n, f) = (1/K) sum_k x(n, kF+f). Its reference in the tests is matmul(x, head-mean matrix).
template <class T> Var<T> head_mean(const Var<T>& x, Eigen::Index heads);
template <class T> Var<T> add_scalar(const Var<T>& a, T s);          // a + s

// ---- activations (elementwise, shape-preserving) ----
template <class T> Var<T> relu(const Var<T>& a);
template <class T> Var<T> leaky_relu(const Var<T>& a, T slope = T(0.01));
template <class T> Var<T> elu(const Var<T>& a, T alpha = T(1));
template <class T> Var<T> tanh(const Var<T>& a);
template <class T> Var<T> sigmoid(const Var<T>& a);
// log(1 + e^x), computed as max(x, 0) + log1p(e^-|x|): no overflow for large |x|.
template <class T> Var<T> softplus(const Var<T>& a);
// x Phi(x), Phi the standard normal CDF (the exact form, as PyTorch's default gelu);
// d/dx = Phi(x) + x phi(x).
template <class T> Var<T> gelu(const Var<T>& a);
// Binary cross-entropy of logits x against targets y (same shape), elementwise:
// -y log sigmoid(x) - (1 - y) log(1 - sigmoid(x)) = max(x, 0) - x y + log1p(e^-|x|),
// stable for any x; reduce it with sum or mean. d/dx = sigmoid(x) - y, d/dy = -x.
template <class T> Var<T> bce_with_logits(const Var<T>& x, const Var<T>& y);
// The LSTM cell's state update, fused (PyTorch gate order i, f, g, o in the
// column blocks of z, (N, 4H)): lstm_c = sigmoid(z_f) * c_prev + sigmoid(z_i) * tanh(z_g),
// lstm_h = sigmoid(z_o) * tanh(c). Each is one node (instead of ten (N, H)-sized ones) that
// keeps the gates' activations it needs for its backward in its own state.
template <class T> Var<T> lstm_c(const Var<T>& z, const Var<T>& c_prev);  // (N,4H), (N,H) -> (N,H)
template <class T> Var<T> lstm_h(const Var<T>& z, const Var<T>& c);       // (N,4H), (N,H) -> (N,H)
template <class T> Var<T> exp(const Var<T>& a);
template <class T> Var<T> log(const Var<T>& a);  // natural log; non-positive input gives -inf/NaN

// ---- row-wise normalisation: each row of (N,F) independently ----
template <class T> Var<T> softmax_rows(const Var<T>& a);      // (N,F) -> (N,F), rows sum to 1
template <class T> Var<T> log_softmax_rows(const Var<T>& a);  // (N,F) -> (N,F)
// The classification loss: the mean over rows of -log softmax(logits row)[label], one fused
// node (sum(pick_cols(log_softmax_rows(x), labels)) / -N in one pass, its backward in one).
// (N,C) logits, N labels in [0, C) -> (1,1)
template <class T> Var<T> cross_entropy_rows(const Var<T>& logits, const std::vector<int>& labels);
// Each row to mean 0 and variance 1: (x - mean) / sqrt(var + eps), var biased (as
// PyTorch's LayerNorm without its affine part; LayerNorm in nn.h adds it). (N,F) -> (N,F)
template <class T> Var<T> layer_norm_rows(const Var<T>& a, T eps = T(1e-5));

// ---- regularisation ----
// Training: each entry zeroed with probability p, the rest scaled by 1 / (1 - p)
// (the mask drawn from rng, saved for backward). Evaluation (training = false)
// or p = 0: returns a itself, records nothing. p outside [0, 1) is refused.
template <class T> Var<T> dropout(const Var<T>& a, double p, Rng& rng, bool training = true);

// ---- reductions ----
template <class T> Var<T> sum(const Var<T>& a);        // (N,F) -> (1,1)
template <class T> Var<T> mean(const Var<T>& a);       // (N,F) -> (1,1); empty input -> 0
template <class T> Var<T> sum_rows(const Var<T>& a);   // (N,F) -> (N,1): each row's sum
template <class T> Var<T> mean_rows(const Var<T>& a);  // (N,F) -> (N,1): each row's mean

// ---- column blocks (heads, gates, streams) ----
template <class T> Var<T> concat_cols(const std::vector<Var<T>>& parts);  // same N -> (N, sum F_i)
template <class T> Var<T> concat_rows(const std::vector<Var<T>>& parts);  // same F -> (sum N_i, F)
// The sum of several same-shape tensors in one node (e.g. the results of the
// relations into one node type, plus a self term): all (N,F) -> (N,F)
template <class T> Var<T> add_n(const std::vector<Var<T>>& parts);
// The elementwise maximum of several same-shape tensors; the gradient goes to the input that
// won each entry (the first on ties; a NaN wins, so it propagates): all (N,F) -> (N,F)
template <class T> Var<T> max_n(const std::vector<Var<T>>& parts);
template <class T> Var<T> slice_cols(const Var<T>& a, Eigen::Index start, Eigen::Index width);  // (N,F) -> (N,width)
template <class T> Var<T> slice_rows(const Var<T>& a, Eigen::Index start, Eigen::Index count);  // (N,F) -> (count,F); all rows: a itself

// ---- row indexing: an adjoint pair, the primitives of message passing ----
// out[e] = X[idx[e]]: (N,F), idx of length E in [0,N) -> (E,F)
template <class T> Var<T> gather_rows(const Var<T>& x, const std::vector<int>& idx);
// out[idx[e]] += M[e]: (E,F), idx of length E in [0,n) -> (n,F); rows nobody hits stay 0
template <class T> Var<T> scatter_add_rows(const Var<T>& m, const std::vector<int>& idx, Eigen::Index n);
// out[i] = A(i, col[i]): (N,F), col of length N in [0,F) -> (N,1) (e.g. log-prob of the taken action)
template <class T> Var<T> pick_cols(const Var<T>& a, const std::vector<int>& col);

// ---- binary messages: bits with a straight-through gradient ----
// The straight-through threshold: out = 1 where x > 0, else 0 (NaN gives NaN); the backward
// passes the gradient unchanged (d out / dx := 1). (N,F) -> (N,F)
template <class T> Var<T> ste_bits(const Var<T>& x);
// A two-class Gumbel-Softmax sample per entry of e (N,F), its two logits l_k = w_k e + b_k
// from one Linear(1 -> 2) shared by every entry (w, b: (1,2)), so d = l1 - l0 =
// (w1 - w0) e + (b1 - b0). noise (N,F): the difference g1 - g0 of two standard Gumbel draws,
// i.e. a standard logistic draw (hashed_logistic in random.h; all zeros: the deterministic
// bit, 1 iff P(1) = sigmoid(d) > 1/2). soft = sigmoid((d + noise) / tau) is the relaxed
// sample of class 1. hard = true: out = 1 where d + noise > 0, else 0 (an exact sample,
// P(1) = sigmoid(d)), and the backward is soft's gradient (straight-through); hard = false:
// out = soft, the relaxation itself (the reference the tests compare the hard backward with).
// tau must be positive and finite. (N,F), (1,2), (1,2), (N,F) -> (N,F)
template <class T>
Var<T> gumbel_bits(const Var<T>& e, const Var<T>& w, const Var<T>& b, const Mat<T>& noise, T tau, bool hard = true);
// The summed entropy (nats) of the bits gumbel_bits(e, w, b, ...) samples: sum over the
// entries of H(p), p = sigmoid(d), d = (w1 - w0) e + (b1 - b0), H(p) = -p log p - (1-p) log(1-p)
// = softplus(d) - p d; 0 for a bit that is certain, log 2 for a fair coin. A penalty on it
// makes the messages decisive (rl/: --bit-entropy-coef). (N,F), (1,2), (1,2) -> (1,1)
template <class T> Var<T> bit_entropy(const Var<T>& e, const Var<T>& w, const Var<T>& b);

// ---- graph cutting ----
template <class T> Var<T> detach(const Var<T>& a);  // same value, no gradient flows back

}  // namespace hn
