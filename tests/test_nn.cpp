// ParamStore, Linear and LSTMCell.
#include "autograd/gradcheck.h"
#include "autograd/module.h"
#include "autograd/nn.h"

#include <catch2/catch.hpp>

#include <cmath>

using namespace hn;

TEST_CASE("ParamStore names every parameter and refuses duplicates", "[nn]") {
    ParamStore<float> s;
    Rng rng(3);
    Linear<float> a(s, "enc", 4, 3, rng);
    LSTMCell<float> l(s, "lstm", 3, 5, rng);
    std::vector<std::string> names;
    for (auto& p : s) names.push_back(p.name);
    REQUIRE(names == std::vector<std::string>{"enc.W", "enc.b", "lstm.Wx", "lstm.Wh", "lstm.b"});
    REQUIRE(s.num_scalars() == 4 * 3 + 3 + 3 * 20 + 5 * 20 + 20);
    REQUIRE_THROWS_WITH(Linear<float>(s, "enc", 2, 2, rng), "ParamStore::add: the name 'enc.W' is already registered");
    REQUIRE(s.find("lstm.Wh") == &s[3]);
    REQUIRE(s.find("nope") == nullptr);
}

TEST_CASE("xavier_uniform stays within its bound and is seeded", "[nn]") {
    Rng r1(5), r2(5);
    Matf a = xavier_uniform<float>(30, 20, r1), b = xavier_uniform<float>(30, 20, r2);
    REQUIRE(a == b);
    const float bound = std::sqrt(6.0f / 50.0f);
    REQUIRE(a.cwiseAbs().maxCoeff() <= bound);
    REQUIRE(a.cwiseAbs().maxCoeff() > 0.9f * bound);  // actually spans the range
}

TEST_CASE("Linear computes x W + b and passes gradcheck", "[nn][grad]") {
    ParamStore<double> s;
    Rng rng(1);
    Linear<double> lin(s, "lin", 3, 2, rng);
    lin.bias().value << 0.5, -1.0;
    Matd x(2, 3);
    x << 1, 2, 3, -1, 0, 1;
    Tape<double> t;
    Matd expect = (x * lin.weight().value).rowwise() + lin.bias().value.row(0);
    REQUIRE(lin.forward(t, t.constant(x)).value().isApprox(expect));

    Parameter<double> xin("x", x);
    auto r = gradcheck([&](Tape<double>& tt) { return tanh(lin.forward(tt, tt.param(xin))); },
                       {&xin, &lin.weight(), &lin.bias()});
    INFO(r.message);
    REQUIRE(r.ok);
    REQUIRE_THROWS_WITH(lin.forward(t, t.constant(Matd::Zero(2, 4))),
                        "Linear 'lin.W': input (2x4) but the layer takes 3 features");
}

TEST_CASE("LSTMCell matches a step computed by hand", "[nn]") {
    ParamStore<double> s;
    Rng rng(2);
    LSTMCell<double> cell(s, "cell", 1, 1, rng);
    // gates i f g o, one unit each: x Wx + h Wh + b
    s[0].value << 0.5, -0.3, 0.8, 0.1;   // Wx (1, 4)
    s[1].value << 0.2, 0.4, -0.6, 0.7;   // Wh (1, 4)
    s[2].value << 0.0, 1.0, 0.1, -0.2;   // b  (1, 4)
    const double x = 2.0, h = 0.5, c = -1.0;
    auto sig = [](double v) { return 1.0 / (1.0 + std::exp(-v)); };
    const double gi = sig(0.5 * x + 0.2 * h + 0.0);
    const double gf = sig(-0.3 * x + 0.4 * h + 1.0);
    const double gg = std::tanh(0.8 * x - 0.6 * h + 0.1);
    const double go = sig(0.1 * x + 0.7 * h - 0.2);
    const double c1 = gf * c + gi * gg;
    const double h1 = go * std::tanh(c1);

    Tape<double> t;
    auto out = cell.forward(t, t.constant(Matd::Constant(1, 1, x)),
                            {t.constant(Matd::Constant(1, 1, h)), t.constant(Matd::Constant(1, 1, c))});
    REQUIRE(out.c.value()(0, 0) == Approx(c1).epsilon(1e-12));
    REQUIRE(out.h.value()(0, 0) == Approx(h1).epsilon(1e-12));
}

TEST_CASE("LSTMCell unrolled over three steps passes gradcheck for inputs, state and weights", "[nn][grad]") {
    ParamStore<double> s;
    Rng rng(4);
    LSTMCell<double> cell(s, "cell", 3, 4, rng);
    Rng data(9);
    auto rnd = [&](const char* n, int r, int c) {
        Matd m(r, c);
        for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = data.uniform(-1, 1);
        return Parameter<double>(n, m);
    };
    auto x = rnd("x", 2, 3), h0 = rnd("h0", 2, 4), c0 = rnd("c0", 2, 4);
    auto r = gradcheck([&](Tape<double>& t) {
        LSTMState<double> st{t.param(h0), t.param(c0)};
        auto xi = t.param(x);
        for (int k = 0; k < 3; ++k) st = cell.forward(t, xi, st);
        return concat_cols<double>({st.h, st.c});
    }, {&x, &h0, &c0, &s[0], &s[1], &s[2]});
    INFO(r.message);
    REQUIRE(r.ok);
}

TEST_CASE("LSTMCell refuses mismatched state", "[nn][errors]") {
    ParamStore<float> s;
    Rng rng(1);
    LSTMCell<float> cell(s, "cell", 3, 4, rng);
    Tape<float> t;
    auto st = cell.zero_state(t, 2);
    REQUIRE_NOTHROW(cell.forward(t, t.constant(Matf::Zero(2, 3)), st));
    REQUIRE_THROWS_AS(cell.forward(t, t.constant(Matf::Zero(5, 3)), st), ShapeError);
}

TEST_CASE("Linear without bias is x W: no bias parameter, gradcheck, sparse form equal", "[nn][grad]") {
    ParamStore<double> s;
    Rng rng(4);
    Linear<double> lin(s, "lin", 3, 2, rng, false);
    REQUIRE(s.size() == 1);
    REQUIRE_FALSE(lin.has_bias());
    REQUIRE_THROWS_WITH(lin.bias(), "Linear 'lin.W': built without a bias");
    Matd x(2, 3);
    x << 1, 0, 3, 0, 0, 1;
    Tape<double> t;
    REQUIRE(lin.forward(t, t.constant(x)).value().isApprox(x * lin.weight().value));
    REQUIRE(lin.forward_sparse(t, t.constant(x)).value().isApprox(x * lin.weight().value));
    Parameter<double> xp("x", x);
    auto r = gradcheck([&](Tape<double>& tp) { return lin.forward(tp, tp.param(xp)); }, {&xp, &s[0]});
    INFO(r.message);
    REQUIRE(r.ok);
}

TEST_CASE("LayerNorm: rows to mean 0 and variance 1, then gamma and beta; gradcheck", "[nn][grad]") {
    ParamStore<double> s;
    LayerNorm<double> ln(s, "ln", 4);
    Matd x(3, 4);
    x << 1, 2, 3, 4, -5, 0, 5, 10, 7, 7, 7, 8;
    Tape<double> t;
    Matd y = layer_norm_rows(t.constant(x), 1e-5).value();
    for (Eigen::Index r = 0; r < 3; ++r) {
        REQUIRE(std::abs(y.row(r).mean()) < 1e-12);
        REQUIRE(y.row(r).array().square().mean() == Approx(1.0).epsilon(1e-4));  // var / (var + eps)
    }
    // row 0 by hand: mean 2.5, var 1.25
    REQUIRE(y(0, 0) == Approx(-1.5 / std::sqrt(1.25 + 1e-5)).epsilon(1e-12));
    s[0].value << 1, 2, 3, 4;  // gamma
    s[1].value << 0, 0, 1, -1;  // beta
    Matd z = ln.forward(t, t.constant(x)).value();
    REQUIRE(z(0, 3) == Approx(y(0, 3) * 4 - 1).epsilon(1e-12));
    Parameter<double> xp("x", x);
    auto r = gradcheck([&](Tape<double>& tp) { return ln.forward(tp, tp.param(xp)); }, {&xp, &s[0], &s[1]});
    INFO(r.message);
    REQUIRE(r.ok);
    REQUIRE_THROWS_WITH(ln.forward(t, t.constant(Matd::Ones(2, 3))),
                        "LayerNorm 'ln.gamma': input (2x3) but the layer has 4 features");
    REQUIRE_THROWS_WITH(layer_norm_rows(t.constant(Matd(2, 0)), 1e-5),
                        "layer_norm_rows: input (2x0) has no columns to normalise");
}

TEST_CASE("dropout: a seeded mask scaled by 1/(1-p) in training, the identity in evaluation", "[ops][grad]") {
    Tape<double> t;
    Matd x = Matd::Constant(200, 50, 2.0);
    Rng rng(11);
    Var<double> y = dropout(t.constant(x), 0.3, rng, true);
    const Matd& v = y.value();
    const double dropped = double((v.array() == 0.0).count()) / double(v.size());
    REQUIRE(dropped > 0.27);  // 10000 draws: 0.3 +- 0.005 (one sd)
    REQUIRE(dropped < 0.33);
    REQUIRE(((v.array() == 0.0) || (v.array() - 2.0 / 0.7).abs() < 1e-12).all());  // kept entries scaled
    Var<double> ev = dropout(t.constant(x), 0.3, rng, false);
    REQUIRE(ev.value() == x);
    Rng a(5), b(5);  // the same seed, the same mask
    REQUIRE(dropout(t.constant(x), 0.5, a).value() == dropout(t.constant(x), 0.5, b).value());
    // the gradient is the mask: gradcheck with the mask fixed by reseeding in every evaluation
    Parameter<double> xp("x", Matd::Random(4, 5));
    auto r = gradcheck([&](Tape<double>& tp) {
        Rng fixed(3);
        return dropout(tp.param(xp), 0.4, fixed);
    }, {&xp});
    INFO(r.message);
    REQUIRE(r.ok);
    REQUIRE_THROWS_WITH(dropout(t.constant(x), 1.0, rng), "dropout: p = 1.000000 is outside [0, 1)");
    REQUIRE_THROWS_AS(dropout(t.constant(x), -0.1, rng), ShapeError);
}

TEST_CASE("Embedding looks rows up; its gradient touches only the rows looked up", "[nn][grad]") {
    ParamStore<double> s;
    Rng rng(2);
    Embedding<double> emb(s, "emb", 6, 3, rng);
    const Matd table = emb.table().value;
    Tape<double> t;
    Var<double> y = emb.forward(t, {4, 1, 4});
    REQUIRE(y.value().row(0) == table.row(4));
    REQUIRE(y.value().row(1) == table.row(1));
    s.zero_grad();
    t.backward(sum(y));
    const Matd& g = emb.table().grad;
    REQUIRE(g.row(4) == Matd::Constant(1, 3, 2.0));  // looked up twice
    REQUIRE(g.row(1) == Matd::Constant(1, 3, 1.0));
    REQUIRE(g.row(0).isZero());
    REQUIRE_THROWS_AS(emb.forward(t, {6}), ShapeError);
    auto r = gradcheck([&](Tape<double>& tp) { return emb.forward(tp, {0, 5, 5, 2}); }, {&s[0]});
    INFO(r.message);
    REQUIRE(r.ok);
}

TEST_CASE("NoGrad: parameters and ops record values only, backward sends nothing", "[tape]") {
    ParamStore<double> s;
    Rng rng(1);
    Linear<double> lin(s, "lin", 3, 2, rng);
    Tape<double> t;
    Matd x = Matd::Random(4, 3);
    Matd with_grad = lin.forward(t, t.constant(x)).value();
    t.clear();
    s.zero_grad();
    {
        NoGrad<double> no_grad(t);
        REQUIRE_FALSE(t.grad_enabled());
        Var<double> y = sum(lin.forward(t, t.leaf(x)));
        REQUIRE(lin.forward(t, t.constant(x)).value() == with_grad);  // same values
        REQUIRE_FALSE(y.requires_grad());
        t.backward(y);  // nothing on the path requires a gradient
        for (size_t i = 0; i < t.size(); ++i) REQUIRE_FALSE(t.node(static_cast<int>(i)).grad_ready);
    }
    REQUIRE(t.grad_enabled());  // restored at the end of the scope
    REQUIRE(s[0].grad.isZero());
    REQUIRE(s[1].grad.isZero());
    t.backward(sum(lin.forward(t, t.constant(x))));  // and gradients flow again
    REQUIRE_FALSE(s[0].grad.isZero());
}

TEST_CASE("state_dict and load_state_dict: by name, a module by its prefix, strict refusals that change nothing",
          "[nn][module]") {
    Rng rng(1);
    ParamStore<float> a, b;
    Linear<float> a1(a, "enc.fc", 3, 4, rng), a2(a, "head", 4, 2, rng);
    Linear<float> b1(b, "enc.fc", 3, 4, rng), b2(b, "head", 4, 2, rng);
    const StateDict<float> sd = state_dict(a);
    REQUIRE(sd.size() == 4);
    REQUIRE(state_dict(a, "enc").size() == 2);  // enc.fc.W, enc.fc.b
    REQUIRE(state_dict(a, "en").empty());       // a prefix is a whole module name
    REQUIRE(load_state_dict(b, sd).missing.empty());
    for (size_t i = 0; i < a.size(); ++i) REQUIRE(b[i].value == a[i].value);
    // strict: a missing value or an unknown name is refused, and nothing is loaded
    ParamStore<float> c;
    Linear<float> c1(c, "enc.fc", 3, 4, rng), c2(c, "head", 4, 2, rng);
    const Matf before = c[0].value;
    StateDict<float> partial = state_dict(a, "enc");
    partial["decoder.W"] = Matf::Zero(1, 1);
    REQUIRE_THROWS_WITH(load_state_dict(c, partial),
                        "load_state_dict: 2 parameter(s) without a value (the first: 'head.W'); 1 name(s) without a parameter "
                        "(the first: 'decoder.W'); nothing loaded (load_state_dict(..., false) loads what matches)");
    REQUIRE(c[0].value == before);
    const LoadReport r = load_state_dict(c, partial, false);  // not strict: what matches, and a report
    REQUIRE(r.missing == std::vector<std::string>{"head.W", "head.b"});
    REQUIRE(r.unexpected == std::vector<std::string>{"decoder.W"});
    REQUIRE(c[0].value == a[0].value);
    StateDict<float> wrong = sd;
    wrong["head.W"] = Matf::Zero(2, 4);
    const Matf head = c[2].value;
    REQUIRE_THROWS_WITH(load_state_dict(c, wrong, false),
                        "load_state_dict: 'head.W' is (2x4) in the dict but (4x2) in the model; nothing loaded");
    REQUIRE(c[2].value == head);
}

TEST_CASE("summary: tensors and parameters per module, at a depth", "[nn][module]") {
    Rng rng(1);
    ParamStore<float> ps;
    Linear<float> l1(ps, "enc.fc", 3, 4, rng), l2(ps, "enc.out", 4, 4, rng, false), l3(ps, "head", 4, 2, rng);
    REQUIRE(summary(ps) ==
            "module  tensors   parameters\n"
            "enc           3           32\n"
            "head          2           10\n"
            "total         5           42\n");
    REQUIRE(summary(ps, 2) ==
            "module   tensors   parameters\n"
            "enc.fc         2           16\n"
            "enc.out        1           16\n"
            "head.W         1            8\n"
            "head.b         1            2\n"
            "total          5           42\n");
    REQUIRE_THROWS_WITH(summary(ps, 0), "summary: depth must be 1 or more, got 0");
}

TEST_CASE("Dropout follows its Mode: dropped and rescaled while training, the identity in evaluation", "[nn][module]") {
    Rng rng(3);
    Mode mode;
    Dropout<float> drop(0.5, mode, rng);
    Tape<float> t;
    const Var<float> x = t.constant(Matf::Ones(20, 20));
    const Matf y = drop.forward(x).value();
    int zeros = 0;
    for (Eigen::Index i = 0; i < y.size(); ++i) {
        REQUIRE((y.data()[i] == 0.0f || y.data()[i] == 2.0f));
        zeros += y.data()[i] == 0.0f;
    }
    REQUIRE(zeros > 150);
    REQUIRE(zeros < 250);
    mode.eval();
    REQUIRE(drop.forward(x).value() == Matf::Ones(20, 20));
    mode.train();
    REQUIRE(drop.forward(x).value() != Matf::Ones(20, 20));
    REQUIRE_THROWS_WITH(Dropout<float>(1.0, mode, rng), "Dropout: p = 1.000000 is outside [0, 1)");
}
