#include "rl/mahac.h"

#include "autograd/ops.h"
#include "graph/message_passing.h"
#include "io/metadata.h"
#include "io/safetensors.h"

#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace hn::rl {
namespace {

std::string hex_state(const Rng& r) {
    const Rng::State s = r.state();
    std::ostringstream os;
    os << std::hex << s.s[0] << ":" << s.s[1] << ":" << s.s[2] << ":" << s.s[3] << ":" << (s.has_spare ? 1 : 0) << ":"
       << std::hexfloat << s.spare;
    return os.str();
}

// The inverse of hex_state: four 64-bit words in hex (not all zero: the generator would be
// stuck), the spare flag 0 or 1, and the spare normal as a finite hexfloat.
void set_hex_state(Rng& r, const std::string& text) {
    auto bad = [&]() -> void {
        throw std::runtime_error("checkpoint: malformed random-generator state '" + text.substr(0, 120) + "'");
    };
    std::vector<std::string> f;
    for (size_t at = 0;;) {
        const size_t next = text.find(':', at);
        f.push_back(text.substr(at, next == std::string::npos ? std::string::npos : next - at));
        if (next == std::string::npos) break;
        at = next + 1;
    }
    if (f.size() != 6) bad();
    Rng::State s{};
    for (int k = 0; k < 4; ++k) {
        const std::string& w = f[size_t(k)];
        if (w.empty() || w.size() > 16 || w.find_first_not_of("0123456789abcdef") != std::string::npos) bad();
        s.s[k] = std::strtoull(w.c_str(), nullptr, 16);
    }
    if ((s.s[0] | s.s[1] | s.s[2] | s.s[3]) == 0) bad();
    if (f[4] != "0" && f[4] != "1") bad();
    char* end = nullptr;
    s.spare = std::strtod(f[5].c_str(), &end);
    if (f[5].empty() || *end != '\0' || !std::isfinite(s.spare)) bad();
    s.has_spare = f[4] == "1";
    r.set_state(s);
}

}  // namespace

int sample_action(const Matf& lp, Eigen::Index row, Rng& rng, bool greedy) {
    Eigen::Index best = 0;
    if (greedy) {
        lp.row(row).maxCoeff(&best);
        return int(best);
    }
    double u = rng.uniform(), acc = 0;
    for (Eigen::Index a = 0; a < lp.cols(); ++a) {
        acc += std::exp(double(lp(row, a)));
        if (u < acc) return int(a);
    }
    return int(lp.cols() - 1);  // rounding: the last action
}

std::map<std::string, std::string> env_metadata(const env::EnvConfig& e) {
    return {{"env.dim", std::to_string(e.dim)},
            {"env.vision", std::to_string(e.vision)},
            {"env.predators", std::to_string(e.n_predators)},
            {"env.capture", std::to_string(e.n_capture)},
            {"env.max_steps", std::to_string(e.max_steps)},
            {"env.reward", env::to_string(e.reward)},
            {"env.capture_vision", std::to_string(e.capture_vision)}};
}

env::EnvConfig env_from_metadata(const std::map<std::string, std::string>& m) {
    env::EnvConfig e;
    e.dim = int(io::meta_int(m, "env.dim", 1, 100000));
    e.vision = int(io::meta_int(m, "env.vision", 0, 100000));
    e.n_predators = int(io::meta_int(m, "env.predators", 0, 100000));
    e.n_capture = int(io::meta_int(m, "env.capture", 0, 100000));
    e.max_steps = int(io::meta_int(m, "env.max_steps", 1, 100000000));
    e.reward = io::meta_enum(m, "env.reward", env::kRewardNames);
    e.capture_vision = int(io::meta_int(m, "env.capture_vision", -1, 100000));
    e.validate();
    return e;
}

// A schedule decays linearly to 0 ("linear", true) or stays constant ("none", false).
constexpr io::EnumNames<bool, 2> kDecayNames{"schedule", {{{true, "linear"}, {false, "none"}}}};

std::map<std::string, std::string> TrainConfig::to_metadata() const {
    auto num = io::format_double;
    std::map<std::string, std::string> m = model.to_metadata();
    for (auto& [k, v] : env_metadata(env)) m[k] = v;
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
    return m;
}

void check_checkpoint_format(const std::map<std::string, std::string>& m) {
    const long long format = io::meta_int(m, "format_version", 1, 1000000, 1);
    if (format > kCheckpointFormat)
        throw std::runtime_error("checkpoint: format version " + std::to_string(format) +
                                 " is newer than this build reads (1 .. " + std::to_string(kCheckpointFormat) +
                                 "): it was written by a later hetnet");
}

TrainConfig TrainConfig::from_metadata(const std::map<std::string, std::string>& m) {
    check_checkpoint_format(m);
    TrainConfig c;
    c.model = ModelConfig::from_metadata(m);
    c.env = env_from_metadata(m);
    c.env_name = io::meta_string(m, "env");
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
    try {
        c.validate();
    } catch (const std::invalid_argument& e) {
        throw std::runtime_error(std::string("checkpoint: ") + e.what());
    }
    return c;
}


PhaseTimes& PhaseTimes::operator+=(const PhaseTimes& o) {
    act += o.act;
    env += o.env;
    loss += o.loss;
    backward += o.backward;
    optim += o.optim;
    total += o.total;
    return *this;
}

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Seeds of world w's two generators (starts: inside VecEnv; actions: here).
uint64_t action_seed(uint64_t seed, int w) { return seed * 0x2545F4914F6CDD1DULL + 17 + 0x9E3779B97F4A7C15ULL * uint64_t(w); }

}  // namespace

// One slice of the batch: worlds [first, first + count), a replica of the
// model, a tape, and what the rollout recorded.
struct Shard {
    struct Step {
        std::vector<Var<float>> logp;       // per class: (B*n_c, 1), the taken actions
        std::vector<Var<float>> entropy;    // per class: (B*n_c, 1)
        Var<float> gate_logp;               // IC3Net: (N, 1)
        std::vector<Var<float>> values;
        std::vector<unsigned char> acting;  // (B*n), env-major: the agent's action mattered
        std::vector<unsigned char> running; // (B): the world was in an episode at this step
        std::vector<unsigned char> ended;   // (B): its episode ended with this step
        Matf rewards;                       // (B, n)
    };

    Shard(const TrainConfig& cfg, int first, int count)
        : first(first), model(cfg.env, cfg.model, cfg.seed),
          venv(cfg.env, count, cfg.seed ^ 0xE57E5EEDULL, cfg.rollout == RolloutKind::segments, first) {
        for (int b = 0; b < count; ++b) act_rng.emplace_back(action_seed(cfg.seed, first + b));
    }

    int first;
    Model model;
    env::VecEnv venv;
    std::vector<Rng> act_rng;  // per world: action sampling
    Tape<float> tape;
    std::vector<Step> steps;
    std::vector<Matf> bootstrap;  // per value entry: (rows, 1), the value after the last step
    // per value entry q: (rows, T) of values, returns, advantages; owner of each row
    std::vector<Matf> V, R, A;
    std::vector<std::vector<std::array<int, 3>>> owner;
    std::vector<Matf> adv;  // per class: (B*n_c, T), the acting agents' advantages
    UpdateStats st;
    double steps_sum = 0, success_sum = 0, reward_sum = 0;
    double n_act = 0, n_val = 0;
    std::vector<double> adv_s1, adv_s2, adv_n;  // per class
};

namespace {
double physical_memory_bytes() {
    const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGE_SIZE);
    return pages > 0 && page > 0 ? double(pages) * double(page) : 0.0;
}
}  // namespace

void TrainConfig::validate(int threads) const {
    auto need_range = [](const char* name, double v, double lo, double hi) {
        if (!(v >= lo && v <= hi)) {  // also refuses NaN
            std::ostringstream os;
            os << "training: " << name << " = " << v << " is not allowed (" << lo << " .. " << hi << ")";
            throw std::invalid_argument(os.str());
        }
    };
    need_range("batch", batch, 1, 100000);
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
    need_range("comm_range", model.hetnet.comm_range, -1e9, 1e9);
    env.validate();
    const double need = memory_estimate(threads), limit = 0.5 * physical_memory_bytes();
    if (limit > 0 && need > limit) {
        std::ostringstream os;
        os << std::fixed << std::setprecision(1) << "training: this run would need about " << need / double(1 << 30) << " GiB (model, batch of "
           << batch << " worlds and one update's tape), more than half of this machine's "
           << 2 * limit / double(1 << 30) << " GiB; give a smaller --batch, --segment, model or grid";
        throw std::invalid_argument(os.str());
    }
}

double TrainConfig::memory_estimate(int threads) const {
    const double C = env.n_classes(), n = env.n_agents(), W = std::max(env.obs_width(0), env.obs_width(1));
    const int T = segment > 0 && rollout == RolloutKind::segments ? segment : env.max_steps;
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
    const double env_bytes = 4.0 * double(batch) * n * W * 2;
    const double tape_bytes = 4.0 * 2 * double(T + 1) * double(batch) * n * per_agent_step;  // values and gradients
    return param_bytes + env_bytes + tape_bytes;
}

Trainer::Trainer(const TrainConfig& cfg, int threads) : cfg_(cfg), model_((cfg.validate(threads), cfg.env), cfg.model, cfg.seed) {
    if (cfg_.segment == 0) cfg_.segment = cfg.env.max_steps;
    const int S = std::max(1, std::min(threads, cfg.batch));
    for (int k = 0; k < S; ++k) {
        const int first = cfg.batch * k / S, last = cfg.batch * (k + 1) / S;
        shards_.push_back(std::make_unique<Shard>(cfg, first, last - first));
    }
    adam_.lr = rmsprop_.lr = cfg.lr;
}

Trainer::~Trainer() = default;

namespace {

// Step 2: one rollout of the shard's worlds, on its tape.
void rollout(Shard& sh, const TrainConfig& cfg, PhaseTimes& tm) {
    const env::EnvConfig& ec = cfg.env;
    Model& model = sh.model;
    env::VecEnv& venv = sh.venv;
    const int B = venv.batch(), C = ec.n_classes(), n = ec.n_agents();
    const bool segments = cfg.rollout == RolloutKind::segments;
    venv.reset();
    sh.tape.clear();
    sh.steps.clear();
    sh.st = UpdateStats{};
    sh.steps_sum = sh.success_sum = sh.reward_sum = 0;
    model.params().zero_grad();
    rl::PolicyMemory mem = model.initial_memory(sh.tape, B);
    std::vector<int> actions(static_cast<size_t>(B * n));
    std::vector<unsigned char> first_over(size_t(B), 0);
    for (int t = 0; segments ? t < cfg.segment : !venv.all_over(); ++t) {
        if (t > 0 && t % cfg.detach_every == 0)
            for (auto& s : mem.lstm) s = {detach(s.h), detach(s.c)};
        Shard::Step s;
        for (int b = 0; b < B; ++b) s.running.push_back(venv.over(b) ? 0 : 1);
        for (int b = 0; b < B; ++b)
            for (int i = 0; i < n; ++i) s.acting.push_back(!venv.over(b) && !venv.world(b).done[size_t(i)]);
        auto t0 = Clock::now();
        rl::PolicyOutput out = model.forward(sh.tape, venv, mem);
        for (int c = 0; c < C; ++c) {
            s.entropy.push_back(
                scale(sum_rows(mul(exp(out.log_probs[size_t(c)]), out.log_probs[size_t(c)])), -1.0f));
        }
        tm.act += since(t0);
        t0 = Clock::now();
        std::vector<std::vector<int>> picked(static_cast<size_t>(C));
        for (int c = 0; c < C; ++c) {
            const Matf& lp = out.log_probs[size_t(c)].value();
            picked[size_t(c)].resize(size_t(lp.rows()));
            for (int b = 0; b < B; ++b)
                for (int j = 0; j < ec.count(c); ++j) {
                    const int row = b * ec.count(c) + j, agent = ec.first_agent(c) + j;
                    const int a = venv.over(b) ? int(env::STAY) : sample_action(lp, row, sh.act_rng[size_t(b)]);
                    picked[size_t(c)][size_t(row)] = a;
                    actions[size_t(b * n + agent)] = a;
                }
        }
        std::vector<int> gate_pick;
        if (model.gated()) {
            const Matf& g = out.gate_log_probs.value();
            gate_pick.resize(size_t(g.rows()));
            // gate rows are class-major: class c's agent j of team b
            int row = 0;
            for (int c = 0; c < C; ++c)
                for (int b = 0; b < B; ++b)
                    for (int j = 0; j < ec.count(c); ++j, ++row) {
                        gate_pick[size_t(row)] = sample_action(g, row, sh.act_rng[size_t(b)]);
                        mem.gates[size_t(row)] = float(gate_pick[size_t(row)]);
                    }
        }
        venv.step(actions);
        s.rewards = venv.rewards();
        s.ended.assign(size_t(B), 0);
        for (int b = 0; b < B; ++b) s.ended[size_t(b)] = venv.ended(b);
        for (const env::EpisodeStats& e : venv.finished()) {
            // statistics from each world's first episode: it began with the update, so with
            // segment >= max_steps it always ends inside it (an unbiased sample of episodes);
            // shorter segments count every episode that ends in them (biased to short ones)
            if (segments && cfg.segment >= cfg.env.max_steps && first_over[size_t(e.env)]) continue;
            first_over[size_t(e.env)] = 1;
            ++sh.st.episodes;
            sh.steps_sum += e.steps;
            sh.success_sum += e.success;
            sh.reward_sum += e.mean_reward;
        }
        for (int b = 0; b < B; ++b) sh.st.env_steps += s.running[size_t(b)];
        tm.env += since(t0);
        t0 = Clock::now();
        for (int c = 0; c < C; ++c) s.logp.push_back(pick_cols(out.log_probs[size_t(c)], picked[size_t(c)]));
        if (model.gated()) s.gate_logp = pick_cols(out.gate_log_probs, gate_pick);
        s.values = out.values;
        if (segments) model.restart(sh.tape, mem, s.ended);
        sh.steps.push_back(std::move(s));
        tm.act += since(t0);
    }
    // the critic's value after the last step: the bootstrap of episodes the segment cut
    sh.bootstrap.clear();
    auto t0 = Clock::now();
    if (segments) {
        rl::PolicyOutput last = model.forward(sh.tape, venv, mem);
        for (const auto& v : last.values) sh.bootstrap.push_back(v.value());
    } else {
        for (const auto& v : sh.steps[0].values) sh.bootstrap.push_back(Matf::Zero(v.rows(), 1));
    }
    tm.act += since(t0);
}

// Step 3: returns and advantages of the shard's rows, and its sums for the
// batch-wide normalisation.
void advantages(Shard& sh, const TrainConfig& cfg) {
    const env::EnvConfig& ec = cfg.env;
    const Model& model = sh.model;
    const int B = sh.venv.batch(), C = ec.n_classes(), n = ec.n_agents(), T = int(sh.steps.size());
    const auto& steps = sh.steps;
    const ValueTarget target = model.value_target();
    auto signal = [&](const Shard::Step& s, int b, int c, int j) -> double {
        double sum = 0;
        int cnt = 0;
        for (int i = 0; i < n; ++i) {
            const int ci = ec.class_of(i);
            const bool in = target == ValueTarget::team_mean || (target == ValueTarget::class_mean && ci == c) ||
                            (target == ValueTarget::own && i == ec.first_agent(c) + j);
            if (in) sum += s.rewards(b, i), ++cnt;
        }
        return cnt ? sum / cnt : 0.0;
    };
    const size_t Q = steps[0].values.size();
    sh.V.assign(Q, Matf());
    sh.R.assign(Q, Matf());
    sh.A.assign(Q, Matf());
    sh.owner.assign(Q, {});
    for (size_t q = 0; q < Q; ++q) {
        const Eigen::Index rows = steps[0].values[q].rows();
        sh.V[q].resize(rows, T);
        for (int t = 0; t < T; ++t) sh.V[q].col(t) = steps[size_t(t)].values[q].value().col(0);
        sh.owner[q].assign(size_t(rows), {-1, -1, -1});
    }
    for (int b = 0; b < B; ++b)
        for (int c = 0; c < C; ++c)
            for (int j = 0; j < ec.count(c); ++j) {
                auto [q, row] = model.value_of(b, c, j);
                sh.owner[size_t(q)][size_t(row)] = {b, c, j};
            }
    for (size_t q = 0; q < Q; ++q) {
        sh.R[q].setZero(sh.V[q].rows(), T);
        sh.A[q].setZero(sh.V[q].rows(), T);
        for (Eigen::Index row = 0; row < sh.V[q].rows(); ++row) {
            const auto [b, c, j] = sh.owner[q][size_t(row)];
            if (b < 0) continue;  // a value row no agent uses (a class without agents)
            double next_adv = 0, next_v = sh.bootstrap[q](row, 0);
            for (int t = T - 1; t >= 0; --t) {
                const Shard::Step& s = steps[size_t(t)];
                if (!s.running[size_t(b)]) {
                    next_adv = next_v = 0;
                    continue;
                }
                const bool terminal = s.ended[size_t(b)];
                const double v = sh.V[q](row, t);
                const double delta = signal(s, b, c, j) + cfg.gamma * (terminal ? 0.0 : next_v) - v;
                const double a = delta + cfg.gamma * cfg.gae_lambda * (terminal ? 0.0 : next_adv);
                sh.A[q](row, t) = float(a);
                sh.R[q](row, t) = float(a + v);
                next_adv = a;
                next_v = v;
            }
        }
    }
    sh.adv.assign(size_t(C), Matf());
    sh.adv_s1.assign(size_t(C), 0.0);
    sh.adv_s2.assign(size_t(C), 0.0);
    sh.adv_n.assign(size_t(C), 0.0);
    for (int c = 0; c < C; ++c) {
        sh.adv[size_t(c)].setZero(B * ec.count(c), T);
        for (int t = 0; t < T; ++t)
            for (int b = 0; b < B; ++b)
                for (int j = 0; j < ec.count(c); ++j) {
                    if (!steps[size_t(t)].acting[size_t(b * n + ec.first_agent(c) + j)]) continue;
                    auto [q, row] = model.value_of(b, c, j);
                    const double a = sh.A[size_t(q)](row, t);
                    sh.adv[size_t(c)](b * ec.count(c) + j, t) = float(a);
                    sh.adv_s1[size_t(c)] += a;
                    sh.adv_s2[size_t(c)] += a * a;
                    sh.adv_n[size_t(c)] += 1;
                }
    }
    sh.n_act = sh.n_val = 0;
    for (const Shard::Step& s : steps) {
        for (unsigned char a : s.acting) sh.n_act += a;
        for (size_t q = 0; q < Q; ++q)
            for (Eigen::Index row = 0; row < sh.V[q].rows(); ++row)
                sh.n_val += sh.owner[q][size_t(row)][0] >= 0 && s.running[size_t(sh.owner[q][size_t(row)][0])];
    }
}

// Steps 3-4: normalise with the batch's statistics, build the shard's share of
// the loss, run backward (gradients land in the replica's parameters).
// Returns the shard's share of the loss, and adds its parts to st.
float loss_and_backward(Shard& sh, const TrainConfig& cfg, double entropy_coef, const std::vector<double>& mean,
                        const std::vector<double>& sd, double n_act, double n_val, PhaseTimes& tm) {
    auto t0 = Clock::now();
    const env::EnvConfig& ec = cfg.env;
    const Model& model = sh.model;
    const int B = sh.venv.batch(), C = ec.n_classes(), n = ec.n_agents(), T = int(sh.steps.size());
    Tape<float>& tape = sh.tape;
    for (int c = 0; c < C; ++c)
        if (sd[size_t(c)] >= 0) sh.adv[size_t(c)].array() = (sh.adv[size_t(c)].array() - float(mean[size_t(c)])) / float(sd[size_t(c)] + 1e-8);
    const size_t Q = sh.V.size();
    double pl = 0, vl = 0, ent = 0;
    std::vector<Var<float>> terms;
    for (int t = 0; t < T; ++t) {
        const Shard::Step& s = sh.steps[size_t(t)];
        Matf gate_w;
        if (model.gated()) gate_w = Matf::Zero(s.gate_logp.rows(), 1);
        int gate_row = 0;
        for (int c = 0; c < C; ++c) {
            const int rows = B * ec.count(c);
            Matf wp = Matf::Zero(rows, 1), we = Matf::Zero(rows, 1);
            for (int b = 0; b < B; ++b)
                for (int j = 0; j < ec.count(c); ++j) {
                    const int row = b * ec.count(c) + j;
                    if (!s.acting[size_t(b * n + ec.first_agent(c) + j)]) continue;
                    const double a = sh.adv[size_t(c)](row, t);
                    wp(row, 0) = float(-cfg.policy_coef * a / n_act);
                    we(row, 0) = float(-entropy_coef / n_act);
                    if (model.gated()) gate_w(gate_row + row, 0) = wp(row, 0);
                    pl += -s.logp[size_t(c)].value()(row, 0) * a / n_act;
                    ent += s.entropy[size_t(c)].value()(row, 0) / n_act;
                }
            gate_row += rows;
            if (rows == 0) continue;
            terms.push_back(sum(mul(s.logp[size_t(c)], tape.constant(wp))));
            if (entropy_coef != 0) terms.push_back(sum(mul(s.entropy[size_t(c)], tape.constant(we))));
        }
        if (model.gated()) terms.push_back(sum(mul(s.gate_logp, tape.constant(gate_w))));
        for (size_t q = 0; q < Q; ++q) {
            const Eigen::Index rows = sh.V[q].rows();
            if (rows == 0) continue;
            Matf target_r(rows, 1), wv = Matf::Zero(rows, 1);
            for (Eigen::Index row = 0; row < rows; ++row) {
                target_r(row, 0) = sh.R[q](row, t);
                const int b = sh.owner[q][size_t(row)][0];
                if (b >= 0 && s.running[size_t(b)]) {
                    wv(row, 0) = float(cfg.value_coef / n_val);
                    vl += std::pow(sh.V[q](row, t) - sh.R[q](row, t), 2) / n_val;
                }
            }
            Var<float> d = sub(s.values[q], tape.constant(target_r));
            terms.push_back(sum(mul(mul(d, d), tape.constant(wv))));
        }
    }
    Var<float> loss = sum(concat_cols(terms));
    const float lv = loss.value()(0, 0);
    tm.loss += since(t0);
    t0 = Clock::now();
    if (std::isfinite(lv)) tape.backward(loss);
    tm.backward += since(t0);
    sh.st.policy_loss = pl;
    sh.st.value_loss = vl;
    sh.st.entropy = ent;
    return lv;
}

}  // namespace

UpdateStats Trainer::update() {
    const auto t_update = Clock::now();
    const int C = cfg_.env.n_classes(), S = int(shards_.size());
    std::vector<PhaseTimes> tm(static_cast<size_t>(S));
    // phase 1 (parallel): rollouts and each shard's advantages
    auto phase1 = [&](int k) {
        rollout(*shards_[size_t(k)], cfg_, tm[size_t(k)]);
        auto t0 = Clock::now();
        advantages(*shards_[size_t(k)], cfg_);
        tm[size_t(k)].loss += since(t0);
    };
    if (S == 1) {
        phase1(0);  // no parallel region: every kernel may use OpenMP itself
    } else {
#pragma omp parallel for num_threads(S) schedule(static, 1)
        for (int k = 0; k < S; ++k) phase1(k);
    }
    // the batch's statistics
    std::vector<double> s1(size_t(C), 0.0), s2(size_t(C), 0.0), cnt(size_t(C), 0.0), mean(size_t(C), 0.0),
        sd(size_t(C), -1.0);
    double n_act = 0, n_val = 0;
    for (const auto& sh : shards_) {
        for (int c = 0; c < C; ++c) {
            s1[size_t(c)] += sh->adv_s1[size_t(c)];
            s2[size_t(c)] += sh->adv_s2[size_t(c)];
            cnt[size_t(c)] += sh->adv_n[size_t(c)];
        }
        n_act += sh->n_act;
        n_val += sh->n_val;
    }
    for (int c = 0; c < C; ++c)
        if (cnt[size_t(c)] > 1) {
            mean[size_t(c)] = s1[size_t(c)] / cnt[size_t(c)];
            sd[size_t(c)] = std::sqrt(std::max(0.0, s2[size_t(c)] / cnt[size_t(c)] - mean[size_t(c)] * mean[size_t(c)]));
        }
    n_act = std::max(n_act, 1.0);
    n_val = std::max(n_val, 1.0);
    // the schedule: lr and entropy weight decay linearly to 0 over the run, when asked
    const long total_updates = long(cfg_.epochs) * cfg_.updates_per_epoch;
    const double left = total_updates > 0 ? std::max(0.0, 1.0 - double(updates_done_) / double(total_updates)) : 1.0;
    const double entropy_coef = cfg_.entropy_coef * (cfg_.entropy_decay ? left : 1.0);
    // phase 2 (parallel): each shard's loss and backward
    std::vector<float> losses(static_cast<size_t>(S), 0.0f);
    auto phase2 = [&](int k) {
        losses[size_t(k)] =
            loss_and_backward(*shards_[size_t(k)], cfg_, entropy_coef, mean, sd, n_act, n_val, tm[size_t(k)]);
    };
    if (S == 1) {
        phase2(0);
    } else {
#pragma omp parallel for num_threads(S) schedule(static, 1)
        for (int k = 0; k < S; ++k) phase2(k);
    }
    for (float lv : losses)
        if (!std::isfinite(lv)) throw std::runtime_error("training: the loss became " + std::to_string(lv) + " (not finite)");
    // phase 3: sum the replicas' gradients into the master, clip, step, copy back
    auto t0 = Clock::now();
    ParamStore<float>& ps = model_.params();
    for (size_t i = 0; i < ps.size(); ++i) {
        ps[i].grad = shards_[0]->model.params()[i].grad;
        for (int k = 1; k < S; ++k) ps[i].grad += shards_[size_t(k)]->model.params()[i].grad;
    }
    UpdateStats st;
    st.grad_norm = clip_grad_norm(ps, cfg_.grad_clip);
    if (!std::isfinite(st.grad_norm)) throw std::runtime_error("training: the gradient norm is not finite");
    const double lr = cfg_.lr * (cfg_.lr_decay ? left : 1.0);
    adam_.lr = rmsprop_.lr = lr;
    if (cfg_.optimizer == OptimizerKind::adam) adam_.step(ps);
    else rmsprop_.step(ps);
    for (size_t i = 0; i < ps.size(); ++i)  // thrown before any checkpoint holds it
        if (!ps[i].value.allFinite())
            throw std::runtime_error("training: parameter '" + ps[i].name +
                                     "' became non-finite after the optimizer step (is --lr too large?)");
    for (auto& sh : shards_)
        for (size_t i = 0; i < ps.size(); ++i) sh->model.params()[i].value = ps[i].value;
    ++updates_done_;
    tm[0].optim += since(t0);

    // ---- statistics
    double steps_sum = 0, success_sum = 0, reward_sum = 0;
    for (const auto& sh : shards_) {
        st.env_steps += sh->st.env_steps;
        st.episodes += sh->st.episodes;
        st.policy_loss += sh->st.policy_loss;
        st.value_loss += sh->st.value_loss;
        st.entropy += sh->st.entropy;
        steps_sum += sh->steps_sum;
        success_sum += sh->success_sum;
        reward_sum += sh->reward_sum;
        sh->tape.clear();
    }
    st.avg_steps = st.episodes ? steps_sum / st.episodes : 0;
    st.success = st.episodes ? success_sum / st.episodes : 0;
    st.avg_reward = st.episodes ? reward_sum / st.episodes : 0;
    env_steps_ += st.env_steps;
    st.time = tm[0];
    st.time.total = since(t_update);
    return st;
}

EpochStats Trainer::epoch() {
    auto t0 = std::chrono::steady_clock::now();
    EpochStats e;
    for (int u = 0; u < cfg_.updates_per_epoch; ++u) {
        UpdateStats s = update();
        const double k = 1.0 / cfg_.updates_per_epoch;
        e.mean.env_steps += s.env_steps;
        e.mean.episodes += s.episodes;
        e.mean.avg_steps += k * s.avg_steps;
        e.mean.success += k * s.success;
        e.mean.avg_reward += k * s.avg_reward;
        e.mean.policy_loss += k * s.policy_loss;
        e.mean.value_loss += k * s.value_loss;
        e.mean.entropy += k * s.entropy;
        e.mean.grad_norm += k * s.grad_norm;
        e.mean.time += s.time;
    }
    e.epoch = ++epochs_done_;
    e.env_steps = env_steps_;
    e.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return e;
}

void Trainer::save_checkpoint(const std::string& path) const {
    std::vector<io::NamedTensor> ts;
    const ParamStore<float>& ps = model_.params();
    for (const Parameter<float>& p : ps) ts.push_back({p.name, p.value});
    const bool adam = cfg_.optimizer == OptimizerKind::adam;
    for (size_t i = 0; i < ps.size(); ++i) {
        if (adam && i < adam_.m.size()) {
            ts.push_back({"optim.m." + ps[i].name, adam_.m[i]});
            ts.push_back({"optim.v." + ps[i].name, adam_.v[i]});
        }
        if (!adam && i < rmsprop_.v.size()) ts.push_back({"optim.v." + ps[i].name, rmsprop_.v[i]});
    }
    std::map<std::string, std::string> meta = cfg_.to_metadata();
    meta["format_version"] = std::to_string(kCheckpointFormat);
    meta["epochs_done"] = std::to_string(epochs_done_);
    meta["env_steps_done"] = std::to_string(env_steps_);
    meta["adam_t"] = std::to_string(adam_.t);
    meta["updates_done"] = std::to_string(updates_done_);
    for (const auto& sh : shards_)
        for (int b = 0; b < sh->venv.batch(); ++b) {
            const std::string w = std::to_string(sh->first + b);
            meta["rng.env." + w] = hex_state(sh->venv.rng(b));
            meta["rng.act." + w] = hex_state(sh->act_rng[size_t(b)]);
        }
    io::save_safetensors(path, ts, meta);
}

void Trainer::load_checkpoint(const std::string& path) {
    io::SafetensorsFile f = io::load_safetensors(path);
    check_checkpoint_format(f.metadata);
    ParamStore<float>& ps = model_.params();
    io::load_params(f, path, ps, "optim.");
    const bool adam = cfg_.optimizer == OptimizerKind::adam;
    std::vector<Matf> m, v;
    for (const Parameter<float>& p : ps) {
        const io::NamedTensor* tv = f.find("optim.v." + p.name);
        const io::NamedTensor* tm = f.find("optim.m." + p.name);
        if (!tv || (adam && !tm)) {  // no optimizer state yet (saved before the first step)
            m.clear();
            v.clear();
            break;
        }
        for (const io::NamedTensor* t : {tv, adam ? tm : tv})  // refused now, not an epoch later
            if (t->value.rows() != p.value.rows() || t->value.cols() != p.value.cols())
                throw std::runtime_error("checkpoint '" + path + "': optimizer state '" + t->name + "' is " +
                                         shape_str(t->value) + " but its parameter is " + shape_str(p.value));
        v.push_back(tv->value);
        if (adam) m.push_back(tm->value);
    }
    if (adam) {
        adam_.m = m;
        adam_.v = v;
        adam_.t = io::meta_int(f.metadata, "adam_t", 0, std::numeric_limits<long long>::max());
    } else {
        rmsprop_.v = v;
    }
    epochs_done_ = int(io::meta_int(f.metadata, "epochs_done", 0, 1000000000));
    env_steps_ = io::meta_int(f.metadata, "env_steps_done", 0, std::numeric_limits<long long>::max());
    if (!f.metadata.count("rng.act.0"))
        throw std::runtime_error("checkpoint: '" + path +
                                 "' was written by an older version (one shared action generator); it can be "
                                 "evaluated and rendered, but not resumed");
    updates_done_ = io::meta_int(f.metadata, "updates_done", 0, std::numeric_limits<long long>::max());
    for (const auto& sh : shards_) {
        for (int b = 0; b < sh->venv.batch(); ++b) {
            const std::string w = std::to_string(sh->first + b);
            set_hex_state(sh->venv.rng(b), io::meta_string(f.metadata, "rng.env." + w));
            set_hex_state(sh->act_rng[size_t(b)], io::meta_string(f.metadata, "rng.act." + w));
        }
        for (size_t i = 0; i < ps.size(); ++i) sh->model.params()[i].value = ps[i].value;
    }
}

}  // namespace hn::rl
