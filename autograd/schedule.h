// autograd/schedule.h — learning-rate schedules for any optimizer, and early stopping.
//
//   auto sched = hn::LrSchedule::cosine(/*total=*/200).with_warmup(10);
//   for (long long step = 0; step < 200; ++step) {
//       sched.apply(adam, /*base_lr=*/1e-3, step);   // adam.lr = 1e-3 * sched.factor(step)
//       ... forward, backward, adam.step(params);
//   }
//   hn::EarlyStopping<float> stop(/*patience=*/20);    // higher is better by default
//   if (stop.update(val_accuracy, params)) break;       // true: no gain for `patience` checks
//   stop.restore(params);                               // the best parameters back
//
// factor(step), step counted from 0:
//   constant        1
//   step(k, g)      g^floor(step / k)                       (PyTorch StepLR)
//   cosine(N, m)    m + (1 - m) (1 + cos(pi min(step, N) / N)) / 2   (CosineAnnealingLR, eta_min = m lr)
//   linear(N, e)    1 + (e - 1) min(step, N) / N            (LinearLR from 1 to e)
// with_warmup(W) multiplies the first W steps by (step + 1) / W (a linear warm-up to the
// schedule, which itself starts after the warm-up: factor(W + s) = schedule(s)).
// Bad arguments (a non-positive period, a factor outside its range, NaN) throw
// std::invalid_argument naming them.
#pragma once

#include "autograd/nn.h"

#include <string>
#include <vector>

namespace hn {

class LrSchedule {
public:
    static LrSchedule constant();
    static LrSchedule step(long long every, double gamma);
    static LrSchedule cosine(long long total, double min_factor = 0.0);
    static LrSchedule linear(long long total, double end_factor);
    LrSchedule with_warmup(long long steps) const;

    double factor(long long step) const;
    // Any optimizer with a public `lr` (Adam, AdamW, RMSprop): opt.lr = base_lr * factor(step).
    template <class Opt>
    void apply(Opt& opt, double base_lr, long long step) const {
        opt.lr = base_lr * factor(step);
    }

private:
    enum class Kind { constant, step, cosine, linear } kind_ = Kind::constant;
    long long period_ = 1, warmup_ = 0;
    double value_ = 1.0;  // gamma, min_factor or end_factor
};

// Stops when `update`'s metric has not improved on the best by more than min_delta for
// `patience` calls in a row; keeps a copy of the parameters at the best call.
template <class T>
class EarlyStopping {
public:
    explicit EarlyStopping(int patience, double min_delta = 0.0, bool higher_is_better = true);
    // True when training should stop. A non-finite metric counts as no improvement.
    bool update(double metric, const ParamStore<T>& params);
    // Copies the best parameters' values back (names and shapes must match).
    void restore(ParamStore<T>& params) const;
    double best() const { return best_; }
    int best_call() const { return best_call_; }  // 0-based index of the best update(); -1 before any
    bool has_best() const { return best_call_ >= 0; }

private:
    int patience_;
    double min_delta_;
    bool higher_;
    double best_ = 0;
    int best_call_ = -1, calls_ = 0, since_best_ = 0;
    std::vector<std::string> names_;
    std::vector<Mat<T>> values_;
};

extern template class EarlyStopping<float>;
extern template class EarlyStopping<double>;

}  // namespace hn
