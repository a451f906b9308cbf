#include "autograd/optim.h"

#include <cmath>
#include <stdexcept>

namespace hn {
namespace {

// Sizes the per-parameter state on first use; refuses a store that changed.
template <class T>
void ensure_state(std::vector<Mat<T>>& state, const ParamStore<T>& params, const char* who) {
    if (state.empty()) {
        for (const Parameter<T>& p : params) state.push_back(Mat<T>::Zero(p.value.rows(), p.value.cols()));
        return;
    }
    if (state.size() != params.size())
        throw std::invalid_argument(std::string(who) + ": optimizer state has " + std::to_string(state.size()) +
                                    " buffers but the model has " + std::to_string(params.size()) + " parameters");
    for (size_t i = 0; i < state.size(); ++i)
        if (state[i].rows() != params[i].value.rows() || state[i].cols() != params[i].value.cols())
            throw ShapeError(std::string(who) + ": state for '" + params[i].name + "' is " + shape_str(state[i]) +
                             " but the parameter is " + shape_str(params[i].value));
}

}  // namespace

template <class T>
void Adam<T>::step(ParamStore<T>& params) {
    ensure_state(m, params, "Adam");
    ensure_state(v, params, "Adam");
    ++t;
    const double bc1 = 1.0 - std::pow(beta1, static_cast<double>(t));
    const double bc2 = 1.0 - std::pow(beta2, static_cast<double>(t));
    const T step_size = static_cast<T>(lr / bc1);
    const T inv_sqrt_bc2 = static_cast<T>(1.0 / std::sqrt(bc2));
    const T b1 = static_cast<T>(beta1), b2 = static_cast<T>(beta2), e = static_cast<T>(eps);
    for (size_t i = 0; i < params.size(); ++i) {
        Parameter<T>& p = params[i];
        auto g = p.grad.array();
        if (weight_decay != 0) p.value *= static_cast<T>(1.0 - lr * weight_decay);
        m[i].array() = b1 * m[i].array() + (T(1) - b1) * g;
        v[i].array() = b2 * v[i].array() + (T(1) - b2) * g.square();
        p.value.array() -= step_size * m[i].array() / (v[i].array().sqrt() * inv_sqrt_bc2 + e);
    }
}

template <class T>
void RMSprop<T>::step(ParamStore<T>& params) {
    ensure_state(v, params, "RMSprop");
    const T a = static_cast<T>(alpha), e = static_cast<T>(eps), l = static_cast<T>(lr);
    for (size_t i = 0; i < params.size(); ++i) {
        Parameter<T>& p = params[i];
        auto g = p.grad.array();
        v[i].array() = a * v[i].array() + (T(1) - a) * g.square();
        p.value.array() -= l * g / (v[i].array().sqrt() + e);
    }
}

template <class T>
double clip_grad_norm(ParamStore<T>& params, double max_norm) {
    double sq = 0.0;
    for (const Parameter<T>& p : params) sq += static_cast<double>(p.grad.squaredNorm());
    const double norm = std::sqrt(sq);
    if (!std::isfinite(norm)) return norm;
    const double coef = max_norm / (norm + 1e-6);
    if (coef < 1.0)
        for (Parameter<T>& p : params) p.grad *= static_cast<T>(coef);
    return norm;
}

template struct Adam<float>;
template struct Adam<double>;
template struct RMSprop<float>;
template struct RMSprop<double>;
template double clip_grad_norm<float>(ParamStore<float>&, double);
template double clip_grad_norm<double>(ParamStore<double>&, double);

}  // namespace hn
