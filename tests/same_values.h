// tests/same_values.h — shared by the message-passing tests: random parameters, and two
// builds of one computation held to each other, values and every gradient.
#pragma once

#include "autograd/random.h"
#include "autograd/tape.h"

#include <catch2/catch.hpp>

#include <functional>
#include <vector>

namespace hn::testing {

// A (r, c) parameter of uniform values in [lo, hi), from its own seed.
inline Parameter<double> rnd(const char* name, Eigen::Index r, Eigen::Index c, uint64_t seed, double lo = -1,
                             double hi = 1) {
    Rng rng(seed);
    Matd m(r, c);
    for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = rng.uniform(lo, hi);
    return Parameter<double>(name, m);
}

using Build = std::function<Var<double>(Tape<double>&)>;

// Runs both builds with the same random output weights; their values and the gradients of
// every parameter agree to 1e-12 relative.
inline void require_same(const Build& a, const Build& b, const std::vector<Parameter<double>*>& params) {
    auto run = [&](const Build& f, Matd& value, std::vector<Matd>& grads) {
        Tape<double> t;
        for (auto* p : params) p->grad.setZero();
        Var<double> out = f(t);
        value = out.value();
        Rng rng(77);
        Matd R(out.rows(), out.cols());
        for (Eigen::Index i = 0; i < R.size(); ++i) R.data()[i] = rng.uniform(-1, 1);
        t.backward(out, R);
        grads.clear();
        for (auto* p : params) grads.push_back(p->grad);
    };
    Matd v1, v2;
    std::vector<Matd> g1, g2;
    run(a, v1, g1);
    run(b, v2, g2);
    REQUIRE(v1.rows() == v2.rows());
    REQUIRE(v1.cols() == v2.cols());
    REQUIRE((v1 - v2).cwiseAbs().maxCoeff() <= 1e-12 * (1 + v2.cwiseAbs().maxCoeff()));
    for (size_t i = 0; i < params.size(); ++i) {
        INFO("gradient of " << params[i]->name);
        REQUIRE((g1[i] - g2[i]).cwiseAbs().maxCoeff() <= 1e-12 * (1 + g2[i].cwiseAbs().maxCoeff()));
    }
}

}  // namespace hn::testing
