// MAHAC training: it learns, it is reproducible, and resume is exact.
#include "rl/evaluate.h"
#include "rl/learned_policy.h"
#include "io/safetensors.h"
#include "rl/mahac.h"

#include <catch2/catch.hpp>

#include <cstdio>
#include <filesystem>

using namespace hn;
using namespace hn::rl;

namespace {

// A tiny task: one predator on a 3x3 grid, 12 steps.
TrainConfig tiny(ModelKind kind = ModelKind::hetnet) {
    TrainConfig c;
    c.env = env::EnvConfig::pp();
    c.env.dim = 3;
    c.env.vision = 1;
    c.env.n_predators = 1;
    c.env.max_steps = 12;
    c.env_name = "tiny";
    c.model.kind = kind;
    c.model.hetnet.encoder_hidden = 16;
    c.model.hetnet.heads = 2;
    c.model.hetnet.head_dim = 8;
    c.model.commnet.hidden = 16;
    c.batch = 16;
    c.updates_per_epoch = 5;
    c.lr = 1e-2;
    c.entropy_coef = 0.0;
    c.seed = 5;
    return c;
}

double eval_steps(Model& m, const env::EnvConfig& e) {
    LearnedPolicy p(m, 3);
    return evaluate(e, p, 200, 3, "tiny").avg_steps;
}

bool same_params(const ParamStore<float>& a, const ParamStore<float>& b) {
    for (size_t i = 0; i < a.size(); ++i)
        if (!(a[i].value == b[i].value)) return false;
    return true;
}

}  // namespace

TEST_CASE("training measurably beats the untrained policy, and the reversed gradient does not", "[train]") {
    const TrainConfig cfg = tiny();
    env::RandomPolicy random;
    const double random_steps = evaluate(cfg.env, random, 200, 3, "tiny").avg_steps;
    Trainer good(cfg);
    const double before = eval_steps(good.model(), cfg.env);
    for (int e = 0; e < 24; ++e) good.epoch();
    const double after = eval_steps(good.model(), cfg.env);
    INFO("random " << random_steps << ", untrained " << before << ", trained " << after);
    REQUIRE(after < 0.7 * random_steps);
    REQUIRE(after < 0.7 * before);
    TrainConfig flipped = cfg;
    flipped.policy_coef = -1.0;  // the policy gradient with its sign reversed
    Trainer bad(flipped);
    for (int e = 0; e < 24; ++e) bad.epoch();
    const double worse = eval_steps(bad.model(), cfg.env);
    INFO("reversed " << worse);
    REQUIRE(worse > 1.3 * after);
}

TEST_CASE("the same seed gives the same run, a different seed another", "[train][determinism]") {
    for (ModelKind k : {ModelKind::hetnet, ModelKind::ic3net}) {
        Trainer a(tiny(k)), b(tiny(k));
        TrainConfig other = tiny(k);
        other.seed = 6;
        Trainer c(other);
        for (int e = 0; e < 2; ++e) {
            EpochStats sa = a.epoch(), sb = b.epoch();
            c.epoch();
            REQUIRE(sa.mean.avg_steps == sb.mean.avg_steps);
            REQUIRE(sa.mean.policy_loss == sb.mean.policy_loss);
            REQUIRE(sa.env_steps == sb.env_steps);
        }
        REQUIRE(same_params(a.model().params(), b.model().params()));
        REQUIRE_FALSE(same_params(a.model().params(), c.model().params()));
    }
}

TEST_CASE("a resumed run equals the uninterrupted run bit for bit", "[train][checkpoint]") {
    for (OptimizerKind opt : {OptimizerKind::adam, OptimizerKind::rmsprop}) {
        TrainConfig cfg = tiny();
        cfg.optimizer = opt;
        Trainer straight(cfg);
        straight.epoch();
        EpochStats s2 = straight.epoch();

        const std::string path = (std::filesystem::temp_directory_path() / "hetnet-test-resume.safetensors").string();
        Trainer first(cfg);
        first.epoch();
        first.save_checkpoint(path);
        Trainer resumed(cfg);
        resumed.load_checkpoint(path);
        REQUIRE(resumed.epochs_done() == 1);
        EpochStats r2 = resumed.epoch();
        REQUIRE(r2.epoch == 2);
        REQUIRE(r2.env_steps == s2.env_steps);
        REQUIRE(r2.mean.avg_steps == s2.mean.avg_steps);
        REQUIRE(r2.mean.value_loss == s2.mean.value_loss);
        REQUIRE(same_params(resumed.model().params(), straight.model().params()));
        std::remove(path.c_str());
    }
}

TEST_CASE("the training configuration round-trips through checkpoint metadata", "[train]") {
    TrainConfig c = tiny(ModelKind::commnet);
    c.lr = 1.234e-4;
    c.entropy_coef = 0.0;
    c.model.hetnet.critic = layers::CriticKind::per_agent;
    TrainConfig d = TrainConfig::from_metadata(c.to_metadata());
    REQUIRE(d.to_metadata() == c.to_metadata());
    REQUIRE(d.lr == c.lr);
    REQUIRE(d.env.dim == 3);
}

TEST_CASE("a checkpoint whose random-generator state is malformed is refused", "[train][checkpoint][errors]") {
    const TrainConfig cfg = tiny();
    Trainer t(cfg);
    const std::string path = (std::filesystem::temp_directory_path() / "hetnet-test-badrng.safetensors").string();
    t.save_checkpoint(path);
    io::SafetensorsFile f = io::load_safetensors(path);
    f.metadata["rng"] = "12:34:zz";
    io::save_safetensors(path, f.tensors, f.metadata);
    Trainer u(cfg);
    REQUIRE_THROWS_WITH(u.load_checkpoint(path), Catch::Contains("malformed random-generator state"));
    std::remove(path.c_str());
}
