// Graph store, batching, and the fused message-passing
// kernels against their naive references (values and gradients) and against
// central differences.
#include "autograd/gradcheck.h"
#include "autograd/ops.h"
#include "parallel/threads.h"
#include "graph/graph_file.h"
#include "graph/reference.h"
#include "graph/sampling.h"
#include "graph/transform.h"
#include "io/file.h"

#include "tests/same_values.h"

#include <catch2/catch.hpp>

#include <omp.h>

#include <filesystem>
#include <functional>
#include <map>
#include <set>

using namespace hn;
using namespace hn::graph;

namespace {

std::shared_ptr<Schema> abc_schema() {
    auto s = std::make_shared<Schema>();
    s->add_node_type("A");
    s->add_node_type("B");
    s->add_node_type("C");
    s->add_edge_type("A", "ab", "B");     // 0
    s->add_edge_type("C", "cb", "B");     // 1
    s->add_edge_type("B", "bb", "B");     // 2
    s->add_edge_type("A", "empty", "B");  // 3: never given edges
    s->add_edge_type("B", "ba", "A");     // 4
    return s;
}

// Random edges; the last destination node of every relation gets none (zero in-degree).
HeteroGraph random_graph(int nA, int nB, int nC, int edges_per_rel, uint64_t seed) {
    static const std::shared_ptr<Schema> s = abc_schema();  // shared, so the graphs can be batched
    Rng rng(seed);
    const std::vector<int> n = {nA, nB, nC};
    std::vector<EdgeList> edges;
    for (int r : {0, 1, 2, 4}) {
        EdgeList el;
        el.edge_type = r;
        const int ns = n[size_t(s->edge_type(r).src)], nd = n[size_t(s->edge_type(r).dst)];
        if (nd > 1)
            for (int e = 0; e < edges_per_rel; ++e) {
                el.src.push_back(int(rng.below(uint64_t(ns))));
                el.dst.push_back(int(rng.below(uint64_t(nd - 1))));
            }
        edges.push_back(el);
    }
    return HeteroGraph(s, n, edges);
}

using testing::Build;
using testing::require_same;
using testing::rnd;

// The random tensors the kernel tests feed a random_graph: features per source type (K*F
// wide; XA2 for the empty relation), attention terms (K wide) and per-edge weights.
struct Inputs {
    Parameter<double> XA, XC, XB, XA2, elA, erB, s0, a1, s2, s3;
    Inputs(const HeteroGraph& g, int K, int F)
        : XA(rnd("XA", g.num_nodes(0), K * F, 1)), XC(rnd("XC", g.num_nodes(2), K * F, 2)),
          XB(rnd("XB", g.num_nodes(1), K * F, 3)), XA2(rnd("XA2", g.num_nodes(0), K * F, 9)),
          elA(rnd("elA", g.num_nodes(0), K, 4)), erB(rnd("erB", g.num_nodes(1), K, 5)),
          s0(rnd("s0", g.num_edges(0), K, 6)), a1(rnd("a1", g.num_edges(1), K, 10)),
          s2(rnd("s2", g.num_edges(2), K, 7)), s3(rnd("s3", 0, K, 8)) {}
};

}  // namespace

// ---------------------------------------------------------------- schema
TEST_CASE("schema: ids, lookups and clear errors", "[graph][schema]") {
    auto s = abc_schema();
    REQUIRE(s->num_node_types() == 3);
    REQUIRE(s->num_edge_types() == 5);
    REQUIRE(s->edge_type("C", "cb", "B") == 1);
    REQUIRE(s->edge_types_into(s->node_type("B")) == std::vector<int>{0, 1, 2, 3});
    REQUIRE(s->edge_type_str(4) == "(B, ba, A)");
    REQUIRE_THROWS_WITH(s->node_type("Z"), "schema: unknown node type 'Z' (known: A, B, C)");
    REQUIRE_THROWS_WITH(s->add_edge_type("A", "ab", "B"), "schema: edge type (A, ab, B) already exists");
    REQUIRE_THROWS_WITH(s->edge_type_between(0, 1), "schema: several edge types go from A to B; name the relation");
    REQUIRE_THROWS_WITH(s->edge_type_between(2, 0), "schema: no edge type goes from C to A");
}

// ---------------------------------------------------------------- store and indexes
TEST_CASE("graph: edges sorted by destination, stable, with both CSR indexes", "[graph][store]") {
    auto s = abc_schema();
    // (A, ab, B): edges given out of order
    HeteroGraph g(s, {3, 4, 1}, {EdgeList{0, {2, 0, 1, 0}, {3, 1, 1, 0}}});
    const Relation& r = g.relation(0);
    REQUIRE(r.dst == std::vector<int>{0, 1, 1, 3});
    REQUIRE(r.src == std::vector<int>{0, 0, 1, 2});  // the two edges into 1 keep their input order
    REQUIRE(r.input_order == std::vector<int>{3, 1, 2, 0});
    REQUIRE(r.position == std::vector<int>{3, 1, 2, 0});
    REQUIRE_FALSE(r.given_sorted);
    REQUIRE(r.in_ptr == std::vector<int>{0, 1, 3, 3, 4});
    REQUIRE(r.in_degree(2) == 0);
    REQUIRE(r.out_ptr == std::vector<int>{0, 2, 3, 4});
    REQUIRE(r.out_eid == std::vector<int>{0, 1, 2, 3});
    REQUIRE(r.out_dst == std::vector<int>{0, 1, 1, 3});
    // a relation whose source order differs from its destination order
    HeteroGraph g2(s, {3, 4, 1}, {EdgeList{0, {1, 0, 1}, {0, 2, 3}}});
    REQUIRE(g2.relation(0).out_eid == std::vector<int>{1, 0, 2});
    REQUIRE(g2.relation(0).out_dst == std::vector<int>{2, 0, 3});
    REQUIRE(g.num_edges(3) == 0);  // not given: empty
    REQUIRE(g.relation(3).in_ptr == std::vector<int>(5, 0));
    REQUIRE(g.total_edges() == 4);
    // the merged index into B lists each destination's edges over all relations into B
    const DstIndex& ix = g.into(1);
    REQUIRE(ix.ptr == std::vector<int>{0, 1, 3, 3, 4});
    REQUIRE(ix.src == std::vector<int>{0, 0, 1, 2});
    REQUIRE(ix.slot == std::vector<int>(4, 0));
}

TEST_CASE("schema: frozen once a graph is built on it; equality is by names and order", "[graph][schema]") {
    auto s = abc_schema();
    auto copy = std::make_shared<Schema>(*s);
    REQUIRE(*copy == *s);
    HeteroGraph g(s, {3, 4, 1}, {});
    REQUIRE(s->frozen());
    REQUIRE_THROWS_WITH(s->add_edge_type("A", "late", "B"),
                        "schema: cannot add edge type (A, late, B): a graph or layer is already built on this schema "
                        "(build a new schema instead)");
    REQUIRE_THROWS_WITH(s->add_node_type("D"), Catch::StartsWith("schema: cannot add node type 'D'"));
    copy->add_edge_type("A", "late", "B");  // the copy was never built on: still open
    REQUIRE_FALSE(*copy == *s);
    REQUIRE(s->str().rfind("node types A, B, C; edge types (A, ab, B)", 0) == 0);
}

TEST_CASE("graph: bad edges and counts are refused naming the relation and the bound", "[graph][store][errors]") {
    auto s = abc_schema();
    REQUIRE_THROWS_WITH(HeteroGraph(s, {3, 4, 1}, {EdgeList{0, {0, 3}, {0, 0}}}),
                        "graph: edge 1 of (A, ab, B): source 3 is not a node of type A (it has 3)");
    REQUIRE_THROWS_WITH(HeteroGraph(s, {3, 4, 1}, {EdgeList{1, {0}, {-1}}}),
                        "graph: edge 0 of (C, cb, B): destination -1 is not a node of type B (it has 4)");
    REQUIRE_THROWS_WITH(HeteroGraph(s, {3, 4}, {}), "graph: got 2 node counts for 3 node types");
    REQUIRE_THROWS_WITH(HeteroGraph(s, {3, 4, 1}, {EdgeList{9, {}, {}}}),
                        "graph: unknown edge type id 9 (the schema has 5)");
    REQUIRE_THROWS_WITH(HeteroGraph(s, {3, 4, 1}, {EdgeList{0, {0}, {}}}),
                        "graph: (A, ab, B) has 1 sources but 0 destinations");
}

TEST_CASE("batching shifts node ids per type and message passing on the batch equals per-graph results",
          "[graph][batch]") {
    HeteroGraph g1 = random_graph(3, 5, 2, 9, 1), g2 = random_graph(4, 2, 3, 7, 2), g3 = random_graph(1, 3, 1, 4, 3);
    HeteroGraph b = batch({&g1, &g2, &g3});
    REQUIRE(b.num_graphs() == 3);
    REQUIRE(b.num_nodes(1) == 10);
    REQUIRE(b.node_offset(2, 1) == 7);
    REQUIRE(b.total_edges() == g1.total_edges() + g2.total_edges() + g3.total_edges());
    // copy_u_sum over (A, ab, B) on the batch = the per-graph results stacked
    Rng rng(4);
    Matd XA = Matd::Random(b.num_nodes(0), 5);
    Tape<double> t;
    Matd whole = copy_u_sum(b, 0, t.constant(XA)).value();
    const std::vector<const HeteroGraph*> parts = {&g1, &g2, &g3};
    for (int gi = 0; gi < 3; ++gi) {
        const HeteroGraph& g = *parts[size_t(gi)];
        Matd part = copy_u_sum(g, 0, t.constant(XA.middleRows(b.node_offset(gi, 0), g.num_nodes(0)))).value();
        REQUIRE(whole.middleRows(b.node_offset(gi, 1), g.num_nodes(1)).isApprox(part));
    }
    // per-edge tensors of the batch: graph i's edges after graph i-1's, each in its given order
    Matd XB = Matd::Random(b.num_nodes(1), 2), XA2 = Matd::Random(b.num_nodes(0), 2);
    Matd scores = u_add_v(b, 0, t.constant(XA2), t.constant(XB)).value();
    Eigen::Index row = 0;
    for (int gi = 0; gi < 3; ++gi) {
        const HeteroGraph& g = *parts[size_t(gi)];
        Matd part = u_add_v(g, 0, t.constant(XA2.middleRows(b.node_offset(gi, 0), g.num_nodes(0))),
                            t.constant(XB.middleRows(b.node_offset(gi, 1), g.num_nodes(1)))).value();
        REQUIRE(scores.middleRows(row, g.num_edges(0)) == part);
        row += g.num_edges(0);
    }
    REQUIRE_THROWS_WITH(batch({&g1, nullptr}), "graph batch: a null graph");
    HeteroGraph other(abc_schema(), {1, 1, 1}, {});
    REQUIRE_THROWS_WITH(batch({&g1, &other}), "graph batch: the graphs have different schemas");
}

// ---------------------------------------------------------------- fused vs reference
TEST_CASE("fused kernels equal their naive references, values and gradients, across sizes", "[graph][mp]") {
    for (int n : {1, 7, 8, 9, 31, 33}) {
        INFO("nodes per type " << n << " (destination sets of " << n << ")");
        HeteroGraph g = random_graph(n, n + 1, std::max(1, n / 2), 3 * n + 1, uint64_t(n));
        for (int K : {1, 4}) {
            const int F = K == 1 ? 9 : 3;
            Inputs in(g, K, F);
            auto& [XA, XC, XB, XA2, elA, erB, s0, a1, s2, s3] = in;

            require_same([&](Tape<double>& t) { return u_add_v(g, 0, t.param(elA), t.param(erB)); },
                         [&](Tape<double>& t) { return reference::u_add_v(g, 0, t.param(elA), t.param(erB)); },
                         {&elA, &erB});
            require_same([&](Tape<double>& t) { return edge_softmax(g, 0, t.param(s0)); },
                         [&](Tape<double>& t) { return reference::edge_softmax(g, 0, t.param(s0)); }, {&s0});
            for (double slope : {0.2, -0.5}) {
                require_same([&](Tape<double>& t) { return gat_attention(g, 0, t.param(elA), t.param(erB), slope); },
                             [&](Tape<double>& t) { return reference::gat_attention(g, 0, t.param(elA), t.param(erB), slope); },
                             {&elA, &erB});
                // el and er also feed a later op: gat_attention's backward adds to gradients already there
                require_same([&](Tape<double>& t) {
                    Var<double> el = t.param(elA), er = t.param(erB);
                    return add(gat_attention(g, 0, el, er, slope), u_add_v(g, 0, el, er));
                }, [&](Tape<double>& t) {
                    Var<double> el = t.param(elA), er = t.param(erB);
                    return add(reference::gat_attention(g, 0, el, er, slope), reference::u_add_v(g, 0, el, er));
                }, {&elA, &erB});
                // one side constant: each backward pass alone
                require_same([&](Tape<double>& t) { return gat_attention(g, 0, t.constant(elA.value), t.param(erB), slope); },
                             [&](Tape<double>& t) {
                                 return reference::gat_attention(g, 0, t.constant(elA.value), t.param(erB), slope);
                             }, {&erB});
                require_same([&](Tape<double>& t) { return gat_attention(g, 0, t.param(elA), t.constant(erB.value), slope); },
                             [&](Tape<double>& t) {
                                 return reference::gat_attention(g, 0, t.param(elA), t.constant(erB.value), slope);
                             }, {&elA});
            }
            // all relations into B, including the empty one
            auto fused_sum = [&](Tape<double>& t) {
                return u_mul_e_sum<double>(g, {0, 1, 2, 3}, {t.param(XA), t.param(XC), t.param(XB), t.param(XA2)},
                                           {edge_softmax(g, 0, t.param(s0)), t.param(a1), t.param(s2), t.param(s3)});
            };
            auto ref_sum = [&](Tape<double>& t) {
                return reference::u_mul_e_sum<double>(
                    g, {0, 1, 2, 3}, {t.param(XA), t.param(XC), t.param(XB), t.param(XA2)},
                    {reference::edge_softmax(g, 0, t.param(s0)), t.param(a1), t.param(s2), t.param(s3)});
            };
            require_same(fused_sum, ref_sum, {&XA, &XC, &XB, &XA2, &s0, &a1, &s2});
            // a subset of the relations into B takes the per-relation path instead of the merged index
            require_same([&](Tape<double>& t) {
                return u_mul_e_sum<double>(g, {2, 1}, {t.param(XB), t.param(XC)}, {t.param(s2), t.param(a1)});
            }, [&](Tape<double>& t) {
                return reference::u_mul_e_sum<double>(g, {2, 1}, {t.param(XB), t.param(XC)}, {t.param(s2), t.param(a1)});
            }, {&XB, &XC, &s2, &a1});
            // only the features or only the weights need a gradient: the one-sided backward passes
            require_same([&](Tape<double>& t) {
                return u_mul_e_sum<double>(g, {2, 1}, {t.constant(XB.value), t.param(XC)}, {t.param(s2), t.constant(a1.value)});
            }, [&](Tape<double>& t) {
                return reference::u_mul_e_sum<double>(g, {2, 1}, {t.constant(XB.value), t.param(XC)},
                                                      {t.param(s2), t.constant(a1.value)});
            }, {&XC, &s2});
            for (int r : {0, 1, 3, 4}) {
                Parameter<double>& X = r == 1 ? XC : (r == 4 ? XB : XA);
                require_same([&](Tape<double>& t) { return copy_u_sum(g, r, t.param(X)); },
                             [&](Tape<double>& t) { return reference::copy_u_sum(g, r, t.param(X)); }, {&X});
                require_same([&](Tape<double>& t) { return copy_u_mean(g, r, t.param(X)); },
                             [&](Tape<double>& t) { return reference::copy_u_mean(g, r, t.param(X)); }, {&X});
                require_same([&](Tape<double>& t) { return copy_u_max(g, r, t.param(X)); },
                             [&](Tape<double>& t) { return reference::copy_u_max(g, r, t.param(X)); }, {&X});
            }
        }
    }
}

TEST_CASE("float u_mul_e_sum at the vectorised head widths equals the double reference; on AVX-512 the "
          "weights' gradient sums each head in lane order", "[graph][mp][float]") {
    // The float kernels take fixed-width paths for F = 8, 16, 32, 64 (and four heads of 16 at
    // once on AVX-512), which the double tests above never reach.
    HeteroGraph g = random_graph(40, 37, 29, 300, 5);
    const std::vector<int> rels = {0, 1};  // (A, ab, B) and (C, cb, B), both into B
    for (int K : {1, 3, 4, 5, 8}) {
        for (int F : {7, 8, 16, 32, 64}) {
            INFO("heads " << K << " x width " << F);
            const Parameter<double> Xd[2] = {rnd("XA", g.num_nodes(0), K * F, 11), rnd("XC", g.num_nodes(2), K * F, 12)};
            const Parameter<double> Ad[2] = {rnd("a0", g.num_edges(0), K, 13), rnd("a1", g.num_edges(1), K, 14)};
            const Matd Gd = rnd("G", g.num_nodes(1), K * F, 15).value;
            // the double reference on the float inputs' exact values
            auto f2d = [](const Matd& m) { return Matd(m.cast<float>().cast<double>()); };
            Tape<double> td;
            std::vector<Var<double>> xd, ad;
            for (int i = 0; i < 2; ++i) {
                xd.push_back(td.constant(f2d(Xd[i].value)));
                ad.push_back(td.constant(f2d(Ad[i].value)));
            }
            Parameter<double> PX[2] = {{"x0", f2d(Xd[0].value)}, {"x1", f2d(Xd[1].value)}};
            Parameter<double> PA[2] = {{"a0", f2d(Ad[0].value)}, {"a1", f2d(Ad[1].value)}};
            Var<double> ref = reference::u_mul_e_sum<double>(g, rels, {td.param(PX[0]), td.param(PX[1])},
                                                             {td.param(PA[0]), td.param(PA[1])});
            td.backward(ref, f2d(Gd));
            Tape<float> tf;
            Parameter<float> QX[2] = {{"x0", Xd[0].value.cast<float>()}, {"x1", Xd[1].value.cast<float>()}};
            Parameter<float> QA[2] = {{"a0", Ad[0].value.cast<float>()}, {"a1", Ad[1].value.cast<float>()}};
            Var<float> out = u_mul_e_sum<float>(g, rels, {tf.param(QX[0]), tf.param(QX[1])},
                                               {tf.param(QA[0]), tf.param(QA[1])});
            const Matf Gf = Gd.cast<float>();
            tf.backward(out, Gf);
            auto close = [](const Matf& a, const Matd& b) {  // float rounding of sums of a few hundred terms
                REQUIRE(a.rows() == b.rows());
                REQUIRE(a.cols() == b.cols());
                const double tol = 1e-5 * std::max(1.0, b.cwiseAbs().maxCoeff());
                return (a.cast<double>() - b).cwiseAbs().maxCoeff() <= tol;
            };
            REQUIRE(close(out.value(), ref.value()));
            for (int i = 0; i < 2; ++i) {
                REQUIRE(close(QX[i].grad, PX[i].grad));
                REQUIRE(close(QA[i].grad, PA[i].grad));
            }
#if defined(__AVX512F__)
            if (F == 16) {  // d a[e, k] = ((0 + p_0) + p_1) + ... + p_15, p_f = X[src e, kF+f] G[dst e, kF+f] rounded
                for (int i = 0; i < 2; ++i) {
                    const Relation& rel = g.relation(rels[size_t(i)]);
                    const Matf Xf = QX[i].value;
                    for (int e = 0; e < rel.num_edges(); ++e) {
                        const int ie = rel.position[size_t(e)];  // the internal id of given edge e
                        const int u = rel.src[size_t(ie)], j = rel.dst[size_t(ie)];
                        for (int k = 0; k < K; ++k) {
                            volatile float acc = 0.0f;  // volatile: no fused multiply-add, no reordering
                            for (int f = 0; f < 16; ++f) {
                                volatile float p = Xf(u, k * 16 + f) * Gf(j, k * 16 + f);
                                acc = acc + p;
                            }
                            REQUIRE(QA[i].grad(e, k) == acc);
                        }
                    }
                }
            }
#endif
        }
    }
}

TEST_CASE("u_mul_e_sum and u_mean_sum relation by relation (tables beyond the cache) give the destination-major bits",
          "[graph][mp]") {
    HeteroGraph g = random_graph(30, 25, 20, 200, 9);
    const long saved = graph::sorted::relation_major_above();
    for (const std::vector<int>& rels : {std::vector<int>{0, 1, 2, 3}, std::vector<int>{2, 1}}) {
        for (const bool mean : {false, true}) {
            for (const bool with_base : {false, true}) {
                INFO("relations " << rels.size() << ", mean " << mean << ", base " << with_base);
                auto run = [&](long above) {
                    graph::sorted::relation_major_above() = above;
                    Tape<float> t;
                    std::vector<Parameter<float>> X, A;
                    for (size_t i = 0; i < rels.size(); ++i) {
                        X.emplace_back("x", rnd("x", g.num_nodes(g.relation(rels[i]).src_type), 8, 50 + i).value.cast<float>());
                        A.emplace_back("a", rnd("a", g.num_edges(rels[i]), 2, 60 + i).value.cast<float>());
                    }
                    Parameter<float> B("b", rnd("b", g.num_dst_nodes(1), 8, 70).value.cast<float>());
                    std::vector<Var<float>> xs, as;
                    for (size_t i = 0; i < rels.size(); ++i) xs.push_back(t.param(X[i])), as.push_back(t.param(A[i]));
                    const Var<float> base = with_base ? t.param(B) : Var<float>();
                    Var<float> out = mean ? graph::sorted::u_mean_sum<float>(g, rels, xs, base)
                                          : graph::sorted::u_mul_e_sum<float>(g, rels, xs, as, base);
                    t.backward(out, rnd("g", out.rows(), out.cols(), 80).value.cast<float>());
                    std::vector<Matf> res = {out.value(), B.grad};
                    for (auto& x : X) res.push_back(x.grad);
                    for (auto& a : A) res.push_back(a.grad);
                    return res;
                };
                // the tables here are under 1 KiB: above 1 GiB none go relation by relation; above the
                // largest one's size, all do (together they outgrow it, none alone)
                long total = 0, largest = 0;
                for (int r : rels) {
                    const long bytes = long(g.num_nodes(g.relation(r).src_type)) * 8 * long(sizeof(float));
                    total += bytes, largest = std::max(largest, bytes);
                }
                REQUIRE(total > largest);
                const auto by_destination = run(1 << 30), by_relation = run(largest);
                graph::sorted::relation_major_above() = saved;
                REQUIRE(by_destination.size() == by_relation.size());
                for (size_t k = 0; k < by_destination.size(); ++k) {
                    INFO("result " << k);
                    REQUIRE(by_destination[k].cwiseNotEqual(by_relation[k]).count() == 0);
                }
                REQUIRE(by_destination[0].cwiseAbs().maxCoeff() > 0);
            }
        }
    }
    graph::sorted::relation_major_above() = saved;
}

TEST_CASE("u_mean_sum equals u_mul_e_sum with 1 / in-degree weights, bit for bit, values and gradients",
          "[graph][mp]") {
    HeteroGraph g = random_graph(30, 25, 20, 200, 8);
    auto mean_weights = [&](int r) {  // internal order
        const Relation& rel = g.relation(r);
        Matd w(rel.num_edges(), 1);
        for (size_t j = 0; j + 1 < rel.in_ptr.size(); ++j)
            for (int e = rel.in_ptr[j]; e < rel.in_ptr[j + 1]; ++e) w(e, 0) = 1.0 / double(rel.in_ptr[j + 1] - rel.in_ptr[j]);
        return w;
    };
    const int F = 16;
    for (const std::vector<int>& rels : {std::vector<int>{0, 1, 2, 3}, std::vector<int>{2, 1}, std::vector<int>{0}}) {
        for (const bool with_base : {false, true}) {
            for (const bool used_rows : {false, true}) {
                INFO("relations " << rels.size() << ", base " << with_base << ", used-source rows " << used_rows);
                std::vector<Parameter<double>> P;
                for (size_t i = 0; i < rels.size(); ++i) {
                    const int r = rels[i];
                    const int rows = used_rows ? g.used_sources(r).size() : g.num_nodes(g.relation(r).src_type);
                    P.push_back(rnd("x", rows, F, 20 + i));
                }
                Parameter<double> B = rnd("b", g.num_dst_nodes(1), F, 30);
                auto run = [&](bool mean, auto tag) {
                    using T = decltype(tag);
                    Tape<T> t;
                    std::vector<Parameter<T>> Q;
                    for (auto& p : P) Q.emplace_back("x", p.value.template cast<T>());
                    Parameter<T> QB("b", B.value.template cast<T>());
                    std::vector<Var<T>> xs, ws;
                    for (size_t i = 0; i < rels.size(); ++i) {
                        xs.push_back(t.param(Q[i]));
                        ws.push_back(t.constant(mean_weights(rels[i]).template cast<T>()));
                    }
                    const Var<T> base = with_base ? t.param(QB) : Var<T>();
                    Var<T> out = mean ? graph::sorted::u_mean_sum<T>(g, rels, xs, base)
                                      : graph::sorted::u_mul_e_sum<T>(g, rels, xs, ws, base);
                    const Mat<T> G = rnd("g", out.rows(), out.cols(), 40).value.template cast<T>();
                    t.backward(out, G);
                    std::vector<Mat<T>> res = {out.value(), QB.grad};
                    for (auto& q : Q) res.push_back(q.grad);
                    return res;
                };
                const auto fa = run(true, 0.0f), fb = run(false, 0.0f);  // float, then double
                for (size_t k = 0; k < fa.size(); ++k) REQUIRE(fa[k].cwiseNotEqual(fb[k]).count() == 0);
                const auto da = run(true, 0.0), db = run(false, 0.0);
                for (size_t k = 0; k < da.size(); ++k) REQUIRE(da[k].cwiseNotEqual(db[k]).count() == 0);
                REQUIRE(da[0].cwiseAbs().maxCoeff() > 0);
            }
        }
    }
    Tape<double> t;
    REQUIRE_THROWS_WITH(graph::sorted::u_mean_sum<double>(g, {0, 1}, {t.constant(Matd::Zero(30, 4))}),
                        "u_mean_sum: 2 relations but 1 feature tensors");
}

TEST_CASE("fused kernels equal their references on two threads (their parallel passes)", "[graph][mp][threads]") {
    // 6000 edges a relation x 4 heads: above hn::kParallelWork, so every kernel splits its loops
    HeteroGraph g = random_graph(300, 400, 200, 6000, 31);
    const int K = 4;
    Inputs in(g, K, 4);
    auto& [XA, XC, XB, XA2, elA, erB, s0, a1, s2, s3] = in;
    REQUIRE(long(g.num_edges(0)) * K >= hn::kParallelWork);
    omp_set_num_threads(2);
    require_same([&](Tape<double>& t) { return u_add_v(g, 0, t.param(elA), t.param(erB)); },
                 [&](Tape<double>& t) { return reference::u_add_v(g, 0, t.param(elA), t.param(erB)); }, {&elA, &erB});
    require_same([&](Tape<double>& t) { return edge_softmax(g, 0, t.param(s0)); },
                 [&](Tape<double>& t) { return reference::edge_softmax(g, 0, t.param(s0)); }, {&s0});
    require_same([&](Tape<double>& t) {
        Var<double> el = t.param(elA), er = t.param(erB);
        return add(gat_attention(g, 0, el, er, 0.2), u_add_v(g, 0, el, er));
    }, [&](Tape<double>& t) {
        Var<double> el = t.param(elA), er = t.param(erB);
        return add(reference::gat_attention(g, 0, el, er, 0.2), reference::u_add_v(g, 0, el, er));
    }, {&elA, &erB});
    require_same([&](Tape<double>& t) { return gat_attention(g, 0, t.param(elA), t.constant(erB.value), 0.2); },
                 [&](Tape<double>& t) { return reference::gat_attention(g, 0, t.param(elA), t.constant(erB.value), 0.2); },
                 {&elA});
    require_same([&](Tape<double>& t) {
        return u_mul_e_sum<double>(g, {0, 1, 2, 3}, {t.param(XA), t.param(XC), t.param(XB), t.param(XA2)},
                                   {gat_attention(g, 0, t.param(elA), t.param(erB), 0.2), t.param(a1), t.param(s2), t.param(s3)});
    }, [&](Tape<double>& t) {
        return reference::u_mul_e_sum<double>(
            g, {0, 1, 2, 3}, {t.param(XA), t.param(XC), t.param(XB), t.param(XA2)},
            {reference::gat_attention(g, 0, t.param(elA), t.param(erB), 0.2), t.param(a1), t.param(s2), t.param(s3)});
    }, {&XA, &XC, &XB, &XA2, &elA, &erB, &a1, &s2});
    require_same([&](Tape<double>& t) {
        return u_mul_e_sum<double>(g, {2, 1}, {t.constant(XB.value), t.param(XC)}, {t.param(s2), t.constant(a1.value)});
    }, [&](Tape<double>& t) {
        return reference::u_mul_e_sum<double>(g, {2, 1}, {t.constant(XB.value), t.param(XC)}, {t.param(s2), t.constant(a1.value)});
    }, {&XC, &s2});
    require_same([&](Tape<double>& t) { return copy_u_mean(g, 0, t.param(XA)); },
                 [&](Tape<double>& t) { return reference::copy_u_mean(g, 0, t.param(XA)); }, {&XA});
    omp_set_num_threads(omp_get_num_procs());
}

TEST_CASE("used_sources: each relation's sources with an edge, ascending, with local ids and their CSR", "[graph][store]") {
    HeteroGraph g = random_graph(40, 10, 5, 12, 3);  // 12 edges from 40 A nodes: most unused
    for (int r = 0; r < g.schema().num_edge_types(); ++r) {
        const Relation& rel = g.relation(r);
        const UsedSources& us = g.used_sources(r);
        REQUIRE(&us == &g.used_sources(r));  // built once, kept
        std::set<int> with_edges(rel.src.begin(), rel.src.end());
        REQUIRE(us.ids == std::vector<int>(with_edges.begin(), with_edges.end()));
        REQUIRE(us.local.size() == rel.src.size());
        for (size_t e = 0; e < rel.src.size(); ++e) REQUIRE(us.ids[size_t(us.local[e])] == rel.src[e]);
        REQUIRE(us.out_ptr.size() == us.ids.size() + 1);
        for (int i = 0; i < us.size(); ++i) {
            const int u = us.ids[size_t(i)];
            REQUIRE(us.out_ptr[size_t(i) + 1] - us.out_ptr[size_t(i)] == rel.out_ptr[size_t(u) + 1] - rel.out_ptr[size_t(u)]);
            REQUIRE(us.out_ptr[size_t(i)] == rel.out_ptr[size_t(u)]);
        }
    }
    REQUIRE(g.used_sources(0).size() < g.num_nodes(0));
    REQUIRE(g.used_sources(3).size() == 0);  // the empty relation
    REQUIRE_THROWS_WITH(g.used_sources(9), "used_sources: edge type id 9 is outside [0, 5)");
    REQUIRE_THROWS_WITH(HeteroGraph().used_sources(0), Catch::Contains("the graph is empty"));
}

TEST_CASE("a source tensor with a row per used source gives the values and gradients of the full one",
          "[graph][mp]") {
    // gat_attention's el and u_mul_e_sum's X per relation, given as gather_rows(full, used ids):
    // the same values and, through the gather, the same gradients of the full tensors
    auto run = [](const HeteroGraph& g) {
        Inputs in(g, 2, 3);
        auto& [XA, XC, XB, XA2, elA, erB, s0, a1, s2, s3] = in;
        auto used = [&](int r, const Var<double>& x) { return gather_rows(x, g.used_sources(r).ids); };
        REQUIRE(g.used_sources(0).size() < g.num_nodes(0));
        require_same([&](Tape<double>& t) { return gat_attention(g, 0, used(0, t.param(elA)), t.param(erB), 0.2); },
                     [&](Tape<double>& t) { return gat_attention(g, 0, t.param(elA), t.param(erB), 0.2); }, {&elA, &erB});
        // every relation into B (the merged walk), used rows for some, all rows for others
        auto sum = [&](Tape<double>& t, bool compact) {
            Var<double> xa = t.param(XA), xb = t.param(XB), xa2 = t.param(XA2);
            if (compact) xa = used(0, xa), xb = used(2, xb), xa2 = used(3, xa2);
            return u_mul_e_sum<double>(g, {0, 1, 2, 3}, {xa, t.param(XC), xb, xa2},
                                       {gat_attention(g, 0, compact ? used(0, t.param(elA)) : t.param(elA), t.param(erB), 0.2),
                                        t.param(a1), t.param(s2), t.param(s3)});
        };
        require_same([&](Tape<double>& t) { return sum(t, true); }, [&](Tape<double>& t) { return sum(t, false); },
                     {&XA, &XC, &XB, &XA2, &elA, &erB, &a1, &s2});
        // the per-relation walk, and the backward pass for the weights alone
        require_same([&](Tape<double>& t) {
            return u_mul_e_sum<double>(g, {2, 1}, {used(2, t.param(XB)), t.param(XC)}, {t.param(s2), t.param(a1)});
        }, [&](Tape<double>& t) {
            return u_mul_e_sum<double>(g, {2, 1}, {t.param(XB), t.param(XC)}, {t.param(s2), t.param(a1)});
        }, {&XB, &XC, &s2, &a1});
        require_same([&](Tape<double>& t) {
            return u_mul_e_sum<double>(g, {2}, {used(2, t.constant(XB.value))}, {t.param(s2)});
        }, [&](Tape<double>& t) { return u_mul_e_sum<double>(g, {2}, {t.constant(XB.value)}, {t.param(s2)}); }, {&s2});
    };
    SECTION("one thread") { run(random_graph(40, 30, 5, 25, 11)); }
    SECTION("two threads, above the parallel threshold") {
        HeteroGraph g = random_graph(15000, 5000, 800, 10000, 12);
        REQUIRE(long(g.num_edges(0)) * 2 >= hn::kParallelWork);  // 2 heads: the attention's passes split too
        omp_set_num_threads(2);
        run(g);
        omp_set_num_threads(omp_get_num_procs());
    }
}

TEST_CASE("used-source rows pass gradcheck; a tensor of neither row count is refused naming used_sources",
          "[graph][mp][grad][errors]") {
    HeteroGraph g = random_graph(9, 6, 3, 5, 21);
    const int K = 2, F = 3;
    const UsedSources& u0 = g.used_sources(0);
    REQUIRE(u0.size() < g.num_nodes(0));
    auto XA = rnd("XA", u0.size(), K * F, 1), el = rnd("el", u0.size(), K, 3), er = rnd("er", 6, K, 4);
    auto XC = rnd("XC", g.used_sources(1).size(), K * F, 2), a1 = rnd("a1", g.num_edges(1), K, 5);
    auto r = gradcheck([&](Tape<double>& t) {
        return u_mul_e_sum<double>(g, {0, 1}, {t.param(XA), t.param(XC)},
                                   {gat_attention(g, 0, t.param(el), t.param(er), 0.2), t.param(a1)});
    }, {&XA, &XC, &el, &er, &a1});
    INFO(r.message);
    REQUIRE(r.ok);
    Tape<double> t;
    const std::string ns = std::to_string(g.num_nodes(0)), nu = std::to_string(u0.size());
    REQUIRE_THROWS_WITH(gat_attention(g, 0, t.constant(Matd::Zero(u0.size() + 1, K)), t.constant(er.value), 0.2),
                        "gat_attention: source term of (A, ab, B) is (" + std::to_string(u0.size() + 1) +
                            "x2) but needs " + ns + " rows (one per source node) or " + nu +
                            " (one per source the relation uses, used_sources)");
}

TEST_CASE("fused kernels pass gradcheck against central differences", "[graph][mp][grad]") {
    HeteroGraph g = random_graph(5, 6, 3, 14, 21);
    const int K = 2, F = 3;
    auto XA = rnd("XA", 5, K * F, 1), XC = rnd("XC", 3, K * F, 2), el = rnd("el", 5, K, 3), er = rnd("er", 6, K, 4);
    auto a1 = rnd("a1", g.num_edges(1), K, 5);
    auto check = [](auto f, std::vector<Parameter<double>*> ps) {
        auto r = gradcheck(f, ps);
        INFO(r.message);
        REQUIRE(r.ok);
    };
    check([&](Tape<double>& t) { return u_add_v(g, 0, t.param(el), t.param(er)); }, {&el, &er});
    check([&](Tape<double>& t) { return edge_softmax(g, 0, leaky_relu(u_add_v(g, 0, t.param(el), t.param(er)), 0.2)); },
          {&el, &er});
    check([&](Tape<double>& t) { return gat_attention(g, 0, t.param(el), t.param(er), 0.2); }, {&el, &er});
    check([&](Tape<double>& t) {
        return u_mul_e_sum<double>(g, {0, 1}, {t.param(XA), t.param(XC)},
                                   {edge_softmax(g, 0, u_add_v(g, 0, t.param(el), t.param(er))), t.param(a1)});
    }, {&XA, &XC, &el, &er, &a1});
    check([&](Tape<double>& t) { return copy_u_sum(g, 0, t.param(XA)); }, {&XA});
    check([&](Tape<double>& t) { return copy_u_mean(g, 1, t.param(XC)); }, {&XC});
    check([&](Tape<double>& t) { return copy_u_max(g, 0, t.param(XA)); }, {&XA});
    check([&](Tape<double>& t) { return add_n<double>({t.param(XA), t.param(XA), scale(t.param(XA), 2.0)}); }, {&XA});
}

TEST_CASE("u_mul_e_sum with a base equals base + u_mul_e_sum, on the merged and the per-relation walk",
          "[graph][mp][grad]") {
    HeteroGraph g = random_graph(9, 7, 3, 20, 31);
    const int K = 2, F = 3;
    Inputs in(g, K, F);
    auto& [XA, XC, XB, XA2, elA, erB, s0, a1, s2, s3] = in;
    auto base = rnd("base", g.num_nodes(1), K * F, 12);
    for (bool merged : {true, false}) {
        INFO((merged ? "every relation into B" : "two of them"));
        const std::vector<int> rels = merged ? std::vector<int>{0, 1, 2, 3} : std::vector<int>{2, 1};
        auto X = [&](Tape<double>& t) {
            return merged ? std::vector<Var<double>>{t.param(XA), t.param(XC), t.param(XB), t.param(XA2)}
                          : std::vector<Var<double>>{t.param(XB), t.param(XC)};
        };
        auto A = [&](Tape<double>& t) {
            return merged ? std::vector<Var<double>>{t.param(s0), t.param(a1), t.param(s2), t.param(s3)}
                          : std::vector<Var<double>>{t.param(s2), t.param(a1)};
        };
        // the base also read by another op: its gradient adds to what is there
        require_same([&](Tape<double>& t) {
            Var<double> b = t.param(base);
            return add(sorted::u_mul_e_sum<double>(g, rels, X(t), A(t), b), b);
        }, [&](Tape<double>& t) {
            Var<double> b = t.param(base);
            return add(add(b, sorted::u_mul_e_sum<double>(g, rels, X(t), A(t))), b);
        }, {&XA, &XC, &XB, &XA2, &s0, &a1, &s2, &base});
    }
    auto r = gradcheck([&](Tape<double>& t) {
        return sorted::u_mul_e_sum<double>(g, {2, 1}, {t.param(XB), t.param(XC)}, {t.param(s2), t.param(a1)}, t.param(base));
    }, {&XB, &XC, &s2, &a1, &base});
    INFO(r.message);
    REQUIRE(r.ok);
    Tape<double> t;
    REQUIRE_THROWS_WITH(sorted::u_mul_e_sum<double>(g, {2}, {t.constant(XB.value)}, {t.constant(s2.value)},
                                                    t.constant(Matd::Zero(7, 5))),
                        "u_mul_e_sum: the base (7x5) is not (7x6) (a row per destination, the features' width)");
}

TEST_CASE("gat_attention_from_features equals gat_attention of two head_dots, and passes gradcheck",
          "[graph][mp][grad]") {
    // relation 0 is (A, ab, B): x_src per A node (or per used source), x_dst per B node
    auto run = [](const HeteroGraph& g, int K, int F, double slope) {
        INFO("K " << K << ", F " << F << ", slope " << slope);
        auto xs = rnd("xs", g.num_nodes(0), K * F, 1), xd = rnd("xd", g.num_nodes(1), K * F, 2);
        auto as = rnd("as", 1, K * F, 3), ad = rnd("ad", 1, K * F, 4);
        auto composed = [&](Tape<double>& t, const Var<double>& x_src, const Var<double>& x_dst) {
            return sorted::gat_attention(g, 0, head_dot(x_src, t.param(as), K), head_dot(x_dst, t.param(ad), K), slope);
        };
        auto fused = [&](Tape<double>& t, const Var<double>& x_src, const Var<double>& x_dst) {
            return sorted::gat_attention_from_features(g, 0, x_src, t.param(as), x_dst, t.param(ad), K, slope);
        };
        require_same([&](Tape<double>& t) { return fused(t, t.param(xs), t.param(xd)); },
                     [&](Tape<double>& t) { return composed(t, t.param(xs), t.param(xd)); }, {&xs, &xd, &as, &ad});
        // the features also feed a later op (the backward adds to gradients already there), one side constant
        require_same([&](Tape<double>& t) {
            Var<double> x = t.param(xs);
            return add(fused(t, x, t.constant(xd.value)), sorted::u_add_v(g, 0, head_dot(x, t.param(ad), K), head_dot(t.param(xd), t.param(as), K)));
        }, [&](Tape<double>& t) {
            Var<double> x = t.param(xs);
            return add(composed(t, x, t.constant(xd.value)), sorted::u_add_v(g, 0, head_dot(x, t.param(ad), K), head_dot(t.param(xd), t.param(as), K)));
        }, {&xs, &xd, &as, &ad});
        // a source tensor with one row per used source
        auto used = [&](const Var<double>& x) { return gather_rows(x, g.used_sources(0).ids); };
        require_same([&](Tape<double>& t) { return fused(t, used(t.param(xs)), t.param(xd)); },
                     [&](Tape<double>& t) { return composed(t, t.param(xs), t.param(xd)); }, {&xs, &xd, &as, &ad});
    };
    HeteroGraph g = random_graph(9, 7, 3, 20, 31);
    REQUIRE(g.used_sources(0).size() < g.num_nodes(0));
    for (int K : {1, 4})
        for (double slope : {0.2, -0.5}) run(g, K, K == 1 ? 5 : 3, slope);
    SECTION("two threads, above the parallel threshold") {
        HeteroGraph big = random_graph(15000, 5000, 800, 10000, 12);
        REQUIRE(long(big.num_edges(0)) * 2 >= hn::kParallelWork);
        omp_set_num_threads(2);
        run(big, 2, 3, 0.2);
        omp_set_num_threads(omp_get_num_procs());
    }
    SECTION("gradcheck") {
        HeteroGraph small = random_graph(5, 6, 3, 14, 21);
        auto xs = rnd("xs", 5, 6, 1), xd = rnd("xd", 6, 6, 2), as = rnd("as", 1, 6, 3), ad = rnd("ad", 1, 6, 4);
        auto r = gradcheck([&](Tape<double>& t) {
            return sorted::gat_attention_from_features(small, 0, t.param(xs), t.param(as), t.param(xd), t.param(ad), 2, 0.2);
        }, {&xs, &xd, &as, &ad});
        INFO(r.message);
        REQUIRE(r.ok);
    }
    SECTION("bad shapes are refused by name") {
        Tape<double> t;
        const Var<double> xs = t.constant(Matd::Zero(9, 6)), xd = t.constant(Matd::Zero(7, 6)), a = t.constant(Matd::Zero(1, 6));
        REQUIRE_THROWS_WITH(sorted::gat_attention_from_features(g, 0, xs, a, t.constant(Matd::Zero(6, 6)), a, 2, 0.2),
                            "gat_attention_from_features: destination features of (A, ab, B) is (6x6) but needs 7 rows");
        REQUIRE_THROWS_WITH(sorted::gat_attention_from_features(g, 0, xs, t.constant(Matd::Zero(1, 4)), xd, a, 2, 0.2),
                            "gat_attention_from_features: source features (9x6) and attention vector (1x4) with 2 heads: "
                            "need x (N, K*F), a (1, K*F), K >= 1");
        REQUIRE_THROWS_WITH(sorted::gat_attention_from_features(g, 0, xs, a, xd, a, 4, 0.2),
                            Catch::StartsWith("gat_attention_from_features: source features (9x6)"));
    }
}

TEST_CASE("edge softmax: each destination's incoming weights sum to 1 per head, stably; no edges gives nothing",
          "[graph][mp]") {
    HeteroGraph g = random_graph(4, 5, 2, 12, 5);
    Matd s = Matd::Random(g.num_edges(0), 3) * 1000.0;  // huge scores
    Tape<double> t;
    Matd a = sorted::edge_softmax(g, 0, t.constant(s)).value();  // internal order: in_ptr's blocks
    REQUIRE(a.allFinite());
    const Relation& rel = g.relation(0);
    for (int j = 0; j < g.num_nodes(1); ++j) {
        if (rel.in_degree(j) == 0) continue;
        Eigen::RowVectorXd tot = a.middleRows(rel.in_ptr[size_t(j)], rel.in_degree(j)).colwise().sum();
        REQUIRE(tot.isApprox(Eigen::RowVectorXd::Ones(3)));
    }
    // the destination with no incoming edge receives exactly zero from u_mul_e_sum
    Matd X = Matd::Random(4, 6);
    Matd out = sorted::u_mul_e_sum<double>(g, {0}, {t.constant(X)}, {t.constant(a)}).value();
    REQUIRE(out.row(g.num_nodes(1) - 1).isZero());
    REQUIRE(out.allFinite());
}

TEST_CASE("per-edge tensors follow the order the edges were given; graph::sorted uses the internal order",
          "[graph][mp]") {
    auto s = abc_schema();
    // two edges into B given destination-last-first: edge 0 is 0 -> 1, edge 1 is 1 -> 0
    HeteroGraph g(s, {2, 2, 1}, {EdgeList{0, {0, 1}, {1, 0}}});
    REQUIRE_FALSE(g.relation(0).given_sorted);
    REQUIRE(g.relation(0).position == std::vector<int>{1, 0});
    Tape<double> t;
    Matd X(2, 1);
    X << 1, 1;
    Matd w(2, 1);
    w << 1000, 1;  // edge 0's weight, then edge 1's
    Matd y = u_mul_e_sum<double>(g, {0}, {t.constant(X)}, {t.constant(w)}).value();
    REQUIRE(y(1, 0) == 1000.0);  // edge 0 (into node 1) carries 1000
    REQUIRE(y(0, 0) == 1.0);
    // u_add_v's rows are the given edges: el[src] + er[dst]
    Matd el(2, 1), er(2, 1);
    el << 10, 20;
    er << 1, 2;
    Matd sc = u_add_v(g, 0, t.constant(el), t.constant(er)).value();
    REQUIRE(sc(0, 0) == 12.0);  // edge 0: 0 -> 1
    REQUIRE(sc(1, 0) == 21.0);  // edge 1: 1 -> 0
    // graph::sorted takes and returns the internal order (row e = Relation::src[e] -> dst[e])
    Matd ss = sorted::u_add_v(g, 0, t.constant(el), t.constant(er)).value();
    REQUIRE(ss(0, 0) == 21.0);
    REQUIRE(ss(1, 0) == 12.0);
    Matd ws(2, 1);
    ws << 1, 1000;
    REQUIRE(sorted::u_mul_e_sum<double>(g, {0}, {t.constant(X)}, {t.constant(ws)}).value() == y);
    // on a larger unsorted graph: each given-order op is its sorted twin, permuted
    HeteroGraph r = random_graph(4, 5, 2, 12, 7);
    const Relation& rel = r.relation(0);
    REQUIRE_FALSE(rel.given_sorted);
    Matd A = Matd::Random(4, 2), B = Matd::Random(5, 2), S = Matd::Random(rel.num_edges(), 2);
    Matd given = u_add_v(r, 0, t.constant(A), t.constant(B)).value();
    Matd internal = sorted::u_add_v(r, 0, t.constant(A), t.constant(B)).value();
    Matd soft_given = edge_softmax(r, 0, t.constant(S)).value();
    Matd S_internal(S.rows(), S.cols());
    for (int e = 0; e < rel.num_edges(); ++e) S_internal.row(e) = S.row(rel.input_order[size_t(e)]);
    Matd soft_internal = sorted::edge_softmax(r, 0, t.constant(S_internal)).value();
    for (int e = 0; e < rel.num_edges(); ++e) {
        REQUIRE(internal.row(e) == given.row(rel.input_order[size_t(e)]));
        REQUIRE(soft_internal.row(e) == soft_given.row(rel.input_order[size_t(e)]));
    }
}

TEST_CASE("sort_by_destination gives the internal order, so the graph needs no permutation", "[graph][store]") {
    auto s = abc_schema();
    EdgeList el{0, {2, 0, 1, 0}, {3, 1, 1, 0}};
    sort_by_destination(el);
    REQUIRE(el.dst == std::vector<int>{0, 1, 1, 3});
    REQUIRE(el.src == std::vector<int>{0, 0, 1, 2});  // stable: the two edges into 1 keep their order
    HeteroGraph g(s, {3, 4, 1}, {el});
    REQUIRE(g.relation(0).given_sorted);
    EdgeList bad{0, {1, 2}, {0}};
    REQUIRE_THROWS_WITH(sort_by_destination(bad), "sort_by_destination: 2 sources but 1 destinations");
}

TEST_CASE("message passing refuses mismatched shapes naming the relation", "[graph][mp][errors]") {
    HeteroGraph g = random_graph(4, 5, 2, 12, 5);
    Tape<float> t;
    auto X = t.constant(Matf::Zero(3, 4));  // A has 4 nodes, not 3
    REQUIRE_THROWS_WITH(copy_u_sum(g, 0, X), "copy_u_sum: X (source features of (A, ab, B)) is (3x4) but needs 4 rows");
    auto XA = t.constant(Matf::Zero(4, 6));
    REQUIRE_THROWS_WITH(u_mul_e_sum<float>(g, {0, 4}, {XA, XA}, {t.constant(Matf::Zero(g.num_edges(0), 2)),
                                                             t.constant(Matf::Zero(g.num_edges(4), 2))}),
                        "u_mul_e_sum: (B, ba, A) does not end at B like the first relation");
    REQUIRE_THROWS_WITH(u_mul_e_sum<float>(g, {0}, {XA}, {t.constant(Matf::Zero(g.num_edges(0), 4))}),
                        "u_mul_e_sum: features (4x6) do not split into 4 heads");
    REQUIRE_THROWS_AS(edge_softmax(g, 7, XA), ShapeError);
}

TEST_CASE("ops own the graphs they ran on: a graph freed before backward is fine; an empty graph is refused",
          "[graph][mp][errors]") {
    Parameter<float> x("x", Matf::Random(4, 6));
    Tape<float> t;
    Var<float> out;
    Matf want;
    {
        HeteroGraph g = random_graph(4, 5, 2, 12, 5);
        out = copy_u_sum(g, 0, t.param(x));  // (A, ab, B): 5 rows
        want = out.value();
    }  // g is gone; the tape's node keeps what backward needs
    x.grad.setZero();
    t.backward(out, Matf::Ones(out.rows(), out.cols()));
    // each A node's gradient row is its out-degree in (A, ab, B)
    HeteroGraph same = random_graph(4, 5, 2, 12, 5);
    for (int u = 0; u < 4; ++u) {
        const Relation& rel = same.relation(0);
        REQUIRE(x.grad(u, 0) == float(rel.out_ptr[size_t(u) + 1] - rel.out_ptr[size_t(u)]));
    }
    HeteroGraph empty;
    REQUIRE(empty.empty());
    REQUIRE_THROWS_WITH(copy_u_sum(empty, 0, t.param(x)), Catch::StartsWith("copy_u_sum: the graph is empty"));
    HeteroGraph moved = random_graph(4, 5, 2, 12, 5), to = std::move(moved);
    REQUIRE_THROWS_WITH(moved.num_nodes(0), Catch::Contains("the graph is empty (default-constructed or moved-from)"));
    REQUIRE(to.num_nodes(0) == 4);
}

// ---------------------------------------------------------------- graph files
namespace {
std::string graph_path(const char* name) {
    const auto dir = std::filesystem::temp_directory_path() / "hetnet-test-graph-files";
    std::filesystem::create_directories(dir);
    return (dir / name).string();
}
// The message of load_graph on a file holding `text`.
std::string load_error(const std::string& text) {
    const std::string p = graph_path("bad.graph");
    io::write_file_atomic(p, text);
    try {
        load_graph(p);
    } catch (const std::runtime_error& e) {
        return std::string(e.what()).substr(p.size());  // drop the path: ":LINE: what"
    }
    return "(loaded)";
}
}  // namespace

TEST_CASE("graph files: a saved graph loads back equal, edges in their given order", "[graph][files]") {
    HeteroGraph g = random_graph(4, 5, 2, 12, 9);  // unsorted edges, an empty relation (C has 2 nodes)
    const std::string p = graph_path("g.graph");
    save_graph(p, g);
    HeteroGraph h = load_graph(p);
    REQUIRE(h.schema() == g.schema());
    REQUIRE(h.num_nodes() == g.num_nodes());
    for (int r = 0; r < g.schema().num_edge_types(); ++r) {
        INFO(g.schema().edge_type_str(r));
        REQUIRE(h.relation(r).src == g.relation(r).src);
        REQUIRE(h.relation(r).dst == g.relation(r).dst);
        REQUIRE(h.relation(r).input_order == g.relation(r).input_order);
    }
    // per-edge results equal (given order)
    Tape<double> t;
    Matd A = Matd::Random(4, 2), B = Matd::Random(5, 2);
    REQUIRE(u_add_v(h, 0, t.constant(A), t.constant(B)).value() == u_add_v(g, 0, t.constant(A), t.constant(B)).value());
    // a hand-written file with comments and blank lines
    io::write_file_atomic(p, "hetnet-graph 1\n# papers and authors\nnode paper 3\n\nnode author 2\n"
                             "edge author writes paper 3\n0 2\n1 0\n1 1\nedge paper cites paper 0\n");
    HeteroGraph w = load_graph(p);
    REQUIRE(w.schema().str() == "node types paper, author; edge types (author, writes, paper), (paper, cites, paper)");
    REQUIRE(w.num_edges(0) == 3);
    REQUIRE(w.relation(0).input_order == std::vector<int>{1, 2, 0});
}

TEST_CASE("graph files: a saved graph carries a checksum; an edited or truncated one is refused", "[graph][files][errors]") {
    const std::string p = graph_path("sum.graph");
    save_graph(p, random_graph(4, 5, 2, 12, 9));
    const std::string text = io::read_file(p);
    REQUIRE(text.find("\nchecksum fnv1a64 ") != std::string::npos);
    // one edge id changed, still in range: only the checksum can tell
    const size_t at = text.find("edge A ab B");
    const size_t digit = text.find_first_of("0123456789", text.find('\n', at) + 1);
    std::string edited = text;
    edited[digit] = edited[digit] == '0' ? '1' : '0';
    const std::string why = load_error(edited);
    REQUIRE(why.find("the checksum line does not match the content above it") != std::string::npos);
    REQUIRE(why.find("the file was edited or damaged after it was saved") != std::string::npos);
    // a truncated file (the checksum line lost with the last edges), and one cut exactly at a
    // relation's start (every count above it whole): both refused, never read as a smaller graph
    const std::string cut = text.substr(0, text.rfind("\n", text.rfind("checksum") - 2) + 1);
    REQUIRE(load_error(cut).find("its checksum line is missing, though save_graph wrote it") != std::string::npos);
    const size_t second = text.find("\nedge ", text.find("\nedge ") + 1);
    REQUIRE(second != std::string::npos);
    REQUIRE(load_error(text.substr(0, second + 1)).find("the file was cut short") != std::string::npos);
    // the untouched file loads
    REQUIRE(load_error(text) == "(loaded)");
}

TEST_CASE("graph files: every fault is refused naming the line", "[graph][files][errors]") {
    const std::string head = "hetnet-graph 1\nnode A 2\nnode B 3\n";
    REQUIRE(load_error("") == ":0: not a graph file: the first line must be 'hetnet-graph 1'");
    REQUIRE(load_error("hetnet-graph 7\n") == ":1: graph file version 7, this program reads version 1");
    REQUIRE(load_error(head + "node A 4\n") == ":4: node type 'A' is declared twice");
    REQUIRE(load_error(head + "node C -1\n") == ":4: the node count of 'C' -1 is outside [0, 2147483647)");
    REQUIRE(load_error(head + "node C 2x\n") == ":4: the node count of 'C' '2x' is not a whole number");
    REQUIRE(load_error(head + "edge A r Z 1\n0 0\n") == ":4: edge type (A, r, Z): no node type 'Z' above it");
    REQUIRE(load_error(head + "edge A r B 2\n0 1\n") == ":5: (A, r, B) declares 2 edges, the file has 1");
    REQUIRE(load_error(head + "edge A r B 1\n0 1\n1 1\n") == ":6: (A, r, B) declares 1 edges, the file has more");
    REQUIRE(load_error(head + "edge A r B 1\n2 0\n") == ":5: source A 2 is outside [0, 2)");
    REQUIRE(load_error(head + "edge A r B 1\n0 3\n") == ":5: destination B 3 is outside [0, 3)");
    REQUIRE(load_error(head + "edge A r B 1\n0\n") == ":5: an edge is 'SOURCE DESTINATION', got 1 fields");
    REQUIRE(load_error(head + "edge A r B 0\nedge A r B 0\n") == ":5: schema: edge type (A, r, B) already exists");
    REQUIRE(load_error(head + "edge A r B 0\nnode C 1\n") == ":5: node type 'C' is declared after the first edge type");
    REQUIRE(load_error(head + "vertex C 1\n") ==
            ":4: unknown line 'vertex' (allowed: node, edge, and edge lines after an edge)");
    // a name that cannot be written is refused at save, and the old file stays
    const std::string p = graph_path("keep.graph");
    save_graph(p, random_graph(2, 3, 2, 3, 1));
    const std::string before = io::read_file(p);
    auto s = std::make_shared<Schema>();
    s->add_node_type("a b");
    REQUIRE_THROWS_WITH(save_graph(p, HeteroGraph(s, {1}, {})),
                        Catch::Contains("node type name 'a b' cannot be written"));
    REQUIRE(io::read_file(p) == before);
}

// ---------------------------------------------------------------- neighbour sampling
TEST_CASE("sample_neighbors: seeds first, at most fanout in-edges per node and relation, all real edges",
          "[graph][sampling]") {
    HeteroGraph g = random_graph(30, 40, 10, 300, 4);
    const Schema& s = g.schema();
    const std::vector<int> fanout = {3, 2, -1, 0, 4};  // (A,ab,B) 3, r1 2, r2 all, r3 none, r4 4
    Rng rng(1);
    Sample sm = sample_neighbors(g, {{"B", {7, 3, 11}}}, fanout, 2, rng);
    REQUIRE(sm.num_seeds == std::vector<int>{0, 3, 0});
    REQUIRE(std::vector<int>(sm.node_ids[1].begin(), sm.node_ids[1].begin() + 3) == std::vector<int>{7, 3, 11});
    for (int r = 0; r < s.num_edge_types(); ++r) {
        INFO(s.edge_type_str(r));
        const Relation& sub = sm.graph.relation(r);
        const Relation& full = g.relation(r);
        std::map<int, int> per_dst;
        for (int e = 0; e < sub.num_edges(); ++e) {
            const int u = sm.node_ids[size_t(sub.src_type)][size_t(sub.src[size_t(e)])];
            const int j = sm.node_ids[size_t(sub.dst_type)][size_t(sub.dst[size_t(e)])];
            ++per_dst[j];
            int in_full = 0;  // the edge exists in the full graph
            for (int f = full.in_ptr[size_t(j)]; f < full.in_ptr[size_t(j) + 1]; ++f) in_full += full.src[size_t(f)] == u;
            REQUIRE(in_full > 0);
        }
        for (auto [j, k] : per_dst) {
            const int cap = fanout[size_t(r)] < 0 ? full.in_degree(j) : std::min(fanout[size_t(r)], full.in_degree(j));
            REQUIRE(k == cap);  // every expanded node keeps exactly min(fanout, degree)
        }
        if (fanout[size_t(r)] == 0) REQUIRE(sub.num_edges() == 0);
    }
    // the seeds' in-edges of (A, ab, B): each seed keeps min(3, degree)
    for (int lj = 0; lj < 3; ++lj) REQUIRE(sm.graph.relation(0).in_degree(lj) == std::min(3, g.relation(0).in_degree(sm.node_ids[1][size_t(lj)])));
    // deterministic for a seed; another seed samples other edges
    Rng a(5), b(5), c(6);
    Sample s1 = sample_neighbors(g, {{"B", {1, 2}}}, fanout, 2, a), s2 = sample_neighbors(g, {{"B", {1, 2}}}, fanout, 2, b);
    REQUIRE(s1.node_ids == s2.node_ids);
    REQUIRE(s1.graph.relation(0).src == s2.graph.relation(0).src);
    // a fanout per hop: 1 edge per relation for the seeds, then none
    Rng d(2);
    Sample per_hop = sample_neighbors(g, {{"B", {1, 2}}}, {std::vector<int>(5, 1), std::vector<int>(5, 0)}, d);
    for (int r = 0; r < 5; ++r)
        for (int j = 0; j < per_hop.graph.num_nodes(per_hop.graph.relation(r).dst_type); ++j)
            REQUIRE(per_hop.graph.relation(r).in_degree(j) <= 1);
    for (int r = 0; r < 5; ++r) {  // only the two seeds (local ids 0, 1 of B) were expanded
        const Relation& rel = per_hop.graph.relation(r);
        for (int e = 0; e < rel.num_edges(); ++e) {
            REQUIRE(rel.dst_type == 1);
            REQUIRE(rel.dst[size_t(e)] < 2);
        }
    }
    REQUIRE(per_hop.graph.total_edges() > 0);
    // zero hops: the seeds alone, no edges
    Sample none = sample_neighbors(g, {{"A", {0}}, {"B", {0}}}, fanout, 0, c);
    REQUIRE(none.graph.total_edges() == 0);
    REQUIRE(none.graph.num_nodes() == std::vector<int>{1, 1, 0});
}

TEST_CASE("sample_neighbors: a hub's picks are the partial shuffle of its whole in-edge list, listed or not",
          "[graph][sampling]") {
    // b0 has `deg` in-edges from distinct a nodes, given in a scrambled order; with fanout 5 a
    // hub above 40 in-edges is shuffled without copying its list (graph/sampling.cpp): its picks
    // must be those of the partial Fisher-Yates shuffle of the whole list, draw for draw
    for (int deg : {3, 40, 41, 1000}) {
        INFO("in-degree " << deg);
        auto schema = std::make_shared<Schema>();
        schema->add_node_type("A");
        schema->add_node_type("B");
        schema->add_edge_type("A", "ab", "B");
        EdgeList el{0, {}, {}};
        for (int i = 0; i < deg; ++i) el.src.push_back((i * 7919) % deg), el.dst.push_back(0);
        const HeteroGraph g(schema, {deg, 1}, {el});
        for (uint64_t seed : {1u, 2u, 3u}) {
            const Relation& rel = g.relation(0);
            std::vector<int> list;
            for (int e = rel.in_ptr[0]; e < rel.in_ptr[1]; ++e) list.push_back(e);
            Rng ref(seed);
            std::vector<int> expected;
            const int k = std::min(5, deg);
            for (int e = 0; e < k; ++e) {
                std::swap(list[size_t(e)], list[size_t(e) + ref.below(uint64_t(deg - e))]);
                expected.push_back(rel.src[size_t(list[size_t(e)])]);
            }
            Rng rng(seed);
            const Sample sm = sample_neighbors(g, {{"B", {0}}}, {5}, 1, rng);
            std::vector<int> got;
            for (int u : sm.graph.relation(0).src) got.push_back(sm.node_ids[0][size_t(u)]);
            REQUIRE(got == expected);
            REQUIRE(std::set<int>(got.begin(), got.end()).size() == size_t(k));  // distinct
        }
    }
}

TEST_CASE("sample_neighbors: a call after a refused one samples as if it were the first", "[graph][sampling]") {
    HeteroGraph g = random_graph(30, 40, 10, 300, 4);
    const std::vector<int> f(5, 3);
    Rng a(9), b(9), junk(1);
    Sample first = sample_neighbors(g, {{"B", {5, 6}}}, f, 2, a);
    REQUIRE_THROWS(sample_neighbors(g, {{"B", {5, 6, 6}}}, f, 2, junk));  // fails midway through the seeds
    sample_neighbors(g, {{"A", {1, 2, 3}}}, f, 2, junk);                   // a success in between
    Sample again = sample_neighbors(g, {{"B", {5, 6}}}, f, 2, b);
    REQUIRE(again.node_ids == first.node_ids);
}

TEST_CASE("sample_neighbors refuses bad seeds, fanouts and hops", "[graph][sampling][errors]") {
    HeteroGraph g = random_graph(3, 4, 2, 5, 1);
    Rng rng(1);
    const std::vector<int> f(5, 2);
    REQUIRE_THROWS_WITH(sample_neighbors(g, {{"B", {4}}}, f, 1, rng), "sample_neighbors: seed 4 is not a node of type B (it has 4)");
    REQUIRE_THROWS_WITH(sample_neighbors(g, {{"B", {1, 1}}}, f, 1, rng), "sample_neighbors: seed 1 of type B given twice");
    REQUIRE_THROWS_WITH(sample_neighbors(g, {{"B", {1}}}, {2, 2}, 1, rng),
                        "sample_neighbors: 2 fanouts at hop 0 for 5 edge types (one per edge type, in schema order)");
    REQUIRE_THROWS_WITH(sample_neighbors(g, {{"B", {1}}}, f, -1, rng), "sample_neighbors: negative hop count -1");
    REQUIRE_THROWS_WITH(sample_neighbors(g, {{"Q", {1}}}, f, 1, rng), Catch::StartsWith("schema: unknown node type 'Q'"));
}

TEST_CASE("both samplers leave out excluded edges and their reverses, drawing each fanout from the rest",
          "[graph][sampling]") {
    const HeteroGraph g = add_reverse_relations(random_graph(30, 40, 10, 300, 4));
    const Schema& s = g.schema();
    const int ab = s.edge_type("A", "ab", "B"), rev = s.edge_type("B", "rev_ab", "A");
    // link prediction on (A, ab, B): the batch's positive edges are the first 20 given ones
    const EdgeList given = given_edges(g, ab);
    EdgeList batch{ab, {given.src.begin(), given.src.begin() + 20}, {given.dst.begin(), given.dst.begin() + 20}};
    const std::vector<EdgeList> exclude = with_reverses(g, {batch});
    REQUIRE(exclude.size() == 2);
    REQUIRE(exclude[1].edge_type == rev);
    REQUIRE(exclude[1].src == batch.dst);
    std::set<std::pair<int, int>> banned;  // (source, destination) of ab
    for (size_t i = 0; i < batch.src.size(); ++i) banned.insert({batch.src[i], batch.dst[i]});
    std::map<std::string, std::vector<int>> seeds;
    for (int v : std::set<int>(batch.dst.begin(), batch.dst.end())) seeds["B"].push_back(v);
    for (int u : std::set<int>(batch.src.begin(), batch.src.end())) seeds["A"].push_back(u);
    const std::vector<int> all(size_t(s.num_edge_types()), -1), three(size_t(s.num_edge_types()), 3);
    // every edge kept: the sample is the 2-hop neighbourhood without the banned pairs
    for (const auto& fanout : {all, three}) {
        Rng a(3), b(3);
        const Sample sm = sample_neighbors(g, seeds, {fanout, fanout}, a, exclude);
        const Blocks bl = sample_blocks(g, seeds, {fanout, fanout}, b, exclude);
        auto check = [&](const HeteroGraph& sub, const std::vector<std::vector<int>>& src_ids,
                         const std::vector<std::vector<int>>& dst_ids) {
            for (int r : {ab, rev}) {
                const Relation& rel = sub.relation(r);
                std::map<int, int> per_dst;
                for (int e = 0; e < rel.num_edges(); ++e) {
                    const int u = src_ids[size_t(rel.src_type)][size_t(rel.src[size_t(e)])];
                    const int v = dst_ids[size_t(rel.dst_type)][size_t(rel.dst[size_t(e)])];
                    REQUIRE(banned.count(r == ab ? std::make_pair(u, v) : std::make_pair(v, u)) == 0);
                    ++per_dst[v];
                }
                for (auto [v, k] : per_dst) {  // the fanout drawn from the edges left
                    const Relation& full = g.relation(r);
                    int left = 0;
                    for (int f = full.in_ptr[size_t(v)]; f < full.in_ptr[size_t(v) + 1]; ++f) {
                        const int u = full.src[size_t(f)];
                        left += banned.count(r == ab ? std::make_pair(u, v) : std::make_pair(v, u)) == 0;
                    }
                    REQUIRE(k == (fanout[size_t(r)] < 0 ? left : std::min(left, fanout[size_t(r)])));
                }
            }
        };
        check(sm.graph, sm.node_ids, sm.node_ids);
        for (size_t k = 0; k < bl.blocks.size(); ++k)
            check(bl.blocks[k], bl.src_ids[k], bl.src_ids[k]);  // a block's destinations lead its sources
    }
    // without the exclusion the banned edges are there (the check above can fail)
    Rng c(3);
    const Sample open = sample_neighbors(g, seeds, {all}, c);
    int seen = 0;
    const Relation& rel = open.graph.relation(ab);
    for (int e = 0; e < rel.num_edges(); ++e)
        seen += banned.count({open.node_ids[0][size_t(rel.src[size_t(e)])], open.node_ids[1][size_t(rel.dst[size_t(e)])]}) > 0;
    REQUIRE(seen >= 20);
    // a pair that is no edge, and a bad relation id, are refused
    Rng d(1);
    REQUIRE_THROWS_WITH(sample_blocks(g, seeds, {three}, d, {{ab, {0}, {39}}}),
                        Catch::Contains("excluded edge 0 -> 39 is not an edge of (A, ab, B)"));
    REQUIRE_THROWS_WITH(sample_neighbors(g, seeds, {three}, d, {{99, {0}, {0}}}), Catch::Contains("edge type id 99"));
}

TEST_CASE("pair_seeds: every end point once per type, in the order met, and each pair's rows", "[graph][sampling]") {
    const HeteroGraph g = random_graph(6, 5, 3, 10, 2);
    const Schema& s = g.schema();
    const int ab = s.edge_type("A", "ab", "B"), bb = s.edge_type("B", "bb", "B");
    // positives and negatives of (A, ab, B), then pairs of (B, bb, B); pairs need not be edges
    const PairSeeds ps = pair_seeds(g, {{ab, {4, 1, 4}, {2, 2, 0}}, {bb, {3, 2}, {2, 1}}});
    REQUIRE(ps.seeds.at("A") == std::vector<int>{4, 1});
    REQUIRE(ps.seeds.at("B") == std::vector<int>{2, 0, 3, 1});
    REQUIRE(ps.seeds.count("C") == 0);
    REQUIRE(ps.src_row == std::vector<std::vector<int>>{{0, 1, 0}, {2, 0}});
    REQUIRE(ps.dst_row == std::vector<std::vector<int>>{{0, 0, 1}, {0, 3}});
    // the rows are where the samplers put the seeds
    Rng rng(1);
    const Blocks b = sample_blocks(g, ps.seeds, {std::vector<int>(size_t(s.num_edge_types()), 2)}, rng);
    for (size_t k = 0; k < ps.seeds.at("B").size(); ++k) REQUIRE(b.src_ids.back()[1][k] == ps.seeds.at("B")[k]);
    REQUIRE_THROWS_WITH(pair_seeds(g, {{ab, {6}, {0}}}), "pair_seeds: node 6 is not a node of type A (it has 6)");
    REQUIRE_THROWS_WITH(pair_seeds(g, {{ab, {1, 2}, {0}}}), Catch::Contains("2 sources but 1 destinations"));
}

// ---------------------------------------------------------------- transforms, negatives, splits
TEST_CASE("add_reverse_relations and add_self_loops build new graphs, edges in their given order", "[graph][transform]") {
    auto s = abc_schema();
    HeteroGraph g(s, {3, 4, 1}, {EdgeList{0, {2, 0, 1}, {3, 1, 1}}, EdgeList{2, {1, 0}, {0, 1}}});
    HeteroGraph rev = add_reverse_relations(g);
    REQUIRE(rev.schema().num_edge_types() == 2 * s->num_edge_types());
    const int back = rev.schema().edge_type("B", "rev_ab", "A");
    REQUIRE(rev.num_edges(back) == 3);
    Tape<double> t;  // reversed edges: rev_ab's given edge i is ab's edge i, ends swapped
    Matd xb(4, 1), xa(3, 1);
    xb << 0, 10, 20, 30;
    xa << 100, 200, 300;
    Matd sc = u_add_v(rev, back, t.constant(xb), t.constant(xa)).value();  // xb[src] + xa[dst]
    REQUIRE(sc(0, 0) == 30 + 300);  // ab's edge 0 was 2 -> 3
    REQUIRE(sc(2, 0) == 10 + 200);  // ab's edge 2 was 1 -> 1
    REQUIRE(rev.relation(0).src == g.relation(0).src);  // the old relations are kept as they were
    // self loops: only relations within one type, (B, bb, B) here; a node that has one keeps just it
    const int bb = s->edge_type("B", "bb", "B");
    HeteroGraph loops = add_self_loops(g);
    REQUIRE(loops.num_edges(bb) == 2 + 4);  // 1 -> 0, 0 -> 1, then 0 -> 0 ... 3 -> 3
    REQUIRE(loops.num_edges(0) == 3);       // A -> B is not within a type
    REQUIRE(add_self_loops(loops).num_edges(bb) == 6);
}

TEST_CASE("negative_edges draws uniform non-edges; split_ids cuts a seeded shuffle", "[graph][transform]") {
    HeteroGraph g = random_graph(6, 7, 2, 20, 3);
    Rng rng(4);
    EdgePairs neg = negative_edges(g, 0, 500, rng);
    REQUIRE(neg.src.size() == 500);
    const Relation& rel = g.relation(0);
    std::vector<int> hits(7, 0);
    for (size_t k = 0; k < neg.src.size(); ++k) {
        REQUIRE(neg.src[k] >= 0);
        REQUIRE(neg.src[k] < 6);
        ++hits[size_t(neg.dst[k])];
        bool edge = false;
        for (int e = rel.in_ptr[size_t(neg.dst[k])]; e < rel.in_ptr[size_t(neg.dst[k]) + 1]; ++e) edge |= rel.src[size_t(e)] == neg.src[k];
        REQUIRE_FALSE(edge);
    }
    for (int j = 0; j < 7; ++j) REQUIRE(hits[size_t(j)] > 5);  // every destination drawn (500 draws over 7)
    REQUIRE_THROWS_WITH(negative_edges(g, 9, 1, rng), "negative_edges: edge type id 9 is outside [0, 5)");
    auto s2 = abc_schema();
    HeteroGraph full(s2, {1, 1, 1}, {EdgeList{0, {0}, {0}}});
    REQUIRE_THROWS_WITH(negative_edges(full, 0, 1, rng), Catch::Contains("100 draws in a row were edges of (A, ab, B)"));
    Rng a(1), b(1);
    Split sa = split_ids(10, 0.6, 0.2, a), sb = split_ids(10, 0.6, 0.2, b);
    REQUIRE(sa.train.size() == 6);
    REQUIRE(sa.validation.size() == 2);
    REQUIRE(sa.test.size() == 2);
    REQUIRE(sa.train == sb.train);
    std::vector<int> all = sa.train;
    all.insert(all.end(), sa.validation.begin(), sa.validation.end());
    all.insert(all.end(), sa.test.begin(), sa.test.end());
    std::sort(all.begin(), all.end());
    for (int i = 0; i < 10; ++i) REQUIRE(all[size_t(i)] == i);
    REQUIRE_THROWS_WITH(split_ids(10, 0.8, 0.3, a), Catch::Contains("must be in [0, 1] and sum to at most 1"));
}

TEST_CASE("building graphs: named edges with their id maps, CSR arrays, degrees, parallel edges removed",
          "[graph][build]") {
    NamedEdges writes{"author", "writes", "paper", {"ann", "bob", "ann", "cid"}, {"p1", "p1", "p2", "p3"}};
    NamedEdges cites{"paper", "cites", "paper", {"p2", "p3", "p3", "p4"}, {"p1", "p1", "p1", "p2"}};
    const NamedGraph ng = from_named_edges({writes, cites}, {{"venue", {"icml"}}});
    const HeteroGraph& g = ng.graph;
    const Schema& s = g.schema();
    REQUIRE(s.num_node_types() == 3);
    REQUIRE(g.num_nodes(s.node_type("author")) == 3);
    REQUIRE(g.num_nodes(s.node_type("paper")) == 4);
    REQUIRE(g.num_nodes(s.node_type("venue")) == 1);  // isolated, but asked for
    REQUIRE(ng.names.at("paper") == std::vector<std::string>{"p1", "p2", "p3", "p4"});  // first met first
    REQUIRE(ng.id("author", "cid") == 2);
    REQUIRE_THROWS_WITH(ng.id("author", "dan"), "NamedGraph: no node 'dan' of type 'author'");
    REQUIRE_THROWS_WITH(ng.id("editor", "x"), "NamedGraph: no node type 'editor'");
    const int w = s.edge_type("author", "writes", "paper"), c = s.edge_type("paper", "cites", "paper");
    const EdgeList back = given_edges(g, w);
    for (size_t e = 0; e < writes.src.size(); ++e) {  // every edge maps back to its names
        REQUIRE(ng.names.at("author")[size_t(back.src[e])] == writes.src[e]);
        REQUIRE(ng.names.at("paper")[size_t(back.dst[e])] == writes.dst[e]);
    }
    REQUIRE(in_degrees(g, c) == std::vector<int>{3, 1, 0, 0});   // p1 cited three times, p2 once
    REQUIRE(out_degrees(g, c) == std::vector<int>{0, 1, 2, 1});  // p3 cites twice
    REQUIRE(out_degrees(g, w) == std::vector<int>{2, 1, 1});
    // p3 -> p1 is there twice: to_simple keeps it once, everything else as it was
    const HeteroGraph simple = to_simple(g);
    REQUIRE(simple.num_edges(c) == 3);
    REQUIRE(simple.num_edges(w) == 4);
    REQUIRE(given_edges(simple, c).src == std::vector<int>{1, 2, 3});
    REQUIRE(given_edges(simple, c).dst == std::vector<int>{0, 0, 1});
    REQUIRE_THROWS_WITH(from_named_edges({writes, writes}), Catch::Contains("already exists"));
    NamedEdges uneven = writes;
    uneven.dst.pop_back();
    REQUIRE_THROWS_WITH(from_named_edges({uneven}), "from_named_edges: (author, writes, paper) has 4 sources and 3 destinations");
    // CSR over the sources: 0 -> {1, 2}, 1 -> {}, 2 -> {0}
    const EdgeList csr = from_csr(c, {0, 2, 2, 3}, {1, 2, 0}, 4);
    REQUIRE(csr.src == std::vector<int>{0, 0, 2});
    REQUIRE(csr.dst == std::vector<int>{1, 2, 0});
    REQUIRE_THROWS_WITH(from_csr(c, {0, 2, 1}, {1, 2}, 4), "from_csr: indptr decreases at source 1 (2 then 1)");
    REQUIRE_THROWS_WITH(from_csr(c, {0, 2}, {1, 9}, 4), "from_csr: index 1 is 9, outside [0, 4)");
    REQUIRE_THROWS_WITH(from_csr(c, {1, 2}, {1}, 4), Catch::StartsWith("from_csr: indptr must start at 0"));
    REQUIRE_THROWS_WITH(from_csr(c, {0, 3}, {1}, 4), "from_csr: indptr ends at 3 but there are 1 indices");
}

TEST_CASE("to_homogeneous and to_heterogeneous: one node type and one relation, every id mapped, and back",
          "[graph][build]") {
    NamedEdges writes{"author", "writes", "paper", {"ann", "bob", "ann"}, {"p1", "p1", "p2"}};
    NamedEdges cites{"paper", "cites", "paper", {"p2", "p3"}, {"p1", "p1"}};
    const HeteroGraph g = from_named_edges({writes, cites}).graph;  // author: ann, bob; paper: p1, p2, p3
    const Homogeneous h = to_homogeneous(g);
    REQUIRE(h.graph.schema().str() == "node types node; edge types (node, edge, node)");
    REQUIRE(h.type_offset == std::vector<int>{0, 2, 5});
    REQUIRE(h.node_type == std::vector<int>{0, 0, 1, 1, 1});
    REQUIRE(h.node_id == std::vector<int>{0, 1, 0, 1, 2});
    const EdgeList all = given_edges(h.graph, 0);
    REQUIRE(all.src == std::vector<int>{0, 1, 0, 3, 4});  // writes (authors 0, 1), then cites (papers from 2)
    REQUIRE(all.dst == std::vector<int>{2, 2, 3, 2, 2});
    REQUIRE(h.edge_type == std::vector<int>{0, 0, 0, 1, 1});
    REQUIRE(h.edge_id == std::vector<int>{0, 1, 2, 0, 1});
    const HeteroGraph back = to_heterogeneous(h.graph, g.schema_ptr(), h.node_type, h.edge_type);
    REQUIRE(back.num_nodes() == g.num_nodes());
    for (int r = 0; r < 2; ++r) {
        REQUIRE(given_edges(back, r).src == given_edges(g, r).src);
        REQUIRE(given_edges(back, r).dst == given_edges(g, r).dst);
    }
    std::vector<int> wrong = h.edge_type;
    wrong[0] = 1;  // an author -> paper edge labelled cites
    REQUIRE_THROWS_WITH(to_heterogeneous(h.graph, g.schema_ptr(), h.node_type, wrong),
                        "to_heterogeneous: edge 0 (0 -> 2) joins a author to a paper, but its relation is (paper, cites, paper)");
    wrong[0] = 7;
    REQUIRE_THROWS_WITH(to_heterogeneous(h.graph, g.schema_ptr(), h.node_type, wrong),
                        Catch::Contains("edge 0 has relation 7, outside [0, 2)"));
    REQUIRE_THROWS_WITH(to_heterogeneous(h.graph, g.schema_ptr(), {0, 0}, h.edge_type),
                        "to_heterogeneous: 2 node types given for 5 nodes");
    REQUIRE_THROWS_WITH(to_heterogeneous(g, g.schema_ptr(), h.node_type, h.edge_type),
                        Catch::Contains("a homogeneous graph has one of each"));
}
