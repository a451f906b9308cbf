// CommNet and IC3Net baselines.
#include "autograd/ops.h"
#include "env/grid_game.h"
#include "rl/policy/commnet.h"

#include <catch2/catch.hpp>

using namespace hn;
using namespace hn::rl;

namespace {

// Predator 0's log-probs after two steps; `gates_on` sets IC3Net's gates before the second step.
Matf predator0_after_two_steps(CommNetPolicy& pol, const env::VecEnv& venv, bool gates_on) {
    Tape<float> tape;
    PolicyMemory mem = pol.initial_memory(tape, venv.batch());
    pol.forward(tape, venv, mem);
    std::fill(mem.gates.begin(), mem.gates.end(), gates_on ? 1.0f : 0.0f);
    return pol.forward(tape, venv, mem).log_probs[0].value().row(0);
}

}  // namespace

TEST_CASE("CommNet / IC3Net: shapes, masked actions, gradients", "[commnet]") {
    for (bool gated : {false, true}) {
        INFO((gated ? "IC3Net" : "CommNet"));
        env::VecEnv venv(env::GridGame(env::EnvConfig::pcp()), 5, 2);
        ParamStore<float> ps;
        Rng rng(3);
        CommNetConfig cfg;
        cfg.gated = gated;
        CommNetPolicy pol(ps, venv.team(), cfg, rng);
        Tape<float> tape;
        PolicyMemory mem = pol.initial_memory(tape, 5);
        pol.forward(tape, venv, mem);
        PolicyOutput out = pol.forward(tape, venv, mem);
        REQUIRE(out.log_probs[0].rows() == 10);
        REQUIRE(out.log_probs[0].cols() == 5);  // no CAPTURE for predators
        REQUIRE(out.log_probs[1].cols() == 6);
        REQUIRE(out.values[1].rows() == 5);
        // the masked CAPTURE leaves the predators' 5 actions a full distribution
        REQUIRE(out.log_probs[0].value().array().exp().rowwise().sum().isApprox(Eigen::ArrayXf::Ones(10), 1e-5f));
        REQUIRE(out.gate_log_probs.valid() == gated);
        if (gated) REQUIRE(out.gate_log_probs.rows() == 15);
        std::vector<Var<float>> terms = {sum(out.log_probs[0]), sum(out.log_probs[1]), sum(out.values[0]),
                                         sum(out.values[1])};
        if (gated) terms.push_back(sum(out.gate_log_probs));
        ps.zero_grad();
        tape.backward(sum(concat_cols(terms)));
        for (auto& p : ps) {
            INFO(p.name);
            REQUIRE(p.grad.cwiseAbs().maxCoeff() > 0.0f);
        }
    }
}

TEST_CASE("CommNet hears teammates; IC3Net with its gates off does not", "[commnet]") {
    env::EnvConfig ec = env::EnvConfig::pcp();
    const env::GridGame game(ec);
    env::VecEnv a(game, 1, 5), b(game, 1, 5);
    a.reset({env::GridGame::to_start(env::StartConfig{{0, 0}, {{0, 4}, {1, 4}, {4, 0}}})});
    b.reset({env::GridGame::to_start(env::StartConfig{{0, 0}, {{0, 4}, {1, 4}, {4, 1}}})});  // only the capture agent moved
    REQUIRE(a.obs(0).row(0) == b.obs(0).row(0));
    for (bool gated : {false, true}) {
        ParamStore<float> ps;
        Rng rng(8);
        CommNetConfig cfg;
        cfg.gated = gated;
        CommNetPolicy pol(ps, game.team(), cfg, rng);
        REQUIRE_FALSE(predator0_after_two_steps(pol, a, true).isApprox(predator0_after_two_steps(pol, b, true)));
        if (gated) REQUIRE(predator0_after_two_steps(pol, a, false) == predator0_after_two_steps(pol, b, false));
    }
}
