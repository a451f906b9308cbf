// The tape itself: ordering, accumulation, reuse, error handling.
#include "autograd/gemm.h"
#include "autograd/ops.h"

#include <catch2/catch.hpp>

#include <cmath>
#include <limits>

using namespace hn;

TEST_CASE("backward is a reverse loop: a 200k-node chain needs no recursion", "[tape]") {
    Tape<double> t;
    Parameter<double> p("p", Matd::Constant(1, 1, 0.5));
    Var<double> x = t.param(p);
    for (int i = 0; i < 200000; ++i) x = add_scalar(x, 1e-6);
    t.backward(sum(x));
    REQUIRE(p.grad(0, 0) == 1.0);
    REQUIRE(t.size() == 200002);
}

TEST_CASE("a parameter used on several tape entries accumulates into one grad", "[tape]") {
    Tape<double> t;
    Parameter<double> p("p", Matd::Constant(1, 1, 3.0));
    auto y = add(mul(t.param(p), t.param(p)), t.param(p));  // p^2 + p -> 2p + 1
    t.backward(y);
    REQUIRE(p.grad(0, 0) == 7.0);
    t.clear();
    t.backward(add(mul(t.param(p), t.param(p)), t.param(p)));  // no zero_grad: accumulates
    REQUIRE(p.grad(0, 0) == 14.0);
}

TEST_CASE("a parameter's transposed operand is made once per backward and never outlives it", "[tape]") {
    // dx = g W^T reads W's operand from the tape's cache: it must follow W between backwards
    // (the optimizer changes W), and two parameters of one shape must not share one
    Tape<float> t;
    Parameter<float> W("W", Matf::Random(5, 7)), V("V", Matf::Random(5, 7));
    const Matf X = Matf::Random(6, 5);
    for (int step = 0; step < 3; ++step) {
        t.clear();
        Var<float> x = t.leaf(X), y = t.leaf(X);
        Var<float> loss = add(sum(matmul(x, t.param(W))), sum(matmul(x, t.param(W))));  // W read twice
        loss = add(loss, sum(mul(matmul(y, t.param(V)), matmul(y, t.param(V)))));
        t.backward(loss);
        const Matf ones = Matf::Ones(6, 7);
        const Matf want_x = 2 * ones * W.value.transpose();
        const Matf yv = X * V.value;
        const Matf want_y = 2 * yv * V.value.transpose();  // d sum((yV)^2) = 2 (yV) V^T
        REQUIRE((x.grad() - want_x).cwiseAbs().maxCoeff() < 1e-4f);
        REQUIRE((y.grad() - want_y).cwiseAbs().maxCoeff() < 1e-3f * (1 + want_y.cwiseAbs().maxCoeff()));
        W.value = Matf::Random(5, 7);  // as an optimizer step would, before the next forward
        V.value *= 0.5f;
    }
}

TEST_CASE("gemm::nt_with refuses an operand made for another shape", "[tape][errors]") {
    Matf y(3, 4), wt;
    const Matf g = Matf::Random(3, 5), w = Matf::Random(4, 5), other = Matf::Random(5, 4);
    gemm::nt_operand(wt, other);
    if (wt.size() == 0) {  // Eigen's path (no libxsmm): no operand to get wrong
        gemm::nt_with(y, g, w, wt, false);
        REQUIRE((y - g * w.transpose()).cwiseAbs().maxCoeff() < 1e-5f);
    } else {
        REQUIRE_THROWS_WITH(gemm::nt_with(y, g, w, wt, false), Catch::Contains("not made by nt_operand from this w"));
        gemm::nt_operand(wt, w);
        gemm::nt_with(y, g, w, wt, false);
        REQUIRE((y - g * w.transpose()).cwiseAbs().maxCoeff() < 1e-5f);
    }
}

TEST_CASE("constants get no gradient and paths without parameters are skipped", "[tape]") {
    Tape<float> t;
    auto c = t.constant(Matf::Ones(2, 2));
    auto y = sum(mul(c, c));
    REQUIRE_FALSE(y.requires_grad());
    t.backward(y);  // nothing to do, no throw
    REQUIRE_THROWS_AS(c.grad(), ShapeError);
}

TEST_CASE("clear() rewinds and the next step of equal shapes reuses every buffer", "[tape]") {
    Tape<float> t;
    Parameter<float> w("w", Matf::Random(8, 8));
    Matf input = Matf::Random(16, 8);
    auto step = [&] {
        t.clear();
        auto y = sum(tanh(matmul(t.constant(input), t.param(w))));
        t.backward(y);
        return y;
    };
    step();
    std::vector<const float*> before;
    for (size_t i = 0; i < t.size(); ++i) before.push_back(t.node(static_cast<int>(i)).value.data());
    std::vector<const float*> grads_before;
    for (size_t i = 0; i < t.size(); ++i) grads_before.push_back(t.node(static_cast<int>(i)).grad.data());
    step();
    for (size_t i = 0; i < t.size(); ++i) {
        INFO("node " << i << " (" << t.node(static_cast<int>(i)).op << ")");
        REQUIRE(t.node(static_cast<int>(i)).value.data() == before[i]);
        REQUIRE(t.node(static_cast<int>(i)).grad.data() == grads_before[i]);
    }
}

TEST_CASE("a stale gradient does not leak into the next step", "[tape]") {
    Tape<double> t;
    Parameter<double> p("p", Matd::Constant(1, 1, 2.0));
    auto run = [&](double k) {
        t.clear();
        p.grad.setZero();
        t.backward(scale(mul(t.param(p), t.param(p)), k));
        return p.grad(0, 0);
    };
    REQUIRE(run(1.0) == 4.0);
    REQUIRE(run(3.0) == 12.0);  // intermediate grads were re-zeroed, not accumulated from step 1
}

TEST_CASE("inputs from another tape, cleared handles and empty handles are refused", "[tape][errors]") {
    Tape<float> t1, t2;
    auto a = t1.constant(Matf::Ones(2, 2));
    auto b = t2.constant(Matf::Ones(2, 2));
    REQUIRE_THROWS_WITH(add(a, b), "add: input belongs to another tape");
    t1.clear();
    REQUIRE_THROWS_AS(relu(a), ShapeError);
    REQUIRE_THROWS_WITH(Var<float>().value(), "Var: use of an empty handle");
    // a handle kept across clear() is refused even once the tape has regrown past its id
    // (it would otherwise read whatever node now sits there)
    auto again = t1.constant(Matf::Constant(2, 2, 7.0f));
    REQUIRE(again.id() == a.id());
    REQUIRE_THROWS_WITH(relu(a), Catch::Contains("recorded before tape.clear()") && Catch::Contains("stale handle"));
    REQUIRE_THROWS_WITH(t1.backward(a), "backward: input was recorded before tape.clear() (a stale handle)");
    REQUIRE_THROWS_WITH(a.value(), Catch::StartsWith("Var: use of a handle recorded before tape.clear()"));
    REQUIRE(again.value()(0, 0) == 7.0f);
}

TEST_CASE("a backward that accumulates a gradient of the wrong shape is refused", "[tape][errors]") {
    Tape<float> t;
    Parameter<float> p("p", Matf::Ones(2, 3));
    Var<float> x = t.param(p);
    Var<float> y = t.push("bad_op", [](Tape<float>& tape, Node<float>& n) {
        tape.accumulate(n.in[0], Matf::Ones(3, 2));  // transposed: a bug in the op
    }, {x});
    t.node(y.id()).value = Matf::Ones(2, 3);
    REQUIRE_THROWS_WITH(t.backward(y, Matf::Ones(2, 3)),
                        "backward: a gradient of 3x2 for the 2x3 value of a 'param' node (a bug in the backward of "
                        "an op that uses it)");
}

TEST_CASE("backward with a seed of the wrong shape is refused", "[tape][errors]") {
    Tape<float> t;
    Parameter<float> p("p", Matf::Ones(2, 3));
    auto y = relu(t.param(p));
    REQUIRE_THROWS_WITH(t.backward(y, Matf::Ones(3, 2)), "backward: seed (3x2) does not match root (2x3)");
}

TEST_CASE("borrow reads a matrix in place, without a copy or a gradient", "[tape]") {
    Tape<float> t;
    Matf m = Matf::Random(3, 2);
    auto b = t.borrow(m);
    REQUIRE(b.value().data() == m.data());
    REQUIRE_FALSE(b.requires_grad());
}

TEST_CASE("profiling counts every op per step, forward and backward", "[tape]") {
    Tape<double> t;
    Parameter<double> p("p", Matd::Random(4, 4));
    t.set_profiling(true);
    for (int step = 0; step < 2; ++step) {
        t.clear();
        t.backward(sum(tanh(matmul(t.param(p), t.param(p)))));
    }
    const auto& prof = t.profile();
    REQUIRE(prof.at("matmul").calls == 2);
    REQUIRE(prof.at("tanh").calls == 2);
    REQUIRE(prof.at("param").calls == 4);
    REQUIRE(prof.at("matmul").forward_s >= 0.0);
    REQUIRE(prof.at("matmul").backward_s > 0.0);
    t.reset_profile();
    REQUIRE(t.profile().empty());
}

namespace {
// An op state that counts its constructions and destructions.
struct Counted {
    static inline int alive = 0, made = 0;
    std::vector<int> rows;
    Counted() { ++alive, ++made; }
    ~Counted() { --alive; }
};
struct Other {
    double x = 0;
};
}  // namespace

TEST_CASE("op state: saved by the forward, read by the backward, reused across clear()", "[tape]") {
    Tape<float> t;
    Parameter<float> p("p", Matf::Ones(3, 1));
    Counted::alive = Counted::made = 0;
    // an op that gathers rows by a list kept in its own state
    auto pick = [&](const std::vector<int>& rows) {
        Var<float> y = t.push("pick", [](Tape<float>& tape, Node<float>& n) {
            const std::vector<int>& r = n.saved<Counted>().rows;
            Matf& g = tape.grad_of(n.in[0]);
            for (size_t i = 0; i < r.size(); ++i) g(r[i], 0) += n.grad(static_cast<Eigen::Index>(i), 0);
        }, {t.param(p)});
        Node<float>& n = t.node(y.id());
        n.save<Counted>().rows = rows;
        n.value.resize(static_cast<Eigen::Index>(rows.size()), 1);
        for (size_t i = 0; i < rows.size(); ++i) n.value(static_cast<Eigen::Index>(i), 0) = p.value(rows[i], 0);
        return y;
    };
    t.backward(sum(pick({2, 2, 0, 2})));
    REQUIRE(p.grad(0, 0) == 1.0f);
    REQUIRE(p.grad(1, 0) == 0.0f);
    REQUIRE(p.grad(2, 0) == 3.0f);
    const int* buffer = t.node(1).saved<Counted>().rows.data();
    t.clear();
    p.grad.setZero();
    t.backward(sum(pick({1, 1, 1})));  // same op at the same position: the same object, its buffer reused
    REQUIRE(Counted::made == 1);
    REQUIRE(t.node(1).saved<Counted>().rows.data() == buffer);
    REQUIRE(p.grad(1, 0) == 3.0f);
    REQUIRE(p.grad(2, 0) == 0.0f);
    // another state type at that position replaces (destroys) the old one
    t.clear();
    Var<float> z = t.push("other", nullptr, {t.param(p)});
    t.node(z.id()).save<Other>().x = 2.5;
    REQUIRE(Counted::alive == 0);
    REQUIRE(t.node(1).saved<Other>().x == 2.5);
    // reading a state of the wrong type is a bug in an op: refused, not reinterpreted
    REQUIRE_THROWS_AS(t.node(1).saved<Counted>(), std::logic_error);
    REQUIRE_THROWS_WITH(t.node(0).saved<Other>(), "param: backward reads a state its forward did not save");
}

TEST_CASE("op states are destroyed with their tape", "[tape]") {
    Counted::alive = 0;
    {
        Tape<float> t;
        Var<float> x = t.constant(Matf::Ones(1, 1));
        Var<float> y = t.push("keep", nullptr, {x});
        t.node(y.id()).save<Counted>().rows.assign(100, 1);
        REQUIRE(Counted::alive == 1);
    }
    REQUIRE(Counted::alive == 0);
}

TEST_CASE("a second backward on one recording is refused, and a cleared tape sweeps again", "[tape][errors]") {
    Tape<double> t;
    Parameter<double> p("p", Matd::Constant(1, 1, 3.0));
    auto y = mul(t.param(p), t.param(p));  // p^2 -> 2p
    t.backward(y);
    REQUIRE(p.grad(0, 0) == 6.0);
    REQUIRE_THROWS_WITH(t.backward(y), Catch::StartsWith("backward: this tape was swept already since its last clear()"));
    auto z = add(y, t.param(p));  // more ops on the same recording: still one sweep
    REQUIRE_THROWS_AS(t.backward(z), std::logic_error);
    REQUIRE(p.grad(0, 0) == 6.0);  // nothing was added by the refused sweeps
    t.clear();
    p.grad.setZero();
    t.backward(mul(t.param(p), t.param(p)));
    REQUIRE(p.grad(0, 0) == 6.0);  // the same gradient again, not 5x or 4x it
}

TEST_CASE("DetectAnomaly names a NaN input, the op that makes a NaN, and a backward that sends one", "[tape][errors]") {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    Parameter<double> p("p", Matd::Constant(2, 2, 1.0));
    {   // off (the default): a NaN runs through without a word
        Tape<double> t;
        Matd x = Matd::Ones(2, 2);
        x(1, 0) = nan;
        REQUIRE_NOTHROW(t.backward(sum(matmul(t.constant(x), t.param(p)))));
        REQUIRE_FALSE(DetectAnomaly::on());
    }
    DetectAnomaly on;
    REQUIRE(DetectAnomaly::on());
    {   // a NaN in an input leaf
        Tape<double> t;
        Matd x = Matd::Ones(2, 2);
        x(1, 0) = nan;
        auto xc = t.constant(x);  // node 0
        auto loss = sum(matmul(xc, t.param(p)));
        REQUIRE_THROWS_WITH(t.backward(loss), "anomaly: the forward value of node 0 'constant' (2x2) is not finite at "
                                              "(1, 0) = nan: an input holds it");
    }
    {   // an op that makes -inf from finite inputs: log(0)
        Tape<double> t;
        auto pv = t.param(p);                   // node 0
        auto one = t.constant(Matd::Ones(2, 2));  // node 1
        auto loss = sum(log(sub(pv, one)));       // sub: node 2, log: node 3
        REQUIRE_THROWS_WITH(t.backward(loss), Catch::StartsWith("anomaly: the forward value of node 3 'log' (2x2) is not "
                                                                "finite at (0, 0) = -inf; its inputs are finite"));
    }
    {   // finite forward, infinite gradient: d log(x) / dx = 1/x at a tiny x
        Tape<double> t;
        Parameter<double> q("q", Matd::Constant(1, 1, 1e-310));
        auto loss = sum(log(t.param(q)));
        REQUIRE(std::isfinite(loss.value()(0, 0)));
        REQUIRE_THROWS_WITH(t.backward(loss), Catch::StartsWith("anomaly: the backward of node 1 'log' sent a non-finite "
                                                                "gradient to its input 0 (node 0 'param')"));
    }
    {   // a non-finite seed
        Tape<double> t;
        auto y = relu(t.param(p));
        REQUIRE_THROWS_WITH(t.backward(y, Matd::Constant(2, 2, nan)), Catch::StartsWith("anomaly: backward's seed is not finite"));
    }
    {   // and a finite step passes untouched
        Tape<double> t;
        p.grad.setZero();
        REQUIRE_NOTHROW(t.backward(sum(tanh(matmul(t.param(p), t.param(p))))));
        REQUIRE(p.grad.allFinite());
    }
}
