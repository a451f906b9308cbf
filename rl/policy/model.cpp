#include "rl/policy/model.h"

#include "autograd/ops.h"
#include "io/metadata.h"

#include <stdexcept>

namespace hn::rl {

std::map<std::string, std::string> ModelConfig::to_metadata() const {
    std::map<std::string, std::string> m = {{"model", to_string(kind)},
            {"critic", rl::to_string(hetnet.critic)},
            {"encoder_hidden", std::to_string(hetnet.encoder_hidden)},
            {"layers", std::to_string(hetnet.layers)},
            {"heads", std::to_string(hetnet.heads)},
            {"head_dim", std::to_string(hetnet.head_dim)},
            {"state_out", std::to_string(hetnet.state_out)},
            {"comm_range", io::format_double(hetnet.comm_range)},
            {"comm", hetnet.comm ? "1" : "0"},
            {"commnet_hidden", std::to_string(commnet.hidden)},
            {"comm_coef", io::format_double(commnet.comm_coef)},
            {"message_bits", std::to_string(message_bits())},
            {"last_layer_bits", std::to_string(hetnet.last_layer_bits)},
            {"binarize", rl::to_string(hetnet.binarize)},
            {"gumbel_tau", io::format_double(hetnet.gumbel_tau)}};
    if (hetnet.bit_noise != 1.0) m["bit_noise"] = io::format_double(hetnet.bit_noise);  // written only when set
    if (hetnet.bit_decoder_hidden != 0) m["bit_decoder_hidden"] = std::to_string(hetnet.bit_decoder_hidden);  // the same
    if (hetnet.bit_stop_gradient) m["bit_stop_gradient"] = "1";  // the same
    return m;
}

void ModelConfig::set_messages(int bits, layers::Binarize method, double tau, double noise) {
    hetnet.message_bits = commnet.message_bits = bits;
    hetnet.binarize = commnet.binarize = method;
    hetnet.gumbel_tau = commnet.gumbel_tau = tau;
    hetnet.bit_noise = commnet.bit_noise = noise;
}

void ModelConfig::drop_bits() {
    set_messages(0, layers::Binarize::gumbel, hetnet.gumbel_tau);
    hetnet.last_layer_bits = -1;
    hetnet.bit_decoder_hidden = 0;
    hetnet.bit_stop_gradient = false;
}

std::string ModelConfig::message_kind() const {
    if (!binary()) return "real-valued (32-bit floats)";
    const int M = message_bits();
    const std::string method = " (" + std::string(rl::to_string(hetnet.binarize)) +
                               (hetnet.bit_noise != 1.0 ? ", noise " + io::format_double(hetnet.bit_noise) : "") +
                               (kind == ModelKind::hetnet && hetnet.bit_decoder_hidden > 0
                                    ? ", MLP decoder of " + std::to_string(hetnet.bit_decoder_hidden)
                                    : "") +
                               (kind == ModelKind::hetnet && hetnet.bit_stop_gradient ? ", gradient stopped" : "") +
                               ")";
    auto bits = [](int n) { return std::to_string(n) + (n == 1 ? " bit" : " bits"); };
    if (kind != ModelKind::hetnet || hetnet.last_layer_bits < 0 || hetnet.last_layer_bits == M) return bits(M) + method;
    const int last = hetnet.last_layer_bits;
    const std::string before = hetnet.layers > 2 ? "the first layers " : "the first layer ";
    return (M > 0 ? bits(M) : before + "real-valued") + ", the last layer " +
           (last > 0 ? (M > 0 ? std::to_string(last) : bits(last)) : std::string("real-valued")) + method;
}

ModelConfig ModelConfig::from_metadata(const std::map<std::string, std::string>& m) {
    ModelConfig c;
    c.kind = io::meta_enum(m, "model", kModelNames);
    c.hetnet.critic = io::meta_enum(m, "critic", kCriticNames);
    c.hetnet.encoder_hidden = int(io::meta_int(m, "encoder_hidden", 1, 4096));
    c.hetnet.layers = int(io::meta_int(m, "layers", 2, 3));
    c.hetnet.heads = int(io::meta_int(m, "heads", 1, 64));
    c.hetnet.head_dim = int(io::meta_int(m, "head_dim", 1, 1024));
    c.hetnet.state_out = int(io::meta_int(m, "state_out", 1, 1024));
    c.hetnet.comm_range = io::meta_double(m, "comm_range", -1e9, 1e9);
    c.hetnet.comm = io::meta_int(m, "comm", 0, 1, 1) == 1;  // written since the ablation; before it, always on
    c.commnet.hidden = int(io::meta_int(m, "commnet_hidden", 1, 4096));
    c.commnet.comm_coef = io::meta_double(m, "comm_coef", -1e6, 1e6);
    c.commnet.gated = c.kind == ModelKind::ic3net;
    // written since binary messages; a file without them holds a real-valued model
    const int bits = int(io::meta_int(m, "message_bits", 0, 64, 0));
    const layers::Binarize method = io::meta_enum(m, "binarize", kBinarizeNames, layers::Binarize::gumbel);
    const double tau = io::meta_double(m, "gumbel_tau", 1e-6, 1e6, 1.0);
    c.set_messages(bits, method, tau, io::meta_double(m, "bit_noise", 0.0, 1.0, 1.0));
    c.hetnet.last_layer_bits = int(io::meta_int(m, "last_layer_bits", -1, 64, -1));  // written since per-layer widths
    c.hetnet.bit_decoder_hidden = int(io::meta_int(m, "bit_decoder_hidden", 0, 4096, 0));  // written only when set
    c.hetnet.bit_stop_gradient = io::meta_int(m, "bit_stop_gradient", 0, 1, 0) == 1;  // the same
    return c;
}

// The one place a model kind becomes a policy.
std::unique_ptr<TeamPolicy> make_policy(ParamStore<float>& store, const env::Team& team, ModelConfig& cfg, Rng& rng) {
    switch (cfg.kind) {
        case ModelKind::hetnet: return std::make_unique<HetNetPolicy>(store, team, cfg.hetnet, rng);
        case ModelKind::commnet:
        case ModelKind::ic3net:
            cfg.commnet.gated = cfg.kind == ModelKind::ic3net;
            return std::make_unique<CommNetPolicy>(store, team, cfg.commnet, rng);
    }
    throw std::invalid_argument("model: unknown kind");
}

Model::Model(const env::Team& env, const ModelConfig& cfg, uint64_t seed) : env_(env), cfg_(cfg) {
    Rng rng(seed);
    policy_ = make_policy(params_, env, cfg_, rng);
}

std::string Model::name() const {
    const std::string name = policy_->name();
    if (!cfg_.binary()) return name;
    // "hetnet (per-class critic, 16 bits (gumbel))", "commnet (16 bits (gumbel))"
    return name.back() == ')' ? name.substr(0, name.size() - 1) + ", " + cfg_.message_kind() + ")"
                              : name + " (" + cfg_.message_kind() + ")";
}

rl::PolicyMemory Model::initial_memory(Tape<float>& tape, int batch) { return policy_->initial_memory(tape, batch); }

rl::PolicyOutput Model::forward(Tape<float>& tape, const env::VecEnv& env, rl::PolicyMemory& memory,
                                const rl::MessageNoise& noise) {
    return policy_->forward(tape, env, memory, noise);
}

const std::vector<double>& Model::sent_bits() const { return policy_->sent_bits(); }
const std::vector<double>& Model::real_bits() const { return policy_->real_bits(); }

void Model::restart(Tape<float>& tape, rl::PolicyMemory& memory, const std::vector<unsigned char>& restarted) const {
    const int B = int(restarted.size()), C = env_.n_classes();
    std::vector<Matf> keep;
    for (const auto& s : memory.lstm) keep.push_back(Matf::Ones(s.h.rows(), 1));
    for (int b = 0; b < B; ++b) {
        if (!restarted[size_t(b)]) continue;
        for (int c = 0; c < C; ++c)
            for (int j = 0; j < env_.count(c); ++j) {
                const auto [k, row] = policy_->memory_row(B, c, b, j);
                keep[size_t(k)](row, 0) = 0.0f;
                if (!memory.gates.empty()) memory.gates[size_t(row)] = 1.0f;
            }
    }
    // the masks go on the tape even when no world restarted (a product with ones is exact): the
    // tape then records the same op sequence every update, so each reused node finds a buffer of
    // its shape; an op inserted at varying steps would shift every later node onto a buffer of
    // another shape, and the update would spend a third of its time in malloc, free and page faults
    for (size_t k = 0; k < memory.lstm.size(); ++k) {
        if (memory.lstm[k].h.rows() == 0) continue;
        Var<float> m = tape.constant(keep[k]);
        memory.lstm[k] = {mul(memory.lstm[k].h, m), mul(memory.lstm[k].c, m)};
    }
}

rl::PolicyMemory carry_memory(Tape<float>& tape, const std::vector<Matf>& h, const std::vector<Matf>& c,
                                  const std::vector<float>& gates) {
    rl::PolicyMemory m;
    for (size_t i = 0; i < h.size(); ++i) m.lstm.push_back({tape.constant(h[i]), tape.constant(c[i])});
    m.gates = gates;
    return m;
}

void memory_values(const rl::PolicyMemory& m, std::vector<Matf>& h, std::vector<Matf>& c) {
    h.clear();
    c.clear();
    for (const auto& s : m.lstm) {
        h.push_back(s.h.value());
        c.push_back(s.c.value());
    }
}

}  // namespace hn::rl
