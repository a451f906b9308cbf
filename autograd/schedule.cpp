#include "autograd/schedule.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace hn {

namespace {
void require(bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument("LrSchedule: " + what);
}
}  // namespace

LrSchedule LrSchedule::constant() { return LrSchedule{}; }

LrSchedule LrSchedule::step(long long every, double gamma) {
    require(every >= 1, "step: the period must be at least 1 step (got " + std::to_string(every) + ")");
    require(std::isfinite(gamma) && gamma > 0, "step: gamma must be a positive number");
    LrSchedule s;
    s.kind_ = Kind::step, s.period_ = every, s.value_ = gamma;
    return s;
}

LrSchedule LrSchedule::cosine(long long total, double min_factor) {
    require(total >= 1, "cosine: the length must be at least 1 step (got " + std::to_string(total) + ")");
    require(min_factor >= 0 && min_factor <= 1, "cosine: the final factor must be in [0, 1]");
    LrSchedule s;
    s.kind_ = Kind::cosine, s.period_ = total, s.value_ = min_factor;
    return s;
}

LrSchedule LrSchedule::linear(long long total, double end_factor) {
    require(total >= 1, "linear: the length must be at least 1 step (got " + std::to_string(total) + ")");
    require(end_factor >= 0 && end_factor <= 1e6, "linear: the end factor must be a number from 0");
    LrSchedule s;
    s.kind_ = Kind::linear, s.period_ = total, s.value_ = end_factor;
    return s;
}

LrSchedule LrSchedule::with_warmup(long long steps) const {
    require(steps >= 0, "with_warmup: the warm-up cannot be negative (got " + std::to_string(steps) + ")");
    LrSchedule s = *this;
    s.warmup_ = steps;
    return s;
}

double LrSchedule::factor(long long step) const {
    require(step >= 0, "factor: step " + std::to_string(step) + " (steps count from 0)");
    double warm = 1.0;
    if (step < warmup_) warm = double(step + 1) / double(warmup_);
    const long long s = std::max(0LL, step - warmup_);
    switch (kind_) {
        case Kind::constant: return warm;
        case Kind::step: return warm * std::pow(value_, double(s / period_));
        case Kind::cosine: {
            const double x = double(std::min(s, period_)) / double(period_);
            return warm * (value_ + (1 - value_) * 0.5 * (1 + std::cos(M_PI * x)));
        }
        case Kind::linear: return warm * (1 + (value_ - 1) * double(std::min(s, period_)) / double(period_));
    }
    return warm;
}

template <class T>
EarlyStopping<T>::EarlyStopping(int patience, double min_delta, bool higher_is_better)
    : patience_(patience), min_delta_(min_delta), higher_(higher_is_better) {
    if (patience < 1) throw std::invalid_argument("EarlyStopping: patience must be at least 1 (got " + std::to_string(patience) + ")");
    if (!(min_delta >= 0) || !std::isfinite(min_delta)) throw std::invalid_argument("EarlyStopping: min_delta must be a finite number >= 0");
}

template <class T>
bool EarlyStopping<T>::update(double metric, const ParamStore<T>& params) {
    const int call = calls_++;
    const bool better = std::isfinite(metric) &&
                        (best_call_ < 0 || (higher_ ? metric > best_ + min_delta_ : metric < best_ - min_delta_));
    if (better) {
        best_ = metric;
        best_call_ = call;
        since_best_ = 0;
        names_.clear();
        values_.clear();
        for (const auto& p : params) {
            names_.push_back(p.name);
            values_.push_back(p.value);
        }
        return false;
    }
    return ++since_best_ >= patience_;
}

template <class T>
void EarlyStopping<T>::restore(ParamStore<T>& params) const {
    if (best_call_ < 0) throw std::logic_error("EarlyStopping::restore: no update() has given a finite metric yet");
    if (params.size() != values_.size())
        throw std::invalid_argument("EarlyStopping::restore: " + std::to_string(params.size()) + " parameters, " +
                                    std::to_string(values_.size()) + " were kept");
    for (size_t i = 0; i < values_.size(); ++i) {
        Parameter<T>& p = params[i];
        if (p.name != names_[i] || p.value.rows() != values_[i].rows() || p.value.cols() != values_[i].cols())
            throw std::invalid_argument("EarlyStopping::restore: parameter " + std::to_string(i) + " is '" + p.name +
                                        "', the kept one '" + names_[i] + "' (another model?)");
        p.value = values_[i];
    }
}

template class EarlyStopping<float>;
template class EarlyStopping<double>;

}  // namespace hn
