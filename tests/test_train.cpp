// MAHAC training: it learns, it is reproducible, and resume is exact.
#include "env/fire_game.h"
#include "rl/eval/evaluate.h"
#include "rl/policy/learned_policy.h"
#include "io/file.h"
#include "io/safetensors.h"
#include "rl/train/trainer.h"

#include <catch2/catch.hpp>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>

using namespace hn;
using namespace hn::rl;

namespace {

// Changes the grid world of a run's settings.
template <class Edit>
void set_grid(TrainConfig& c, Edit edit) {
    env::EnvConfig e = env::as_grid(*c.game, "the test").config();
    edit(e);
    c.game = env::GridGame::make(e);
}

// A tiny task: one predator on a 3x3 grid, 12 steps.
TrainConfig tiny(ModelKind kind = ModelKind::hetnet) {
    TrainConfig c;
    env::EnvConfig grid = env::EnvConfig::pp();
    grid.dim = 3;
    grid.vision = 1;
    grid.n_predators = 1;
    grid.max_steps = 12;
    c.game = env::GridGame::make(grid);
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

// A run of `c` trained for one epoch, its checkpoint saved as `file` in the temporary folder: the path.
std::string checkpoint_after_one_epoch(const TrainConfig& c, const std::string& file) {
    Trainer t(c, 1);
    t.epoch();
    const std::string path = (std::filesystem::temp_directory_path() / file).string();
    t.save_checkpoint(path);
    return path;
}

double eval_steps(Model& m, const env::Game& e) {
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
    const double random_steps = evaluate(*cfg.game, random, 200, 3, "tiny").avg_steps;
    Trainer good(cfg);
    const double before = eval_steps(good.model(), *cfg.game);
    for (int e = 0; e < 24; ++e) good.epoch();
    const double after = eval_steps(good.model(), *cfg.game);
    INFO("random " << random_steps << ", untrained " << before << ", trained " << after);
    REQUIRE(after < 0.7 * random_steps);
    REQUIRE(after < 0.7 * before);
    TrainConfig flipped = cfg;
    flipped.policy_coef = -1.0;  // the policy gradient with its sign reversed
    Trainer bad(flipped);
    for (int e = 0; e < 24; ++e) bad.epoch();
    const double worse = eval_steps(bad.model(), *cfg.game);
    INFO("reversed " << worse);
    REQUIRE(worse > 1.3 * after);
}

TEST_CASE("the reward scale changes what is learned from, not what is reported", "[train]") {
    TrainConfig c = tiny();
    Trainer a(c);
    c.reward_scale = 100;
    Trainer b(c);
    const UpdateStats sa = a.update(), sb = b.update();  // the same rollout: the policies start equal
    REQUIRE(sa.avg_reward == sb.avg_reward);           // the game's own rewards in the statistics
    REQUIRE(sa.avg_steps == sb.avg_steps);
    REQUIRE(sb.value_loss > 100 * sa.value_loss);       // value targets 100x: squared errors ~10^4x
    REQUIRE_FALSE(same_params(a.model().params(), b.model().params()));
    TrainConfig d = TrainConfig::from_metadata(c.to_metadata());
    REQUIRE(d.reward_scale == 100);
    auto m = tiny().to_metadata();
    m.erase("reward_scale");  // a checkpoint from before the setting learned from the rewards as they were
    REQUIRE(TrainConfig::from_metadata(m).reward_scale == 1);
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
    struct Case {
        int ppo;
        OptimizerKind opt;
        ModelKind kind;
        int bits;
        double bit_entropy = 0;  // the penalty's weight: it rises with the updates done, which a resume restores
    };
    for (const Case& c : {Case{1, OptimizerKind::adam, ModelKind::hetnet, 0}, Case{1, OptimizerKind::rmsprop, ModelKind::hetnet, 0},
                          Case{3, OptimizerKind::adam, ModelKind::hetnet, 0}, Case{3, OptimizerKind::rmsprop, ModelKind::hetnet, 0},
                          Case{3, OptimizerKind::adam, ModelKind::hetnet, 8}, Case{1, OptimizerKind::adam, ModelKind::ic3net, 8},
                          Case{3, OptimizerKind::adam, ModelKind::hetnet, 8, 50.0}}) {
        INFO("ppo " << c.ppo << ", model " << to_string(c.kind) << ", bits " << c.bits << ", bit entropy " << c.bit_entropy);
        TrainConfig cfg = tiny(c.kind);
        set_grid(cfg, [&](env::EnvConfig& e) { e.n_predators = c.bits > 0 ? 2 : 1; });  // with bits: a team that sends them
        cfg.optimizer = c.opt;
        cfg.ppo_epochs = c.ppo;
        cfg.model.set_messages(c.bits, layers::Binarize::gumbel, 1.0);
        cfg.bit_entropy_coef = c.bit_entropy;
        cfg.epochs = 3;  // the weight of the second epoch's updates is then 5/15 .. 9/15 of it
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
    c.model.hetnet.critic = rl::CriticKind::per_agent;
    c.ppo_epochs = 5;
    c.ppo_clip = 0.3;
    TrainConfig d = TrainConfig::from_metadata(c.to_metadata());
    REQUIRE(d.to_metadata() == c.to_metadata());
    REQUIRE(d.lr == c.lr);
    REQUIRE(env::as_grid(*d.game, "test").config().dim == 3);
    REQUIRE(d.ppo_epochs == 5);
    REQUIRE(d.ppo_clip == 0.3);
    // a checkpoint from before PPO took one step per rollout
    auto old = c.to_metadata();
    old.erase("ppo_epochs");
    old.erase("ppo_clip");
    const TrainConfig e = TrainConfig::from_metadata(old);
    REQUIRE(e.ppo_epochs == 1);
    REQUIRE(e.ppo_clip == 0.2);
}

TEST_CASE("PPO: a replay through unchanged parameters reproduces the rollout exactly; the clip binds once the policy moves",
          "[train][ppo]") {
    for (int bits : {0, 8})  // sampled binary messages: a replay must see the rollout's bits
    for (ModelKind k : {ModelKind::hetnet, ModelKind::commnet, ModelKind::ic3net})
        for (RolloutKind rollout : {RolloutKind::segments, RolloutKind::episodes}) {
            INFO("model " << int(k) << ", rollout " << to_string(rollout) << ", bits " << bits);
            TrainConfig cfg = tiny(k);
            cfg.model.set_messages(bits, layers::Binarize::gumbel, 1.0);
            set_grid(cfg, [&](env::EnvConfig& e) { e.n_predators = 2; });  // a team, so that messages (and IC3Net's gates) matter
            cfg.rollout = rollout;
            cfg.ppo_epochs = 3;
            // steps of 1e-12 leave every parameter's float as it was, so each replay sees the
            // rollout's policy: every ratio is 1 (to float rounding), none leaves 1 +- 1e-5. A
            // replay that fed a step the wrong worlds, memory or gates would move them far more.
            cfg.lr = 1e-12;
            cfg.ppo_clip = 1e-5;
            Trainer still(cfg);
            for (int u = 0; u < 3; ++u) REQUIRE(still.update().clip_fraction == 0.0);
            // real steps: the later passes see another policy and the clip binds for some rows
            cfg.lr = 3e-2;
            cfg.ppo_clip = 0.02;
            Trainer moving(cfg);
            double clipped = 0;
            for (int u = 0; u < 3; ++u) clipped += moving.update().clip_fraction;
            REQUIRE(clipped > 0.0);
            REQUIRE(clipped < 3.0);
        }
}

TEST_CASE("PPO learns the tiny task, and its runs are reproducible at a thread count", "[train][ppo][determinism]") {
    TrainConfig cfg = tiny();
    cfg.ppo_epochs = 4;
    cfg.lr = 3e-3;
    Trainer t(cfg);
    const double before = eval_steps(t.model(), *cfg.game);
    for (int e = 0; e < 12; ++e) t.epoch();
    const double after = eval_steps(t.model(), *cfg.game);
    INFO("untrained " << before << ", trained with PPO " << after);
    REQUIRE(after < 0.7 * before);
    Trainer a(cfg, 2), b(cfg, 2);
    for (int u = 0; u < 3; ++u) {
        const UpdateStats sa = a.update(), sb = b.update();
        REQUIRE(sa.policy_loss == sb.policy_loss);
        REQUIRE(sa.clip_fraction == sb.clip_fraction);
    }
    REQUIRE(same_params(a.model().params(), b.model().params()));
}

TEST_CASE("checkpoints carry their format version; a newer format is refused for evaluation and for resume",
          "[train][checkpoint][errors]") {
    const TrainConfig cfg = tiny();
    Trainer t(cfg);
    const std::string path = (std::filesystem::temp_directory_path() / "hetnet-test-format.safetensors").string();
    t.save_checkpoint(path);
    io::SafetensorsFile f = io::load_safetensors(path);
    REQUIRE(f.metadata.at("format_version") == std::to_string(kCheckpointFormat));
    f.metadata.erase("format_version");  // a file of the first format still loads
    io::save_safetensors(path, f.tensors, f.metadata);
    {
        Trainer u(cfg);
        REQUIRE_NOTHROW(u.load_checkpoint(path));
    }
    f.metadata["format_version"] = "99";
    io::save_safetensors(path, f.tensors, f.metadata);
    Trainer u(cfg);
    REQUIRE_THROWS_WITH(u.load_checkpoint(path), Catch::StartsWith("checkpoint: format version 99 is newer"));
    REQUIRE_THROWS_WITH(TrainConfig::from_metadata(io::load_safetensors(path).metadata),
                        Catch::StartsWith("checkpoint: format version 99 is newer"));
    std::remove(path.c_str());
}

TEST_CASE("a checkpoint whose random-generator state is malformed is refused", "[train][checkpoint][errors]") {
    const TrainConfig cfg = tiny();
    Trainer t(cfg);
    const std::string path = (std::filesystem::temp_directory_path() / "hetnet-test-badrng.safetensors").string();
    t.save_checkpoint(path);
    io::SafetensorsFile f = io::load_safetensors(path);
    const std::string good = f.metadata.at("rng.act.3");
    {  // the good state loads, and the edits below are refused one by one
        Trainer u(cfg);
        REQUIRE_NOTHROW(u.load_checkpoint(path));
    }
    const std::string spare = good.substr(good.rfind(':') + 1);
    for (const std::string& bad : std::vector<std::string>{"12:34:zz", "1:2:3:4:1:nan", "1:2:3:4:1:inf", "0:0:0:0:0:" + spare,
                                  "-1:2:3:4:0:" + spare, "1:2:3:4:2:" + spare, "1:2:3:4:0:", "1:2:3:4:0:" + spare + ":5",
                                  "11111111111111111:2:3:4:0:" + spare, "1:2:3:4:0:" + spare + "x", ":2:3:4:0:" + spare}) {
        INFO(bad);
        f.metadata["rng.act.3"] = bad;
        io::save_safetensors(path, f.tensors, f.metadata);
        Trainer u(cfg);
        REQUIRE_THROWS_WITH(u.load_checkpoint(path), Catch::Contains("malformed random-generator state"));
    }
    std::remove(path.c_str());
}

TEST_CASE("a checkpoint whose optimizer state has the wrong shape is refused at load, not an epoch later",
          "[train][checkpoint][errors]") {
    const TrainConfig cfg = tiny();
    Trainer t(cfg);
    t.epoch();
    const std::string path = (std::filesystem::temp_directory_path() / "hetnet-test-badoptim.safetensors").string();
    t.save_checkpoint(path);
    io::SafetensorsFile f = io::load_safetensors(path);
    bool edited = false;
    for (io::NamedTensor& x : f.tensors)
        if (x.name.rfind("optim.m.", 0) == 0 && !edited) {
            x.value = Matf::Zero(x.value.rows() + 1, x.value.cols());
            edited = true;
        }
    REQUIRE(edited);
    io::save_safetensors(path, f.tensors, f.metadata);
    Trainer u(cfg);
    REQUIRE_THROWS_WITH(u.load_checkpoint(path), Catch::Contains("optimizer state 'optim.m.") &&
                                                     Catch::Contains("but its parameter is"));
    std::remove(path.c_str());
}

TEST_CASE("a checkpoint from before per-world action generators can be evaluated but not resumed",
          "[train][checkpoint][errors]") {
    const TrainConfig cfg = tiny();
    Trainer t(cfg);
    const std::string path = (std::filesystem::temp_directory_path() / "hetnet-test-oldrng.safetensors").string();
    t.save_checkpoint(path);
    io::SafetensorsFile f = io::load_safetensors(path);
    for (int b = 0; b < cfg.batch; ++b) f.metadata.erase("rng.act." + std::to_string(b));
    f.metadata["rng"] = f.metadata["rng.env.0"];
    io::save_safetensors(path, f.tensors, f.metadata);
    Trainer u(cfg);
    REQUIRE_THROWS_WITH(u.load_checkpoint(path), Catch::Contains("older version") && Catch::Contains("not resumed"));
    std::remove(path.c_str());
}

TEST_CASE("segment rollouts cost batch x segment env-steps per update, however good the policy", "[train][rollout]") {
    TrainConfig cfg = tiny();
    cfg.segment = 10;  // shorter than an episode limit of 12: some episodes are cut and bootstrapped
    Trainer t(cfg);
    for (int u = 0; u < 20; ++u) {
        const UpdateStats s = t.update();
        REQUIRE(s.env_steps == long(cfg.batch) * cfg.segment);
    }
    // whole episodes: the batch steps until its longest episode ends, and only running worlds count
    TrainConfig ep = tiny();
    ep.rollout = RolloutKind::episodes;
    Trainer e(ep);
    const UpdateStats s = e.update();
    REQUIRE(s.episodes == ep.batch);
    REQUIRE(s.env_steps == std::lround(s.avg_steps * s.episodes));
}

TEST_CASE("with segment = max_steps the statistics count exactly each world's first episode", "[train][rollout]") {
    TrainConfig cfg = tiny();  // segment 0 = max_steps: every first episode ends inside the segment
    Trainer t(cfg);
    for (int u = 0; u < 3; ++u) REQUIRE(t.update().episodes == cfg.batch);
}

TEST_CASE("sharded updates: each world plays the same episodes at any thread count, and the run is reproducible",
          "[train][threads][determinism]") {
    for (ModelKind k : {ModelKind::hetnet, ModelKind::commnet, ModelKind::ic3net}) {
        const TrainConfig cfg = tiny(k);
        Trainer one(cfg, 1), two(cfg, 2), again(cfg, 2);
        REQUIRE(two.shards() == 2);
        const UpdateStats a = one.update(), b = two.update(), c = again.update();
        // the same parameters before the first update: the same actions, episodes and losses
        REQUIRE(a.env_steps == b.env_steps);
        REQUIRE(a.avg_steps == b.avg_steps);
        // float sums in another order: the entropy (all terms positive) to relative 1e-5; the
        // policy loss sums O(1) terms of both signs (advantages are normalised) to about 5e-4, so
        // its rounding error is absolute: ~1e-6 for ~1e4 float terms of size ~1
        REQUIRE(a.entropy == Approx(b.entropy).epsilon(1e-5));
        REQUIRE(a.policy_loss == Approx(b.policy_loss).margin(1e-5));
        REQUIRE(a.grad_norm == Approx(b.grad_norm).epsilon(1e-4));
        // the same thread count: bit for bit
        REQUIRE(b.policy_loss == c.policy_loss);
        REQUIRE(same_params(two.model().params(), again.model().params()));
        // the gradients were summed over the shards: one step moved the parameters alike
        double diff = 0, norm = 0;
        for (size_t i = 0; i < one.model().params().size(); ++i) {
            diff += (one.model().params()[i].value - two.model().params()[i].value).squaredNorm();
            norm += one.model().params()[i].value.squaredNorm();
        }
        REQUIRE(std::sqrt(diff) < 1e-5 * std::sqrt(norm));
    }
}

TEST_CASE("a resumed sharded run equals the uninterrupted one bit for bit", "[train][threads][checkpoint]") {
    const TrainConfig cfg = tiny();
    Trainer straight(cfg, 2);
    straight.epoch();
    straight.epoch();
    const std::string path = (std::filesystem::temp_directory_path() / "hetnet-test-resume2.safetensors").string();
    Trainer first(cfg, 2);
    first.epoch();
    first.save_checkpoint(path);
    Trainer resumed(cfg, 2);
    resumed.load_checkpoint(path);
    resumed.epoch();
    REQUIRE(same_params(resumed.model().params(), straight.model().params()));
    std::remove(path.c_str());
}

TEST_CASE("the learning rate decays linearly to 0 over the run when asked", "[train]") {
    TrainConfig cfg = tiny();
    cfg.lr_decay = true;
    cfg.epochs = 1;
    cfg.updates_per_epoch = 2;
    Trainer t(cfg);
    auto values = [&] {
        std::vector<Matf> v;
        for (const auto& p : t.model().params()) v.push_back(p.value);
        return v;
    };
    t.update();  // lr * (1 - 0/2)
    const auto before = values();
    t.update();  // lr * (1 - 1/2): still moves
    const auto after = values();
    REQUIRE(before != after);
    t.update();  // past the end: lr 0, nothing moves
    REQUIRE(values() == after);
}

TEST_CASE("restart zeroes exactly the recurrent state of the teams that began a new episode", "[train][rollout]") {
    for (ModelKind k : {ModelKind::hetnet, ModelKind::commnet, ModelKind::ic3net}) {
        TrainConfig cfg = tiny(k);
        set_grid(cfg, [&](env::EnvConfig& e) { e.n_predators = 2; });
        set_grid(cfg, [&](env::EnvConfig& e) { e.n_capture = 1; });
        Model model(cfg.game->team(), cfg.model, 1);
        env::VecEnv venv(*cfg.game, 3, 1);
        Tape<float> tape;
        rl::PolicyMemory mem = model.initial_memory(tape, 3);
        model.forward(tape, venv, mem);
        model.forward(tape, venv, mem);
        for (float& g : mem.gates) g = 0.0f;
        std::vector<Matf> before;
        for (const auto& s : mem.lstm) before.push_back(s.h.value());
        model.restart(tape, mem, {0, 1, 0});  // team 1 restarts
        for (size_t q = 0; q < mem.lstm.size(); ++q) {
            const Matf& h = mem.lstm[q].h.value();
            const Matf& c = mem.lstm[q].c.value();
            for (Eigen::Index row = 0; row < h.rows(); ++row) {
                // which team a row belongs to: HetNet per class (team-major); CommNet class-major
                int team = -1;
                if (k == ModelKind::hetnet) team = int(row) / cfg.game->team().count(int(q));
                else team = row < 3 * 2 ? int(row) / 2 : int(row - 6);
                INFO("model " << to_string(k) << ", state " << q << ", row " << row);
                if (team == 1) {
                    REQUIRE(h.row(row).isZero());
                    REQUIRE(c.row(row).isZero());
                } else {
                    REQUIRE(h.row(row) == before[q].row(row));
                    REQUIRE_FALSE(h.row(row).isZero());
                }
                if (!mem.gates.empty()) REQUIRE(mem.gates[size_t(row)] == (team == 1 ? 1.0f : 0.0f));
            }
        }
    }
}

TEST_CASE("settings outside their range are refused, from the command line or a checkpoint", "[train][errors]") {
    TrainConfig c = tiny();
    c.lr = std::nan("");
    REQUIRE_THROWS_WITH(Trainer(c), Catch::Contains("lr = nan is not allowed"));
    c = tiny();
    c.checkpoint_every = 0;
    REQUIRE_THROWS_WITH(Trainer(c), Catch::Contains("checkpoint_every = 0 is not allowed"));
    c = tiny();
    c.ppo_epochs = 0;
    REQUIRE_THROWS_WITH(Trainer(c), Catch::Contains("ppo_epochs = 0 is not allowed (1 .. 100)"));
    c = tiny();
    c.ppo_clip = 0;
    REQUIRE_THROWS_WITH(Trainer(c), Catch::Contains("ppo_clip = 0 is not allowed"));
    c = tiny();
    c.reward_scale = 0;
    REQUIRE_THROWS_WITH(Trainer(c), Catch::Contains("reward_scale = 0 is not allowed"));
    auto m = tiny().to_metadata();
    m["checkpoint_every"] = "0";  // one flipped bit in "10"
    REQUIRE_THROWS_WITH(TrainConfig::from_metadata(m),
                        Catch::StartsWith("checkpoint: metadata 'checkpoint_every' = '0' is outside 1 .. "));
}

TEST_CASE("edited checkpoint metadata is refused by key, before anything is allocated", "[train][errors]") {
    struct Edit {
        const char* key;
        const char* value;
        const char* says;
    };
    const Edit edits[] = {
        {"batch", "5x", "metadata 'batch' = '5x' is not a whole number"},
        {"epochs", "1e3", "metadata 'epochs' = '1e3' is not a whole number"},
        {"epochs", "", "metadata 'epochs' = '' is not a whole number"},
        {"epochs", " 3", "metadata 'epochs' = ' 3' is not a whole number"},
        {"epochs", "99999999999999999999", "is not a whole number"},
        {"updates_per_epoch", "1000000000", "metadata 'updates_per_epoch' = '1000000000' is outside 1 .. 100000"},
        {"head_dim", "100000", "metadata 'head_dim' = '100000' is outside 1 .. 1024"},
        {"encoder_hidden", "abc", "metadata 'encoder_hidden' = 'abc' is not a whole number"},
        {"seed", "-1", "metadata 'seed' = '-1' is not a whole number from 0"},
        {"seed", "18446744073709551616", "metadata 'seed' = '18446744073709551616' is not a whole number from 0"},
        {"lr", "nan", "metadata 'lr' = 'nan' is not finite"},
        {"lr", "0.1x", "metadata 'lr' = '0.1x' is not a number"},
        {"gamma", "2", "metadata 'gamma' = '2' is outside 0 .. 1"},
        {"comm_range", "inf", "metadata 'comm_range' = 'inf' is not finite"},
        {"env.dim", "5.5", "metadata 'env.dim' = '5.5' is not a whole number"},
        {"segment", "-3", "metadata 'segment' = '-3' is outside 0 .. 100000"},
        // enum values: refused with the known names, never read as a default
        {"env.reward", "friendly", "metadata 'env.reward' = 'friendly' is not a known reward (known: mixed, cooperative or competitive)"},
        {"optimizer", "sgd", "metadata 'optimizer' = 'sgd' is not a known optimizer (known: adam or rmsprop)"},
        {"rollout", "Segments", "metadata 'rollout' = 'Segments' is not a known rollout (known: segments or episodes)"},
        {"lr_decay", "cosine", "metadata 'lr_decay' = 'cosine' is not a known schedule (known: linear or none)"},
        {"model", "gpt", "metadata 'model' = 'gpt' is not a known model (known: hetnet, commnet or ic3net)"},
        {"critic", "per_class", "metadata 'critic' = 'per_class' is not a known critic (known: centralized, per-class or per-agent)"},
        {"comm", "yes", "metadata 'comm' = 'yes' is not a whole number"},
    };
    for (const Edit& e : edits) {
        auto m = tiny().to_metadata();
        m[e.key] = e.value;
        INFO(e.key << " = '" << e.value << "'");
        REQUIRE_THROWS_WITH(TrainConfig::from_metadata(m), Catch::StartsWith("checkpoint: ") && Catch::Contains(e.says));
    }
    // the format version: a missing one is the first format; a newer one is refused
    auto m = tiny().to_metadata();
    REQUIRE_FALSE(m.count("format_version"));  // written by the checkpoint, not the config
    REQUIRE_NOTHROW(TrainConfig::from_metadata(m));
    m["format_version"] = std::to_string(kCheckpointFormat);
    REQUIRE_NOTHROW(TrainConfig::from_metadata(m));
    m["format_version"] = std::to_string(kCheckpointFormat + 1);
    REQUIRE_THROWS_WITH(TrainConfig::from_metadata(m), "checkpoint: format version " + std::to_string(kCheckpointFormat + 1) +
                                                           " is newer than this build reads (1 .. 2): it was written by a later hetnet");
    m["format_version"] = "0";
    REQUIRE_THROWS_WITH(TrainConfig::from_metadata(m), Catch::Contains("metadata 'format_version' = '0' is outside 1 .. 1000000"));
    m = tiny().to_metadata();
    m.erase("lr");
    REQUIRE_THROWS_WITH(TrainConfig::from_metadata(m), "checkpoint: metadata has no 'lr'");
    // a whole run too big for this machine is refused by its estimate, with the estimate
    m = tiny().to_metadata();
    m["batch"] = "100000";
    m["env.dim"] = "40";
    REQUIRE_THROWS_WITH(TrainConfig::from_metadata(m), Catch::Contains("this run would need about"));
}

// ---------------------------------------------------------------- binary messages
namespace {

// A PCP team of the paper's preset with a small model, `bits` per message.
Model pcp_model(ModelKind kind, int bits, bool comm = true, layers::Binarize method = layers::Binarize::gumbel,
                int last_layer_bits = -1) {
    ModelConfig mc;
    mc.kind = kind;
    mc.hetnet.comm = comm;
    mc.set_messages(bits, method, 1.0);
    mc.hetnet.last_layer_bits = last_layer_bits;
    return Model(env::GridGame(env::EnvConfig::pcp()).team(), mc, 3);
}

EvalResult eval_bits(Model& m, bool greedy_bits = false) {
    LearnedPolicy p(m, 4, false, greedy_bits);
    return evaluate(env::GridGame(env::EnvConfig::pcp()), p, 20, 4, "pcp");
}

}  // namespace

TEST_CASE("bandwidth: the bits each agent sends per step, counted from what the model transmits", "[train][binary]") {
    // HetNet on PCP (2 P + 1 A), 2 layers of 4 heads: layer 1 sends per relation 4 x 16 floats, layer 2 the
    // receiver's 4 heads x its action count (P 5, A 6). A P agent sends on p2p and p2a: 2 x 64 + 20 + 24 floats;
    // the A agent on a2p only (it has no A teammate): 64 + 20. Per agent: (2 x 172 + 84) / 3 floats of 32 bits.
    Model real = pcp_model(ModelKind::hetnet, 0);
    const EvalResult r = eval_bits(real);
    REQUIRE(r.bits_per_agent_step == Approx(32.0 * (2 * 172 + 84) / 3.0).epsilon(1e-12));
    REQUIRE(r.real_bits_per_agent_step == r.bits_per_agent_step);
    REQUIRE(r.bandwidth_ratio() == 1.0);
    REQUIRE(r.messages == "real-valued (32-bit floats)");
    // 16 bits per layer, once, to every neighbour
    Model b16 = pcp_model(ModelKind::hetnet, 16);
    const EvalResult rb = eval_bits(b16);
    REQUIRE(rb.bits_per_agent_step == 32.0);
    REQUIRE(rb.real_bits_per_agent_step == r.bits_per_agent_step);
    REQUIRE(rb.bandwidth_ratio() == Approx(r.bits_per_agent_step / 32.0));
    REQUIRE(rb.messages == "16 bits (gumbel), sampled bits");
    REQUIRE(eval_bits(b16, true).messages == "16 bits (gumbel), deterministic bits");
    REQUIRE(rb.to_json().find("\"bits_per_agent_step\": 32") != std::string::npos);
    // the ablation sends nothing; S's edges are not communication
    Model silent = pcp_model(ModelKind::hetnet, 16, false);
    REQUIRE(eval_bits(silent).bits_per_agent_step == 0.0);
    // CommNet broadcasts its hidden state (64 floats), or M bits quantized
    Model cn = pcp_model(ModelKind::commnet, 0), cn8 = pcp_model(ModelKind::commnet, 8);
    REQUIRE(eval_bits(cn).bits_per_agent_step == 64 * 32.0);
    REQUIRE(eval_bits(cn8).bits_per_agent_step == 8.0);
    // IC3Net speaks only with its gate on: between nothing and the full 8 bits, counted step by step
    Model ic = pcp_model(ModelKind::ic3net, 8);
    const EvalResult ri = eval_bits(ic);
    REQUIRE(ri.bits_per_agent_step > 0.0);
    REQUIRE(ri.bits_per_agent_step < 8.0);
    REQUIRE(ri.real_bits_per_agent_step == Approx(ri.bits_per_agent_step * 64 * 32.0 / 8.0));
    // the reference teams count nothing
    env::SearchPolicy search;
    const EvalResult rs = evaluate(env::GridGame(env::EnvConfig::pcp()), search, 5, 4, "pcp");
    REQUIRE(rs.bits_per_agent_step == -1.0);
    REQUIRE(rs.to_json().find("\"bits_per_agent_step\": null") != std::string::npos);
}

TEST_CASE("binary HetNet: the bits every receiver reads are exactly 0 or 1, drawn by key", "[train][binary]") {
    for (layers::Binarize method : {layers::Binarize::gumbel, layers::Binarize::ste}) {
        const Model m = pcp_model(ModelKind::hetnet, 8, true, method);
        env::VecEnv venv(env::GridGame(env::EnvConfig::pcp()), 6, 5);
        ModelConfig mc = m.config();
        ParamStore<float> ps;
        Rng rng(3);
        HetNetPolicy pol(ps, env::GridGame(env::EnvConfig::pcp()).team(), mc.hetnet, rng);
        auto forward = [&](const MessageNoise& noise) {
            Tape<float> tape;
            PolicyMemory mem = pol.initial_memory(tape, 6);
            pol.forward(tape, venv, mem, true, noise);
            pol.forward(tape, venv, mem, true, noise);
            std::vector<Matf> bits;
            for (const auto& layer : pol.last_bits())
                for (const Var<float>& b : layer) bits.push_back(b.value());
            return bits;
        };
        const auto a = forward({true, 11, 0}), again = forward({true, 11, 0}), other = forward({true, 12, 0}),
                   shifted = forward({true, 11, 6}), greedy = forward({false, 11, 0});
        REQUIRE(a.size() == 4);  // 2 layers x classes P, A
        double ones = 0, entries = 0;
        bool differs = false, shift_differs = false;
        for (size_t i = 0; i < a.size(); ++i) {
            REQUIRE(a[i].cols() == 8);
            REQUIRE(a[i].rows() == 6 * (i % 2 == 0 ? 2 : 1));
            for (Eigen::Index k = 0; k < a[i].size(); ++k) REQUIRE((a[i].data()[k] == 0.0f || a[i].data()[k] == 1.0f));
            ones += a[i].sum();
            entries += double(a[i].size());
            REQUIRE(a[i] == again[i]);  // the same key: the same bits
            differs = differs || !(a[i] == other[i]);
            shift_differs = shift_differs || !(a[i] == shifted[i]);
        }
        REQUIRE(ones > 0);
        REQUIRE(ones < entries);
        if (method == layers::Binarize::gumbel) {
            REQUIRE(differs);        // another key: other draws
            REQUIRE(shift_differs);  // other worlds (a shard's offset): other draws
            REQUIRE_FALSE(a[0] == greedy[0]);
        } else {
            for (size_t i = 0; i < a.size(); ++i) REQUIRE(a[i] == other[i]);  // the threshold draws nothing
        }
    }
}

TEST_CASE("per-layer widths: each HetGAT layer sends its own number of bits, a real-valued layer floats",
          "[train][binary]") {
    // PCP's floats per agent (the bandwidth test above): layer 1 (2 x 2 x 64 + 64) / 3, layer 2 (2 x 44 + 20) / 3
    const double layer1 = 32.0 * (2 * 128 + 64) / 3.0, layer2 = 32.0 * (2 * 44 + 20) / 3.0;
    struct Case {
        int bits, last;
        double sent;
        const char* kind;
    };
    for (const Case& k : {Case{16, 8, 24.0, "16 bits, the last layer 8 (gumbel)"},
                          Case{16, 0, 16.0 + layer2, "16 bits, the last layer real-valued (gumbel)"},
                          Case{0, 16, layer1 + 16.0, "the first layer real-valued, the last layer 16 bits (gumbel)"},
                          Case{8, 8, 16.0, "8 bits (gumbel)"}}) {
        INFO("message_bits " << k.bits << ", last_layer_bits " << k.last);
        Model m = pcp_model(ModelKind::hetnet, k.bits, true, layers::Binarize::gumbel, k.last);
        const EvalResult r = eval_bits(m);
        REQUIRE(r.bits_per_agent_step == Approx(k.sent).epsilon(1e-12));
        REQUIRE(r.real_bits_per_agent_step == Approx(layer1 + layer2).epsilon(1e-12));
        REQUIRE(m.config().message_kind() == k.kind);
        // what reached the receivers: per layer, that layer's width of exact bits, or nothing on a real-valued one
        env::VecEnv venv(env::GridGame(env::EnvConfig::pcp()), 6, 5);
        auto& pol = dynamic_cast<HetNetPolicy&>(m.policy());
        Tape<float> tape;
        PolicyMemory mem = pol.initial_memory(tape, 6);
        pol.forward(tape, venv, mem, true, MessageNoise{true, 11, 0});
        REQUIRE(pol.last_bits().size() == 2);
        for (int l = 0; l < 2; ++l) {
            const int width = l == 0 ? k.bits : k.last;
            REQUIRE(pol.last_bits()[size_t(l)].size() == 2);  // classes P and A
            for (const Var<float>& b : pol.last_bits()[size_t(l)]) {
                REQUIRE(b.valid() == (width > 0));
                if (width == 0) continue;
                REQUIRE(b.cols() == width);
                for (Eigen::Index i = 0; i < b.value().size(); ++i)
                    REQUIRE((b.value().data()[i] == 0.0f || b.value().data()[i] == 1.0f));
            }
            // a real-valued layer has no encoder, decoder or Gumbel unit
            bool has_bits = false;
            for (const auto& p : m.params())
                has_bits = has_bits || p.name.rfind("hetnet.gat" + std::to_string(l) + ".", 0) == 0 &&
                                           p.name.find(".bits.") != std::string::npos;
            REQUIRE(has_bits == (width > 0));
        }
    }
    // the same width on every layer is the uniform model, parameter for parameter
    Model uniform = pcp_model(ModelKind::hetnet, 8), same = pcp_model(ModelKind::hetnet, 8, true, layers::Binarize::gumbel, 8);
    REQUIRE(uniform.params().size() == same.params().size());
    for (size_t i = 0; i < uniform.params().size(); ++i) REQUIRE(uniform.params()[i].value == same.params()[i].value);
    // the width round-trips through a checkpoint's metadata; files from before it hold uniform widths
    TrainConfig c = tiny();
    c.model.set_messages(16, layers::Binarize::gumbel, 1.0);
    c.model.hetnet.last_layer_bits = 0;
    REQUIRE(TrainConfig::from_metadata(c.to_metadata()).model.hetnet.last_layer_bits == 0);
    auto old = c.to_metadata();
    old.erase("last_layer_bits");
    REQUIRE(TrainConfig::from_metadata(old).model.hetnet.last_layer_bits == -1);
    auto bad = c.to_metadata();
    bad["last_layer_bits"] = "65";
    REQUIRE_THROWS_WITH(TrainConfig::from_metadata(bad), Catch::Contains("last_layer_bits"));
    ModelConfig wrong;
    wrong.hetnet.last_layer_bits = -2;
    REQUIRE_THROWS_WITH(Model(env::GridGame(env::EnvConfig::pcp()).team(), wrong, 1), Catch::Contains("outside -1..64"));
}

TEST_CASE("relaxed binary HetNet and CommNet: training sends the soft samples, evaluation the gumbel bits", "[train][binary]") {
    for (ModelKind kind : {ModelKind::hetnet, ModelKind::commnet}) {
        INFO("model " << (kind == ModelKind::hetnet ? "hetnet" : "commnet"));
        env::VecEnv venv(env::GridGame(env::EnvConfig::pcp()), 6, 5);
        auto forward = [&](layers::Binarize method, const MessageNoise& noise) {
            Model m = pcp_model(kind, 8, true, method);
            Tape<float> tape;
            PolicyMemory mem = m.initial_memory(tape, 6);
            // HetNet's second step: its layer 1 reads the LSTM, which no message reaches
            for (int step = 0; step < (kind == ModelKind::hetnet ? 2 : 1); ++step) m.forward(tape, venv, mem, noise);
            std::vector<Matf> bits;  // what the receivers' decoders read
            if (auto* het = dynamic_cast<HetNetPolicy*>(&m.policy()))
                for (const auto& layer : het->last_bits())
                    for (const Var<float>& b : layer) bits.push_back(b.value());
            if (auto* cn = dynamic_cast<CommNetPolicy*>(&m.policy())) bits.push_back(cn->last_bits().value());
            return bits;
        };
        const auto soft = forward(layers::Binarize::relaxed, {true, 11, 0, true});
        const auto hard = forward(layers::Binarize::relaxed, {true, 11, 0, false});
        const auto gumbel = forward(layers::Binarize::gumbel, {true, 11, 0, true});
        const auto greedy = forward(layers::Binarize::relaxed, {false, 11, 0, false});
        REQUIRE(!soft.empty());
        REQUIRE(soft.size() == hard.size());
        bool fractional = false;
        for (size_t i = 0; i < soft.size(); ++i) {
            REQUIRE(soft[i].size() == hard[i].size());
            for (Eigen::Index k = 0; k < soft[i].size(); ++k) {
                const float y = soft[i].data()[k], b = hard[i].data()[k];
                REQUIRE((y > 0.0f && y < 1.0f));
                fractional = fractional || (y > 0.01f && y < 0.99f);
                REQUIRE((b == 0.0f || b == 1.0f));                  // what evaluation sends: bits
                if (i < 2)  // the same inputs (a layer 2 reads what layer 1 sent): the soft sample's own bit
                    REQUIRE(b == (y > 0.5f ? 1.0f : 0.0f));
                REQUIRE((greedy[i].data()[k] == 0.0f || greedy[i].data()[k] == 1.0f));
            }
            REQUIRE(gumbel[i] == hard[i]);  // the same parameters and draws as the gumbel model's, trained or not
        }
        REQUIRE(fractional);
    }
}

TEST_CASE("the bits' entropy: the mean over what a forward sampled; its penalty makes training's bits decisive",
          "[train][binary]") {
    env::VecEnv venv(env::GridGame(env::EnvConfig::pcp()), 6, 5);
    // the entropy a forward reports, with the Gumbel units' logits set to l = (0, shift): d = shift everywhere
    auto reported = [&](Model& m, double shift, bool ask) {
        for (auto& p : m.params())
            if (p.name.find(".bits.gumbel.") != std::string::npos) {
                p.value.setZero();
                if (p.name.back() == 'b') p.value(0, 1) = float(shift);
            }
        Tape<float> tape;
        PolicyMemory mem = m.initial_memory(tape, 6);
        MessageNoise noise{true, 11, 0, true, ask};
        const Var<float> H = m.forward(tape, venv, mem, noise).bit_entropy;
        return H.valid() ? double(H.value()(0, 0)) : -1.0;  // -1: none reported
    };
    for (ModelKind kind : {ModelKind::hetnet, ModelKind::commnet})
        for (int last : {-1, 0, 8}) {
            if (kind == ModelKind::commnet && last != -1) continue;
            INFO("model " << (kind == ModelKind::hetnet ? "hetnet" : "commnet") << ", last_layer_bits " << last);
            Model m = pcp_model(kind, 16, true, layers::Binarize::gumbel, last);
            REQUIRE(reported(m, 0.0, false) == -1.0);  // not asked: not on the tape
            // a fair coin per bit: ln 2 exactly, whatever the number of layers, widths and senders
            REQUIRE(reported(m, 0.0, true) == Approx(std::log(2.0)).epsilon(1e-6));
            // d = 3: H(sigmoid(3)) per bit
            const double p = 1.0 / (1.0 + std::exp(-3.0));
            REQUIRE(reported(m, 3.0, true) == Approx(-p * std::log(p) - (1 - p) * std::log(1 - p)).epsilon(1e-5));
        }
    Model ste = pcp_model(ModelKind::hetnet, 8, true, layers::Binarize::ste);
    Tape<float> tape;
    PolicyMemory mem = ste.initial_memory(tape, 6);
    REQUIRE(!ste.forward(tape, venv, mem, MessageNoise{true, 11, 0, true, true}).bit_entropy.valid());  // no probability

    // training: two predators that talk in 8 bits; the penalty is reported and lowers the entropy
    TrainConfig c = tiny();
    set_grid(c, [](env::EnvConfig& e) { e.n_predators = 2; });
    c.model.set_messages(8, layers::Binarize::gumbel, 1.0);
    c.epochs = 6;  // 30 updates: the penalty's weight rises to 29/30 of its value
    auto entropy_after = [&](double coef, double& reported_last) {
        TrainConfig k = c;
        k.bit_entropy_coef = coef;
        Trainer t(k, 1);
        for (int u = 0; u < 30; ++u) reported_last = t.update().bit_entropy;
        env::VecEnv v(*k.game, 16, 9);
        Tape<float> tp;
        PolicyMemory mm = t.model().initial_memory(tp, 16);
        return double(t.model().forward(tp, v, mm, MessageNoise{true, 3, 0, true, true}).bit_entropy.value()(0, 0));
    };
    double none = -1, some = -1;
    const double h0 = entropy_after(0.0, none), h1 = entropy_after(100.0, some);
    INFO("entropy after 30 updates: " << h0 << " without the penalty, " << h1 << " with weight 100");
    REQUIRE(none == 0.0);  // not computed without a weight
    REQUIRE(some > 0.0);
    REQUIRE(some < std::log(2.0));
    REQUIRE(h1 < 0.8 * h0);
    // the weight rises from 0: the first update is the unpenalised one, the second is not
    {
        TrainConfig k = c, w = c;
        k.epochs = w.epochs = 1;
        k.updates_per_epoch = w.updates_per_epoch = 2;
        w.bit_entropy_coef = 50.0;
        Trainer a(k, 1), b(w, 1);
        a.update();
        b.update();
        REQUIRE(same_params(a.model().params(), b.model().params()));
        a.update();
        b.update();
        REQUIRE(!same_params(a.model().params(), b.model().params()));
    }
    // the setting: refused without Gumbel-Softmax bits, in the metadata only when used
    for (layers::Binarize how : {layers::Binarize::ste}) {
        TrainConfig k = c;
        k.model.set_messages(8, how, 1.0);
        k.bit_entropy_coef = 0.5;
        REQUIRE_THROWS_WITH(k.validate(), Catch::Contains("straight-through bits, which have no probability"));
    }
    TrainConfig real = tiny();
    real.bit_entropy_coef = 0.5;
    REQUIRE_THROWS_WITH(real.validate(), Catch::Contains("bit_entropy_coef = 0.5 needs Gumbel-Softmax bits"));
    REQUIRE(c.to_metadata().count("bit_entropy_coef") == 0);
    TrainConfig k = c;
    k.bit_entropy_coef = 0.25;
    REQUIRE(TrainConfig::from_metadata(k.to_metadata()).bit_entropy_coef == 0.25);
}

TEST_CASE("init_parameters: a run starts from a related model's matching parameters, the rest from its seed",
          "[train][binary]") {
    TrainConfig real = tiny();
    real.batch = 4;
    real.updates_per_epoch = 1;
    const std::string path = checkpoint_after_one_epoch(real, "hetnet_init_from_test.safetensors");
    const io::SafetensorsFile f = read_checkpoint(path);
    TrainConfig bits = real;
    bits.seed = 7;
    bits.model.set_messages(8, layers::Binarize::gumbel, 1.0);
    Trainer fresh(bits, 2), b(bits, 2);  // two shards: each holds its own copy of the parameters
    const io::MatchedParams m = b.init_parameters(f, path);
    int copied = 0, kept = 0;
    for (size_t i = 0; i < b.model().params().size(); ++i) {
        const Parameter<float>& p = b.model().params()[i];
        const io::NamedTensor* t = f.find(p.name);
        const bool same_shape = t && t->value.rows() == p.value.rows() && t->value.cols() == p.value.cols();
        if (same_shape) {
            REQUIRE(p.value == t->value);
            ++copied;
        } else {
            REQUIRE(p.value == fresh.model().params()[i].value);  // the seed's
            ++kept;
        }
    }
    REQUIRE(m.copied == copied);
    REQUIRE(m.total == copied + kept);
    REQUIRE(kept > 0);  // the bits' encoders and decoders are new
    REQUIRE(m.summary().find("bits.encoder") != std::string::npos);
    // every shard trains from the copied values: the first update's statistics differ from the fresh run's
    REQUIRE(b.update().policy_loss != fresh.update().policy_loss);
    // a checkpoint sharing nothing with the model is refused, and nothing changes
    TrainConfig cn = tiny(ModelKind::commnet);
    Trainer c(cn, 1);
    const Matf before = c.model().params()[0].value;
    REQUIRE_THROWS_WITH(c.init_parameters(f, path), Catch::Contains("shares no parameter tensor"));
    REQUIRE(c.model().params()[0].value == before);
    std::filesystem::remove(path);
}

TEST_CASE("a curriculum: a model of a smaller grid starts a larger one, its observation encoders' rows mapped",
          "[train][curriculum]") {
    // the map itself: a 6 x 6 grid's cells read the 3 x 3 grid's cell at the same relative place
    env::EnvConfig small = env::EnvConfig::pcp(), large = env::EnvConfig::pcp();
    small.dim = 3;
    large.dim = 6;
    large.max_steps = small.max_steps = 12;
    const env::GridGame gs(small), gl(large);
    for (int cls = 0; cls < 2; ++cls) {
        const std::vector<int> map = gl.observation_map(gs, cls);
        REQUIRE(int(map.size()) == gl.team().obs_width(cls));  // vision 0: one cell, 36 one-hots + 4 channels
        REQUIRE(map.size() == 40);
        REQUIRE(map[0] == 0);              // (0, 0) -> (0, 0)
        REQUIRE(map[1 * 6 + 1] == 0);      // (1, 1) -> (0, 0)
        REQUIRE(map[2 * 6 + 5] == 1 * 3 + 2);  // (2, 5) -> (1, 2)
        REQUIRE(map[5 * 6 + 5] == 8);      // (5, 5) -> (2, 2)
        for (int k = 0; k < 4; ++k) REQUIRE(map[size_t(36 + k)] == 9 + k);  // the class channels their own
    }
    env::EnvConfig seeing = large;
    seeing.vision = 1;
    REQUIRE(env::GridGame(seeing).observation_map(gs, 0).empty());  // another window: no map
    REQUIRE(env::GridGame(seeing).observation_map(gs, 1).empty());  // (the blind class's window follows vision)
    REQUIRE(gs.observation_map(gl, 0).size() == 13);  // a larger grid to a smaller one maps too
    REQUIRE(gs.observation_map(gl, 0)[4] == 2 * 6 + 2);  // (1, 1) -> (2, 2)
    REQUIRE(gl.observation_map(env::FireGame(env::fire::FireConfig{}), 0).empty());

    // a trained 3 x 3 model starts the 6 x 6 one: encoder rows mapped, every other tensor copied
    for (ModelKind kind : {ModelKind::hetnet, ModelKind::commnet}) {
        INFO("model " << to_string(kind));
        TrainConfig c = tiny(kind);
        c.game = env::GridGame::make(small);
        c.batch = 4;
        c.updates_per_epoch = 1;
        const std::string path = checkpoint_after_one_epoch(c, "hetnet_curriculum_test.safetensors");
        const io::SafetensorsFile f = read_checkpoint(path);
        TrainConfig big = c;
        big.game = env::GridGame::make(large);
        big.seed = 9;
        Trainer fresh(big, 1), b(big, 1);
        const io::MatchedParams m = b.init_parameters(f, path);
        REQUIRE(m.copied == m.total);
        REQUIRE(m.mapped.size() == (kind == ModelKind::hetnet ? 2 : 1));
        REQUIRE(m.summary().find("rows mapped") != std::string::npos);
        const std::vector<int> map = gl.observation_map(gs, 0);
        int mapped = 0;
        for (size_t i = 0; i < b.model().params().size(); ++i) {
            const Parameter<float>& p = b.model().params()[i];
            const Matf& t = f.find(p.name)->value;
            if (t.rows() == p.value.rows()) {
                REQUIRE(p.value == t);
                continue;
            }
            ++mapped;
            REQUIRE(p.value.rows() == 40);
            REQUIRE(t.rows() == 13);
            for (Eigen::Index r = 0; r < 40; ++r) REQUIRE(p.value.row(r) == t.row(map[size_t(r)]));
            REQUIRE_FALSE(p.value == fresh.model().params()[i].value);
        }
        REQUIRE(mapped == int(m.mapped.size()));
        // a grid with another window maps nothing: the encoders keep the seed's rows
        TrainConfig other = big;
        other.game = env::GridGame::make(seeing);
        Trainer o(other, 1), o_fresh(other, 1);
        const io::MatchedParams mo = o.init_parameters(f, path);
        REQUIRE(mo.mapped.empty());
        REQUIRE(mo.reshaped.size() == m.mapped.size());
        REQUIRE(o.model().params()[0].value == o_fresh.model().params()[0].value);  // the first encoder's W
        std::filesystem::remove(path);
    }
}

TEST_CASE("bit noise: at 0 training's bits are the deterministic ones; at 1/2 they lie between those and the sampled",
          "[train][binary]") {
    for (ModelKind kind : {ModelKind::hetnet, ModelKind::commnet}) {
        INFO("model " << (kind == ModelKind::hetnet ? "hetnet" : "commnet"));
        env::VecEnv venv(env::GridGame(env::EnvConfig::pcp()), 6, 5);
        auto forward = [&](double noise_scale, const MessageNoise& noise) {
            ModelConfig mc;
            mc.kind = kind;
            mc.set_messages(8, layers::Binarize::gumbel, 1.0, noise_scale);
            Model m(env::GridGame(env::EnvConfig::pcp()).team(), mc, 3);  // the same parameters at every scale
            // logits well away from 0 (at initialisation they are near it, where any noise flips a bit;
            // CommNet's first broadcast encodes a zero state: its encoder's bias alone)
            for (Parameter<float>& p : m.params()) {
                if (p.name.find(".bits.gumbel") != std::string::npos) p.value *= 8.0f;
                if (p.name.find(".bits.encoder") != std::string::npos)
                    for (Eigen::Index k = 0; k < p.value.size(); ++k) p.value.data()[k] += k % 3 == 0 ? 0.4f : -0.2f;
            }
            Tape<float> tape;
            PolicyMemory mem = m.initial_memory(tape, 6);
            m.forward(tape, venv, mem, noise);
            std::vector<Matf> bits;  // what the first layer (CommNet: the broadcast) sent: the same inputs at every scale
            if (auto* het = dynamic_cast<HetNetPolicy*>(&m.policy()))
                for (const Var<float>& b : het->last_bits()[0]) bits.push_back(b.value());
            if (auto* cn = dynamic_cast<CommNetPolicy*>(&m.policy())) bits.push_back(cn->last_bits().value());
            return bits;
        };
        const MessageNoise train{true, 11, 0, true};
        const auto sampled = forward(1.0, train), half = forward(0.5, train), none = forward(0.0, train);
        const auto deterministic = forward(1.0, {false, 11, 0, true});
        REQUIRE(!sampled.empty());
        long flipped = 0, half_flipped = 0;
        for (size_t i = 0; i < sampled.size(); ++i) {
            REQUIRE(none[i] == deterministic[i]);  // no noise: bit = 1 iff P(bit = 1) > 1/2
            for (Eigen::Index k = 0; k < sampled[i].size(); ++k) {
                const float d = deterministic[i].data()[k], s = sampled[i].data()[k], h = half[i].data()[k];
                REQUIRE((h == 0.0f || h == 1.0f));
                // logit + noise / 2 lies between the logit and logit + noise: where those agree, so does it
                if (s == d) REQUIRE(h == d);
                flipped += s != d;
                half_flipped += h != d;
            }
        }
        REQUIRE(flipped > 0);
        REQUIRE(half_flipped > 0);        // half the noise still flips some bits,
        REQUIRE(half_flipped < flipped);  // fewer than the whole
        // an evaluation of a noise-free model says its bits are deterministic
        ModelConfig mc;
        mc.kind = kind;
        mc.set_messages(8, layers::Binarize::gumbel, 1.0, 0.0);
        Model m(env::GridGame(env::EnvConfig::pcp()).team(), mc, 3);
        REQUIRE_THAT(LearnedPolicy(m, 4).messages(), Catch::Contains("deterministic bits") && Catch::Contains("noise 0"));
        mc.set_messages(8, layers::Binarize::gumbel, 1.0, 1.5);
        REQUIRE_THROWS_WITH(Model(env::GridGame(env::EnvConfig::pcp()).team(), mc, 3), Catch::Contains("outside [0, 1]"));
        mc.set_messages(8, layers::Binarize::gumbel, 1.0, std::nan(""));
        REQUIRE_THROWS_WITH(Model(env::GridGame(env::EnvConfig::pcp()).team(), mc, 3), Catch::Contains("bit_noise"));
    }
    // recorded only when set; a file without it holds the published sample
    TrainConfig c = tiny();
    c.model.set_messages(16, layers::Binarize::gumbel, 1.0);
    REQUIRE(c.to_metadata().count("bit_noise") == 0);
    c.model.set_messages(16, layers::Binarize::gumbel, 1.0, 0.25);
    REQUIRE(c.to_metadata().at("bit_noise") == "0.25");
    const TrainConfig d = TrainConfig::from_metadata(c.to_metadata());
    REQUIRE(d.model.hetnet.bit_noise == 0.25);
    REQUIRE(d.model.commnet.bit_noise == 0.25);
    auto bad = c.to_metadata();
    bad["bit_noise"] = "2";
    REQUIRE_THROWS_WITH(TrainConfig::from_metadata(bad), Catch::Contains("bit_noise"));
    c.validate();
    c.model.set_messages(0, layers::Binarize::gumbel, 1.0, 0.25);  // real-valued messages have no noise to scale
    REQUIRE_THROWS_WITH(c.validate(), Catch::Contains("bit_noise scales the noise of Gumbel-Softmax bits") &&
                                       Catch::Contains("real-valued"));
    c.model.set_messages(16, layers::Binarize::ste, 1.0, 0.25);
    REQUIRE_THROWS_WITH(c.validate(), Catch::Contains("straight-through"));
}

TEST_CASE("a checkpoint from before binary messages loads as a real-valued model; bits round-trip", "[train][binary]") {
    TrainConfig c = tiny();
    c.model.set_messages(16, layers::Binarize::ste, 0.5);
    const TrainConfig d = TrainConfig::from_metadata(c.to_metadata());
    REQUIRE(d.model.hetnet.message_bits == 16);
    REQUIRE(d.model.commnet.message_bits == 16);
    REQUIRE(d.model.hetnet.binarize == layers::Binarize::ste);
    REQUIRE(d.model.hetnet.gumbel_tau == 0.5);
    auto old = c.to_metadata();
    for (const char* k : {"message_bits", "binarize", "gumbel_tau"}) old.erase(k);
    const TrainConfig e = TrainConfig::from_metadata(old);
    REQUIRE(e.model.message_bits() == 0);
    REQUIRE(e.model.hetnet.binarize == layers::Binarize::gumbel);
    auto bad = c.to_metadata();
    bad["message_bits"] = "65";
    REQUIRE_THROWS_WITH(TrainConfig::from_metadata(bad), Catch::Contains("message_bits"));
    bad = c.to_metadata();
    bad["binarize"] = "dither";
    REQUIRE_THROWS_WITH(TrainConfig::from_metadata(bad), Catch::Contains("gumbel"));
}

TEST_CASE("a checkpoint's fields are checked against each other and its tensors must be numbers",
          "[train][checkpoint][errors]") {
    const TrainConfig cfg = tiny();
    Trainer t(cfg);
    t.epoch();
    const std::string path = (std::filesystem::temp_directory_path() / "hetnet-test-fields.safetensors").string();
    t.save_checkpoint(path);
    const io::SafetensorsFile good = io::load_safetensors(path);
    auto edited = [&](const std::function<void(io::SafetensorsFile&)>& edit) {
        io::SafetensorsFile f = good;
        edit(f);
        io::save_safetensors(path, f.tensors, f.metadata);  // a valid checksum over the edited data
    };
    auto resume_error = [&]() {
        Trainer u(cfg);
        try {
            u.load_checkpoint(path);
        } catch (const std::exception& e) {
            return std::string(e.what());
        }
        return std::string("loaded");
    };
    edited([](io::SafetensorsFile&) {});
    REQUIRE(resume_error() == "loaded");
    edited([&](io::SafetensorsFile& f) { f.metadata["epochs_done"] = std::to_string(cfg.epochs + 1); });
    REQUIRE_THAT(resume_error(), Catch::Contains("epochs done of") && Catch::Contains("the counters disagree"));
    edited([](io::SafetensorsFile& f) { f.metadata["updates_done"] = "7"; });
    REQUIRE_THAT(resume_error(), Catch::Contains("7 updates done, but 1 epochs of"));
    edited([](io::SafetensorsFile& f) { f.metadata["env"] = ""; });
    REQUIRE_THAT(resume_error(), Catch::Contains("its environment label is empty"));
    // one optimizer moment removed: refused, never a silent restart of every moment
    edited([](io::SafetensorsFile& f) {
        for (size_t k = 0; k < f.tensors.size(); ++k)
            if (f.tensors[k].name.rfind("optim.v.", 0) == 0) {
                f.tensors.erase(f.tensors.begin() + long(k));
                break;
            }
    });
    REQUIRE_THAT(resume_error(), Catch::Contains("is missing while others are there"));
    // a NaN parameter under a valid checksum: refused for resume and for evaluation alike
    edited([](io::SafetensorsFile& f) {
        for (io::NamedTensor& x : f.tensors)
            if (x.name.rfind("optim.", 0) != 0) {
                x.value(0, 0) = std::numeric_limits<float>::quiet_NaN();
                break;
            }
    });
    REQUIRE_THAT(resume_error(), Catch::Contains("holds a value that is not finite"));
    REQUIRE_THROWS_WITH(load_model(path), Catch::Contains("holds a value that is not finite"));
    // today's format without its data checksum: edited by hand, refused
    t.save_checkpoint(path);
    std::string bytes = io::read_file(path);
    uint64_t n = 0;
    std::memcpy(&n, bytes.data(), 8);
    nlohmann::ordered_json header = nlohmann::ordered_json::parse(bytes.substr(8, size_t(n)));  // the tensors in data order
    header["__metadata__"].erase(io::kDataChecksumKey);
    std::string text = header.dump();
    while ((text.size() + 8) % 8) text += ' ';
    const uint64_t m = text.size();
    std::string out(8, '\0');
    std::memcpy(out.data(), &m, 8);
    io::write_file_atomic(path, out + text + bytes.substr(8 + size_t(n)));
    REQUIRE_THAT(resume_error(), Catch::Contains("its data checksum (data_crc32) is missing"));
    std::remove(path.c_str());
}

TEST_CASE("the bits' MLP decoder: HetNet's receivers decode through Linear, ReLU, Linear; recorded only when set",
          "[train][binary]") {
    const env::Team team = env::GridGame(env::EnvConfig::pcp()).team();
    ModelConfig mc;
    mc.set_messages(16, layers::Binarize::gumbel, 1.0);
    mc.hetnet.last_layer_bits = 8;
    Model linear(team, mc, 3);
    mc.hetnet.bit_decoder_hidden = 12;
    Model mlp(team, mc, 3);
    // every receiver of every layer: a hidden Linear from its layer's bits, then the decoder from 12
    int decoders = 0;
    for (int l = 0; l < 2; ++l)
        for (int c = 0; c < team.n_classes(); ++c) {
            const std::string n = "hetnet.gat" + std::to_string(l) + "." + team.class_name(c) + ".bits.decoder";
            INFO(n);
            const Parameter<float>* lin = linear.params().find(n + ".W");
            const Parameter<float>* hid = mlp.params().find(n + "_hidden.W");
            const Parameter<float>* out = mlp.params().find(n + ".W");
            REQUIRE(lin != nullptr);
            REQUIRE(linear.params().find(n + "_hidden.W") == nullptr);
            REQUIRE(hid != nullptr);
            REQUIRE(out != nullptr);
            REQUIRE(hid->value.rows() == (l == 0 ? 16 : 8));
            REQUIRE(hid->value.cols() == 12);
            REQUIRE(out->value.rows() == 12);
            REQUIRE(out->value.cols() == lin->value.cols());
            ++decoders;
        }
    REQUIRE(decoders == 2 * team.n_classes());
    REQUIRE_THAT(LearnedPolicy(mlp, 4).messages(), Catch::Contains("MLP decoder of 12"));
    REQUIRE_THAT(LearnedPolicy(linear, 4).messages(), !Catch::Contains("MLP"));
    // recorded only when set; a file without it holds the Linear decoder
    TrainConfig c = tiny();
    c.model.set_messages(16, layers::Binarize::gumbel, 1.0);
    REQUIRE(c.to_metadata().count("bit_decoder_hidden") == 0);
    c.model.hetnet.bit_decoder_hidden = 32;
    REQUIRE(c.to_metadata().at("bit_decoder_hidden") == "32");
    REQUIRE(TrainConfig::from_metadata(c.to_metadata()).model.hetnet.bit_decoder_hidden == 32);
    auto old = c.to_metadata();
    old.erase("bit_decoder_hidden");
    REQUIRE(TrainConfig::from_metadata(old).model.hetnet.bit_decoder_hidden == 0);
    auto bad = c.to_metadata();
    bad["bit_decoder_hidden"] = "-3";
    REQUIRE_THROWS_WITH(TrainConfig::from_metadata(bad), Catch::Contains("bit_decoder_hidden"));
    c.validate();
    // refused where there are no HetNet bits to decode
    c.model.set_messages(0, layers::Binarize::gumbel, 1.0);
    REQUIRE_THROWS_WITH(c.validate(), Catch::Contains("bit_decoder_hidden shapes the decoder of HetNet's bits") &&
                                       Catch::Contains("real-valued messages"));
    TrainConfig b = tiny(ModelKind::commnet);
    b.model.set_messages(16, layers::Binarize::gumbel, 1.0);
    b.model.hetnet.bit_decoder_hidden = 32;
    REQUIRE_THROWS_WITH(b.validate(), Catch::Contains("not HetNet"));
    mc.hetnet.bit_decoder_hidden = 5000;
    REQUIRE_THROWS_WITH(Model(team, mc, 3), Catch::Contains("bit_decoder_hidden = 5000 is outside 0..4096"));
}

TEST_CASE("bit stop gradient: recorded only when set, said in the model's name, refused without later layers' bits",
          "[train][binary]") {
    TrainConfig c = tiny();
    c.model.set_messages(16, layers::Binarize::gumbel, 1.0);
    REQUIRE(c.to_metadata().count("bit_stop_gradient") == 0);
    c.model.hetnet.bit_stop_gradient = true;
    REQUIRE(c.to_metadata().at("bit_stop_gradient") == "1");
    REQUIRE(TrainConfig::from_metadata(c.to_metadata()).model.hetnet.bit_stop_gradient);
    auto bad = c.to_metadata();
    bad["bit_stop_gradient"] = "2";
    REQUIRE_THROWS_WITH(TrainConfig::from_metadata(bad), Catch::Contains("bit_stop_gradient"));
    c.validate();
    Model m(c.game->team(), c.model, 3);
    REQUIRE_THAT(LearnedPolicy(m, 4).messages(), Catch::Contains("gradient stopped"));
    c.model.hetnet.last_layer_bits = 0;  // bits on the first layer only: nothing after it to stop
    REQUIRE_THROWS_WITH(c.validate(), Catch::Contains("sends no bits after its first layer"));
    c.model.set_messages(0, layers::Binarize::gumbel, 1.0);
    c.model.hetnet.last_layer_bits = 8;  // bits on the last layer only: allowed
    c.validate();
    TrainConfig b = tiny(ModelKind::commnet);
    b.model.set_messages(16, layers::Binarize::gumbel, 1.0);
    b.model.hetnet.bit_stop_gradient = true;
    REQUIRE_THROWS_WITH(b.validate(), Catch::Contains("is not HetNet"));
}
