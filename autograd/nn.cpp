#include "autograd/nn.h"

#include <cmath>
#include <stdexcept>

namespace hn {

// ---------------------------------------------------------------- ParamStore
template <class T>
Parameter<T>& ParamStore<T>::add(const std::string& name, Mat<T> value) {
    if (name.empty()) throw std::invalid_argument("ParamStore::add: a parameter needs a name");
    if (find(name)) throw std::invalid_argument("ParamStore::add: the name '" + name + "' is already registered");
    params_.emplace_back(name, std::move(value));
    return params_.back();
}

template <class T>
const Parameter<T>* ParamStore<T>::find(const std::string& name) const {
    for (const Parameter<T>& p : params_)
        if (p.name == name) return &p;
    return nullptr;
}

template <class T>
Parameter<T>* ParamStore<T>::find(const std::string& name) {
    return const_cast<Parameter<T>*>(static_cast<const ParamStore<T>&>(*this).find(name));
}

template <class T>
void ParamStore<T>::zero_grad() {
    for (Parameter<T>& p : params_) p.grad.setZero(p.value.rows(), p.value.cols());
}

template <class T>
size_t ParamStore<T>::num_scalars() const {
    size_t n = 0;
    for (const Parameter<T>& p : params_) n += static_cast<size_t>(p.value.size());
    return n;
}

// ---------------------------------------------------------------- initialisers
template <class T>
Mat<T> uniform_init(Eigen::Index rows, Eigen::Index cols, double bound, Rng& rng) {
    Mat<T> m(rows, cols);
    for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = static_cast<T>(rng.uniform(-bound, bound));
    return m;
}

template <class T>
Mat<T> xavier_uniform(Eigen::Index fan_in, Eigen::Index fan_out, Rng& rng, double gain) {
    const double bound = gain * std::sqrt(6.0 / static_cast<double>(fan_in + fan_out));
    return uniform_init<T>(fan_in, fan_out, bound, rng);
}

template <class T>
Mat<T> xavier_normal(Eigen::Index rows, Eigen::Index cols, Eigen::Index fan_in, Eigen::Index fan_out, Rng& rng,
                     double gain) {
    const double std_dev = gain * std::sqrt(2.0 / static_cast<double>(fan_in + fan_out));
    Mat<T> m(rows, cols);
    for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = static_cast<T>(std_dev * rng.normal());
    return m;
}

// ---------------------------------------------------------------- Linear
template <class T>
Linear<T>::Linear(ParamStore<T>& store, const std::string& name, Eigen::Index in, Eigen::Index out, Rng& rng,
                  bool bias) {
    if (in <= 0 || out <= 0)
        throw std::invalid_argument("Linear '" + name + "': sizes must be positive, got in=" + std::to_string(in) +
                                    " out=" + std::to_string(out));
    W_ = &store.add(name + ".W", xavier_uniform<T>(in, out, rng));
    if (bias) b_ = &store.add(name + ".b", Mat<T>::Zero(1, out));
}

template <class T>
Parameter<T>& Linear<T>::bias() const {
    if (!b_) throw std::logic_error("Linear '" + W_->name + "': built without a bias");
    return *b_;
}

template <class T>
Var<T> Linear<T>::forward(Tape<T>& tape, const Var<T>& x) const {
    if (x.cols() != W_->value.rows())
        throw ShapeError("Linear '" + W_->name + "': input " + shape_str(x.value()) + " but the layer takes " +
                         std::to_string(W_->value.rows()) + " features");
    if (!b_) return matmul(x, tape.param(*W_));
    return affine(x, tape.param(*W_), tape.param(*b_));
}

template <class T>
Var<T> Linear<T>::forward_sparse(Tape<T>& tape, const Var<T>& x) const {
    if (x.cols() != W_->value.rows())
        throw ShapeError("Linear '" + W_->name + "': input " + shape_str(x.value()) + " but the layer takes " +
                         std::to_string(W_->value.rows()) + " features");
    if (!b_)  // sparse_affine with a zero bias (a (1, out) constant): the cost stays in x's non-zeros
        return sparse_affine(x, tape.param(*W_), tape.constant(Mat<T>::Zero(1, W_->value.cols())));
    return sparse_affine(x, tape.param(*W_), tape.param(*b_));
}

// ---------------------------------------------------------------- LayerNorm, Embedding
template <class T>
LayerNorm<T>::LayerNorm(ParamStore<T>& store, const std::string& name, Eigen::Index features, double eps)
    : eps_(static_cast<T>(eps)) {
    if (features <= 0) throw std::invalid_argument("LayerNorm '" + name + "': features must be positive");
    if (!(eps > 0)) throw std::invalid_argument("LayerNorm '" + name + "': eps must be positive");
    gamma_ = &store.add(name + ".gamma", Mat<T>::Ones(1, features));
    beta_ = &store.add(name + ".beta", Mat<T>::Zero(1, features));
}

template <class T>
Var<T> LayerNorm<T>::forward(Tape<T>& tape, const Var<T>& x) const {
    if (x.cols() != gamma_->value.cols())
        throw ShapeError("LayerNorm '" + gamma_->name + "': input " + shape_str(x.value()) + " but the layer has " +
                         std::to_string(gamma_->value.cols()) + " features");
    return add(mul(layer_norm_rows(x, eps_), tape.param(*gamma_)), tape.param(*beta_));
}

template <class T>
Embedding<T>::Embedding(ParamStore<T>& store, const std::string& name, Eigen::Index num, Eigen::Index dim, Rng& rng) {
    if (num <= 0 || dim <= 0)
        throw std::invalid_argument("Embedding '" + name + "': sizes must be positive, got num=" + std::to_string(num) +
                                    " dim=" + std::to_string(dim));
    Mat<T> w(num, dim);
    for (Eigen::Index i = 0; i < w.size(); ++i) w.data()[i] = static_cast<T>(rng.normal());
    table_ = &store.add(name + ".table", std::move(w));
}

template <class T>
Var<T> Embedding<T>::forward(Tape<T>& tape, const std::vector<int>& ids) const {
    return gather_rows(tape.param(*table_), ids);  // its backward adds into the looked-up rows only
}

// ---------------------------------------------------------------- LSTMCell
template <class T>
LSTMCell<T>::LSTMCell(ParamStore<T>& store, const std::string& name, Eigen::Index in, Eigen::Index hidden,
                      Rng& rng) {
    if (in <= 0 || hidden <= 0)
        throw std::invalid_argument("LSTMCell '" + name + "': sizes must be positive, got in=" +
                                    std::to_string(in) + " hidden=" + std::to_string(hidden));
    const double bound = 1.0 / std::sqrt(static_cast<double>(hidden));
    Wx_ = &store.add(name + ".Wx", uniform_init<T>(in, 4 * hidden, bound, rng));
    Wh_ = &store.add(name + ".Wh", uniform_init<T>(hidden, 4 * hidden, bound, rng));
    b_ = &store.add(name + ".b", uniform_init<T>(1, 4 * hidden, bound, rng));
}

template <class T>
LSTMState<T> LSTMCell<T>::zero_state(Tape<T>& tape, Eigen::Index batch) const {
    const Eigen::Index H = hidden();
    return {tape.constant(Mat<T>::Zero(batch, H)), tape.constant(Mat<T>::Zero(batch, H))};
}

template <class T>
LSTMState<T> LSTMCell<T>::forward(Tape<T>& tape, const Var<T>& x, const LSTMState<T>& s) const {
    const Eigen::Index H = hidden();
    if (x.cols() != in_features() || s.h.cols() != H || s.c.cols() != H || s.h.rows() != x.rows() ||
        s.c.rows() != x.rows())
        throw ShapeError("LSTMCell '" + Wx_->name + "': input " + shape_str(x.value()) + ", h " +
                         shape_str(s.h.value()) + ", c " + shape_str(s.c.value()) + "; expected (N, " +
                         std::to_string(in_features()) + ") and (N, " + std::to_string(H) + ")");
    Var<T> gates = affine_sum<T>({x, s.h}, {tape.param(*Wx_), tape.param(*Wh_)}, tape.param(*b_));
    Var<T> c = lstm_c(gates, s.c);  // sigmoid(f) * c + sigmoid(i) * tanh(g), fused
    return {lstm_h(gates, c), c};   // sigmoid(o) * tanh(c)
}

template class ParamStore<float>;
template class ParamStore<double>;
template class Linear<float>;
template class Linear<double>;
template class LSTMCell<float>;
template class LSTMCell<double>;
template class LayerNorm<float>;
template class LayerNorm<double>;
template class Embedding<float>;
template class Embedding<double>;
template Mat<float> uniform_init<float>(Eigen::Index, Eigen::Index, double, Rng&);
template Mat<double> uniform_init<double>(Eigen::Index, Eigen::Index, double, Rng&);
template Mat<float> xavier_uniform<float>(Eigen::Index, Eigen::Index, Rng&, double);
template Mat<double> xavier_uniform<double>(Eigen::Index, Eigen::Index, Rng&, double);
template Mat<float> xavier_normal<float>(Eigen::Index, Eigen::Index, Eigen::Index, Eigen::Index, Rng&, double);
template Mat<double> xavier_normal<double>(Eigen::Index, Eigen::Index, Eigen::Index, Eigen::Index, Rng&, double);

}  // namespace hn
