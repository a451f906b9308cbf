// graph::metapath_graph against the boolean product of the relations' adjacency matrices, and
// layers/han.h: HAN against its equations node by node (the attention over each metapath's
// neighbours, the attention over the metapaths), gradcheck, its refusals; and HAN learning a
// task that only the metapath neighbours' features answer.
#include "autograd/gradcheck.h"
#include "autograd/ops.h"
#include "autograd/optim.h"
#include "graph/transform.h"
#include "layers/han.h"

#include <catch2/catch.hpp>

#include <cmath>
#include <set>

using namespace hn;
using namespace hn::graph;
using namespace hn::layers;

namespace {

// papers, authors, subjects: writes / written_by, about / has
HeteroGraph library(uint64_t seed, int P = 6, int A = 4, int S = 2) {
    auto s = std::make_shared<Schema>();
    s->add_node_type("paper");
    s->add_node_type("author");
    s->add_node_type("subject");
    s->add_edge_type("author", "writes", "paper");
    s->add_edge_type("paper", "written_by", "author");
    s->add_edge_type("paper", "about", "subject");
    s->add_edge_type("subject", "has", "paper");
    Rng rng(seed);
    EdgeList w{0, {}, {}}, wb{1, {}, {}}, ab{2, {}, {}}, has{3, {}, {}};
    for (int p = 0; p < P - 1; ++p) {  // the last paper has no author and no subject
        for (int k = 0; k < 2; ++k) {
            const int a = int(rng.below(uint64_t(A)));
            w.src.push_back(a), w.dst.push_back(p), wb.src.push_back(p), wb.dst.push_back(a);
        }
        const int sj = int(rng.below(uint64_t(S)));
        ab.src.push_back(p), ab.dst.push_back(sj), has.src.push_back(sj), has.dst.push_back(p);
    }
    return HeteroGraph(s, {P, A, S}, {w, wb, ab, has});
}

// Adjacency (N_src x N_dst, 0/1) of relation r.
Matd adjacency(const HeteroGraph& g, int r) {
    const Relation& rel = g.relation(r);
    Matd m = Matd::Zero(g.num_nodes(rel.src_type), g.num_nodes(rel.dst_type));
    for (int e = 0; e < rel.num_edges(); ++e) m(rel.src[size_t(e)], rel.dst[size_t(e)]) = 1;
    return m;
}

double elu_ref(double x) { return x > 0 ? x : std::exp(x) - 1; }

// HAN's output by its equations, node by node and head by head.
Matd naive_han(ParamStore<double>& ps, const HeteroGraph& mg, const Matd& h, const HANConfig& c, const std::string& name) {
    const int K = c.heads, F = c.head_dim, N = int(h.rows());
    const Matd hp = h * ps.find(name + ".proj.W")->value;
    std::vector<Matd> z;
    std::vector<double> w;
    for (int r = 0; r < mg.schema().num_edge_types(); ++r) {
        const std::string m = mg.schema().edge_type(r).name;
        const Matd as = ps.find(name + ".a_src." + m)->value, ad = ps.find(name + ".a_dst." + m)->value;
        const Relation& rel = mg.relation(r);
        Matd zr = Matd::Zero(N, K * F);
        for (int i = 0; i < N; ++i)
            for (int k = 0; k < K; ++k) {
                std::vector<std::pair<int, double>> e;  // (j, score)
                for (int x = 0; x < rel.num_edges(); ++x)
                    if (rel.dst[size_t(x)] == i) {
                        const int j = rel.src[size_t(x)];
                        double s = 0;
                        for (int f = 0; f < F; ++f) s += ad(0, k * F + f) * hp(i, k * F + f) + as(0, k * F + f) * hp(j, k * F + f);
                        e.push_back({j, s > 0 ? s : c.negative_slope * s});
                    }
                double mx = -1e300, den = 0;
                for (auto& [j, s] : e) mx = std::max(mx, s);
                for (auto& [j, s] : e) den += std::exp(s - mx);
                for (int f = 0; f < F; ++f) {
                    double acc = 0;
                    for (auto& [j, s] : e) acc += std::exp(s - mx) / den * hp(j, k * F + f);
                    zr(i, k * F + f) = elu_ref(acc);
                }
            }
        const Matd W = ps.find(name + ".sem.W")->value, b = ps.find(name + ".sem.b")->value, q = ps.find(name + ".sem.q")->value;
        Matd t = zr * W;
        t.rowwise() += b.row(0);
        w.push_back((t.array().tanh().matrix() * q).mean());
        z.push_back(zr);
    }
    double mx = -1e300, den = 0;
    for (double x : w) mx = std::max(mx, x);
    for (double x : w) den += std::exp(x - mx);
    Matd out = Matd::Zero(N, K * F);
    for (size_t m = 0; m < z.size(); ++m) out += std::exp(w[m] - mx) / den * z[m];
    return out;
}

}  // namespace

TEST_CASE("metapath_graph: the pairs a walk joins, once each, against the boolean adjacency product", "[graph][han]") {
    const HeteroGraph g = library(3, 8, 5, 3);
    const HeteroGraph mg = metapath_graph(g, {{"PAP", {"written_by", "writes"}}, {"PSP", {"about", "has"}},
                                              {"APSPA", {"writes", "about", "has", "written_by"}}});
    REQUIRE(mg.schema().num_edge_types() == 3);
    REQUIRE(mg.schema().edge_type_str(0) == "(paper, PAP, paper)");
    REQUIRE(mg.schema().edge_type_str(2) == "(author, APSPA, author)");
    REQUIRE(mg.num_nodes() == g.num_nodes());
    const std::vector<std::vector<int>> chains = {{1, 0}, {2, 3}, {0, 2, 3, 1}};
    for (int m = 0; m < 3; ++m) {
        Matd reach = adjacency(g, chains[size_t(m)][0]);
        for (size_t k = 1; k < chains[size_t(m)].size(); ++k) reach = reach * adjacency(g, chains[size_t(m)][k]);
        const Relation& rel = mg.relation(m);
        std::set<std::pair<int, int>> got;
        for (int e = 0; e < rel.num_edges(); ++e) REQUIRE(got.insert({rel.src[size_t(e)], rel.dst[size_t(e)]}).second);  // once
        int expect = 0;
        for (int u = 0; u < reach.rows(); ++u)
            for (int v = 0; v < reach.cols(); ++v) {
                expect += reach(u, v) > 0;
                REQUIRE((reach(u, v) > 0) == (got.count({u, v}) == 1));
            }
        REQUIRE(rel.num_edges() == expect);
    }
    // a paper with an author reaches itself through PAP; the one without none
    REQUIRE(mg.relation(0).in_degree(7) == 0);
    bool self = false;
    for (int e = 0; e < mg.relation(0).num_edges(); ++e) self = self || (mg.relation(0).src[size_t(e)] == 0 && mg.relation(0).dst[size_t(e)] == 0);
    REQUIRE(self);
}

TEST_CASE("metapath_graph refuses an unknown relation, a chain that does not join, an empty path, a repeated name",
          "[graph][han][errors]") {
    const HeteroGraph g = library(3);
    REQUIRE_THROWS_WITH(metapath_graph(g, {{"X", {"written_by", "cites"}}}),
                        Catch::Contains("metapath 'X': relation 'cites' is not in the schema"));
    REQUIRE_THROWS_WITH(metapath_graph(g, {{"X", {"written_by", "about"}}}),
                        Catch::Contains("relation 'about' does not start at author, where the walk is after 'written_by'"));
    REQUIRE_THROWS_WITH(metapath_graph(g, {{"X", {}}}), Catch::Contains("metapath 'X' has no relations"));
    REQUIRE_THROWS_WITH(metapath_graph(g, {{"X", {"about", "has"}}, {"X", {"written_by", "writes"}}}),
                        Catch::Contains("two metapaths are named 'X'"));
    REQUIRE_THROWS_WITH(metapath_graph(g, {}), Catch::Contains("no metapath given"));
}

TEST_CASE("HAN equals its equations node by node, and passes gradcheck", "[han][grad]") {
    const HeteroGraph mg = metapath_graph(library(5), {{"PAP", {"written_by", "writes"}}, {"PSP", {"about", "has"}}});
    HANConfig c;
    c.node_type = "paper";
    c.in_dim = 3;
    c.heads = 2;
    c.head_dim = 2;
    c.semantic_dim = 4;
    ParamStore<double> ps;
    Rng rng(2);
    HANLayer<double> han(ps, "han", mg.schema_ptr(), c, rng);
    REQUIRE(han.metapath_ids() == std::vector<int>{0, 1});
    Parameter<double> h("h", Matd::Random(6, 3));
    Tape<double> t;
    const Var<double> out = han.forward(t, mg, t.param(h));
    REQUIRE(out.value().isApprox(naive_han(ps, mg, h.value, c, "han"), 1e-12));
    REQUIRE(out.value().row(5).isZero());  // no metapath neighbour: elu(0) in every metapath
    REQUIRE(han.last_beta().sum() == Approx(1.0));
    std::vector<Parameter<double>*> probe = {&h};
    for (auto& p : ps) probe.push_back(&p);
    auto r = gradcheck([&](Tape<double>& tp) { return han.forward(tp, mg, tp.param(h)); }, probe);
    INFO(r.message);
    REQUIRE(r.ok);
}

TEST_CASE("HAN refuses metapaths that leave the type, unknown names, and wrong inputs", "[han][errors]") {
    const HeteroGraph g = library(5);
    const HeteroGraph mg = metapath_graph(g, {{"PAP", {"written_by", "writes"}}, {"PA", {"written_by"}}});
    ParamStore<float> ps;
    Rng rng(1);
    HANConfig c;
    c.node_type = "paper";
    c.in_dim = 3;
    c.metapaths = {"PA"};
    REQUIRE_THROWS_WITH(HANLayer<float>(ps, "h1", mg.schema_ptr(), c, rng),
                        Catch::Contains("metapath (paper, PA, author) does not start and end at paper"));
    c.metapaths = {"PXP"};
    REQUIRE_THROWS_WITH(HANLayer<float>(ps, "h2", mg.schema_ptr(), c, rng), Catch::Contains("metapath 'PXP' is not a relation"));
    c.metapaths = {};
    c.node_type = "venue";
    REQUIRE_THROWS_WITH(HANLayer<float>(ps, "h3", mg.schema_ptr(), c, rng), Catch::Contains("node_type 'venue' is not a node type"));
    c.node_type = "subject";
    REQUIRE_THROWS_WITH(HANLayer<float>(ps, "h4", mg.schema_ptr(), c, rng),
                        Catch::Contains("no relation of the schema goes from subject to subject"));
    c.node_type = "paper";
    HANLayer<float> han(ps, "h5", mg.schema_ptr(), c, rng);  // every relation paper -> paper: PAP
    REQUIRE(han.metapath_ids() == std::vector<int>{0});
    Tape<float> t;
    REQUIRE_THROWS_WITH(han.forward(t, mg, t.constant(Matf::Zero(6, 4))), Catch::Contains("the input is (6x4), need (6x3)"));
    REQUIRE_THROWS_WITH(han.forward(t, g, t.constant(Matf::Zero(6, 3))), Catch::Contains("HAN 'h5'"));
}

TEST_CASE("HAN learns what only the metapath neighbours' features tell", "[han]") {
    // 300 papers in 2 classes; each paper's own feature is weak, its co-authors' (PAP) carry the class
    auto s = std::make_shared<Schema>();
    s->add_node_type("paper");
    s->add_node_type("author");
    s->add_edge_type("author", "writes", "paper");
    s->add_edge_type("paper", "written_by", "author");
    const int P = 300, A = 60;
    Rng rng(4);
    std::vector<int> cls(P), author_cls(A);
    for (int& a : author_cls) a = int(rng.below(2));
    EdgeList w{0, {}, {}}, wb{1, {}, {}};
    Matf x(P, 2);
    for (int p = 0; p < P; ++p) {
        cls[size_t(p)] = int(rng.below(2));
        for (int k = 0; k < 3; ++k) {
            int a;
            do a = int(rng.below(A));
            while (author_cls[size_t(a)] != cls[size_t(p)]);
            w.src.push_back(a), w.dst.push_back(p), wb.src.push_back(p), wb.dst.push_back(a);
        }
        x(p, 0) = float(cls[size_t(p)] ? 1 : -1) + 2.0f * float(rng.normal());  // noisy
        x(p, 1) = 1;
    }
    const HeteroGraph mg = metapath_graph(HeteroGraph(s, {P, A}, {w, wb}), {{"PAP", {"written_by", "writes"}}});
    ParamStore<float> ps;
    Rng init(3);
    HANConfig c;
    c.node_type = "paper";
    c.in_dim = 2;
    c.heads = 2;
    c.head_dim = 4;
    c.semantic_dim = 8;
    HANLayer<float> han(ps, "han", mg.schema_ptr(), c, init);
    Linear<float> out(ps, "out", 8, 2, init);
    Adam<float> opt;
    opt.lr = 0.02f;
    Tape<float> t;
    std::vector<int> train, train_cls, test;  // a quarter held out
    for (int p = 0; p < P; ++p) {
        if (p % 4 == 0) {
            test.push_back(p);
        } else {
            train.push_back(p);
            train_cls.push_back(cls[size_t(p)]);
        }
    }
    double acc = 0;
    for (int epoch = 0; epoch < 80; ++epoch) {
        t.clear();
        ps.zero_grad();
        const Var<float> logits = out.forward(t, han.forward(t, mg, t.borrow(x)));
        t.backward(cross_entropy_rows(gather_rows(logits, train), train_cls));
        opt.step(ps);
        int ok = 0;
        for (int p : test) {
            Eigen::Index best;
            logits.value().row(p).maxCoeff(&best);
            ok += int(best) == cls[size_t(p)];
        }
        acc = double(ok) / double(test.size());
    }
    int own = 0;  // the paper's own feature alone: its sign
    for (int p : test) own += (x(p, 0) > 0) == (cls[size_t(p)] == 1);
    INFO("HAN held-out accuracy " << acc << ", the own feature's " << double(own) / double(test.size()));
    REQUIRE(double(own) / double(test.size()) < 0.75);
    REQUIRE(acc > 0.9);
}
