#include "rl/policy/learned_policy.h"

#include "rl/train/trainer.h"

namespace hn::rl {

void LearnedPolicy::begin_episodes(const env::VecEnv& env) {
    tape_.clear();
    step_ = 0;
    rl::PolicyMemory m = model_.initial_memory(tape_, env.batch());
    memory_values(m, h_, c_);
    gates_ = m.gates;
}

void LearnedPolicy::act(env::VecEnv& env, std::vector<int>& actions) {
    const env::Team& ec = env.team();
    const int B = env.batch(), n = ec.n_agents();
    tape_.clear();
    rl::PolicyMemory mem = carry_memory(tape_, h_, c_, gates_);
    const rl::MessageNoise noise{!greedy_bits_, message_key(seed_, -1, step_++), 0};
    rl::PolicyOutput out = model_.forward(tape_, env, mem, noise);
    actions.assign(size_t(B * n), 0);  // every agent of every team is written below
    for (int c = 0; c < ec.n_classes(); ++c) {
        const Matf& lp = out.log_probs[size_t(c)].value();
        for (int b = 0; b < B; ++b)
            for (int j = 0; j < ec.count(c); ++j)
                actions[size_t(b * n + ec.first_agent(c) + j)] = sample_action(lp, b * ec.count(c) + j, rng_, greedy_);
    }
    if (model_.gated()) {
        const Matf& g = out.gate_log_probs.value();
        for (Eigen::Index r = 0; r < g.rows(); ++r) mem.gates[size_t(r)] = float(sample_action(g, r, rng_, greedy_));
    }
    memory_values(mem, h_, c_);
    gates_ = mem.gates;
}

}  // namespace hn::rl

namespace hn::rl {

bool LearnedPolicy::sent_bits(std::vector<double>& sent, std::vector<double>& real) const {
    sent = model_.sent_bits();
    real = model_.real_bits();
    return true;
}

std::string LearnedPolicy::messages() const {
    const ModelConfig& c = model_.config();
    if (!c.binary()) return c.message_kind();
    const bool deterministic = greedy_bits_ || c.hetnet.binarize == layers::Binarize::ste || c.hetnet.bit_noise == 0;
    return c.message_kind() + (deterministic ? ", deterministic bits" : ", sampled bits");
}

}  // namespace hn::rl
