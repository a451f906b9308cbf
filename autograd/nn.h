// autograd/nn.h — the parameter registry and the two dense modules.
//
//   ParamStore  owns every Parameter of a model under a unique dotted name
//               ("actor.P.fc.W"); addresses are stable, so modules keep pointers.
//   Linear      y = x W + b           x (N, in), W (in, out), b (1, out); xavier-uniform W, zero b
//               (or y = x W, built with bias = false)
//   LayerNorm   y = layer_norm_rows(x) * gamma + beta    gamma (1, F) ones, beta (1, F) zeros
//   Embedding   y = table[ids]        table (num, dim) ~ N(0, 1), as PyTorch; the backward
//               adds only the looked-up rows into the table's gradient
//   LSTMCell    one step, gates i f g o (PyTorch's order and equations):
//                 [i f g o] = x Wx + h Wh + b    x (N, in), h (N, H), Wx (in, 4H), Wh (H, 4H), b (1, 4H)
//                 c' = sigmoid(f) * c + sigmoid(i) * tanh(g);   h' = sigmoid(o) * tanh(c')
//               init U(-1/sqrt(H), 1/sqrt(H)) for all weights, as PyTorch does.
//
// Modules hold no activations: forward() records ops on the tape it is given.
#pragma once

#include "autograd/ops.h"
#include "autograd/random.h"

#include <deque>
#include <string>

namespace hn {

template <class T>
class ParamStore {
public:
    ParamStore() = default;
    ParamStore(const ParamStore&) = delete;  // modules point into it
    ParamStore& operator=(const ParamStore&) = delete;

    // Registers a new parameter; throws if the name is taken.
    Parameter<T>& add(const std::string& name, Mat<T> value);
    // nullptr when absent.
    Parameter<T>* find(const std::string& name);
    const Parameter<T>* find(const std::string& name) const;
    void zero_grad();
    size_t size() const { return params_.size(); }
    size_t num_scalars() const;

    Parameter<T>& operator[](size_t i) { return params_[i]; }
    const Parameter<T>& operator[](size_t i) const { return params_[i]; }
    auto begin() { return params_.begin(); }
    auto end() { return params_.end(); }
    auto begin() const { return params_.begin(); }
    auto end() const { return params_.end(); }

private:
    std::deque<Parameter<T>> params_;  // registration order = save order
};

// Initialisers (deterministic for a given Rng state).
template <class T> Mat<T> xavier_uniform(Eigen::Index fan_in, Eigen::Index fan_out, Rng& rng, double gain = 1.0);
template <class T> Mat<T> xavier_normal(Eigen::Index rows, Eigen::Index cols, Eigen::Index fan_in,
                                        Eigen::Index fan_out, Rng& rng, double gain = 1.0);
template <class T> Mat<T> uniform_init(Eigen::Index rows, Eigen::Index cols, double bound, Rng& rng);

template <class T>
class Linear {
public:
    Linear() = default;
    Linear(ParamStore<T>& store, const std::string& name, Eigen::Index in, Eigen::Index out, Rng& rng,
           bool bias = true);
    Var<T> forward(Tape<T>& tape, const Var<T>& x) const;  // (N, in) -> (N, out)
    // The same for an x that is mostly zeros (one-hot observations); see sparse_affine.
    Var<T> forward_sparse(Tape<T>& tape, const Var<T>& x) const;
    Eigen::Index in_features() const { return W_->value.rows(); }
    Eigen::Index out_features() const { return W_->value.cols(); }
    Parameter<T>& weight() const { return *W_; }
    bool has_bias() const { return b_ != nullptr; }
    Parameter<T>& bias() const;  // throws for a layer built without one

private:
    Parameter<T>* W_ = nullptr;  // (in, out)
    Parameter<T>* b_ = nullptr;  // (1, out), or none
};

template <class T>
class LayerNorm {
public:
    LayerNorm() = default;
    LayerNorm(ParamStore<T>& store, const std::string& name, Eigen::Index features, double eps = 1e-5);
    Var<T> forward(Tape<T>& tape, const Var<T>& x) const;  // (N, F) -> (N, F)

private:
    Parameter<T>* gamma_ = nullptr;  // (1, F)
    Parameter<T>* beta_ = nullptr;   // (1, F)
    T eps_ = T(1e-5);
};

template <class T>
class Embedding {
public:
    Embedding() = default;
    Embedding(ParamStore<T>& store, const std::string& name, Eigen::Index num, Eigen::Index dim, Rng& rng);
    // ids in [0, num) -> (ids.size(), dim); an id outside is refused naming it.
    Var<T> forward(Tape<T>& tape, const std::vector<int>& ids) const;
    Parameter<T>& table() const { return *table_; }

private:
    Parameter<T>* table_ = nullptr;  // (num, dim)
};

template <class T>
struct LSTMState {
    Var<T> h;  // (N, H)
    Var<T> c;  // (N, H)
};

template <class T>
class LSTMCell {
public:
    LSTMCell() = default;
    LSTMCell(ParamStore<T>& store, const std::string& name, Eigen::Index in, Eigen::Index hidden, Rng& rng);
    LSTMState<T> forward(Tape<T>& tape, const Var<T>& x, const LSTMState<T>& state) const;
    // A zero state of `batch` rows, as constants on `tape`.
    LSTMState<T> zero_state(Tape<T>& tape, Eigen::Index batch) const;
    Eigen::Index hidden() const { return Wh_->value.rows(); }
    Eigen::Index in_features() const { return Wx_->value.rows(); }

private:
    Parameter<T>* Wx_ = nullptr;  // (in, 4H)
    Parameter<T>* Wh_ = nullptr;  // (H, 4H)
    Parameter<T>* b_ = nullptr;   // (1, 4H)
};

extern template class ParamStore<float>;
extern template class ParamStore<double>;
extern template class Linear<float>;
extern template class Linear<double>;
extern template class LSTMCell<float>;
extern template class LSTMCell<double>;
extern template class LayerNorm<float>;
extern template class LayerNorm<double>;
extern template class Embedding<float>;
extern template class Embedding<double>;

}  // namespace hn
