#include "rl/mahac.h"

#include "autograd/ops.h"
#include "graph/message_passing.h"
#include "io/safetensors.h"

#include <chrono>
#include <cmath>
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

void set_hex_state(Rng& r, const std::string& text) {
    Rng::State s{};
    std::istringstream is(text);
    char sep[5] = {};
    int spare_flag = 0;
    is >> std::hex >> s.s[0] >> sep[0] >> s.s[1] >> sep[1] >> s.s[2] >> sep[2] >> s.s[3] >> sep[3] >> spare_flag >> sep[4];
    std::string rest;
    is >> rest;
    char* end = nullptr;
    s.spare = std::strtod(rest.c_str(), &end);
    const bool ok = !is.fail() && std::string(sep, 5) == ":::::" && !rest.empty() && *end == '\0';
    if (!ok) throw std::runtime_error("checkpoint: malformed random-generator state '" + text + "'");
    s.has_spare = spare_flag != 0;
    r.set_state(s);
}

const std::string& need(const std::map<std::string, std::string>& m, const std::string& k) {
    auto it = m.find(k);
    if (it == m.end()) throw std::runtime_error("checkpoint: metadata has no '" + k + "'");
    return it->second;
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
    e.dim = std::stoi(need(m, "env.dim"));
    e.vision = std::stoi(need(m, "env.vision"));
    e.n_predators = std::stoi(need(m, "env.predators"));
    e.n_capture = std::stoi(need(m, "env.capture"));
    e.max_steps = std::stoi(need(m, "env.max_steps"));
    const std::string r = need(m, "env.reward");
    e.reward = r == "cooperative" ? env::RewardMode::cooperative
             : r == "competitive" ? env::RewardMode::competitive
                                  : env::RewardMode::mixed;
    e.capture_vision = std::stoi(need(m, "env.capture_vision"));
    e.validate();
    return e;
}

std::map<std::string, std::string> TrainConfig::to_metadata() const {
    auto num = [](double v) {
        std::ostringstream os;
        os.precision(17);
        os << v;
        return os.str();
    };
    std::map<std::string, std::string> m = model.to_metadata();
    for (auto& [k, v] : env_metadata(env)) m[k] = v;
    m["env"] = env_name;
    m["seed"] = std::to_string(seed);
    m["batch"] = std::to_string(batch);
    m["epochs"] = std::to_string(epochs);
    m["updates_per_epoch"] = std::to_string(updates_per_epoch);
    m["optimizer"] = optimizer == OptimizerKind::adam ? "adam" : "rmsprop";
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

TrainConfig TrainConfig::from_metadata(const std::map<std::string, std::string>& m) {
    TrainConfig c;
    c.model = ModelConfig::from_metadata(m);
    c.env = env_from_metadata(m);
    c.env_name = need(m, "env");
    c.seed = std::stoull(need(m, "seed"));
    c.batch = std::stoi(need(m, "batch"));
    c.epochs = std::stoi(need(m, "epochs"));
    c.updates_per_epoch = std::stoi(need(m, "updates_per_epoch"));
    c.optimizer = need(m, "optimizer") == "rmsprop" ? OptimizerKind::rmsprop : OptimizerKind::adam;
    c.lr = std::stod(need(m, "lr"));
    c.gamma = std::stod(need(m, "gamma"));
    c.gae_lambda = std::stod(need(m, "gae_lambda"));
    c.policy_coef = std::stod(need(m, "policy_coef"));
    c.value_coef = std::stod(need(m, "value_coef"));
    c.entropy_coef = std::stod(need(m, "entropy_coef"));
    c.grad_clip = std::stod(need(m, "grad_clip"));
    c.detach_every = std::stoi(need(m, "detach_every"));
    c.checkpoint_every = std::stoi(need(m, "checkpoint_every"));
    return c;
}

Trainer::Trainer(const TrainConfig& cfg)
    : cfg_(cfg), model_(cfg.env, cfg.model, cfg.seed), venv_(cfg.env, cfg.batch, cfg.seed ^ 0xE57E5EEDULL, false),
      rng_(cfg.seed * 0x2545F4914F6CDD1DULL + 17) {
    if (cfg.batch < 1) throw std::invalid_argument("training: batch must be at least 1");
    if (cfg.detach_every < 1) throw std::invalid_argument("training: detach_every must be at least 1");
    adam_.lr = rmsprop_.lr = cfg.lr;
}

UpdateStats Trainer::update() {
    const env::EnvConfig& ec = cfg_.env;
    const int B = cfg_.batch, C = ec.n_classes(), n = ec.n_agents();
    venv_.reset();
    tape_.clear();
    model_.params().zero_grad();
    layers::PolicyMemory mem = model_.initial_memory(tape_, B);

    struct Step {
        std::vector<Var<float>> logp;       // per class: (B*n_c, 1), the taken actions
        std::vector<Var<float>> entropy;    // per class: (B*n_c, 1)
        Var<float> gate_logp;               // IC3Net: (N, 1)
        std::vector<Var<float>> values;
        std::vector<unsigned char> acting;  // (B*n), env-major: the agent's action mattered
        std::vector<unsigned char> running; // (B): the env was running at this step
        Matf rewards;                       // (B, n)
    };
    std::vector<Step> steps;
    UpdateStats st;
    std::vector<int> actions(static_cast<size_t>(B * n));
    double reward_sum = 0, steps_sum = 0, success_sum = 0;
    while (!venv_.all_over()) {
        const int t = int(steps.size());
        if (t > 0 && t % cfg_.detach_every == 0)
            for (auto& s : mem.lstm) s = {detach(s.h), detach(s.c)};
        Step s;
        for (int b = 0; b < B; ++b) s.running.push_back(venv_.over(b) ? 0 : 1);
        for (int b = 0; b < B; ++b)
            for (int i = 0; i < n; ++i) s.acting.push_back(!venv_.over(b) && !venv_.world(b).done[size_t(i)]);
        layers::PolicyOutput out = model_.forward(tape_, venv_, mem);
        for (int c = 0; c < C; ++c) {
            const Matf& lp = out.log_probs[size_t(c)].value();
            std::vector<int> picked(size_t(lp.rows()));
            for (int b = 0; b < B; ++b)
                for (int j = 0; j < ec.count(c); ++j) {
                    const int row = b * ec.count(c) + j, agent = ec.first_agent(c) + j;
                    const int a = venv_.over(b) ? int(env::STAY) : sample_action(lp, row, rng_);
                    picked[size_t(row)] = a;
                    actions[size_t(b * n + agent)] = a;
                }
            s.logp.push_back(pick_cols(out.log_probs[size_t(c)], picked));
            s.entropy.push_back(scale(sum_rows(mul(exp(out.log_probs[size_t(c)]), out.log_probs[size_t(c)])), -1.0f));
        }
        if (model_.gated()) {
            const Matf& g = out.gate_log_probs.value();
            std::vector<int> picked(size_t(g.rows()));
            for (Eigen::Index r = 0; r < g.rows(); ++r) {
                picked[size_t(r)] = sample_action(g, r, rng_);
                mem.gates[size_t(r)] = float(picked[size_t(r)]);
            }
            s.gate_logp = pick_cols(out.gate_log_probs, picked);
        }
        s.values = out.values;
        venv_.step(actions);
        s.rewards = venv_.rewards();
        for (const env::EpisodeStats& e : venv_.finished()) {
            ++st.episodes;
            steps_sum += e.steps;
            success_sum += e.success;
            reward_sum += e.mean_reward;
        }
        for (int b = 0; b < B; ++b) st.env_steps += s.running[size_t(b)];
        steps.push_back(std::move(s));
    }
    const int T = int(steps.size());

    // ---- returns and advantages, per value row, from its reward signal
    const ValueTarget target = model_.value_target();
    auto signal = [&](const Step& s, int b, int c, int j) -> double {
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
    // per value entry q: (rows, T) of values, returns, advantages
    const size_t Q = steps[0].values.size();
    std::vector<Matf> V(Q), R(Q), A(Q);
    std::vector<std::vector<std::array<int, 3>>> owner(Q);  // for each row: (b, c, j) of an agent it serves
    for (size_t q = 0; q < Q; ++q) {
        const Eigen::Index rows = steps[0].values[q].rows();
        V[q].resize(rows, T);
        for (int t = 0; t < T; ++t) V[q].col(t) = steps[size_t(t)].values[q].value().col(0);
        owner[q].assign(size_t(rows), {-1, -1, -1});
    }
    for (int b = 0; b < B; ++b)
        for (int c = 0; c < C; ++c)
            for (int j = 0; j < ec.count(c); ++j) {
                auto [q, row] = model_.value_of(b, c, j);
                owner[size_t(q)][size_t(row)] = {b, c, j};
            }
    for (size_t q = 0; q < Q; ++q) {
        R[q].setZero(V[q].rows(), T);
        A[q].setZero(V[q].rows(), T);
        for (Eigen::Index row = 0; row < V[q].rows(); ++row) {
            const auto [b, c, j] = owner[q][size_t(row)];
            if (b < 0) continue;  // a value row no agent uses (a class without agents)
            double next_adv = 0, next_v = 0;
            for (int t = T - 1; t >= 0; --t) {
                if (!steps[size_t(t)].running[size_t(b)]) {
                    next_adv = next_v = 0;
                    continue;
                }
                const bool has_next = t + 1 < T && steps[size_t(t) + 1].running[size_t(b)];
                const double v = V[q](row, t);
                const double delta = signal(steps[size_t(t)], b, c, j) + cfg_.gamma * (has_next ? next_v : 0.0) - v;
                const double adv = delta + cfg_.gamma * cfg_.gae_lambda * (has_next ? next_adv : 0.0);
                A[q](row, t) = float(adv);
                R[q](row, t) = float(adv + v);
                next_adv = adv;
                next_v = v;
            }
        }
    }
    // ---- per-agent advantages, normalised per class over the agent-steps that count
    std::vector<Matf> adv(static_cast<size_t>(C));
    for (int c = 0; c < C; ++c) {
        adv[size_t(c)].setZero(B * ec.count(c), T);
        double s1 = 0, s2 = 0, cnt = 0;
        for (int t = 0; t < T; ++t)
            for (int b = 0; b < B; ++b)
                for (int j = 0; j < ec.count(c); ++j) {
                    if (!steps[size_t(t)].acting[size_t(b * n + ec.first_agent(c) + j)]) continue;
                    auto [q, row] = model_.value_of(b, c, j);
                    const double a = A[size_t(q)](row, t);
                    adv[size_t(c)](b * ec.count(c) + j, t) = float(a);
                    s1 += a, s2 += a * a, ++cnt;
                }
        if (cnt > 1) {
            const double mean = s1 / cnt, sd = std::sqrt(std::max(0.0, s2 / cnt - mean * mean));
            adv[size_t(c)].array() = (adv[size_t(c)].array() - float(mean)) / float(sd + 1e-8);
        }
    }
    // ---- the loss
    double n_act = 0, n_val = 0;
    for (const Step& s : steps) {
        for (unsigned char a : s.acting) n_act += a;
        for (size_t q = 0; q < Q; ++q)
            for (Eigen::Index row = 0; row < V[q].rows(); ++row)
                n_val += owner[q][size_t(row)][0] >= 0 && s.running[size_t(owner[q][size_t(row)][0])];
    }
    std::vector<Var<float>> terms;
    for (int t = 0; t < T; ++t) {
        const Step& s = steps[size_t(t)];
        Matf gate_w;
        if (model_.gated()) gate_w = Matf::Zero(s.gate_logp.rows(), 1);
        int gate_row = 0;
        for (int c = 0; c < C; ++c) {
            const int rows = B * ec.count(c);
            Matf wp = Matf::Zero(rows, 1), we = Matf::Zero(rows, 1);
            for (int b = 0; b < B; ++b)
                for (int j = 0; j < ec.count(c); ++j) {
                    const int row = b * ec.count(c) + j;
                    if (!s.acting[size_t(b * n + ec.first_agent(c) + j)]) continue;
                    wp(row, 0) = float(-cfg_.policy_coef * adv[size_t(c)](row, t) / n_act);
                    we(row, 0) = float(-cfg_.entropy_coef / n_act);
                    if (model_.gated()) gate_w(gate_row + row, 0) = wp(row, 0);
                }
            gate_row += rows;
            if (rows == 0) continue;
            terms.push_back(sum(mul(s.logp[size_t(c)], tape_.constant(wp))));
            if (cfg_.entropy_coef != 0) terms.push_back(sum(mul(s.entropy[size_t(c)], tape_.constant(we))));
        }
        if (model_.gated()) terms.push_back(sum(mul(s.gate_logp, tape_.constant(gate_w))));
        for (size_t q = 0; q < Q; ++q) {
            const Eigen::Index rows = V[q].rows();
            if (rows == 0) continue;
            Matf target_r(rows, 1), wv = Matf::Zero(rows, 1);
            for (Eigen::Index row = 0; row < rows; ++row) {
                target_r(row, 0) = R[q](row, t);
                const int b = owner[q][size_t(row)][0];
                if (b >= 0 && s.running[size_t(b)]) wv(row, 0) = float(cfg_.value_coef / n_val);
            }
            Var<float> d = sub(s.values[q], tape_.constant(target_r));
            terms.push_back(sum(mul(mul(d, d), tape_.constant(wv))));
        }
    }
    Var<float> loss = sum(concat_cols(terms));
    const float lv = loss.value()(0, 0);
    if (!std::isfinite(lv)) throw std::runtime_error("training: the loss became " + std::to_string(lv) + " (not finite)");
    tape_.backward(loss);
    st.grad_norm = clip_grad_norm(model_.params(), cfg_.grad_clip);
    if (!std::isfinite(st.grad_norm)) throw std::runtime_error("training: the gradient norm is not finite");
    if (cfg_.optimizer == OptimizerKind::adam) adam_.step(model_.params());
    else rmsprop_.step(model_.params());

    // ---- statistics (the losses' parts, recomputed from the numbers)
    double pl = 0, vl = 0, ent = 0;
    for (int t = 0; t < T; ++t) {
        const Step& s = steps[size_t(t)];
        for (int c = 0; c < C; ++c)
            for (Eigen::Index row = 0; row < s.logp[size_t(c)].rows(); ++row) {
                const int b = int(row) / std::max(1, ec.count(c)), j = int(row) % std::max(1, ec.count(c));
                if (!s.acting[size_t(b * n + ec.first_agent(c) + j)]) continue;
                pl += -s.logp[size_t(c)].value()(row, 0) * adv[size_t(c)](row, t) / n_act;
                ent += s.entropy[size_t(c)].value()(row, 0) / n_act;
            }
        for (size_t q = 0; q < Q; ++q)
            for (Eigen::Index row = 0; row < V[q].rows(); ++row) {
                const int b = owner[q][size_t(row)][0];
                if (b >= 0 && s.running[size_t(b)]) vl += std::pow(V[q](row, t) - R[q](row, t), 2) / n_val;
            }
    }
    st.policy_loss = pl;
    st.value_loss = vl;
    st.entropy = ent;
    st.avg_steps = st.episodes ? steps_sum / st.episodes : 0;
    st.success = st.episodes ? success_sum / st.episodes : 0;
    st.avg_reward = st.episodes ? reward_sum / st.episodes : 0;
    env_steps_ += st.env_steps;
    tape_.clear();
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
    meta["epochs_done"] = std::to_string(epochs_done_);
    meta["env_steps_done"] = std::to_string(env_steps_);
    meta["adam_t"] = std::to_string(adam_.t);
    meta["rng"] = hex_state(rng_);
    for (int b = 0; b < cfg_.batch; ++b) meta["rng.env." + std::to_string(b)] = hex_state(venv_.rng(b));
    io::save_safetensors(path, ts, meta);
}

void Trainer::load_checkpoint(const std::string& path) {
    io::SafetensorsFile f = io::load_safetensors(path);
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
        v.push_back(tv->value);
        if (adam) m.push_back(tm->value);
    }
    if (adam) {
        adam_.m = m;
        adam_.v = v;
        adam_.t = std::stoll(need(f.metadata, "adam_t"));
    } else {
        rmsprop_.v = v;
    }
    epochs_done_ = std::stoi(need(f.metadata, "epochs_done"));
    env_steps_ = std::stol(need(f.metadata, "env_steps_done"));
    set_hex_state(rng_, need(f.metadata, "rng"));
    for (int b = 0; b < cfg_.batch; ++b) set_hex_state(venv_.rng(b), need(f.metadata, "rng.env." + std::to_string(b)));
}

}  // namespace hn::rl
