// Every op's gradient against central differences, in double; shape errors.
#include "autograd/gemm.h"
#include "autograd/gradcheck.h"
#include "autograd/ops.h"

#include <catch2/catch.hpp>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

using namespace hn;

namespace {

Parameter<double> rand_param(const char* name, Eigen::Index r, Eigen::Index c, uint64_t seed, double lo = -1.0,
                             double hi = 1.0) {
    Rng rng(seed);
    Matd m(r, c);
    for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = rng.uniform(lo, hi);
    return Parameter<double>(name, m);
}

// Values away from the kinks of relu / leaky_relu / elu at 0, so the central
// difference never straddles one.
Parameter<double> away_from_zero(const char* name, Eigen::Index r, Eigen::Index c, uint64_t seed) {
    Parameter<double> p = rand_param(name, r, c, seed);
    for (Eigen::Index i = 0; i < p.value.size(); ++i) {
        double& v = p.value.data()[i];
        v = v < 0 ? v - 0.1 : v + 0.1;
    }
    return p;
}

#define REQUIRE_GRADCHECK(expr, ...)                      \
    do {                                                  \
        auto res_ = gradcheck(expr, {__VA_ARGS__});       \
        INFO(res_.message);                               \
        REQUIRE(res_.ok);                                 \
    } while (0)

// The fused op and its composed reference give the same value and the same
// gradient to every parameter, for one random seed gradient of the output's shape.
using Build = std::function<Var<double>(Tape<double>&)>;
void require_equal_to_reference(const Build& fused, const Build& reference, const std::vector<Parameter<double>*>& params) {
    Tape<double> t;
    std::vector<Matd> grads[2];
    Matd value[2], R;
    int k = 0;
    for (const Build* f : {&fused, &reference}) {
        for (auto* p : params) p->grad.setZero();
        t.clear();
        Var<double> y = (*f)(t);
        if (R.size() == 0) R = Matd::Random(y.rows(), y.cols());
        t.backward(y, R);
        value[k] = y.value();
        for (auto* p : params) grads[k].push_back(p->grad);
        ++k;
    }
    REQUIRE(value[0].isApprox(value[1]));
    for (size_t i = 0; i < params.size(); ++i) {
        INFO(params[i]->name);
        REQUIRE(grads[0][i].isApprox(grads[1][i]));
    }
}

}  // namespace

TEST_CASE("gradcheck: matmul", "[ops][grad]") {
    auto a = rand_param("a", 3, 4, 1), b = rand_param("b", 4, 5, 2);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return matmul(t.param(a), t.param(b)); }, &a, &b);
}

TEST_CASE("gradcheck: affine, and it equals its composed reference add(matmul(x, W), b)", "[ops][grad]") {
    auto x = rand_param("x", 5, 3, 1), W = rand_param("W", 3, 4, 2), b = rand_param("b", 1, 4, 3);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return affine(t.param(x), t.param(W), t.param(b)); }, &x, &W, &b);
    require_equal_to_reference([&](Tape<double>& t) { return affine(t.param(x), t.param(W), t.param(b)); },
                               [&](Tape<double>& t) { return add(matmul(t.param(x), t.param(W)), t.param(b)); },
                               {&x, &W, &b});
    Tape<double> t;
    REQUIRE_THROWS_WITH(affine(t.param(x), t.param(W), t.param(x)),
                        "affine: (5x3) * (3x4) + (5x3): need x (N,K), W (K,M), b (1,M)");
}

TEST_CASE("gradcheck: affine_sum, and it equals its composed reference add_n(affine, matmul, ...)", "[ops][grad]") {
    auto x1 = rand_param("x1", 5, 3, 1), W1 = rand_param("W1", 3, 4, 2), x2 = rand_param("x2", 5, 2, 3),
         W2 = rand_param("W2", 2, 4, 4), b = rand_param("b", 1, 4, 5), x3 = rand_param("x3", 5, 1, 6),
         W3 = rand_param("W3", 1, 4, 7);
    auto two = [&](Tape<double>& t) { return affine_sum<double>({t.param(x1), t.param(x2)}, {t.param(W1), t.param(W2)}, t.param(b)); };
    REQUIRE_GRADCHECK(two, &x1, &W1, &x2, &W2, &b);
    require_equal_to_reference(two, [&](Tape<double>& t) {
        return add(affine(t.param(x1), t.param(W1), t.param(b)), matmul(t.param(x2), t.param(W2)));
    }, {&x1, &W1, &x2, &W2, &b});
    // three terms and no bias
    auto three = [&](Tape<double>& t) {
        return affine_sum<double>({t.param(x1), t.param(x2), t.param(x3)}, {t.param(W1), t.param(W2), t.param(W3)});
    };
    REQUIRE_GRADCHECK(three, &x1, &W1, &x2, &W2, &x3, &W3);
    require_equal_to_reference(three, [&](Tape<double>& t) {
        return add_n<double>({matmul(t.param(x1), t.param(W1)), matmul(t.param(x2), t.param(W2)), matmul(t.param(x3), t.param(W3))});
    }, {&x1, &W1, &x2, &W2, &x3, &W3});
    // one input in two terms (its gradient gets both), and a constant input (no gradient asked)
    auto W4 = rand_param("W4", 3, 4, 8);
    require_equal_to_reference(
        [&](Tape<double>& t) {
            Var<double> x = t.param(x1);
            return affine_sum<double>({x, x}, {t.param(W1), t.param(W4)}, t.param(b));
        },
        [&](Tape<double>& t) { return add(affine(t.param(x1), t.param(W1), t.param(b)), matmul(t.param(x1), t.param(W4))); },
        {&x1, &W1, &W4, &b});
    require_equal_to_reference(
        [&](Tape<double>& t) { return affine_sum<double>({t.param(x1), t.constant(x2.value)}, {t.param(W1), t.param(W2)}, t.param(b)); },
        [&](Tape<double>& t) {
            return add(affine(t.param(x1), t.param(W1), t.param(b)), matmul(t.constant(x2.value), t.param(W2)));
        },
        {&x1, &W1, &W2, &b});
    Tape<double> t;
    REQUIRE_THROWS_WITH(affine_sum<double>({t.param(x1), t.param(x2)}, {t.param(W1), t.param(W1)}, t.param(b)),
                        "affine_sum: term 1: (5x2) * (3x4), term 0: (5x3) * (3x4): need every x_i (N,K_i), W_i (K_i,M)");
    REQUIRE_THROWS_WITH(affine_sum<double>({t.param(x1)}, {t.param(W1), t.param(W2)}),
                        "affine_sum: 1 inputs and 2 weights: need as many of each, at least one");
    REQUIRE_THROWS_WITH(affine_sum<double>({t.param(x1)}, {t.param(W1)}, t.param(x3)),
                        "affine_sum: bias (5x1): need (1,4)");
}

TEST_CASE("matmul and affine on tall inputs split their rows over two threads: the same values and gradients",
          "[ops][threads]") {
    // 4096 x 32 x 16: tall and narrow, above the split's threshold (rows >= 8 x the widths,
    // >= 1024 rows, >= 2^20 multiply-adds), so forward, dx and dW take their row-split paths
    const Eigen::Index N = 4096, K = 32, M = 16;
    auto x = rand_param("x", N, K, 1), W = rand_param("W", K, M, 2), b = rand_param("b", 1, M, 3);
    const Matd G = Matd::Random(N, M);
    REQUIRE(N * K * M >= (1L << 20));
    const int saved = omp_get_max_threads();
    omp_set_num_threads(2);
    for (const bool with_bias : {false, true}) {
        INFO((with_bias ? "affine" : "matmul"));
        for (auto* p : {&x, &W, &b}) p->grad.setZero();
        Tape<double> t;
        Var<double> xv = t.param(x);
        // x is used twice (the second through a slice): its gradient accumulates onto the first
        Var<double> y = with_bias ? affine(xv, t.param(W), t.param(b)) : matmul(xv, t.param(W));
        Var<double> y2 = matmul(slice_rows(xv, 0, N), t.param(W));
        t.backward(add(y, y2), G);
        const Matd ref = x.value * W.value + (with_bias ? Matd(b.value.replicate(N, 1)) : Matd::Zero(N, M));
        REQUIRE(y.value().isApprox(ref, 1e-13));
        REQUIRE(x.grad.isApprox(2.0 * G * W.value.transpose(), 1e-13));
        REQUIRE(W.grad.isApprox(2.0 * x.value.transpose() * G, 1e-13));
        if (with_bias) REQUIRE(b.grad.isApprox(G.colwise().sum(), 1e-13));
    }
    omp_set_num_threads(saved);
}

TEST_CASE("row gathers, the cross-entropy and elementwise maps on two threads give the one-thread bits",
          "[ops][threads]") {
    // sizes above hn::kParallelWork, so each op takes its shared path; repeated gather indices
    // (several entries adding into one gradient row) included
    const Eigen::Index N = 3000, C = 24;
    auto x = rand_param("x", N, C, 4);
    Rng rng(9);
    std::vector<int> idx(5000), labels(5000);
    for (int& i : idx) i = int(rng.below(uint64_t(N / 10)));  // about 17 entries per gathered row
    for (int& l : labels) l = int(rng.below(uint64_t(C)));
    auto run = [&](int threads) {
        const int saved = omp_get_max_threads();
        omp_set_num_threads(threads);
        x.grad.setZero();
        Tape<double> t;
        Var<double> g = gather_rows(t.param(x), idx);               // (5000, C)
        Var<double> loss = cross_entropy_rows(add(relu(g), tanh(g)), labels);
        t.backward(loss);
        omp_set_num_threads(saved);
        return std::make_pair(loss.value()(0, 0), Matd(x.grad));
    };
    const auto one = run(1), two = run(2);
    REQUIRE(one.first == two.first);
    REQUIRE(one.second.cwiseNotEqual(two.second).count() == 0);
    REQUIRE(one.second.cwiseAbs().maxCoeff() > 0);
}

TEST_CASE("gemm: float products (libxsmm's kernels when built with them) equal double Eigen products", "[ops][gemm]") {
    INFO("libxsmm: " << (gemm::using_xsmm() ? "on" : "off"));
    // rows across the 64-row blocks and their tails; widths from 1 to wider than the kernels take
    const int rows[] = {0, 1, 5, 63, 64, 65, 130, 1100};
    const int widths[] = {1, 3, 8, 32, 64, 256, 300};
    Rng rng(17);
    auto random = [&](Eigen::Index r, Eigen::Index c) {
        Matf m(r, c);
        for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = float(rng.uniform(-1, 1));
        return m;
    };
    // relative to the size of the terms: float rounding of a K-term sum
    auto close = [](const Matf& got, const Matd& want, Eigen::Index terms) {
        if (want.size() == 0) return got.rows() == want.rows() && got.cols() == want.cols();
        const double tol = 1e-6 * double(terms + 1) * std::max(1.0, want.cwiseAbs().maxCoeff());
        return got.rows() == want.rows() && got.cols() == want.cols() &&
               (got.size() == 0 || (got.cast<double>() - want).cwiseAbs().maxCoeff() <= tol);
    };
    for (int N : rows)
        for (int K : widths)
            for (int M : {1, 8, 32, 64, 256}) {
                INFO("N " << N << ", K " << K << ", M " << M);
                const Matf a = random(N, K), b = random(K, M), g = random(N, M), y0 = random(N, M);
                const Matf dx0 = random(N, K), dw0 = random(K, M);
                const Matd A = a.cast<double>(), B = b.cast<double>(), G = g.cast<double>();
                Matf y(N, M), dx(N, K), dw(K, M);
                gemm::nn(y, a, b, false);
                REQUIRE(close(y, A * B, K));
                y = y0;
                gemm::nn(y, a, b, true);
                REQUIRE(close(y, y0.cast<double>() + A * B, K));
                gemm::nt(dx, g, b, false);
                REQUIRE(close(dx, G * B.transpose(), M));
                dx = dx0;
                gemm::nt(dx, g, b, true);
                REQUIRE(close(dx, dx0.cast<double>() + G * B.transpose(), M));
                gemm::tn(dw, a, g, false);
                REQUIRE(close(dw, A.transpose() * G, N));
                dw = dw0;
                gemm::tn(dw, a, g, true);
                REQUIRE(close(dw, dw0.cast<double>() + A.transpose() * G, N));
            }
}

TEST_CASE("gradcheck: head_mean, and it equals its composed reference matmul(x, head-mean matrix)", "[ops][grad]") {
    const Eigen::Index K = 3, F = 2;
    auto x = rand_param("x", 4, K * F, 1);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return head_mean(t.param(x), K); }, &x);
    Matd M = Matd::Zero(K * F, F);  // averages the heads' f-th columns
    for (Eigen::Index k = 0; k < K; ++k) M.block(k * F, 0, F, F) = Matd::Identity(F, F) / double(K);
    require_equal_to_reference([&](Tape<double>& t) { return head_mean(t.param(x), K); },
                               [&](Tape<double>& t) { return matmul(t.param(x), t.constant(M)); }, {&x});
    // used twice: the second backward adds to the first
    require_equal_to_reference([&](Tape<double>& t) { Var<double> v = t.param(x); return add(head_mean(v, K), head_mean(v, K)); },
                               [&](Tape<double>& t) { return scale(matmul(t.param(x), t.constant(M)), 2.0); }, {&x});
    Tape<double> t;
    REQUIRE_THROWS_WITH(head_mean(t.param(x), 4), "head_mean: (4x6) with 4 heads: need x (N, K*F), K >= 1");
}

TEST_CASE("gradcheck: head_dot, and it equals its composed reference matmul(mul(x, w), head-sum matrix)", "[ops][grad]") {
    const Eigen::Index K = 3, F = 2;
    auto x = rand_param("x", 4, K * F, 1), w = rand_param("w", 1, K * F, 2);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return head_dot(t.param(x), t.param(w), K); }, &x, &w);
    Matd S = Matd::Zero(K * F, K);  // sums each head's F columns
    for (Eigen::Index k = 0; k < K; ++k) S.block(k * F, k, F, 1).setOnes();
    require_equal_to_reference([&](Tape<double>& t) { return head_dot(t.param(x), t.param(w), K); },
                               [&](Tape<double>& t) { return matmul(mul(t.param(x), t.param(w)), t.constant(S)); },
                               {&x, &w});
    Tape<double> t;
    REQUIRE_THROWS_WITH(head_dot(t.param(x), t.param(w), 4),
                        "head_dot: (4x6) and (1x6) with 4 heads: need x (N, K*F), w (1, K*F), K >= 1");
}

TEST_CASE("sparse_affine equals affine on a mostly-zero input, and passes gradcheck", "[ops][grad]") {
    auto x = rand_param("x", 6, 9, 31), W = rand_param("W", 9, 4, 32), b = rand_param("b", 1, 4, 33);
    for (Eigen::Index i = 0; i < x.value.size(); ++i)
        if (i % 3 != 0) x.value.data()[i] = 0.0;  // two thirds zeros
    x.value.row(2).setZero();                   // and a row with none
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return sparse_affine(t.param(x), t.param(W), t.param(b)); }, &x, &W, &b);
    Tape<double> t;
    Matd R = Matd::Random(6, 4);
    for (auto* p : {&x, &W, &b}) p->grad.setZero();
    auto s = sparse_affine(t.param(x), t.param(W), t.param(b));
    t.backward(s, R);
    const Matd ys = s.value(), gW = W.grad, gb = b.grad;
    for (auto* p : {&x, &W, &b}) p->grad.setZero();
    t.clear();
    auto d = affine(t.param(x), t.param(W), t.param(b));
    t.backward(d, R);
    REQUIRE(ys.isApprox(d.value()));
    REQUIRE(gW.isApprox(W.grad));
    REQUIRE(gb.isApprox(b.grad));
}

TEST_CASE("gradcheck: add, sub, mul with every broadcast shape", "[ops][grad]") {
    auto a = rand_param("a", 3, 4, 1);
    for (auto [r, c] : {std::pair<int, int>{3, 4}, {1, 4}, {3, 1}, {1, 1}}) {
        auto b = rand_param("b", r, c, 2);
        INFO("b is " << r << "x" << c);
        REQUIRE_GRADCHECK([&](Tape<double>& t) { return add(t.param(a), t.param(b)); }, &a, &b);
        REQUIRE_GRADCHECK([&](Tape<double>& t) { return sub(t.param(a), t.param(b)); }, &a, &b);
        REQUIRE_GRADCHECK([&](Tape<double>& t) { return mul(t.param(a), t.param(b)); }, &a, &b);
    }
}

TEST_CASE("gradcheck: an input used twice accumulates both paths", "[ops][grad]") {
    auto a = rand_param("a", 2, 3, 3);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { auto x = t.param(a); return mul(x, add(x, x)); }, &a);
}

TEST_CASE("gradcheck: scale and add_scalar", "[ops][grad]") {
    auto a = rand_param("a", 2, 5, 4);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return scale(t.param(a), -2.5); }, &a);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return add_scalar(t.param(a), 0.7); }, &a);
}

TEST_CASE("gradcheck: activations", "[ops][grad]") {
    auto a = away_from_zero("a", 4, 6, 5);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return relu(t.param(a)); }, &a);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return leaky_relu(t.param(a), 0.2); }, &a);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return elu(t.param(a), 1.3); }, &a);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return tanh(t.param(a)); }, &a);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return sigmoid(t.param(a)); }, &a);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return exp(t.param(a)); }, &a);
    auto pos = rand_param("pos", 4, 6, 6, 0.2, 3.0);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return log(t.param(pos)); }, &pos);
}

TEST_CASE("gradcheck: gelu, which equals x Phi(x)", "[ops][grad]") {
    auto a = rand_param("a", 4, 5, 43, -4.0, 4.0);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return gelu(t.param(a)); }, &a);
    Tape<double> t;
    Matd ref(4, 5);
    for (Eigen::Index i = 0; i < ref.size(); ++i) {
        const double x = a.value.data()[i];
        ref.data()[i] = x * 0.5 * std::erfc(-x / std::sqrt(2.0));
    }
    REQUIRE(gelu(t.param(a)).value().isApprox(ref, 1e-12));
}

TEST_CASE("gradcheck: softplus and bce_with_logits, which equal their definitions and stay finite for large logits",
          "[ops][grad]") {
    auto a = rand_param("a", 4, 5, 41, -4.0, 4.0), y = rand_param("y", 4, 5, 42, 0.0, 1.0);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return softplus(t.param(a)); }, &a);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return bce_with_logits(t.param(a), t.param(y)); }, &a, &y);
    Tape<double> t;
    Matd sp_ref(4, 5), bce_ref(4, 5);  // the definitions, element by element
    for (Eigen::Index i = 0; i < sp_ref.size(); ++i) {
        const double x = a.value.data()[i], yy = y.value.data()[i], sig = 1.0 / (1.0 + std::exp(-x));
        sp_ref.data()[i] = std::log(1.0 + std::exp(x));
        bce_ref.data()[i] = -(yy * std::log(sig) + (1.0 - yy) * std::log(1.0 - sig));
    }
    REQUIRE(softplus(t.param(a)).value().isApprox(sp_ref, 1e-12));
    REQUIRE(bce_with_logits(t.param(a), t.param(y)).value().isApprox(bce_ref, 1e-12));
    Matd big(1, 4);
    big << -800, -30, 30, 800;  // e^800 overflows: the stable forms must not
    Matd ones = Matd::Ones(1, 4);
    const Matd sp = softplus(t.constant(big)).value(), l = bce_with_logits(t.constant(big), t.constant(ones)).value();
    REQUIRE(sp.allFinite());
    REQUIRE(sp(0, 3) == 800.0);
    REQUIRE(sp(0, 0) == Approx(0.0).margin(1e-300));
    REQUIRE(l.allFinite());
    REQUIRE(l(0, 0) == Approx(800.0));  // a confident wrong logit costs |x|
    REQUIRE(l(0, 3) == Approx(0.0).margin(1e-300));
    REQUIRE_THROWS_WITH(bce_with_logits(t.constant(big), t.constant(Matd::Ones(2, 4))),
                        "bce_with_logits: logits (1x4) and targets (2x4) differ in shape");
}

TEST_CASE("gradcheck: the fused LSTM state ops, and they equal their composition", "[ops][grad]") {
    const Eigen::Index N = 3, H = 4;
    auto z = rand_param("z", N, 4 * H, 31, -2.0, 2.0), c = rand_param("c", N, H, 32);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return lstm_c(t.param(z), t.param(c)); }, &z, &c);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return lstm_h(t.param(z), t.param(c)); }, &z, &c);
    // both at once, as LSTMCell uses them: z feeds both, and h reads the new c
    auto both = [&](Tape<double>& t) {
        Var<double> zz = t.param(z);
        Var<double> cn = lstm_c(zz, t.param(c));
        return mul(lstm_h(zz, cn), cn);
    };
    REQUIRE_GRADCHECK(both, &z, &c);
    Tape<double> t;
    Var<double> zz = t.param(z), cp = t.param(c);
    Var<double> i = sigmoid(slice_cols(zz, 0, H)), f = sigmoid(slice_cols(zz, H, H));
    Var<double> g = tanh(slice_cols(zz, 2 * H, H)), o = sigmoid(slice_cols(zz, 3 * H, H));
    Var<double> c_ref = add(mul(f, cp), mul(i, g));
    Var<double> h_ref = mul(o, tanh(c_ref));
    Var<double> c_new = lstm_c(zz, cp);
    REQUIRE(c_new.value().isApprox(c_ref.value(), 1e-14));
    REQUIRE(lstm_h(zz, c_new).value().isApprox(h_ref.value(), 1e-14));
    REQUIRE_THROWS_WITH(lstm_c(zz, t.param(z)), Catch::Contains("lstm_c") && Catch::Contains("need z (N, 4H)"));
}

TEST_CASE("gradcheck: row-wise softmax and log_softmax", "[ops][grad]") {
    auto a = rand_param("a", 5, 7, 7, -3.0, 3.0);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return softmax_rows(t.param(a)); }, &a);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return log_softmax_rows(t.param(a)); }, &a);
}

TEST_CASE("cross_entropy_rows: the composed loss's value and gradient, gradcheck, stable, bad labels refused",
          "[ops][grad]") {
    auto a = rand_param("a", 6, 4, 11, -3.0, 3.0);
    const std::vector<int> y = {0, 3, 1, 1, 2, 0};
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return cross_entropy_rows(t.param(a), y); }, &a);
    // the same as the three ops it fuses, value and gradient
    Tape<double> t1, t2;
    a.grad.setZero();
    auto fused = cross_entropy_rows(t1.param(a), y);
    t1.backward(fused);
    const Matd g1 = a.grad;
    a.grad.setZero();
    auto composed = scale(sum(pick_cols(log_softmax_rows(t2.param(a)), y)), -1.0 / 6.0);
    t2.backward(composed);
    REQUIRE(fused.value()(0, 0) == Approx(composed.value()(0, 0)).epsilon(1e-12));
    REQUIRE(g1.isApprox(a.grad, 1e-12));
    a.grad.setZero();
    Tape<double> t;
    Matd big(2, 3);
    big << 1000, 1001, 1002, -1000, -1000, -1000;
    auto l = cross_entropy_rows(t.constant(big), {2, 0});
    REQUIRE(l.value()(0, 0) == Approx((std::log(1 + std::exp(-1.0) + std::exp(-2.0)) + std::log(3.0)) / 2));
    REQUIRE_THROWS_WITH(cross_entropy_rows(t.constant(big), {2, 3}),
                        Catch::Contains("cross_entropy_rows") && Catch::Contains("label 3 of row 1 is outside [0, 3)"));
    REQUIRE_THROWS_WITH(cross_entropy_rows(t.constant(big), {-1, 0}), Catch::Contains("label -1 of row 0"));
    REQUIRE_THROWS_WITH(cross_entropy_rows(t.constant(big), {0}), Catch::Contains("1 labels for logits (2x3): need one per row"));
}

TEST_CASE("softmax rows are stable for large inputs and sum to one", "[ops]") {
    Tape<double> t;
    Matd x(2, 3);
    x << 1000, 1001, 1002, -1000, -1000, -1000;
    auto y = softmax_rows(t.constant(x));
    auto ly = log_softmax_rows(t.constant(x));
    REQUIRE(y.value().allFinite());
    REQUIRE(ly.value().allFinite());
    REQUIRE(y.value().row(0).sum() == Approx(1.0));
    REQUIRE(y.value()(1, 0) == Approx(1.0 / 3.0));
    REQUIRE(ly.value()(0, 2) == Approx(-std::log(1 + std::exp(-1.0) + std::exp(-2.0))));
}

TEST_CASE("gradcheck: reductions", "[ops][grad]") {
    auto a = rand_param("a", 3, 4, 8);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return sum(t.param(a)); }, &a);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return mean(t.param(a)); }, &a);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return sum_rows(t.param(a)); }, &a);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return mean_rows(t.param(a)); }, &a);
}

TEST_CASE("reductions of empty tensors are zero, not NaN", "[ops]") {
    Tape<double> t;
    auto e = t.leaf(Matd(0, 3));
    REQUIRE(mean(e).value()(0, 0) == 0.0);
    REQUIRE(sum(e).value()(0, 0) == 0.0);
    REQUIRE(mean_rows(t.leaf(Matd(2, 0))).value().isZero());
}

TEST_CASE("gradcheck: slice_rows; the whole range is the input itself", "[ops][grad]") {
    auto a = rand_param("a", 5, 3, 4);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return slice_rows(t.param(a), 1, 3); }, &a);
    Tape<double> t;
    Var<double> x = t.param(a);
    REQUIRE(slice_rows(x, 2, 2).value() == a.value.middleRows(2, 2));
    REQUIRE(slice_rows(x, 0, 5).id() == x.id());
    REQUIRE_THROWS_WITH(slice_rows(x, 4, 2), "slice_rows: rows [4, 6) do not fit in (5x3)");
}

TEST_CASE("gradcheck: concat_cols and slice_cols", "[ops][grad]") {
    auto a = rand_param("a", 3, 2, 9), b = rand_param("b", 3, 5, 10), c = rand_param("c", 3, 1, 11);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return concat_cols<double>({t.param(a), t.param(b), t.param(c)}); },
                      &a, &b, &c);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return slice_cols(t.param(b), 1, 3); }, &b);
    auto d = rand_param("d", 2, 5, 22);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return concat_rows<double>({t.param(b), t.param(d), t.param(b)}); }, &b, &d);
    // slicing the concatenation back gives the parts
    Tape<double> t;
    auto cat = concat_cols<double>({t.param(a), t.param(b)});
    REQUIRE(slice_cols(cat, 2, 5).value() == b.value);
}

TEST_CASE("gradcheck: gather_rows and scatter_add_rows, with repeats and untouched rows", "[ops][grad]") {
    auto x = rand_param("x", 5, 3, 12);
    const std::vector<int> idx = {4, 0, 4, 2, 4, 0};  // row 1 and 3 never gathered; row 4 three times
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return gather_rows(t.param(x), idx); }, &x);
    auto m = rand_param("m", 6, 3, 13);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return scatter_add_rows(t.param(m), idx, 7); }, &m);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return gather_rows(t.param(x), std::vector<int>{}); }, &x);
}

TEST_CASE("gather and scatter are adjoint: <gather(X), M> == <X, scatter(M)>", "[ops]") {
    auto x = rand_param("x", 5, 3, 14), m = rand_param("m", 6, 3, 15);
    const std::vector<int> idx = {1, 1, 3, 0, 4, 4};
    Tape<double> t;
    double lhs = gather_rows(t.param(x), idx).value().cwiseProduct(m.value).sum();
    double rhs = x.value.cwiseProduct(scatter_add_rows(t.param(m), idx, 5).value()).sum();
    REQUIRE(lhs == Approx(rhs).epsilon(1e-12));
    REQUIRE(scatter_add_rows(t.param(m), idx, 5).value().row(2).isZero());
}

TEST_CASE("gradcheck: pick_cols", "[ops][grad]") {
    auto a = rand_param("a", 4, 3, 16);
    REQUIRE_GRADCHECK([&](Tape<double>& t) { return pick_cols(t.param(a), {2, 0, 0, 1}); }, &a);
}

TEST_CASE("detach stops the gradient", "[ops]") {
    auto a = rand_param("a", 2, 2, 17);
    Tape<double> t;
    auto x = t.param(a);
    auto y = sum(add(x, mul(detach(x), x)));  // dy/dx = 1 + detach(x) (the detached factor is constant)
    a.grad.setZero();
    t.backward(y);
    REQUIRE(a.grad.isApprox((a.value.array() + 1.0).matrix()));
}

TEST_CASE("a composed expression (two-layer net with loss) passes gradcheck", "[ops][grad]") {
    auto x = rand_param("x", 6, 4, 18), w1 = rand_param("w1", 4, 8, 19), w2 = rand_param("w2", 8, 3, 20);
    REQUIRE_GRADCHECK([&](Tape<double>& t) {
        auto h = tanh(matmul(t.param(x), t.param(w1)));
        auto lp = log_softmax_rows(matmul(h, t.param(w2)));
        return mean(pick_cols(lp, {0, 1, 2, 0, 1, 2}));
    }, &x, &w1, &w2);
}

// ---------------------------------------------------------------- the checker can fail
namespace {
// y = 2x with a backward that forgets the factor 2.
Var<double> broken_double(const Var<double>& a) {
    Tape<double>& t = a.tape();
    Var<double> out = t.push("broken", [](Tape<double>& t, Node<double>& n) { t.grad_of(n.in[0]) += n.grad; }, {a});
    t.node(out.id()).value = 2.0 * a.value();
    return out;
}
// y = x^2 with the correct backward, as the control.
Var<double> right_square(const Var<double>& a) {
    Tape<double>& t = a.tape();
    Var<double> out = t.push("square", [](Tape<double>& t, Node<double>& n) {
        t.grad_of(n.in[0]) += 2.0 * n.grad.cwiseProduct(t.value(n.in[0]));
    }, {a});
    t.node(out.id()).value = a.value().cwiseProduct(a.value());
    return out;
}
}  // namespace

TEST_CASE("gradcheck rejects a deliberately wrong backward and accepts the right one", "[ops][grad]") {
    auto a = rand_param("a", 3, 3, 21);
    auto bad = gradcheck([&](Tape<double>& t) { return broken_double(t.param(a)); }, {&a});
    REQUIRE_FALSE(bad.ok);
    REQUIRE(bad.message.find("'a'") != std::string::npos);
    auto good = gradcheck([&](Tape<double>& t) { return right_square(t.param(a)); }, {&a});
    REQUIRE(good.ok);
}

// ---------------------------------------------------------------- bad input
TEST_CASE("shape mismatches throw ShapeError naming the op and both shapes", "[ops][errors]") {
    Tape<float> t;
    auto a = t.constant(Matf::Zero(3, 4));
    auto b = t.constant(Matf::Zero(5, 2));
    auto msg = [](auto f) {
        try {
            f();
        } catch (const ShapeError& e) {
            return std::string(e.what());
        }
        return std::string("no exception");
    };
    REQUIRE(msg([&] { matmul(a, b); }) == "matmul: (3x4) * (5x2): inner sizes differ");
    REQUIRE(msg([&] { add(a, b); }).find("add: (3x4) and (5x2)") == 0);
    REQUIRE(msg([&] { mul(a, t.constant(Matf::Zero(3, 2))); }).find("mul: (3x4) and (3x2)") == 0);
    REQUIRE(msg([&] { concat_cols<float>({a, b}); }).find("concat_cols") == 0);
    REQUIRE(msg([&] { slice_cols(a, 2, 3); }) == "slice_cols: columns [2, 5) do not fit in (3x4)");
    REQUIRE(msg([&] { gather_rows(a, {0, 3}); }) ==
            "gather_rows: index 3 at position 1 is outside [0, 3) of the source (3x4)");
    REQUIRE(msg([&] { gather_rows(a, {-1}); }).find("index -1") != std::string::npos);
    REQUIRE(msg([&] { scatter_add_rows(a, {0, 1}, 4); }).find("scatter_add_rows: got 2 indices") == 0);
    REQUIRE(msg([&] { scatter_add_rows(a, {0, 1, 9}, 4); }).find("outside [0, 4)") != std::string::npos);
    REQUIRE(msg([&] { pick_cols(a, {0, 1, 4}); }).find("pick_cols: index 4") == 0);
}

TEST_CASE("NaN propagates through every elementwise and row op", "[ops][nan]") {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    using Op = std::function<Var<float>(const Var<float>&)>;
    // elementwise: the NaN's own cell is NaN
    const std::vector<std::pair<const char*, Op>> cellwise = {
        {"relu", [](const Var<float>& x) { return relu(x); }},
        {"leaky_relu", [](const Var<float>& x) { return leaky_relu(x); }},
        {"elu", [](const Var<float>& x) { return elu(x); }},
        {"tanh", [](const Var<float>& x) { return hn::tanh(x); }},
        {"sigmoid", [](const Var<float>& x) { return sigmoid(x); }},
        {"softplus", [](const Var<float>& x) { return softplus(x); }},
        {"gelu", [](const Var<float>& x) { return gelu(x); }},
        {"bce_with_logits", [](const Var<float>& x) { return bce_with_logits(x, x); }},
        {"exp", [](const Var<float>& x) { return hn::exp(x); }},
        {"log", [](const Var<float>& x) { return hn::log(x); }},
        {"scale", [](const Var<float>& x) { return scale(x, 2.0f); }},
        {"add_scalar", [](const Var<float>& x) { return add_scalar(x, 1.0f); }},
        {"mul", [](const Var<float>& x) { return mul(x, x); }},
        {"lstm_c", [](const Var<float>& x) { return lstm_c(concat_cols<float>({x, x, x, x}), x); }},
        {"lstm_h", [](const Var<float>& x) { return lstm_h(concat_cols<float>({x, x, x, x}), x); }},
        {"dropout", [](const Var<float>& x) {  // a dropped NaN stays NaN (NaN * 0)
            static Rng rng(1);
            return dropout(x, 0.5, rng);
        }},
    };
    // row ops: the NaN's row is NaN; reductions: NaN
    const std::vector<std::pair<const char*, Op>> rowwise = {
        {"softmax_rows", [](const Var<float>& x) { return softmax_rows(x); }},
        {"log_softmax_rows", [](const Var<float>& x) { return log_softmax_rows(x); }},
        {"sum_rows", [](const Var<float>& x) { return sum_rows(x); }},
        {"mean_rows", [](const Var<float>& x) { return mean_rows(x); }},
        {"head_dot", [](const Var<float>& x) { return head_dot(x, x.tape().constant(Matf::Ones(1, 4)), 2); }},
        {"head_mean", [](const Var<float>& x) { return head_mean(x, 2); }},
        {"layer_norm_rows", [](const Var<float>& x) { return layer_norm_rows(x); }},
    };
    for (const float where : {-1.0f, 1.0f}) {  // the NaN among negatives or among positives
        Matf m = Matf::Constant(3, 4, where * 0.5f);
        m(1, 2) = nan;
        for (const auto& [name, op] : cellwise) {
            INFO(name << ", other inputs " << where * 0.5f);
            Tape<float> t;
            Parameter<float> p("p", m);
            Var<float> y = op(t.param(p));
            REQUIRE(std::isnan(y.value()(1, 2)));
            if (where > 0) REQUIRE_FALSE(std::isnan(y.value()(0, 0)));  // and only there
        }
        for (const auto& [name, op] : rowwise) {
            INFO(name);
            Tape<float> t;
            Var<float> y = op(t.constant(m));
            REQUIRE(y.value().row(1).hasNaN());
            if (where > 0) REQUIRE_FALSE(y.value().row(0).hasNaN());
        }
        Tape<float> t;
        REQUIRE(std::isnan(sum(t.constant(m)).value()(0, 0)));
        REQUIRE(std::isnan(mean(t.constant(m)).value()(0, 0)));
    }
}

// ---------------------------------------------------------------- binary messages
namespace {

// dL/dx of L = sum(out .* R) for one op on one input, and the op's value.
struct OneBackward {
    Matd value, grad;
};
OneBackward backward_of(const Build& f, Parameter<double>& x, const Matd& R) {
    Tape<double> t;
    x.grad.setZero(x.value.rows(), x.value.cols());
    Var<double> y = f(t);
    t.backward(y, R);
    return {y.value(), x.grad};
}

}  // namespace

TEST_CASE("ste_bits: exactly 0 or 1 (1 iff x > 0), and the gradient passes unchanged", "[ops][binary]") {
    Parameter<double> x = rand_param("x", 7, 5, 31);
    x.value(0, 0) = 0.0;  // 0 is not > 0
    const Matd R = Matd::Random(7, 5);
    const OneBackward b = backward_of([&](Tape<double>& t) { return ste_bits(t.param(x)); }, x, R);
    for (Eigen::Index i = 0; i < x.value.size(); ++i)
        REQUIRE(b.value.data()[i] == (x.value.data()[i] > 0 ? 1.0 : 0.0));
    REQUIRE(b.grad == R);  // the identity, exactly
    Tape<double> t;
    Matd nan = Matd::Zero(1, 2);
    nan(0, 1) = std::numeric_limits<double>::quiet_NaN();
    REQUIRE(std::isnan(ste_bits(t.constant(nan)).value()(0, 1)));  // a fault upstream is not hidden as a bit
}

TEST_CASE("gumbel_bits: the relaxed sample gradchecks; the hard bits take exactly its gradient", "[ops][binary][grad]") {
    Parameter<double> e = rand_param("e", 6, 4, 41, -2.0, 2.0);
    Parameter<double> w = rand_param("w", 1, 2, 42);
    Parameter<double> b = rand_param("b", 1, 2, 43);
    Matd noise(6, 4);
    for (Eigen::Index i = 0; i < noise.size(); ++i) noise.data()[i] = hashed_logistic(9, uint64_t(i));
    for (double tau : {1.0, 0.5, 2.0}) {
        INFO("tau " << tau);
        Build soft = [&](Tape<double>& t) { return gumbel_bits(t.param(e), t.param(w), t.param(b), noise, tau, false); };
        Build hard = [&](Tape<double>& t) { return gumbel_bits(t.param(e), t.param(w), t.param(b), noise, tau, true); };
        REQUIRE_GRADCHECK(soft, &e, &w, &b);
        // the soft sample is the two-class softmax of (l + g) / tau, with l_k = w_k e + b_k
        Tape<double> t;
        const Matd s = soft(t).value();
        for (Eigen::Index i = 0; i < 6; ++i)
            for (Eigen::Index j = 0; j < 4; ++j) {
                const double l0 = w.value(0, 0) * e.value(i, j) + b.value(0, 0);
                const double l1 = w.value(0, 1) * e.value(i, j) + b.value(0, 1) + noise(i, j);
                REQUIRE(s(i, j) == Approx(std::exp(l1 / tau) / (std::exp(l0 / tau) + std::exp(l1 / tau))).epsilon(1e-12));
            }
        // the hard forward: exact bits, 1 where the soft sample is above 1/2
        const Matd h = hard(t).value();
        for (Eigen::Index i = 0; i < h.size(); ++i) REQUIRE(h.data()[i] == (s.data()[i] > 0.5 ? 1.0 : 0.0));
        REQUIRE(h.sum() > 0);
        REQUIRE(h.sum() < double(h.size()));
        // the hard backward is the soft one, to the last bit, for every input
        const Matd R = Matd::Random(6, 4);
        for (Parameter<double>* p : {&e, &w, &b}) {
            INFO(p->name);
            const OneBackward gs = backward_of(soft, *p, R), gh = backward_of(hard, *p, R);
            REQUIRE(gh.grad == gs.grad);
            REQUIRE(gh.grad.norm() > 0);
        }
    }
}

TEST_CASE("bit_entropy: the bits' summed entropy, its gradient against finite differences", "[ops][binary][grad]") {
    Parameter<double> e = rand_param("e", 5, 3, 51, -3.0, 3.0);
    Parameter<double> w = rand_param("w", 1, 2, 52);
    Parameter<double> b = rand_param("b", 1, 2, 53);
    Build H = [&](Tape<double>& t) { return bit_entropy(t.param(e), t.param(w), t.param(b)); };
    REQUIRE_GRADCHECK(H, &e, &w, &b);
    // the value: sum of -p log p - (1-p) log(1-p) with p = sigmoid((w1 - w0) e + b1 - b0)
    Tape<double> t;
    double want = 0;
    for (Eigen::Index i = 0; i < e.value.size(); ++i) {
        const double d = (w.value(0, 1) - w.value(0, 0)) * e.value.data()[i] + b.value(0, 1) - b.value(0, 0);
        const double p = 1.0 / (1.0 + std::exp(-d));
        want += -p * std::log(p) - (1 - p) * std::log(1 - p);
    }
    REQUIRE(H(t).value()(0, 0) == Approx(want).epsilon(1e-12));
    // a fair coin is log 2, a certain bit (|d| = 800: exp overflows, the value must not) 0
    Matd we(1, 2), be(1, 2), x(1, 3);
    we << 0.0, 1.0;
    be << 0.0, 0.0;
    x << 0.0, 800.0, -800.0;
    const Matd v = bit_entropy(t.constant(x), t.constant(we), t.constant(be)).value();
    REQUIRE(v(0, 0) == Approx(std::log(2.0)).epsilon(1e-12));
    REQUIRE_THROWS_WITH(bit_entropy(t.constant(x), t.constant(Matd(Matd::Zero(2, 1))), t.constant(be)),
                        Catch::Contains("bit_entropy: w is (2x1)"));
}

TEST_CASE("gumbel_bits: bit = 1 with probability sigmoid(d) under logistic noise; without noise iff sigmoid(d) > 1/2",
          "[ops][binary]") {
    const int n = 40000;
    const double ds[] = {-2.0, -0.5, 0.0, 0.7, 1.5};
    Tape<double> t;
    Matd e(n, 5), noise(n, 5);
    for (int i = 0; i < n; ++i)
        for (int k = 0; k < 5; ++k) {
            e(i, k) = ds[k];
            noise(i, k) = hashed_logistic(77, uint64_t(i) * 5 + uint64_t(k));
        }
    Matd w(1, 2), b(1, 2);
    w << 0.0, 1.0;  // d = e
    b << 0.0, 0.0;
    const Matd bits = gumbel_bits(t.constant(e), t.constant(w), t.constant(b), noise, 1.0).value();
    for (int k = 0; k < 5; ++k) {
        const double p = 1.0 / (1.0 + std::exp(-ds[k])), freq = bits.col(k).mean();
        INFO("d = " << ds[k] << ": frequency " << freq << ", sigmoid " << p);
        REQUIRE(std::abs(freq - p) < 4.0 * std::sqrt(p * (1 - p) / n));  // four standard errors
    }
    const Matd det = gumbel_bits(t.constant(e), t.constant(w), t.constant(b), Matd(Matd::Zero(n, 5)), 1.0).value();
    for (int k = 0; k < 5; ++k) REQUIRE(det(0, k) == (ds[k] > 0 ? 1.0 : 0.0));
    REQUIRE_THROWS_WITH(gumbel_bits(t.constant(e), t.constant(w), t.constant(b), noise, 0.0),
                        Catch::Contains("gumbel_bits: tau = 0"));
    REQUIRE_THROWS_WITH(gumbel_bits(t.constant(e), t.constant(w), t.constant(b), Matd(Matd::Zero(2, 2)), 1.0),
                        Catch::Contains("gumbel_bits: noise is (2x2)"));
}
