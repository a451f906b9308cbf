// graph/metrics.h against definitions computed the slow way.
#include "graph/metrics.h"

#include "autograd/random.h"

#include <catch2/catch.hpp>

#include <limits>

using namespace hn;
using namespace hn::graph::metrics;

TEST_CASE("classification: accuracy and macro-F1 as counted by hand", "[metrics]") {
    //            labels 0 0 1 1 1 2, predictions 0 1 1 1 0 0; class 3 never occurs
    const std::vector<int> y = {0, 0, 1, 1, 1, 2}, p = {0, 1, 1, 1, 0, 0};
    const ClassScores s = classification(p, y, 4);
    REQUIRE(s.accuracy == Approx(3.0 / 6.0));
    // class 0: tp 1, fp 2, fn 1 -> 2/5; class 1: tp 2, fp 1, fn 1 -> 4/6; class 2: tp 0, fn 1 -> 0
    REQUIRE(s.f1[0] == Approx(2.0 / 5.0));
    REQUIRE(s.f1[1] == Approx(4.0 / 6.0));
    REQUIRE(s.f1[2] == 0.0);
    REQUIRE(s.f1[3] == -1.0);  // absent: not averaged
    REQUIRE(s.classes_counted == 3);
    REQUIRE(s.macro_f1 == Approx((0.4 + 4.0 / 6.0 + 0.0) / 3.0));
    const ClassScores perfect = classification(y, y, 3);
    REQUIRE(perfect.accuracy == 1.0);
    REQUIRE(perfect.macro_f1 == 1.0);
    Matf logits(3, 3);
    logits << 0, 2, 1,  //
        5, 5, 1,        // a tie: the first
        -1, -2, -0.5;
    REQUIRE(argmax_rows(logits) == std::vector<int>{1, 0, 2});
    REQUIRE_THROWS_WITH(classification({0, 1}, {0}, 2), "metrics: 2 predictions for 1 labels");
    REQUIRE_THROWS_WITH(classification({0, 5}, {0, 1}, 2), "metrics: prediction 5 at row 1 is outside [0, 2)");
    REQUIRE_THROWS_WITH(classification({}, {}, 2), "metrics: no rows to score");
}

TEST_CASE("ranking: MRR and Hits@k from ranks; ties pessimistic by default", "[metrics]") {
    Matf neg(3, 4);
    neg << 0.1f, 0.2f, 0.3f, 0.4f,  // the positive 0.5 beats all: rank 1
        0.9f, 0.5f, 0.1f, 0.8f,     // 0.6: two above -> rank 3
        0.7f, 0.7f, 0.1f, 0.2f;     // 0.7 tied with two: pessimistic 3, optimistic 1, average 2
    const std::vector<float> pos = {0.5f, 0.6f, 0.7f};
    const RankScores p = ranking(pos, neg, {1, 3});
    REQUIRE(p.ranks == std::vector<double>{1, 3, 3});
    REQUIRE(p.mrr == Approx((1.0 + 1.0 / 3 + 1.0 / 3) / 3));
    REQUIRE(p.hits.at(1) == Approx(1.0 / 3));
    REQUIRE(p.hits.at(3) == Approx(1.0));
    REQUIRE(ranking(pos, neg, {1}, Ties::optimistic).ranks == std::vector<double>{1, 3, 1});
    REQUIRE(ranking(pos, neg, {1}, Ties::average).ranks == std::vector<double>{1, 3, 2});
    REQUIRE_THROWS_WITH(ranking({0.5f}, neg, {1}), "metrics: 1 positives for 3 rows of negatives");
    REQUIRE_THROWS_WITH(ranking(pos, neg, {0}), "metrics: Hits@0: k must be at least 1");
    const float nan_row[2] = {0.1f, std::numeric_limits<float>::quiet_NaN()};
    REQUIRE_THROWS_WITH(rank_of(0.5f, nan_row, 2), "metrics: a negative score is not finite");
}

TEST_CASE("ROC-AUC: the share of positive-negative pairs ordered right, ties one half", "[metrics]") {
    Rng rng(3);
    for (int trial = 0; trial < 20; ++trial) {
        std::vector<float> s;
        std::vector<int> y;
        for (int i = 0; i < 60; ++i) {
            s.push_back(float(rng.below(8)));  // many ties
            y.push_back(int(rng.below(2)));
        }
        y[0] = 0, y[1] = 1;
        double pairs = 0, right = 0;  // every pair, counted
        for (size_t i = 0; i < s.size(); ++i)
            for (size_t j = 0; j < s.size(); ++j)
                if (y[i] == 1 && y[j] == 0) {
                    pairs += 1;
                    right += s[i] > s[j] ? 1.0 : s[i] == s[j] ? 0.5 : 0.0;
                }
        REQUIRE(roc_auc(s, y) == Approx(right / pairs).margin(1e-12));
    }
    REQUIRE(roc_auc({0.1f, 0.9f}, {0, 1}) == 1.0);
    REQUIRE(roc_auc({0.1f, 0.9f}, {1, 0}) == 0.0);
    REQUIRE_THROWS_WITH(roc_auc({0.1f, 0.2f}, {1, 1}), "metrics: ROC-AUC needs positives and negatives (2 and 0 given)");
    REQUIRE_THROWS_WITH(roc_auc({0.1f}, {2}), "metrics: label 2 at row 0 (allowed: 0 or 1)");
}
