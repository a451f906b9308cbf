// rl/policy/commnet.h — the CommNet and IC3Net baselines, in the same framework.
//
// One network shared by every agent of every class (as the paper ran the
// baselines on heterogeneous teams), on agents stacked class-major
// (class c's agent j of team b is row offset_c + b*n_c + j):
//   x_i   = Linear(obs_i)                      (narrower observation rows are zero-padded)
//   m_i   = C * sum_{j != i, same team} w_ij h_j(t-1)
//   h_i,c_i = LSTMCell(x_i + m_i, (h_i, c_i))
//   logits = Linear(h_i) over the largest action set; actions a class does
//            not have (P's CAPTURE) are masked out; value = Linear(h_i)
// CommNet: w_ij = 1 / (n - 1), the mean of the other agents' hidden states.
// IC3Net:  w_ij = g_i g_j / (n - 1), with g the binary gate actions each agent
//          sampled at the previous step from its gate head Linear(h_i) -> 2
//          (both sender and receiver must be on); gates start on.
// The message passing is graph::u_mul_e_sum over a one-type team graph.
// Quantized broadcast (message_bits = M > 0): an agent sends M bits instead
// of its H floats, b_j = binarize(enc(h_j(t-1))) (Linear H -> M, then the
// binarization of layers/hetgat.h), and every receiver reads dec(b_j)
// (Linear M -> H) in place of h_j(t-1): the same budget of bits as binary HetNet.
#pragma once

#include "autograd/nn.h"
#include "env/vec_env.h"
#include "graph/hetero_graph.h"
#include "layers/hetgat.h"
#include "rl/policy/policy.h"

#include <memory>

namespace hn::rl {

struct CommNetConfig {
    int hidden = 64;
    double comm_coef = 1.0;  // C
    bool gated = false;      // true: IC3Net
    int message_bits = 0;    // M bits per agent and step instead of H floats; 0 = real-valued
    layers::Binarize binarize = layers::Binarize::gumbel;
    double gumbel_tau = 1.0;
    double bit_noise = 1.0;  // the scale of the bits' logistic noise (HetNetConfig::bit_noise)
};

class CommNetPolicy : public TeamPolicy {
public:
    CommNetPolicy(ParamStore<float>& store, const env::Team& env, const CommNetConfig& cfg, Rng& rng);

    PolicyMemory initial_memory(Tape<float>& tape, int batch) override;
    PolicyOutput forward(Tape<float>& tape, const env::VecEnv& env, PolicyMemory& memory,
                         const MessageNoise& noise = {}) override;
    const CommNetConfig& config() const { return cfg_; }
    // What each team's agents broadcast in the last forward, in bits (IC3Net: only the agents
    // whose gate was on), and the same without quantization (H floats of 32 bits).
    const std::vector<double>& sent_bits() const override { return sent_bits_; }
    const std::vector<double>& real_bits() const override { return real_bits_; }
    // One LSTM state over all agents, class-major rows (the gates' rows too).
    std::pair<int, int> memory_row(int B, int c, int b, int j) const override;
    // One value per agent (its row in its class's output).
    std::pair<int, int> value_of(int b, int c, int j) const override { return {c, b * env_.count(c) + j}; }
    // CommNet: the team's mean return; IC3Net: the agent's own.
    ValueTarget value_target() const override { return cfg_.gated ? ValueTarget::own : ValueTarget::team_mean; }
    bool gated() const override { return cfg_.gated; }
    std::string name() const override { return cfg_.gated ? "ic3net" : "commnet"; }
    // The shared encoder reads every class's rows (padded to the widest): one entry per class.
    std::vector<std::pair<std::string, int>> observation_inputs() const override {
        std::vector<std::pair<std::string, int>> out;
        for (int c = 0; c < env_.n_classes(); ++c) out.emplace_back(encoder_.weight().name, c);
        return out;
    }
    // The bits broadcast in the last forward (quantized models: (N, M), class-major rows).
    const Var<float>& last_bits() const { return last_bits_; }

private:
    const graph::HeteroGraph& graph_for(int batch);
    env::Team env_;
    CommNetConfig cfg_;
    int width_ = 0;  // the widest observation row
    Linear<float> encoder_, action_head_, value_head_, gate_head_;
    LSTMCell<float> lstm_;
    Linear<float> bit_encoder_, bit_gumbel_, bit_decoder_;  // message_bits > 0
    std::shared_ptr<graph::Schema> schema_;
    graph::HeteroGraph graph_;
    int graph_batch_ = -1;
    std::vector<double> sent_bits_, real_bits_;
    Var<float> last_bits_;
    NoiseCache noise_cache_;  // the rollout's Gumbel draws, for its PPO replays
};

}  // namespace hn::rl
