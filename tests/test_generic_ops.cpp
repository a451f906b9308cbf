// The generic message ops (gsddmm, gspmm, edge_softmax by source and across relations)
// against their naive compositions from gather_rows / scatter_add_rows, values and
// gradients, and against central differences.
#include "autograd/gradcheck.h"
#include "autograd/ops.h"
#include "graph/generic_ops.h"
#include "graph/message_passing.h"

#include "tests/same_values.h"

#include <catch2/catch.hpp>

#include <functional>

using namespace hn;
using namespace hn::graph;

namespace {

// Two node types, three relations; edges given out of destination order (so every per-edge
// tensor is permuted), node U4 and V3 with no edges at all, a repeated edge.
HeteroGraph two_types() {
    auto s = std::make_shared<Schema>();
    s->add_node_type("U");
    s->add_node_type("V");
    s->add_edge_type("U", "uv", "V");  // 0
    s->add_edge_type("V", "vv", "V");  // 1
    s->add_edge_type("U", "uv2", "V"); // 2
    std::vector<EdgeList> edges = {
        {0, {0, 3, 1, 0, 2, 1, 3, 3}, {2, 0, 1, 1, 0, 2, 2, 1}},
        {1, {2, 0, 1, 0}, {0, 2, 2, 1}},
        {2, {1, 2, 2}, {1, 0, 1}},
    };
    return HeteroGraph(s, {5, 4}, edges);
}

using testing::Build;
using testing::require_same;
using testing::rnd;

void require_gradcheck(const Build& f, const std::vector<Parameter<double>*>& params) {
    auto r = gradcheck(f, params);
    INFO(r.message);
    REQUIRE(r.ok);
}

Var<double> reciprocal(const Var<double>& x) { return exp(scale(log(x), -1.0)); }  // x > 0

// The naive compositions, on the given edge order.
Var<double> naive_edge(const HeteroGraph& g, int r, EdgeOp op, const Var<double>& X, const Var<double>& R, bool on_edges) {
    const EdgeList el = given_edges(g, r);
    const Var<double> x = gather_rows(X, el.src);
    const Var<double> y = on_edges ? R : gather_rows(R, el.dst);
    switch (op) {
        case EdgeOp::add: return add(x, y);
        case EdgeOp::sub: return sub(x, y);
        case EdgeOp::mul: return mul(x, y);
        case EdgeOp::div: return mul(x, reciprocal(y));
        case EdgeOp::dot: return sum_rows(mul(x, y));
    }
    return x;
}

Var<double> naive_sum(const HeteroGraph& g, int r, Message msg, bool mean, const Var<double>& X, const Var<double>& E) {
    const EdgeList el = given_edges(g, r);
    const int nd = g.num_nodes(g.schema().edge_type(r).dst);
    Var<double> m;
    switch (msg) {
        case Message::copy_u: m = gather_rows(X, el.src); break;
        case Message::copy_e: m = E; break;
        case Message::u_mul_e: m = mul(gather_rows(X, el.src), E); break;  // E (E_r, 1) broadcasts
        case Message::u_add_e: m = add(gather_rows(X, el.src), E); break;
    }
    Var<double> out = scatter_add_rows(m, el.dst, nd);
    if (!mean) return out;
    Matd inv = Matd::Zero(nd, 1);
    for (int v : el.dst) inv(v, 0) += 1;
    for (int v = 0; v < nd; ++v) inv(v, 0) = inv(v, 0) > 0 ? 1.0 / inv(v, 0) : 0.0;
    return mul(out, X.valid() ? X.tape().constant(inv) : E.tape().constant(inv));
}

// softmax over the given groups of edges (group_of[e]: e's source or destination)
Var<double> naive_softmax(const std::vector<Var<double>>& scores, const std::vector<std::vector<int>>& group_of, int groups) {
    std::vector<Var<double>> a, sums;
    for (size_t i = 0; i < scores.size(); ++i) {
        a.push_back(exp(scores[i]));
        sums.push_back(scatter_add_rows(a[i], group_of[i], groups));
    }
    const Var<double> total = add_n(sums);
    std::vector<Var<double>> out;
    for (size_t i = 0; i < scores.size(); ++i) out.push_back(mul(a[i], reciprocal(gather_rows(total, group_of[i]))));
    return concat_rows(out);
}

}  // namespace

TEST_CASE("gsddmm: u_op_v and u_op_e equal their compositions and pass gradcheck", "[graph][generic]") {
    const HeteroGraph g = two_types();
    const int F = 3;
    for (int r : {0, 1}) {
        const int ns = g.num_nodes(g.schema().edge_type(r).src), nd = g.num_nodes(g.schema().edge_type(r).dst);
        auto X = rnd("X", ns, F, 1), Y = rnd("Y", nd, F, 2, 0.5, 2.0), E = rnd("E", g.num_edges(r), F, 3, 0.5, 2.0);
        for (EdgeOp op : {EdgeOp::add, EdgeOp::sub, EdgeOp::mul, EdgeOp::div, EdgeOp::dot}) {
            INFO("relation " << r << ", op " << to_string(op));
            require_same([&](Tape<double>& t) { return u_op_v(g, r, op, t.param(X), t.param(Y)); },
                         [&](Tape<double>& t) { return naive_edge(g, r, op, t.param(X), t.param(Y), false); }, {&X, &Y});
            require_same([&](Tape<double>& t) { return u_op_e(g, r, op, t.param(X), t.param(E)); },
                         [&](Tape<double>& t) { return naive_edge(g, r, op, t.param(X), t.param(E), true); }, {&X, &E});
            require_gradcheck([&](Tape<double>& t) { return u_op_v(g, r, op, t.param(X), t.param(Y)); }, {&X, &Y});
            require_gradcheck([&](Tape<double>& t) { return u_op_e(g, r, op, t.param(X), t.param(E)); }, {&X, &E});
        }
    }
}

TEST_CASE("gspmm: every message with sum and mean equals its composition; the backward runs on the reversed relation",
          "[graph][generic]") {
    const HeteroGraph g = two_types();
    const int F = 4;
    for (int r : {0, 2}) {
        auto X = rnd("X", 5, F, 4), E = rnd("E", g.num_edges(r), F, 5), w = rnd("w", g.num_edges(r), 1, 6);
        for (Message msg : {Message::copy_u, Message::copy_e, Message::u_mul_e, Message::u_add_e})
            for (Reduce red : {Reduce::sum, Reduce::mean}) {
                INFO("relation " << r << ", " << to_string(msg) << ", " << to_string(red));
                const bool mean = red == Reduce::mean;
                auto fused = [&](Parameter<double>& e) {
                    return [&, msg, red](Tape<double>& t) {
                        return gspmm(g, r, msg, red, msg == Message::copy_e ? Var<double>() : t.param(X),
                                     msg == Message::copy_u ? Var<double>() : t.param(e));
                    };
                };
                auto naive = [&](Parameter<double>& e) {
                    return [&, msg, mean](Tape<double>& t) {
                        return naive_sum(g, r, msg, mean, msg == Message::copy_e ? Var<double>() : t.param(X),
                                         msg == Message::copy_u ? Var<double>() : t.param(e));
                    };
                };
                std::vector<Parameter<double>*> ps;
                if (msg != Message::copy_e) ps.push_back(&X);
                if (msg != Message::copy_u) ps.push_back(&E);
                require_same(fused(E), naive(E), ps);
                require_gradcheck(fused(E), ps);
                if (msg == Message::u_mul_e) {  // one weight per edge, broadcast over the features
                    require_same(fused(w), naive(w), {&X, &w});
                    require_gradcheck(fused(w), {&X, &w});
                }
            }
    }
}

TEST_CASE("gspmm max and min pick the extreme message per entry and send the gradient to it", "[graph][generic]") {
    const HeteroGraph g = two_types();
    const int F = 3, r = 0;
    auto X = rnd("X", 5, F, 7), E = rnd("E", g.num_edges(r), F, 8), w = rnd("w", g.num_edges(r), 1, 9);
    const EdgeList el = given_edges(g, r);
    for (Message msg : {Message::copy_u, Message::copy_e, Message::u_mul_e, Message::u_add_e})
        for (Reduce red : {Reduce::max, Reduce::min})
            for (bool scalar : {false, true}) {
                if (scalar && msg != Message::u_mul_e) continue;
                INFO(to_string(msg) << ", " << to_string(red) << (scalar ? ", one weight per edge" : ""));
                Parameter<double>& e = scalar ? w : E;
                auto build = [&](Tape<double>& t) {
                    return gspmm(g, r, msg, red, msg == Message::copy_e ? Var<double>() : t.param(X),
                                 msg == Message::copy_u ? Var<double>() : t.param(e));
                };
                Tape<double> t;
                const Matd out = build(t).value();
                // the plain loop over the given edges
                Matd expect = Matd::Zero(4, F);
                std::vector<bool> seen(4, false);
                for (size_t k = 0; k < el.src.size(); ++k) {
                    const int u = el.src[k], v = el.dst[k];
                    for (int f = 0; f < F; ++f) {
                        const double ef = e.value(Eigen::Index(k), scalar ? 0 : f);
                        const double m = msg == Message::copy_u ? X.value(u, f)
                                         : msg == Message::copy_e ? ef
                                         : msg == Message::u_mul_e ? X.value(u, f) * ef
                                                                   : X.value(u, f) + ef;
                        if (!seen[size_t(v)] || (red == Reduce::max ? m > expect(v, f) : m < expect(v, f)))
                            expect(v, f) = m;
                    }
                    seen[size_t(v)] = true;
                }
                REQUIRE((out - expect).cwiseAbs().maxCoeff() < 1e-15);
                REQUIRE(out.row(3).isZero());  // V3 has no incoming edge
                std::vector<Parameter<double>*> ps;
                if (msg != Message::copy_e) ps.push_back(&X);
                if (msg != Message::copy_u) ps.push_back(&e);
                require_gradcheck(build, ps);  // random inputs: no ties, so the max is differentiable
            }
}

TEST_CASE("edge_softmax by source and across relations equal their compositions and pass gradcheck",
          "[graph][generic]") {
    const HeteroGraph g = two_types();
    const int K = 2;
    auto s0 = rnd("s0", g.num_edges(0), K, 10), s1 = rnd("s1", g.num_edges(1), K, 11), s2 = rnd("s2", g.num_edges(2), K, 12);
    const EdgeList e0 = given_edges(g, 0), e1 = given_edges(g, 1), e2 = given_edges(g, 2);
    // by source: each source's outgoing weights sum to 1 per column
    require_same([&](Tape<double>& t) { return edge_softmax(g, 0, t.param(s0), GroupBy::source); },
                 [&](Tape<double>& t) { return naive_softmax({t.param(s0)}, {e0.src}, 5); }, {&s0});
    require_gradcheck([&](Tape<double>& t) { return edge_softmax(g, 0, t.param(s0), GroupBy::source); }, {&s0});
    // by destination: the same op as message_passing.h's
    require_same([&](Tape<double>& t) { return edge_softmax(g, 0, t.param(s0), GroupBy::destination); },
                 [&](Tape<double>& t) { return naive_softmax({t.param(s0)}, {e0.dst}, 4); }, {&s0});
    // across the three relations into V (given in another order than the schema's)
    auto across = [&](Tape<double>& t) {
        return concat_rows(edge_softmax<double>(g, {2, 0, 1}, {t.param(s2), t.param(s0), t.param(s1)}));
    };
    require_same(across, [&](Tape<double>& t) {
        return naive_softmax({t.param(s2), t.param(s0), t.param(s1)}, {e2.dst, e0.dst, e1.dst}, 4);
    }, {&s0, &s1, &s2});
    require_gradcheck(across, {&s0, &s1, &s2});
    // a subset of the relations normalises over that subset only
    require_same([&](Tape<double>& t) { return concat_rows(edge_softmax<double>(g, {0, 2}, {t.param(s0), t.param(s2)})); },
                 [&](Tape<double>& t) { return naive_softmax({t.param(s0), t.param(s2)}, {e0.dst, e2.dst}, 4); },
                 {&s0, &s2});
}

TEST_CASE("the generic ops refuse wrong shapes and relations, naming the op, relation and shapes",
          "[graph][generic][errors]") {
    const HeteroGraph g = two_types();
    Tape<double> t;
    const Var<double> X = t.constant(Matd::Ones(5, 3)), Y = t.constant(Matd::Ones(4, 3));
    const Var<double> bad = t.constant(Matd::Ones(4, 2));
    REQUIRE_THROWS_WITH(u_op_v(g, 0, EdgeOp::add, X, bad),
                        Catch::Contains("u_op_v(add)") && Catch::Contains("(U, uv, V)") && Catch::Contains("(4x2)") &&
                            Catch::Contains("3 columns"));
    REQUIRE_THROWS_WITH(u_op_e(g, 0, EdgeOp::mul, X, Y), Catch::Contains("E (edge features of (U, uv, V)) is (4x3) but needs 8 rows"));
    REQUIRE_THROWS_WITH(gspmm(g, 0, Message::u_mul_e, Reduce::sum, X, t.constant(Matd::Ones(8, 2))),
                        Catch::Contains("needs 3 columns (X's) or 1"));
    REQUIRE_THROWS_WITH(gspmm(g, 0, Message::copy_u, Reduce::max, Var<double>(), Var<double>()),
                        Catch::Contains("X (source features of (U, uv, V)) is missing"));
    REQUIRE_THROWS_WITH(gspmm(g, 7, Message::copy_u, Reduce::sum, X, Var<double>()), Catch::Contains("edge type id 7"));
    const Var<double> s0 = t.constant(Matd::Ones(8, 2)), s1 = t.constant(Matd::Ones(4, 2));
    REQUIRE_THROWS_WITH(edge_softmax<double>(g, {0, 0}, {s0, s0}), Catch::Contains("is given twice"));
    REQUIRE_THROWS_WITH(edge_softmax<double>(g, {0}, {s0, s1}), Catch::Contains("one score tensor per relation"));
    REQUIRE_THROWS_WITH(edge_softmax(g, 1, s0, GroupBy::source), Catch::Contains("scores of (V, vv, V) is (8x2) but needs 4 rows"));
}
