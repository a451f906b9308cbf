// Optimizer steps against values computed by hand from PyTorch's formulas.
#include "autograd/optim.h"

#include <catch2/catch.hpp>

#include <cmath>

using namespace hn;

namespace {
ParamStore<double>& one_param(ParamStore<double>& s, double value) {
    s.add("p", Matd::Constant(1, 1, value));
    return s;
}
}  // namespace

TEST_CASE("Adam: two steps match the hand computation", "[optim]") {
    ParamStore<double> s;
    one_param(s, 1.0);
    Adam<double> opt;
    opt.lr = 0.1;
    // step 1, g = 0.5: m = 0.05, v = 0.00025; m^ = 0.5, v^ = 0.25 -> p -= 0.1 * 0.5 / (0.5 + 1e-8)
    s[0].grad(0, 0) = 0.5;
    opt.step(s);
    const double p1 = 1.0 - 0.1 * 0.5 / (0.5 + 1e-8);
    REQUIRE(s[0].value(0, 0) == Approx(p1).epsilon(1e-12));
    // step 2, g = -1: m = 0.9*0.05 - 0.1 = -0.055, v = 0.999*0.00025 + 0.001 = 0.00124975
    s[0].grad(0, 0) = -1.0;
    opt.step(s);
    const double m = -0.055, v = 0.00124975;
    const double mh = m / (1 - 0.81), vh = v / (1 - 0.999 * 0.999);
    REQUIRE(s[0].value(0, 0) == Approx(p1 - 0.1 * mh / (std::sqrt(vh) + 1e-8)).epsilon(1e-12));
    REQUIRE(opt.t == 2);
}

TEST_CASE("RMSprop with the published settings: two steps match the hand computation", "[optim]") {
    ParamStore<double> s;
    one_param(s, 1.0);
    RMSprop<double> opt;  // lr 1e-4, alpha 0.97, eps 1e-6
    REQUIRE(opt.alpha == 0.97);
    REQUIRE(opt.eps == 1e-6);
    s[0].grad(0, 0) = 2.0;
    opt.step(s);
    const double v1 = 0.03 * 4.0;
    const double p1 = 1.0 - 1e-4 * 2.0 / (std::sqrt(v1) + 1e-6);
    REQUIRE(s[0].value(0, 0) == Approx(p1).epsilon(1e-12));
    s[0].grad(0, 0) = -1.0;
    opt.step(s);
    const double v2 = 0.97 * v1 + 0.03 * 1.0;
    REQUIRE(s[0].value(0, 0) == Approx(p1 + 1e-4 / (std::sqrt(v2) + 1e-6)).epsilon(1e-12));
}

TEST_CASE("clip_grad_norm scales to the global norm and leaves small gradients alone", "[optim]") {
    ParamStore<double> s;
    s.add("a", Matd::Zero(1, 2));
    s.add("b", Matd::Zero(1, 1));
    s[0].grad << 3.0, 0.0;
    s[1].grad << 4.0;  // global norm 5
    REQUIRE(clip_grad_norm(s, 1.0) == Approx(5.0));
    REQUIRE(s[0].grad(0, 0) == Approx(3.0 / (5.0 + 1e-6)));
    REQUIRE(s[1].grad(0, 0) == Approx(4.0 / (5.0 + 1e-6)));
    REQUIRE(clip_grad_norm(s, 10.0) == Approx(1.0).epsilon(1e-5));
    REQUIRE(s[1].grad(0, 0) == Approx(4.0 / (5.0 + 1e-6)));  // unchanged
}

TEST_CASE("an optimizer refuses a model whose parameters changed shape", "[optim][errors]") {
    ParamStore<double> s;
    one_param(s, 1.0);
    Adam<double> opt;
    opt.step(s);
    s[0].value = Matd::Zero(2, 2);
    s[0].grad = Matd::Zero(2, 2);
    REQUIRE_THROWS_AS(opt.step(s), ShapeError);
}

TEST_CASE("AdamW decays the weights before the Adam step (decoupled), as torch.optim.AdamW", "[optim]") {
    ParamStore<double> s;
    one_param(s, 2.0);
    AdamW<double> opt;
    REQUIRE(opt.weight_decay == 0.01);
    opt.lr = 0.1;
    s[0].grad(0, 0) = 0.5;
    opt.step(s);
    // p = 2 * (1 - 0.1 * 0.01) = 1.998, then the plain Adam step of 0.1 * 0.5 / (0.5 + 1e-8)
    REQUIRE(s[0].value(0, 0) == Approx(2.0 * (1 - 0.001) - 0.1 * 0.5 / (0.5 + 1e-8)).epsilon(1e-12));
    // with a zero gradient only the decay moves the weight (m and v are not zero: the first step's moments)
    ParamStore<double> z;
    one_param(z, 3.0);
    AdamW<double> still;
    still.lr = 0.5;
    still.weight_decay = 0.2;
    z[0].grad(0, 0) = 0.0;
    still.step(z);
    REQUIRE(z[0].value(0, 0) == Approx(3.0 * (1 - 0.1)).epsilon(1e-12));
}
