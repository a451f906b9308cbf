#include "graph/metrics.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

namespace hn::graph::metrics {

namespace {
void require(bool ok, const std::string& what) {
    if (!ok) throw std::invalid_argument("metrics: " + what);
}
}  // namespace

std::vector<int> argmax_rows(const Matf& m) {
    require(m.cols() > 0, "argmax_rows of a matrix without columns");
    std::vector<int> out(size_t(m.rows()));
    for (Eigen::Index r = 0; r < m.rows(); ++r) {
        Eigen::Index best = 0;
        for (Eigen::Index c = 1; c < m.cols(); ++c)
            if (m(r, c) > m(r, best)) best = c;
        out[size_t(r)] = int(best);
    }
    return out;
}

ClassScores classification(const std::vector<int>& predicted, const std::vector<int>& labels, int n_classes) {
    require(predicted.size() == labels.size(), std::to_string(predicted.size()) + " predictions for " +
                                                   std::to_string(labels.size()) + " labels");
    require(!labels.empty(), "no rows to score");
    require(n_classes >= 1, "n_classes = " + std::to_string(n_classes));
    std::vector<long> tp(size_t(n_classes), 0), fp(size_t(n_classes), 0), fn(size_t(n_classes), 0);
    long ok = 0;
    for (size_t i = 0; i < labels.size(); ++i) {
        const int p = predicted[i], t = labels[i];
        require(t >= 0 && t < n_classes, "label " + std::to_string(t) + " at row " + std::to_string(i) +
                                             " is outside [0, " + std::to_string(n_classes) + ")");
        require(p >= 0 && p < n_classes, "prediction " + std::to_string(p) + " at row " + std::to_string(i) +
                                             " is outside [0, " + std::to_string(n_classes) + ")");
        if (p == t) ++ok, ++tp[size_t(t)];
        else ++fp[size_t(p)], ++fn[size_t(t)];
    }
    ClassScores s;
    s.accuracy = double(ok) / double(labels.size());
    s.f1.assign(size_t(n_classes), -1.0);
    double sum = 0;
    for (int c = 0; c < n_classes; ++c) {
        const long d = 2 * tp[size_t(c)] + fp[size_t(c)] + fn[size_t(c)];
        if (d == 0) continue;
        s.f1[size_t(c)] = 2.0 * double(tp[size_t(c)]) / double(d);
        sum += s.f1[size_t(c)];
        ++s.classes_counted;
    }
    s.macro_f1 = sum / double(s.classes_counted);
    return s;
}

double rank_of(float positive, const float* negatives, int n, Ties ties) {
    require(std::isfinite(positive), "a positive score is not finite");
    long above = 0, tied = 0;
    for (int k = 0; k < n; ++k) {
        require(std::isfinite(negatives[k]), "a negative score is not finite");
        above += negatives[k] > positive;
        tied += negatives[k] == positive;
    }
    const double best = 1.0 + double(above), worst = 1.0 + double(above + tied);
    return ties == Ties::optimistic ? best : ties == Ties::pessimistic ? worst : 0.5 * (best + worst);
}

RankScores ranking(const std::vector<float>& positive, const Matf& negatives, const std::vector<int>& ks, Ties ties) {
    require(!positive.empty(), "no queries to rank");
    require(Eigen::Index(positive.size()) == negatives.rows(),
            std::to_string(positive.size()) + " positives for " + std::to_string(negatives.rows()) + " rows of negatives");
    for (int k : ks) require(k >= 1, "Hits@" + std::to_string(k) + ": k must be at least 1");
    RankScores s;
    const Matf neg = negatives;  // row-major walk below
    for (int k : ks) s.hits[k] = 0;
    for (size_t q = 0; q < positive.size(); ++q) {
        std::vector<float> row(size_t(neg.cols()));
        for (Eigen::Index c = 0; c < neg.cols(); ++c) row[size_t(c)] = neg(Eigen::Index(q), c);
        const double r = rank_of(positive[q], row.data(), int(row.size()), ties);
        s.ranks.push_back(r);
        s.mrr += 1.0 / r;
        for (int k : ks) s.hits[k] += r <= double(k);
    }
    const double n = double(positive.size());
    s.mrr /= n;
    for (auto& [k, h] : s.hits) h /= n;
    return s;
}

double roc_auc(const std::vector<float>& scores, const std::vector<int>& labels) {
    require(scores.size() == labels.size(), std::to_string(scores.size()) + " scores for " + std::to_string(labels.size()) + " labels");
    std::vector<size_t> order(scores.size());
    std::iota(order.begin(), order.end(), size_t(0));
    long pos = 0, neg = 0;
    for (size_t i = 0; i < scores.size(); ++i) {
        require(std::isfinite(scores[i]), "score " + std::to_string(i) + " is not finite");
        require(labels[i] == 0 || labels[i] == 1, "label " + std::to_string(labels[i]) + " at row " + std::to_string(i) +
                                                      " (allowed: 0 or 1)");
        (labels[i] ? pos : neg) += 1;
    }
    require(pos > 0 && neg > 0, "ROC-AUC needs positives and negatives (" + std::to_string(pos) + " and " +
                                    std::to_string(neg) + " given)");
    std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return scores[a] < scores[b]; });
    // the positives' mean rank among all scores (ties share the mean of their ranks)
    double rank_sum = 0;
    for (size_t i = 0; i < order.size();) {
        size_t j = i;
        while (j < order.size() && scores[order[j]] == scores[order[i]]) ++j;
        const double mean_rank = 0.5 * double(i + 1 + j);  // ranks i+1 .. j
        for (size_t k = i; k < j; ++k)
            if (labels[order[k]]) rank_sum += mean_rank;
        i = j;
    }
    return (rank_sum - 0.5 * double(pos) * double(pos + 1)) / (double(pos) * double(neg));
}

}  // namespace hn::graph::metrics
