// autograd/gradcheck.h — compare backward() with central differences.
//
// Usage (in double, so the comparison is tight):
//
//   hn::Parameter<double> x("x", hn::Matd::Random(3, 4));
//   auto r = hn::gradcheck([&](hn::Tape<double>& t) { return hn::tanh(t.param(x)); }, {&x});
//   REQUIRE(r.ok);   // r.message says which element disagreed, and by how much
//
// The function builds any output from the probed parameters; the check
// reduces it to the scalar L = sum(out .* R) with a fixed random R (so every
// output element matters, with a different weight), takes dL/dp from one
// backward pass, and compares each element with (L(p+eps) - L(p-eps)) / 2eps.
// Elements agree when |analytic - numeric| <= atol + rtol * |numeric|.
#pragma once

#include "autograd/tape.h"
#include "autograd/random.h"

#include <cmath>
#include <sstream>
#include <string>
#include <vector>

namespace hn {

struct GradCheckOptions {
    double eps = 1e-6;
    double atol = 1e-6;
    double rtol = 1e-5;
    uint64_t seed = 7;
};

struct GradCheckResult {
    bool ok = true;
    double max_abs_err = 0.0;
    std::string message;  // the first disagreeing element, when !ok
};

template <class F>
GradCheckResult gradcheck(F build, const std::vector<Parameter<double>*>& params, GradCheckOptions opt = {}) {
    Tape<double> tape;
    Matd R;
    auto loss_of = [&](bool with_backward) {
        tape.clear();
        Var<double> out = build(tape);
        if (R.size() == 0) {
            Rng rng(opt.seed);
            R.resize(out.rows(), out.cols());
            for (Eigen::Index i = 0; i < R.size(); ++i) R.data()[i] = rng.uniform(-1.0, 1.0);
        }
        if (R.rows() != out.rows() || R.cols() != out.cols())
            throw ShapeError("gradcheck: the output's shape changed between evaluations");
        double L = out.value().cwiseProduct(R).sum();
        if (with_backward) tape.backward(out, R);
        return L;
    };

    for (Parameter<double>* p : params) p->grad.setZero(p->value.rows(), p->value.cols());
    loss_of(true);
    std::vector<Matd> analytic;
    for (Parameter<double>* p : params) analytic.push_back(p->grad);

    GradCheckResult res;
    for (size_t k = 0; k < params.size(); ++k) {
        Matd& v = params[k]->value;
        for (Eigen::Index i = 0; i < v.size(); ++i) {
            const double orig = v.data()[i];
            v.data()[i] = orig + opt.eps;
            const double lp = loss_of(false);
            v.data()[i] = orig - opt.eps;
            const double lm = loss_of(false);
            v.data()[i] = orig;
            const double num = (lp - lm) / (2.0 * opt.eps);
            const double ana = analytic[k].data()[i];
            const double err = std::abs(ana - num);
            res.max_abs_err = std::max(res.max_abs_err, err);
            if (!(err <= opt.atol + opt.rtol * std::abs(num)) && res.ok) {
                res.ok = false;
                std::ostringstream os;
                os << "gradcheck: '" << params[k]->name << "' element " << i << ": analytic " << ana
                   << " vs numeric " << num << " (|diff| " << err << ")";
                res.message = os.str();
            }
        }
    }
    return res;
}

}  // namespace hn
