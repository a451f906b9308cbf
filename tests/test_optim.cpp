// Optimizer steps against values computed by hand from PyTorch's formulas.
#include "autograd/optim.h"
#include "autograd/schedule.h"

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

TEST_CASE("learning-rate schedules: each factor as its formula, warm-up first, on any optimizer", "[optim][schedule]") {
    REQUIRE(LrSchedule::constant().factor(0) == 1.0);
    REQUIRE(LrSchedule::constant().factor(12345) == 1.0);
    const LrSchedule st = LrSchedule::step(10, 0.5);
    REQUIRE(st.factor(0) == 1.0);
    REQUIRE(st.factor(9) == 1.0);
    REQUIRE(st.factor(10) == 0.5);
    REQUIRE(st.factor(25) == 0.25);
    const LrSchedule co = LrSchedule::cosine(100, 0.1);
    REQUIRE(co.factor(0) == Approx(1.0));
    REQUIRE(co.factor(50) == Approx(0.1 + 0.9 * 0.5));
    REQUIRE(co.factor(100) == Approx(0.1));
    REQUIRE(co.factor(1000) == Approx(0.1));  // held at the end
    for (long long s = 0; s < 100; ++s) REQUIRE(co.factor(s + 1) <= co.factor(s));
    const LrSchedule li = LrSchedule::linear(4, 0.0);
    REQUIRE(li.factor(0) == 1.0);
    REQUIRE(li.factor(1) == 0.75);
    REQUIRE(li.factor(4) == 0.0);
    const LrSchedule wu = LrSchedule::cosine(10).with_warmup(5);
    REQUIRE(wu.factor(0) == Approx(0.2));  // (0 + 1) / 5 of the schedule's first value
    REQUIRE(wu.factor(4) == Approx(1.0));
    REQUIRE(wu.factor(5) == Approx(1.0));   // the schedule starts after the warm-up
    REQUIRE(wu.factor(10) == Approx(LrSchedule::cosine(10).factor(5)));
    Adam<float> adam;
    RMSprop<float> rms;
    wu.apply(adam, 1e-3, 0);
    wu.apply(rms, 1e-4, 10);
    REQUIRE(adam.lr == Approx(2e-4));
    REQUIRE(rms.lr == Approx(1e-4 * LrSchedule::cosine(10).factor(5)));
    REQUIRE_THROWS_WITH(LrSchedule::step(0, 0.5), Catch::StartsWith("LrSchedule: step: the period must be at least 1 step"));
    REQUIRE_THROWS_WITH(LrSchedule::cosine(10, 1.5), "LrSchedule: cosine: the final factor must be in [0, 1]");
    REQUIRE_THROWS_WITH(LrSchedule::step(3, std::nan("")), "LrSchedule: step: gamma must be a positive number");
    REQUIRE_THROWS_WITH(co.factor(-1), Catch::StartsWith("LrSchedule: factor: step -1"));
}

TEST_CASE("early stopping: stops after `patience` checks without gain and gives back the best parameters", "[optim][schedule]") {
    ParamStore<float> ps;
    Parameter<float>& w = ps.add("w", Matf::Constant(2, 2, 0.0f));
    EarlyStopping<float> stop(2, /*min_delta=*/0.01);
    const std::vector<double> metric = {0.5, 0.7, 0.705, std::nan(""), 0.69};
    std::vector<bool> said;
    for (size_t k = 0; k < metric.size(); ++k) {
        w.value.setConstant(float(k));  // the parameters at check k
        said.push_back(stop.update(metric[k], ps));
        if (said.back()) break;
    }
    // 0.705 is not 0.01 better than 0.7; NaN is no gain: stop at the fourth check
    REQUIRE(said == std::vector<bool>{false, false, false, true});
    REQUIRE(stop.best() == 0.7);
    REQUIRE(stop.best_call() == 1);
    stop.restore(ps);
    REQUIRE(w.value(0, 0) == 1.0f);
    EarlyStopping<float> lower(1, 0.0, /*higher_is_better=*/false);
    REQUIRE_FALSE(lower.update(2.0, ps));
    REQUIRE_FALSE(lower.update(1.0, ps));
    REQUIRE(lower.update(1.5, ps));
    ParamStore<float> other;
    other.add("v", Matf::Zero(2, 2));
    REQUIRE_THROWS_WITH(stop.restore(other), Catch::Contains("is 'v', the kept one 'w'"));
    REQUIRE_THROWS_WITH(EarlyStopping<float>(0), "EarlyStopping: patience must be at least 1 (got 0)");
    EarlyStopping<float> fresh(3);
    REQUIRE_THROWS_AS(fresh.restore(ps), std::logic_error);
}
