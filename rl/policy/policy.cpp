#include "rl/policy/policy.h"

#include <cmath>

namespace hn::rl {

int sample_action(const Matf& lp, Eigen::Index row, Rng& rng, bool greedy) {
    Eigen::Index best = 0;
    if (greedy) {
        lp.row(row).maxCoeff(&best);
        return int(best);
    }
    double u = rng.uniform(), acc = 0;
    for (Eigen::Index a = 0; a < lp.cols(); ++a) {
        acc += std::exp(double(lp(row, a)));
        if (u < acc) return int(a);
    }
    return int(lp.cols() - 1);  // rounding: the last action
}

}  // namespace hn::rl
