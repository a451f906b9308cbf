// rl/policy/hetnet.h — the HetNet policy and its critics (paper section 5).
//
// Per class c (P, A, ...): encoder Linear -> ReLU -> LSTMCell on the class's
// observation rows. A simpler equivalent of the published code's two streams
// for P (position channels and class channels, each Linear -> ReLU ->
// LSTMCell, concatenated): one stream over the whole observation row; for the
// blind A class the two are the same thing (its class channels are constant).
// The State Summary Node S (one per team, or one per class with the
// per-class critic) gets the team's descriptors [agents of each class..., the world's size
// (Game::size: the grid side), t / max_steps] ([n_P, n_A, dim, t / max_steps] in PP and PCP)
// and receives only agent -> S edges, so dropping it changes no action.
// Then `layers` HetGAT layers: hidden ones K heads x head_dim concatenated
// with ReLU; the last one averages K heads into each class's action count
// (S: state_out features), no activation. Policies: log_softmax per class.
//
// Critics (values, one Var per entry of `values`):
//   centralized  Linear(relu(h_S))                 -> 1 entry, (B, 1)
//   per-class    Linear_c(relu(h_S_c))             -> C entries, (B, 1) each
//   per-agent    Linear_c([out_i, h_S of i's team]) -> C entries, (B*n_c, 1) each
// Rows follow env::VecEnv: class c's agent j of team b is row b*n_c + j.
//
// Binary messages (message_bits = M > 0): on the agent-to-agent relations
// only, every HetGAT layer's senders transmit M bits (layers/hetgat.h); the
// edges into S, the critic's node, stay real-valued (S is not a channel).
// last_layer_bits >= 0 gives the last layer its own width (0: real-valued
// there), e.g. 16 bits of what each agent perceives and 8 of what it prefers.
#pragma once

#include "env/vec_env.h"
#include "io/enum_names.h"
#include "layers/hetgat.h"
#include "rl/policy/policy.h"
#include "rl/policy/team_graph.h"

#include <memory>
#include <string>
#include <vector>

namespace hn::rl {

enum class CriticKind { centralized, per_class, per_agent };
inline constexpr io::EnumNames<CriticKind, 3> kCriticNames{
    "critic", {{{CriticKind::centralized, "centralized"}, {CriticKind::per_class, "per-class"}, {CriticKind::per_agent, "per-agent"}}}};
static_assert(kCriticNames.size() == size_t(CriticKind::per_agent) + 1, "every critic has a name");
inline const char* to_string(CriticKind c) { return kCriticNames.name(c); }

struct HetNetConfig {
    int encoder_hidden = 64;  // encoder Linear width = LSTMCell hidden size, per class
    int layers = 2;           // HetGAT layers: 2 (the published code) or 3 (the paper's text)
    int heads = 4;
    int head_dim = 16;
    int state_out = 8;        // S's width after the last layer (the critic's input)
    CriticKind critic = CriticKind::per_class;
    double comm_range = -1;   // < 0: fully connected teams; else edges between agents within this distance
    bool comm = true;         // false: no agent-to-agent edges (the ablation: each agent hears only
                              // itself; S still hears every agent, for the critic)
    int message_bits = 0;     // M bits per sender and layer on agent-to-agent edges; 0 = real-valued
    int last_layer_bits = -1; // the last HetGAT layer's M when >= 0 (0: real-valued there); -1: message_bits
    layers::Binarize binarize = layers::Binarize::gumbel;
    double gumbel_tau = 1.0;
    double bit_noise = 1.0;   // Gumbel-Softmax bits: the scale of their logistic noise wherever they are
                              // sampled (1: the published sample; 0: bit = 1 iff P(bit = 1) > 1/2)
    int bit_decoder_hidden = 0; // > 0: each receiver decodes bits through an MLP of this hidden width
                                // (Linear, ReLU, Linear); 0: one Linear (the published decoder)
    bool bit_stop_gradient = false; // the bits of every layer after the first send no estimated gradient
                                    // into the layer before (their encoders still learn)

    // The bits layer l's senders transmit (0: real-valued messages on that layer).
    int layer_bits(int l) const { return l + 1 == layers && last_layer_bits >= 0 ? last_layer_bits : message_bits; }
    // Some layer from `from` on sends bits.
    bool binary(int from = 0) const {
        for (int l = from; l < layers; ++l)
            if (layer_bits(l) > 0) return true;
        return false;
    }
};

inline constexpr io::EnumNames<layers::Binarize, 3> kBinarizeNames{
    "binarize",
    {{{layers::Binarize::gumbel, "gumbel"}, {layers::Binarize::ste, "ste"}, {layers::Binarize::relaxed, "relaxed"}}}};
static_assert(kBinarizeNames.size() == size_t(layers::Binarize::relaxed) + 1, "every binarization has a name");
inline const char* to_string(layers::Binarize b) { return kBinarizeNames.name(b); }

class HetNetPolicy : public TeamPolicy {
public:
    HetNetPolicy(ParamStore<float>& store, const env::Team& env, const HetNetConfig& cfg, Rng& rng);

    // Also starts a new rollout: graphs kept for earlier steps' backward are released.
    PolicyMemory initial_memory(Tape<float>& tape, int batch) override;
    // One step for every team of `env`; `memory` is read and replaced by the new state.
    // with_state_node = false drops S (and its edges) from the graph: the actions must not change.
    PolicyOutput forward(Tape<float>& tape, const env::VecEnv& env, PolicyMemory& memory, bool with_state_node,
                         const MessageNoise& noise = {});
    PolicyOutput forward(Tape<float>& tape, const env::VecEnv& env, PolicyMemory& memory,
                         const MessageNoise& noise = {}) override {
        return forward(tape, env, memory, true, noise);
    }
    // What the agents of each team sent to each other in the last forward, in bits (all
    // layers; 0 without communication), and what the same model without bits would send.
    const std::vector<double>& sent_bits() const override { return sent_bits_; }
    const std::vector<double>& real_bits() const override { return real_bits_; }
    // One LSTM state per class, team-major rows.
    std::pair<int, int> memory_row(int, int c, int b, int j) const override { return {c, b * env_.count(c) + j}; }
    // The critic's rows (the table above).
    std::pair<int, int> value_of(int b, int c, int j) const override;
    ValueTarget value_target() const override;
    std::string name() const override;
    std::vector<std::pair<std::string, int>> observation_inputs() const override;  // the encoders' W
    // The bits each class's rows transmitted in the last forward, per layer (binary models:
    // (B*n_c, M) of exact 0s and 1s, an empty Var on a real-valued layer; no layers for a
    // real-valued model), for tests and inspection.
    const std::vector<std::vector<Var<float>>>& last_bits() const { return last_bits_; }

    const HetNetConfig& config() const { return cfg_; }
    const env::Team& team() const { return env_; }
    const graph::Schema& schema() const { return *schema_; }

private:
    const graph::HeteroGraph& graph_for(const env::VecEnv& env, bool with_state_node);
    env::Team env_;
    HetNetConfig cfg_;
    rl::TeamLayout layout_;
    std::shared_ptr<graph::Schema> schema_;
    std::vector<Linear<float>> encoder_;   // per class
    std::vector<LSTMCell<float>> lstm_;    // per class
    std::vector<layers::HetGATLayer<float>> gat_;
    std::vector<Linear<float>> critic_;    // 1 (centralized) or one per class
    // The communication graph, rebuilt when the batch changes, or every step with a range
    // (the ops on the tape keep the graphs they ran on alive themselves).
    graph::HeteroGraph graph_, graph_no_state_;
    int graph_batch_ = -1;
    Matf state_input_;  // (S nodes, 4)
    std::vector<int> channels_;  // the agent-to-agent edge types (where bits are sent)
    std::vector<double> sent_bits_, real_bits_;  // per team, for the graph in graph_
    std::vector<std::vector<Var<float>>> last_bits_;
    NoiseCache noise_cache_;  // the rollout's Gumbel draws, for its PPO replays
};

}  // namespace hn::rl
