// autograd/optim.h — optimizers over a ParamStore, and gradient clipping.
//
// Both follow PyTorch's update rules exactly (so settings carry over):
//   Adam:    m = b1 m + (1-b1) g;  v = b2 v + (1-b2) g^2
//            p -= lr * (m / (1-b1^t)) / (sqrt(v / (1-b2^t)) + eps)
//   RMSprop: v = alpha v + (1-alpha) g^2;   p -= lr * g / (sqrt(v) + eps)
// Defaults: Adam as PyTorch; RMSprop as the published HetNet code
// (lr 1e-4, alpha 0.97, eps 1e-6). State is one buffer per parameter, in the
// store's registration order, public so checkpoints can save and restore it.
#pragma once

#include "autograd/nn.h"

#include <vector>

namespace hn {

// weight_decay > 0 makes it AdamW (decoupled decay, PyTorch's torch.optim.AdamW):
// p *= 1 - lr * weight_decay before each update, not added to the gradient.
template <class T>
struct Adam {
    double lr = 1e-3, beta1 = 0.9, beta2 = 0.999, eps = 1e-8;
    double weight_decay = 0;  // 0: plain Adam
    long long t = 0;          // steps taken
    std::vector<Mat<T>> m;    // first moments, one per parameter
    std::vector<Mat<T>> v;    // second moments, one per parameter
    void step(ParamStore<T>& params);
};

// AdamW: Adam with decoupled weight decay (PyTorch's default 0.01).
template <class T>
struct AdamW : Adam<T> {
    AdamW() { this->weight_decay = 0.01; }
};

template <class T>
struct RMSprop {
    double lr = 1e-4, alpha = 0.97, eps = 1e-6;
    std::vector<Mat<T>> v;    // running mean of g^2, one per parameter
    void step(ParamStore<T>& params);
};

// Scales all gradients so their global L2 norm is at most max_norm (PyTorch's
// clip_grad_norm_: factor max_norm / (norm + 1e-6) when below 1). Returns the
// norm before clipping. A non-finite norm is returned as is and nothing is scaled.
template <class T>
double clip_grad_norm(ParamStore<T>& params, double max_norm);

extern template struct Adam<float>;
extern template struct Adam<double>;
extern template struct RMSprop<float>;
extern template struct RMSprop<double>;

}  // namespace hn
