// graph/metrics.h — the scores node classification and link prediction are reported in.
//
//   auto s = graph::metrics::classification(graph::metrics::argmax_rows(logits), labels, n_classes);
//   s.accuracy, s.macro_f1
//   auto r = graph::metrics::ranking(pos_scores, neg_scores, {1, 10});  // one row of negatives per query
//   r.mrr, r.hits[1]                                                     // Hits@10
//   double auc = graph::metrics::roc_auc(scores, is_positive);
//
// Macro-F1 is the mean F1 over the classes that occur among the labels or the predictions (a
// class absent from both has no F1). A rank is 1 + the negatives that beat the positive; how a
// tie counts is the caller's choice: pessimistic (a tied negative beats it: never flatters,
// the default), optimistic, or the mean of the two. ROC-AUC is the probability that a positive
// scores above a negative, ties counted one half (the Mann-Whitney statistic). Every function
// refuses mismatched sizes, labels outside [0, n_classes), empty inputs and non-finite scores by
// name (std::invalid_argument).
#pragma once

#include "autograd/tensor.h"

#include <map>
#include <vector>

namespace hn::graph::metrics {

// The column of each row's largest entry (the first of equal ones).
std::vector<int> argmax_rows(const Matf& m);

struct ClassScores {
    double accuracy = 0;
    double macro_f1 = 0;
    std::vector<double> f1;  // per class; -1 for a class absent from labels and predictions
    int classes_counted = 0;
};
// predicted, labels: the same length (only the rows to score: select them first).
ClassScores classification(const std::vector<int>& predicted, const std::vector<int>& labels, int n_classes);

enum class Ties { pessimistic, optimistic, average };

struct RankScores {
    double mrr = 0;
    std::map<int, double> hits;  // k -> Hits@k
    std::vector<double> ranks;   // per query
};
// positive: (Q) scores of the true items; negatives: (Q, N) the scores of each query's negatives.
RankScores ranking(const std::vector<float>& positive, const Matf& negatives, const std::vector<int>& ks,
                   Ties ties = Ties::pessimistic);
// The rank of one positive among its negatives.
double rank_of(float positive, const float* negatives, int n, Ties ties = Ties::pessimistic);

// scores and labels (1 positive, 0 negative) of the same length, both classes present.
double roc_auc(const std::vector<float>& scores, const std::vector<int>& labels);

}  // namespace hn::graph::metrics
