// rl/policy/model.h — one trainable team policy: HetNet (any critic), CommNet or
// IC3Net, with its parameters, behind one interface for training and
// evaluation; plus how its values map onto the agents (the baseline of each
// agent and the return each value regresses to).
#pragma once

#include "rl/policy/commnet.h"
#include "rl/policy/hetnet.h"

#include <map>
#include <memory>
#include <string>

namespace hn::rl {

enum class ModelKind { hetnet, commnet, ic3net };
inline constexpr io::EnumNames<ModelKind, 3> kModelNames{
    "model", {{{ModelKind::hetnet, "hetnet"}, {ModelKind::commnet, "commnet"}, {ModelKind::ic3net, "ic3net"}}}};
static_assert(kModelNames.size() == size_t(ModelKind::ic3net) + 1, "every model has a name");
inline const char* to_string(ModelKind k) { return kModelNames.name(k); }

struct ModelConfig {
    ModelKind kind = ModelKind::hetnet;
    rl::HetNetConfig hetnet;
    rl::CommNetConfig commnet;
    // The messages, for every model kind (HetNet's and the baselines' fields alike).
    void set_messages(int bits, layers::Binarize method, double tau, double noise = 1.0);
    // Real-valued messages on every layer, none of the bits' options left (the temperature
    // kept): the model a run trains before its bits are switched on.
    void drop_bits();
    int message_bits() const { return kind == ModelKind::hetnet ? hetnet.message_bits : commnet.message_bits; }
    // Some messages are bits (HetNet: on some layer).
    bool binary() const { return kind == ModelKind::hetnet ? hetnet.binary() : commnet.message_bits > 0; }
    // Some messages are Gumbel-Softmax bits (sampled, with a probability), not straight-through ones.
    bool gumbel_bits() const {
        return binary() && (kind == ModelKind::hetnet ? hetnet.binarize : commnet.binarize) != layers::Binarize::ste;
    }
    // "real-valued (32-bit floats)", "16 bits (gumbel)", "16 bits, the last layer 8 (gumbel)", ...
    std::string message_kind() const;
    // Every setting as strings (stored in checkpoints) and back.
    std::map<std::string, std::string> to_metadata() const;
    static ModelConfig from_metadata(const std::map<std::string, std::string>& m);
};

class Model {
public:
    Model(const env::Team& env, const ModelConfig& cfg, uint64_t seed);

    rl::PolicyMemory initial_memory(Tape<float>& tape, int batch);
    rl::PolicyOutput forward(Tape<float>& tape, const env::VecEnv& env, rl::PolicyMemory& memory,
                             const rl::MessageNoise& noise = {});
    // Per team, the bits its agents sent each other in the last forward, and what the same
    // model with real-valued messages would have sent (rl/hetnet.h, rl/commnet.h).
    const std::vector<double>& sent_bits() const;
    const std::vector<double>& real_bits() const;
    // Zeroes the recurrent state (and opens IC3Net's gates) of every team b
    // with restarted[b] != 0: its world began a new episode.
    void restart(Tape<float>& tape, rl::PolicyMemory& memory, const std::vector<unsigned char>& restarted) const;

    // For agent j of class c in team b: which entry of PolicyOutput::values
    // and which row of it is its baseline.
    std::pair<int, int> value_of(int b, int cls, int j) const { return policy_->value_of(b, cls, j); }
    ValueTarget value_target() const { return policy_->value_target(); }
    bool gated() const { return policy_->gated(); }
    // The policy itself (rl/hetnet.h, rl/commnet.h: HetNetPolicy, CommNetPolicy).
    TeamPolicy& policy() { return *policy_; }
    const TeamPolicy& policy() const { return *policy_; }

    ParamStore<float>& params() { return params_; }
    const ParamStore<float>& params() const { return params_; }
    const ModelConfig& config() const { return cfg_; }
    const env::Team& team() const { return env_; }
    std::string name() const;  // "hetnet (per-class critic)", "commnet", ...

private:
    env::Team env_;
    ModelConfig cfg_;
    ParamStore<float> params_;
    std::unique_ptr<TeamPolicy> policy_;
};

// Copies memory's values onto `tape` as constants (after tape.clear()):
// carries the recurrent state across steps without keeping their graph.
rl::PolicyMemory carry_memory(Tape<float>& tape, const std::vector<Matf>& h, const std::vector<Matf>& c,
                                  const std::vector<float>& gates);
void memory_values(const rl::PolicyMemory& m, std::vector<Matf>& h, std::vector<Matf>& c);

}  // namespace hn::rl
