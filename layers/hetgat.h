// layers/hetgat.h — the heterogeneous graph attention layer (paper eqs. 5-8).
//
// For any schema. Per node type t a self transform W_t; per edge type r
// (s -> t) a transform W_r and attention vectors a_src^r, a_dst^r. With K
// heads of width F_t, for destination j of type t and head k:
//
//   z_j   = W_t h_j + sum_{r into t} sum_{u in N_r(j)} alpha^r_ju W_r h_u
//   alpha^r_ju = softmax over u in N_r(j) of LeakyReLU_0.2(a_dst^r . (W_t h_j) + a_src^r . (W_r h_u))
//   h'_j  = act(concat_k z_j^k)         (merge = concat: (N_t, K*F_t))
//         = act(mean_k z_j^k)           (merge = mean:   (N_t, F_t))
//
// The softmax runs per relation and per head over that relation's incoming
// edges only; a node without incoming edges of a relation gets nothing from
// it. Everything per relation is a loop over the schema built from the
// graph store's ops (gat_attention, u_mul_e_sum): no relation is
// special. W_t and W_r are Linear (with bias); attention vectors are
// xavier-normal with ReLU gain. On a block, W_r runs only on the source rows
// relation r uses (graph::used_rows: HeteroGraph::used_sources, when they are
// under 3/4 of the type's sources). A node type with in_dim 0 has no features:
// it takes no part as a source, and it cannot be a destination.
//
// Binary messages (cfg.binary.bits = M > 0, on the relations in
// cfg.binary.relations; the others stay real-valued): each sender type s
// encodes its rows once per layer, e_u = enc_s(h_u) (Linear in_s -> M), and
// sends M bits b_u = binarize(e_u) to all its neighbours on those relations:
//   gumbel  a hard two-class Gumbel-Softmax sample per scalar, the two logits
//           from one Linear(1 -> 2) shared by every bit and sender type of the
//           layer: P(b = 1) = sigmoid((w1 - w0) e + (b1 - b0)); the backward is
//           the soft sample's gradient (gumbel_bits in autograd/ops.h);
//   ste     b = [e > 0], the gradient passed straight through (ste_bits);
//   relaxed the gumbel bits at evaluation; in training (forward's `training`) the
//           soft sample sigmoid((logit + noise) / tau) itself is sent, so the
//           gradient is exact and the logistic noise pushes the logits apart
//           until the hard bits lose little (as DIAL's discretise/regularise unit).
// Each receiver type t decodes what arrives, m_u = dec_t(b_u) (Linear M ->
// K*F_t, shared by its sender types; with binary.decoder_hidden = D > 0 an MLP,
// Linear M -> D, ReLU, Linear D -> K*F_t), and m_u takes the place of W_r h_u in
// the attention and the sum above. The Gumbel noise comes from the caller
// (BitNoise); without it the bits are deterministic: 1 iff P(b = 1) > 1/2.
// binary.detach_input: e_u = enc_s(detach(h_u)), so that no gradient estimated
// through the bits reaches the layers before (the encoders still learn).
#pragma once

#include "autograd/nn.h"
#include "graph/hetero_graph.h"
#include "graph/node_data.h"

#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace hn::layers {

enum class Activation { none, relu, elu, leaky_relu, tanh };
enum class HeadMerge { concat, mean };

template <class T>
Var<T> activate(Activation a, const Var<T>& x);

enum class Binarize { gumbel, ste, relaxed };

struct BinaryMessages {
    int bits = 0;                          // M per sender and layer; 0 = real-valued messages
    Binarize method = Binarize::gumbel;
    double tau = 1.0;                      // Gumbel-Softmax temperature (> 0)
    std::vector<int> relations;            // the edge types that carry bits (the rest stay real)
    int decoder_hidden = 0;                // > 0: each decoder an MLP with this hidden width (0: Linear)
    bool detach_input = false;             // the encoders read their input detached: the bits' estimated
                                           // gradient trains the encoder and the Gumbel unit, and stops there
};

// The Gumbel noise of one forward: fill(t, L) writes L, (N_t, M), for sender type t, with
// standard logistic draws (hashed_logistic in autograd/random.h: replayable by key).
template <class T>
using BitNoise = std::function<void(int node_type, Mat<T>& noise)>;

// The binarization of e (N, M) into bits: ste, or gumbel with `gumbel` the Linear(1 -> 2) of
// the two logits and `noise` (N, M) their Gumbel difference (zeros: the deterministic bit).
// relaxed: the soft sample in a training forward (`training`), the hard bits otherwise.
// Shared by HetGAT and by the baselines' quantized broadcast (rl/policy/commnet.h).
template <class T>
Var<T> binarize(Tape<T>& tape, const Var<T>& e, Binarize method, double tau, const Linear<T>& gumbel, const Mat<T>& noise,
                bool training = false);

struct HetGATConfig {
    std::vector<int> in_dim;    // per node type: input width (0 = the type has no features)
    std::vector<int> out_dim;   // per node type: F_t, the width of one head
    int heads = 4;              // K
    HeadMerge merge = HeadMerge::concat;
    Activation activation = Activation::relu;
    double negative_slope = 0.2;  // of the LeakyReLU on attention scores
    BinaryMessages binary;        // bits on some relations (bits = 0: none)
};

template <class T>
class HetGATLayer {
public:
    HetGATLayer() = default;
    // Built for the schema the graphs will share: the layer holds it, and a
    // graph on the same schema object is recognised by one pointer compare.
    HetGATLayer(ParamStore<T>& store, const std::string& name, std::shared_ptr<const graph::Schema> schema,
                const HetGATConfig& cfg, Rng& rng);
    // The same for a schema held elsewhere: the layer keeps a copy, and checks
    // each graph's schema against it by names.
    HetGATLayer(ParamStore<T>& store, const std::string& name, const graph::Schema& schema, const HetGATConfig& cfg,
                Rng& rng);

    // h[t]: (N_t, in_dim[t]) per node type t (ignored for in_dim 0), rows
    // checked against the graph's node counts. Returns one tensor per node
    // type, (D_t, K*F_t) or (D_t, F_t), D_t = g.num_dst_nodes(t) (N_t but on a
    // block: only the destinations' rows are computed); invalid Vars for types
    // with in_dim 0.
    // With binary messages: `noise` gives the Gumbel draws (null: deterministic bits), and
    // `sent`, when given, receives per node type the (N_t, M) bits its rows transmitted (an
    // invalid Var for a type that sends none): exactly what the receivers' decoders read.
    // `training`: a training forward (a Binarize::relaxed layer then sends its soft samples).
    // `entropy`, when given (gumbel or relaxed bits), receives the (1,1) summed entropy of the
    // bits it sampled (bit_entropy in autograd/ops.h), over every sending row and bit.
    std::vector<Var<T>> forward(Tape<T>& tape, const graph::HeteroGraph& g, const std::vector<Var<T>>& h,
                                const BitNoise<T>* noise = nullptr, std::vector<Var<T>>* sent = nullptr,
                                bool training = false, Var<T>* entropy = nullptr) const;
    // The same with the inputs and outputs named by node type (graph/node_data.h).
    graph::NodeData<T> forward(Tape<T>& tape, const graph::HeteroGraph& g, const graph::NodeData<T>& h) const;

    // The width of type t's output row.
    int out_width(int t) const;
    // What each node sends over `relations` in one forward on g, in bits, per node type (one
    // entry per node): on binary relations M bits once, whatever its number of them, if it has
    // an edge on one; on a real-valued relation r (s -> t) with an edge of it, its projection
    // W_r h_u of K*F_t floats, 32 bits each. as_real: the count of the same layer without bits.
    std::vector<std::vector<double>> sent_bits(const graph::HeteroGraph& g, const std::vector<int>& relations,
                                               bool as_real = false) const;
    const HetGATConfig& config() const { return cfg_; }

private:
    struct Rel {
        int r = -1;
        Linear<T> W;              // (in_src) -> (K*F_dst); unused on a binary relation
        bool binary = false;      // carries bits: the decoder of its destination type replaces W
        Parameter<T>* a_src = nullptr;  // (1, K*F_dst)
        Parameter<T>* a_dst = nullptr;  // (1, K*F_dst)
    };
    HetGATConfig cfg_;
    std::string name_;
    std::shared_ptr<const graph::Schema> schema_;  // a copy of the one it was built for
    std::vector<Linear<T>> self_;           // per node type (unused for in_dim 0)
    std::vector<std::vector<Rel>> into_;    // per destination type: its relations
    std::vector<Linear<T>> encoder_;        // per sender type with a binary relation: in -> M
    std::vector<Linear<T>> decoder_;        // per receiver type with a binary relation: M (or D) -> K*F
    std::vector<Linear<T>> decoder_hidden_; // the same, decoder_hidden D > 0: M -> D, before a ReLU
    Linear<T> gumbel_;                      // 1 -> 2, shared (Binarize::gumbel, relaxed)
    std::vector<unsigned char> binary_rel_; // per edge type
    std::vector<unsigned char> sends_;      // per node type: sends bits (empty: no binary relation)

    // Receiver type t's decoder on the bits it reads: (rows, M) -> (rows, K*F_t).
    Var<T> decode(Tape<T>& tape, int t, const Var<T>& bits) const;
};

extern template class HetGATLayer<float>;
extern template class HetGATLayer<double>;

}  // namespace hn::layers
