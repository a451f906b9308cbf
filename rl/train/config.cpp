// rl/train/config.cpp — the training configuration: checkpoint metadata both
// ways, validation, and the memory estimate.
#include "rl/train/config.h"
#include "rl/train/checkpoint.h"

#include "env/presets.h"
#include "io/metadata.h"

#include <sys/resource.h>
#include <unistd.h>

#include <cstdio>
#include <iomanip>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hn::rl {

std::map<std::string, std::string> env_metadata(const env::Game& g) {
    std::map<std::string, std::string> m{{"env.game", g.kind()}};
    for (const auto& [k, v] : g.settings()) m["env." + k] = v;
    return m;
}

env::GamePtr env_from_metadata(const std::map<std::string, std::string>& m) {
    const std::string kind = m.count("env.game") ? io::meta_string(m, "env.game") : "grid";
    try {
        return env::make_game(kind, m, "env.");
    } catch (const std::invalid_argument& e) {
        throw std::runtime_error(std::string("checkpoint: ") + e.what());
    }
}

// A schedule decays linearly to 0 ("linear", true) or stays constant ("none", false).
constexpr io::EnumNames<bool, 2> kDecayNames{"schedule", {{{true, "linear"}, {false, "none"}}}};

std::map<std::string, std::string> TrainConfig::to_metadata() const {
    auto num = io::format_double;
    std::map<std::string, std::string> m = model.to_metadata();
    for (auto& [k, v] : env_metadata(*game)) m[k] = v;
    m["env"] = env_name;
    m["seed"] = std::to_string(seed);
    m["batch"] = std::to_string(batch);
    m["rollout"] = to_string(rollout);
    m["segment"] = std::to_string(segment);
    m["lr_decay"] = kDecayNames.name(lr_decay);
    m["entropy_decay"] = kDecayNames.name(entropy_decay);
    m["epochs"] = std::to_string(epochs);
    m["updates_per_epoch"] = std::to_string(updates_per_epoch);
    m["optimizer"] = to_string(optimizer);
    m["lr"] = num(lr);
    m["gamma"] = num(gamma);
    m["gae_lambda"] = num(gae_lambda);
    m["policy_coef"] = num(policy_coef);
    m["value_coef"] = num(value_coef);
    m["entropy_coef"] = num(entropy_coef);
    m["grad_clip"] = num(grad_clip);
    m["detach_every"] = std::to_string(detach_every);
    m["checkpoint_every"] = std::to_string(checkpoint_every);
    m["ppo_epochs"] = std::to_string(ppo_epochs);
    m["ppo_clip"] = num(ppo_clip);
    m["reward_scale"] = num(reward_scale);
    if (!init_from.empty()) m["init_from"] = init_from;  // only when used: other files stay as they were
    if (bit_entropy_coef != 0) m["bit_entropy_coef"] = num(bit_entropy_coef);  // likewise
    return m;
}

TrainConfig TrainConfig::from_metadata(const std::map<std::string, std::string>& m) {
    check_checkpoint_format(m);
    TrainConfig c;
    c.model = ModelConfig::from_metadata(m);
    c.game = env_from_metadata(m);
    c.env_name = io::meta_string(m, "env");
    // a preset's label on another grid or team (what builds before the presets table wrote for
    // `--env pp --dim 6`) is read as what it is: custom
    if (env::find_preset(c.env_name) && env::preset_name(*c.game) != c.env_name) c.env_name = "custom";
    c.seed = io::meta_u64(m, "seed");
    c.batch = int(io::meta_int(m, "batch", 1, 100000));
    // written since the segment rollouts; a checkpoint without them played whole episodes
    c.rollout = io::meta_enum(m, "rollout", kRolloutNames, RolloutKind::episodes);
    c.segment = int(io::meta_int(m, "segment", 0, 100000, 0));
    c.lr_decay = io::meta_enum(m, "lr_decay", kDecayNames, false);
    c.entropy_decay = io::meta_enum(m, "entropy_decay", kDecayNames, false);
    c.epochs = int(io::meta_int(m, "epochs", 1, 1000000000));
    c.updates_per_epoch = int(io::meta_int(m, "updates_per_epoch", 1, 100000));
    c.optimizer = io::meta_enum(m, "optimizer", kOptimizerNames);
    c.lr = io::meta_double(m, "lr", 1e-12, 1e6);
    c.gamma = io::meta_double(m, "gamma", 0, 1);
    c.gae_lambda = io::meta_double(m, "gae_lambda", 0, 1);
    c.policy_coef = io::meta_double(m, "policy_coef", -1e6, 1e6);
    c.value_coef = io::meta_double(m, "value_coef", -1e6, 1e6);
    c.entropy_coef = io::meta_double(m, "entropy_coef", -1e6, 1e6);
    c.grad_clip = io::meta_double(m, "grad_clip", 1e-12, 1e30);
    c.detach_every = int(io::meta_int(m, "detach_every", 1, 1000000000));
    c.checkpoint_every = int(io::meta_int(m, "checkpoint_every", 1, 1000000000));
    // written since PPO; a checkpoint without them took one step per rollout
    c.ppo_epochs = int(io::meta_int(m, "ppo_epochs", 1, 100, 1));
    c.ppo_clip = io::meta_double(m, "ppo_clip", 1e-6, 10, 0.2);
    c.reward_scale = io::meta_double(m, "reward_scale", 1e-9, 1e9, 1.0);  // written since FireCommander
    if (m.count("init_from")) c.init_from = io::meta_string(m, "init_from");
    c.bit_entropy_coef = io::meta_double(m, "bit_entropy_coef", -1e6, 1e6, 0.0);
    try {
        c.validate();
    } catch (const std::invalid_argument& e) {
        throw std::runtime_error(std::string("checkpoint: ") + e.what());
    }
    return c;
}


namespace {
// The memory this process may use, and what bounds it: the machine's physical memory, the
// address-space limit (ulimit -v) and the control group's limit (cgroup v2 memory.max, or v1
// memory.limit_in_bytes), whichever is smallest. 0 when none can be read.
struct MemoryLimit {
    double bytes = 0;
    const char* what = "physical memory";
};

double cgroup_limit_bytes() {
    for (const char* path : {"/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"}) {
        std::FILE* f = std::fopen(path, "r");
        if (!f) continue;
        char buf[64] = {0};
        const size_t n = std::fread(buf, 1, sizeof buf - 1, f);
        std::fclose(f);
        std::string v(buf, n);
        while (!v.empty() && (v.back() == '\n' || v.back() == ' ')) v.pop_back();
        uint64_t x = 0;
        if (io::parse_u64(v, x) && x > 0 && x < (uint64_t(1) << 62)) return double(x);  // "max" or a huge v1 value: none
    }
    return 0;
}

MemoryLimit memory_limit() {
    MemoryLimit m;
    const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
    if (pages > 0 && page > 0) m.bytes = double(pages) * double(page);
    struct rlimit rl {};
    if (::getrlimit(RLIMIT_AS, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY && (m.bytes == 0 || double(rl.rlim_cur) < m.bytes))
        m = {double(rl.rlim_cur), "address-space limit (ulimit -v)"};
    const double cg = cgroup_limit_bytes();
    if (cg > 0 && (m.bytes == 0 || cg < m.bytes)) m = {cg, "control group's memory limit"};
    return m;
}
}  // namespace

void TrainConfig::validate(int threads, int processes) const {
    auto need_range = [](const char* name, double v, double lo, double hi) {
        if (!(v >= lo && v <= hi)) {  // also refuses NaN
            std::ostringstream os;
            os << "training: " << name << " = " << v << " is not allowed (" << lo << " .. " << hi << ")";
            throw std::invalid_argument(os.str());
        }
    };
    need_range("batch", batch, 1, 100000);
    if (batch < processes)  // every process plays at least one world
        throw std::invalid_argument("training: --batch " + std::to_string(batch) + " is smaller than the job's " +
                                    std::to_string(processes) + " processes; give every process at least one world");
    need_range("epochs", epochs, 1, 1e9);
    need_range("updates_per_epoch", updates_per_epoch, 1, 100000);
    need_range("segment", segment, 0, 100000);
    need_range("lr", lr, 1e-12, 1e6);
    need_range("gamma", gamma, 0, 1);
    need_range("gae_lambda", gae_lambda, 0, 1);
    need_range("policy_coef", policy_coef, -1e6, 1e6);
    need_range("value_coef", value_coef, -1e6, 1e6);
    need_range("entropy_coef", entropy_coef, -1e6, 1e6);
    need_range("grad_clip", grad_clip, 1e-12, 1e30);
    need_range("detach_every", detach_every, 1, 1e9);
    need_range("checkpoint_every", checkpoint_every, 1, 1e9);
    need_range("ppo_epochs", ppo_epochs, 1, 100);
    need_range("ppo_clip", ppo_clip, 1e-6, 10);
    need_range("reward_scale", reward_scale, 1e-9, 1e9);
    need_range("comm_range", model.hetnet.comm_range, -1e9, 1e9);
    need_range("bit_entropy_coef", bit_entropy_coef, -1e6, 1e6);
    if (bit_entropy_coef != 0 && !model.gumbel_bits()) {
        std::ostringstream os;
        os << "training: bit_entropy_coef = " << bit_entropy_coef
           << " needs Gumbel-Softmax bits to penalise (--message-bits M with --binarize gumbel or relaxed); this "
              "model's messages are "
           << (!model.binary() ? "real-valued" : "straight-through bits, which have no probability");
        throw std::invalid_argument(os.str());
    }
    need_range("bit_noise", model.hetnet.bit_noise, 0, 1);
    if (model.hetnet.bit_noise != 1.0 && !model.gumbel_bits())
        throw std::invalid_argument(std::string("training: bit_noise scales the noise of Gumbel-Softmax bits; this "
                                                "model's messages are ") +
                                    (!model.binary() ? "real-valued" : "straight-through bits, which draw none"));
    need_range("bit_decoder_hidden", model.hetnet.bit_decoder_hidden, 0, 4096);
    if (model.hetnet.bit_decoder_hidden != 0 && (model.kind != ModelKind::hetnet || !model.binary()))
        throw std::invalid_argument(std::string("training: bit_decoder_hidden shapes the decoder of HetNet's bits; this "
                                                "model is ") +
                                    (model.kind != ModelKind::hetnet ? "not HetNet" : "HetNet with real-valued messages"));
    if (model.hetnet.bit_stop_gradient && (model.kind != ModelKind::hetnet || !model.hetnet.binary(1)))
        throw std::invalid_argument(std::string("training: bit_stop_gradient stops the gradient of the bits of HetNet's "
                                                "layers after the first; this model ") +
                                    (model.kind != ModelKind::hetnet ? "is not HetNet"
                                                                     : "sends no bits after its first layer"));
    if (!game) throw std::invalid_argument("training: no game");
    game->team().validate();
    const MemoryLimit have = memory_limit();
    const double need = memory_estimate(threads), limit = 0.5 * have.bytes;
    if (limit > 0 && need > limit) {
        std::ostringstream os;
        os << std::fixed << std::setprecision(1) << "training: this run would need about " << need / double(1 << 30) << " GiB (model, batch of "
           << batch << " worlds and one update's tape), more than half of the " << 2 * limit / double(1 << 30)
           << " GiB this process may use (its " << have.what << "); give a smaller --batch, --segment, model or grid";
        throw std::invalid_argument(os.str());
    }
}

double TrainConfig::memory_estimate(int threads) const {
    const env::Team& team = game->team();
    double W = 0;
    for (int c = 0; c < team.n_classes(); ++c) W = std::max(W, double(team.obs_width(c)));
    const double C = team.n_classes(), n = team.n_agents();
    const int T = segment > 0 && rollout == RolloutKind::segments ? segment : game->max_steps();
    double params = 0, per_agent_step = 0;  // floats
    if (model.kind == ModelKind::hetnet) {
        const double H = model.hetnet.encoder_hidden, KF = double(model.hetnet.heads) * model.hetnet.head_dim;
        const double L = model.hetnet.layers, wide = std::max(H, KF);
        params = C * (W * H + 8 * H * H) + L * (C + 1) * wide * KF * 2;
        // the observation copy, encoder and LSTM activations, and per layer the projections,
        // attention scores of about n edges per agent and messages
        per_agent_step = W + 24 * H + L * (8 * KF + 4 * model.hetnet.heads * n);
    } else {
        const double H = model.commnet.hidden;
        params = W * H + 12 * H * H;
        per_agent_step = W + 30 * H;
    }
    const double shards = std::max(1, std::min(threads, batch));
    const double param_bytes = 4.0 * params * (4 + 2 * shards);  // value, grad, two moments; a replica per shard
    // the worlds' observations (PPO: also a copy per step of the rollout, for the replays)
    const double env_bytes = 4.0 * double(batch) * n * W * 2 * (ppo_epochs > 1 ? T + 1 : 1);
    const double tape_bytes = 4.0 * 2 * double(T + 1) * double(batch) * n * per_agent_step;  // values and gradients
    return param_bytes + env_bytes + tape_bytes;
}

}  // namespace hn::rl
