// ParamStore, Linear and LSTMCell.
#include "autograd/gradcheck.h"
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
