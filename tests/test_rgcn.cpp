// R-GCN (against a per-edge loop written from the paper's equation), HeteroConv with its
// relation layers (against the layers run alone), and gradchecks.
#include "autograd/gradcheck.h"
#include "autograd/ops.h"
#include "graph/message_passing.h"
#include "layers/hetero_conv.h"
#include "layers/rgcn.h"

#include <cmath>
#include <limits>

#include <catch2/catch.hpp>

using namespace hn;
using namespace hn::graph;
using namespace hn::layers;

namespace {
// Two node types and three relations (one empty into nothing), edges in random order.
HeteroGraph two_type_graph(uint64_t seed) {
    static const std::shared_ptr<Schema> s = [] {
        auto sc = std::make_shared<Schema>();
        sc->add_node_type("user");
        sc->add_node_type("item");
        sc->add_edge_type("user", "buys", "item");
        sc->add_edge_type("item", "bought_by", "user");
        sc->add_edge_type("item", "similar", "item");
        return sc;
    }();
    Rng rng(seed);
    const int U = 5, I = 4;
    std::vector<EdgeList> edges;
    EdgeList buys{0, {}, {}}, by{1, {}, {}}, sim{2, {}, {}};
    for (int e = 0; e < 9; ++e) {
        const int u = int(rng.below(U)), i = int(rng.below(I - 1));  // the last item gets no buyer
        buys.src.push_back(u), buys.dst.push_back(i);
        by.src.push_back(i), by.dst.push_back(u);
    }
    for (int e = 0; e < 5; ++e) sim.src.push_back(int(rng.below(I))), sim.dst.push_back(int(rng.below(I)));
    return HeteroGraph(s, {U, I}, {buys, by, sim});
}

// h'_j = relu(h_j W0 + b + sum_r mean_{u -> j in r} h_u W_r), edge by edge.
std::vector<Matd> naive_rgcn(const RGCNLayer<double>& layer, ParamStore<double>& ps, const HeteroGraph& g,
                             const std::vector<Matd>& h) {
    const Schema& s = g.schema();
    std::vector<Matd> z;
    for (int t = 0; t < s.num_node_types(); ++t) {
        const std::string tn = s.node_type_name(t);
        Matd W0 = ps.find("rgcn.self." + tn + ".W")->value, b = ps.find("rgcn.self." + tn + ".b")->value;
        Matd zt = h[size_t(t)] * W0;
        zt.rowwise() += b.row(0);
        z.push_back(zt);
    }
    for (int r = 0; r < s.num_edge_types(); ++r) {
        const Relation& rel = g.relation(r);
        const Matd W = layer.relation_weight(r);
        for (int j = 0; j < g.num_nodes(rel.dst_type); ++j) {
            Matd acc = Matd::Zero(1, layer.out_dim(rel.dst_type));
            int deg = 0;
            for (int e = 0; e < rel.num_edges(); ++e)
                if (rel.dst[size_t(e)] == j) acc += h[size_t(rel.src_type)].row(rel.src[size_t(e)]) * W, ++deg;
            if (deg > 0) z[size_t(rel.dst_type)].row(j) += acc / double(deg);
        }
    }
    for (Matd& m : z) m = m.cwiseMax(0.0);
    return z;
}
}  // namespace

TEST_CASE("R-GCN equals the paper's equation edge by edge, with and without bases", "[rgcn]") {
    HeteroGraph g = two_type_graph(3);
    for (int out_dim : {4, 2})  // the mean before the product, and the product first
    for (int bases : {0, 2}) {
        INFO("num_bases " << bases << ", out_dim " << out_dim);
        RGCNConfig cfg;
        cfg.in_dim = 3;
        cfg.out_dim = out_dim;
        cfg.num_bases = bases;
        ParamStore<double> ps;
        Rng rng(1);
        RGCNLayer<double> layer(ps, "rgcn", g.schema_ptr(), cfg, rng);
        // parameters: 3 W_r, or 2 bases and the (3 x 2) coefficients; then W and b of a self Linear per type
        REQUIRE(ps.size() == 7u);
        REQUIRE((ps.find("rgcn.coef") != nullptr) == (bases > 0));
        std::vector<Matd> h = {Matd::Random(5, 3), Matd::Random(4, 3)};
        Tape<double> t;
        auto out = layer.forward(t, g, std::vector<Var<double>>{t.constant(h[0]), t.constant(h[1])});
        auto expect = naive_rgcn(layer, ps, g, h);
        for (int ty = 0; ty < 2; ++ty) REQUIRE(out[size_t(ty)].value().isApprox(expect[size_t(ty)], 1e-12));
        if (bases > 0) {  // W_r really is the coefficients' mix of the bases
            Matd w = ps.find("rgcn.coef")->value(1, 0) * ps.find("rgcn.V0")->value +
                     ps.find("rgcn.coef")->value(1, 1) * ps.find("rgcn.V1")->value;
            REQUIRE(layer.relation_weight(1).isApprox(w));
        }
    }
}

TEST_CASE("R-GCN passes gradcheck for bases, coefficients, self loops and inputs", "[rgcn][grad]") {
    // widening (2 -> 3: the mean before the product) and narrowing (3 -> 2: the product first)
    for (int in : {2, 3}) {
    HeteroGraph g = two_type_graph(5);
    RGCNConfig cfg;
    cfg.in_dim = in;
    cfg.out_dim = 5 - in;
    cfg.num_bases = 2;
    cfg.activation = Activation::tanh;
    ParamStore<double> ps;
    Rng rng(2);
    RGCNLayer<double> layer(ps, "rgcn", g.schema_ptr(), cfg, rng);
    Parameter<double> hu("hu", Matd::Random(5, in)), hi("hi", Matd::Random(4, in));
    std::vector<Parameter<double>*> probe = {&hu, &hi};
    for (auto& p : ps) probe.push_back(&p);
    auto r = gradcheck([&](Tape<double>& t) {
        auto out = layer.forward(t, g, NodeData<double>{{"user", t.param(hu)}, {"item", t.param(hi)}});
        return concat_rows<double>({out.at("user"), out.at("item")});
    }, probe);
    INFO(r.message);
    REQUIRE(r.ok);
    }
}

TEST_CASE("R-GCN multiplying only the sources a relation uses: the equation and gradcheck hold", "[rgcn][grad]") {
    // "similar" starts at 2 of the 8 items (under 3/4 of them): the layer multiplies just those
    // rows, and sums the relations into a type in one weighted aggregation on the self term
    auto sc = std::make_shared<Schema>();
    sc->add_node_type("user");
    sc->add_node_type("item");
    sc->add_edge_type("user", "buys", "item");
    sc->add_edge_type("item", "similar", "item");
    Rng grng(9);
    EdgeList buys{0, {}, {}}, sim{1, {}, {}};
    for (int e = 0; e < 12; ++e) buys.src.push_back(int(grng.below(5))), buys.dst.push_back(int(grng.below(8)));
    for (int e = 0; e < 10; ++e) sim.src.push_back(int(grng.below(2))), sim.dst.push_back(int(grng.below(8)));
    const HeteroGraph g(sc, {5, 8}, {buys, sim});
    REQUIRE(g.used_sources(1).size() == 2);
    RGCNConfig cfg;
    cfg.in_dim = 3;
    cfg.out_dim = 2;  // narrowing: the product first
    ParamStore<double> ps;
    Rng rng(4);
    RGCNLayer<double> layer(ps, "rgcn", g.schema_ptr(), cfg, rng);
    Parameter<double> hu("hu", Matd::Random(5, 3)), hi("hi", Matd::Random(8, 3));
    Tape<double> t;
    t.set_profiling(true);
    auto out = layer.forward(t, g, std::vector<Var<double>>{t.param(hu), t.param(hi)});
    t.backward(sum(concat_rows<double>({out[0], out[1]})));
    const auto& ops = t.profile();
    REQUIRE(ops.count("gather_rows") == 1);  // the used items' rows, for "similar"
    REQUIRE(ops.count("u_mean_sum") == 1);  // into item: both relations in one aggregation, no weight tensors
    REQUIRE(ops.count("constant") == 0);
    const auto expect = naive_rgcn(layer, ps, g, {hu.value, hi.value});
    for (int ty = 0; ty < 2; ++ty) REQUIRE(out[size_t(ty)].value().isApprox(expect[size_t(ty)], 1e-12));
    std::vector<Parameter<double>*> probe = {&hu, &hi};
    for (auto& p : ps) probe.push_back(&p);
    auto r = gradcheck([&](Tape<double>& tp) {
        auto o = layer.forward(tp, g, NodeData<double>{{"user", tp.param(hu)}, {"item", tp.param(hi)}});
        return concat_rows<double>({o.at("user"), o.at("item")});
    }, probe);
    INFO(r.message);
    REQUIRE(r.ok);
}

TEST_CASE("R-GCN refuses inputs of the wrong width and graphs of another schema", "[rgcn][errors]") {
    HeteroGraph g = two_type_graph(1);
    RGCNConfig cfg;
    cfg.in_dim = 3;
    cfg.out_dim = 2;
    ParamStore<float> ps;
    Rng rng(1);
    RGCNLayer<float> layer(ps, "rgcn", g.schema_ptr(), cfg, rng);
    Tape<float> t;
    REQUIRE_THROWS_WITH(layer.forward(t, g, std::vector<Var<float>>{t.constant(Matf::Ones(5, 2)), t.constant(Matf::Ones(4, 3))}),
                        "R-GCN 'rgcn': the input of node type 'user' is (5x2), need (5x3)");
    auto other = std::make_shared<Schema>();
    other->add_node_type("user");
    other->add_node_type("item");
    REQUIRE_THROWS_WITH(layer.forward(t, HeteroGraph(other, {5, 4}, {}), std::vector<Var<float>>{t.constant(Matf::Ones(5, 3)), t.constant(Matf::Ones(4, 3))}),
                        Catch::StartsWith("R-GCN 'rgcn': the graph's schema (node types user, item; edge types none) is not the one"));
    REQUIRE_THROWS_AS(RGCNLayer<float>(ps, "bad", g.schema_ptr(), RGCNConfig{3, 2, -1, true, Activation::relu}, rng),
                      std::invalid_argument);
}

// ---------------------------------------------------------------- HeteroConv and its relation layers

TEST_CASE("max_n: the elementwise maximum, its gradient to the winner, NaN wins", "[ops][grad]") {
    Tape<double> t;
    Matd a(1, 3), b(1, 3), c(1, 3);
    a << 1, 5, 2;
    b << 3, 5, 0;
    c << 2, 4, 9;
    Var<double> y = max_n<double>({t.constant(a), t.constant(b), t.constant(c)});
    REQUIRE(y.value() == (Matd(1, 3) << 3, 5, 9).finished());  // the tie at 5 goes to the first
    Parameter<double> pa("a", Matd::Random(3, 4)), pb("b", Matd::Random(3, 4));
    auto r = gradcheck([&](Tape<double>& tp) { return max_n<double>({tp.param(pa), tp.param(pb)}); }, {&pa, &pb});
    INFO(r.message);
    REQUIRE(r.ok);
    Matd n = a;
    n(0, 0) = std::numeric_limits<double>::quiet_NaN();
    REQUIRE(std::isnan(max_n<double>({t.constant(a), t.constant(n)}).value()(0, 0)));
    REQUIRE_THROWS_WITH(max_n<double>({t.constant(a), t.constant(Matd::Ones(2, 3))}),
                        "max_n: input (2x3) differs from the first (1x3)");
}

TEST_CASE("HeteroConv: SAGE and GAT relation layers, aggregated by sum, mean or max; gradcheck", "[hetero_conv][grad]") {
    HeteroGraph g = two_type_graph(7);  // user -buys-> item, item -bought_by-> user, item -similar-> item
    for (Aggregate how : {Aggregate::sum, Aggregate::mean, Aggregate::max}) {
        ParamStore<double> ps;
        Rng rng(3);
        HeteroConv<double> conv(g.schema_ptr(), how);
        auto buys = std::make_shared<SAGEConv<double>>(ps, "buys", 3, 2, 4, rng);
        auto similar = std::make_shared<GATConv<double>>(ps, "similar", 2, 2, 2, 2, rng);
        auto by = std::make_shared<SAGEConv<double>>(ps, "by", 2, 3, 4, rng);
        conv.add("user", "buys", "item", buys);
        conv.add("item", "similar", "item", similar);
        conv.add("item", "bought_by", "user", by);
        Parameter<double> hu("hu", Matd::Random(5, 3)), hi("hi", Matd::Random(4, 2));
        Tape<double> t;
        NodeData<double> out = conv.forward(t, g, NodeData<double>{{"user", t.constant(hu.value)}, {"item", t.constant(hi.value)}});
        // the item output is the aggregate of its two relations' layers, computed alone
        Matd a = buys->forward(t, g, 0, t.constant(hu.value), t.constant(hi.value)).value();
        Matd b = similar->forward(t, g, 2, t.constant(hi.value), t.constant(hi.value)).value();
        Matd expect = how == Aggregate::sum ? Matd(a + b) : how == Aggregate::mean ? Matd((a + b) / 2.0) : Matd(a.cwiseMax(b));
        REQUIRE(out.at("item").value().isApprox(expect, 1e-12));
        REQUIRE(out.at("user").value().isApprox(by->forward(t, g, 1, t.constant(hi.value), t.constant(hu.value)).value()));
        std::vector<Parameter<double>*> probe = {&hu, &hi};
        for (auto& p : ps) probe.push_back(&p);
        auto r = gradcheck([&](Tape<double>& tp) {
            NodeData<double> o = conv.forward(tp, g, NodeData<double>{{"user", tp.param(hu)}, {"item", tp.param(hi)}});
            return concat_rows<double>({o.at("user"), o.at("item")});
        }, probe);
        INFO(r.message);
        REQUIRE(r.ok);
    }
}

TEST_CASE("HeteroConv refuses a relation twice, an unknown relation, unequal widths, a missing input and a forgotten relation",
          "[hetero_conv][errors]") {
    HeteroGraph g = two_type_graph(2);
    ParamStore<float> ps;
    Rng rng(1);
    HeteroConv<float> conv(g.schema_ptr(), Aggregate::sum);
    auto sage = std::make_shared<SAGEConv<float>>(ps, "s", 3, 2, 4, rng);
    conv.add("user", "buys", "item", sage);
    REQUIRE_THROWS_WITH(conv.add("user", "buys", "item", sage), "HeteroConv: (user, buys, item) has a layer already");
    REQUIRE_THROWS_WITH(conv.add("user", "likes", "item", sage), Catch::StartsWith("schema: unknown edge type"));
    conv.add("item", "similar", "item", std::make_shared<SAGEConv<float>>(ps, "w", 2, 2, 5, rng));
    conv.skip("item", "bought_by", "user");
    Tape<float> t;
    REQUIRE_THROWS_WITH(conv.forward(t, g, NodeData<float>{{"user", t.constant(Matf::Ones(5, 3))}, {"item", t.constant(Matf::Ones(4, 2))}}),
                        "HeteroConv: the relations into 'item' give different widths (4 and 5)");
    HeteroConv<float> one(g.schema_ptr(), Aggregate::max);
    one.add("user", "buys", "item", sage);
    const NodeData<float> both{{"user", t.constant(Matf::Ones(5, 3))}, {"item", t.constant(Matf::Ones(4, 2))}};
    // a relation forgotten is refused by name, and so is the destination type it would drop
    REQUIRE_THROWS_WITH(one.forward(t, g, both),
                        "HeteroConv: (item, bought_by, user) has no layer (and no other relation into 'user' has one: "
                        "it would be missing from the output); add() a layer for it, or skip() it to leave it out on purpose");
    one.skip("item", "bought_by", "user");
    REQUIRE_THROWS_WITH(one.forward(t, g, both),
                        "HeteroConv: (item, similar, item) has no layer; add() a layer for it, or skip() it to leave it out on purpose");
    one.skip("item", "similar", "item");
    REQUIRE_THROWS_WITH(one.forward(t, g, NodeData<float>{{"item", t.constant(Matf::Ones(4, 2))}}),
                        "HeteroConv: (user, buys, item) needs the input of node type 'user'");
    NodeData<float> only_item = one.forward(t, g, both);
    REQUIRE(only_item.size() == 1);  // every relation into user skipped, as asked
    REQUIRE(only_item.count("item") == 1);
    REQUIRE_THROWS_WITH(one.add("item", "similar", "item", sage), "HeteroConv: (item, similar, item) was skipped; it cannot also have a layer");
    REQUIRE_THROWS_WITH(one.skip("user", "buys", "item"), "HeteroConv: (user, buys, item) has a layer; it cannot also be skipped");
}

TEST_CASE("GATv2Conv: against its equation edge by edge, and gradcheck", "[hetero_conv][grad]") {
    HeteroGraph g = two_type_graph(11);
    const int r = g.schema().edge_type("user", "buys", "item");
    const int heads = 2, F = 3;
    ParamStore<double> ps;
    Rng rng(5);
    GATv2Conv<double> conv(ps, "v2", 3, 2, heads, F, rng, 0.2);
    Parameter<double> hu("hu", Matd::Random(5, 3)), hi("hi", Matd::Random(4, 2));
    Tape<double> t;
    const Matd out = conv.forward(t, g, r, t.constant(hu.value), t.constant(hi.value)).value();
    // the equation, by hand: alpha_uj^k = softmax_j <a^k, leaky_relu(W_s h_u + W_d h_j)^k>
    const Matd Ws = ps.find("v2.src.W")->value, Wd = ps.find("v2.dst.W")->value;
    const Matd a = ps.find("v2.a")->value, b = ps.find("v2.b")->value;
    const Matd xs = hu.value * Ws, xd = hi.value * Wd;
    const EdgeList el = given_edges(g, r);
    Matd want = b.replicate(4, 1);
    for (int j = 0; j < 4; ++j)
        for (int k = 0; k < heads; ++k) {
            std::vector<double> score;
            std::vector<int> from;
            for (size_t e = 0; e < el.src.size(); ++e) {
                if (el.dst[e] != j) continue;
                double s = 0;
                for (int f = 0; f < F; ++f) {
                    const double z = xs(el.src[e], k * F + f) + xd(j, k * F + f);
                    s += a(0, k * F + f) * (z > 0 ? z : 0.2 * z);
                }
                score.push_back(s);
                from.push_back(el.src[e]);
            }
            double mx = -1e300, den = 0;
            for (double s : score) mx = std::max(mx, s);
            for (double s : score) den += std::exp(s - mx);
            for (size_t q = 0; q < score.size(); ++q)
                for (int f = 0; f < F; ++f) want(j, k * F + f) += std::exp(score[q] - mx) / den * xs(from[q], k * F + f);
        }
    REQUIRE((out - want).cwiseAbs().maxCoeff() < 1e-12);
    REQUIRE(out.row(3).isApprox(b));  // the item nobody buys: only the bias
    std::vector<Parameter<double>*> probe = {&hu, &hi};
    for (auto& p : ps) probe.push_back(&p);
    auto res = gradcheck([&](Tape<double>& tp) { return conv.forward(tp, g, r, tp.param(hu), tp.param(hi)); }, probe);
    INFO(res.message);
    REQUIRE(res.ok);
    REQUIRE_THROWS_WITH(GATv2Conv<double>(ps, "bad", 3, 2, 0, 3, rng), "Linear 'bad.src': sizes must be positive, got in=3 out=0");
    // the fused op itself, given tensors of the wrong shapes
    Tape<double> t2;
    const Var<double> ws = t2.constant(Matd::Random(5, 6)), wd = t2.constant(Matd::Random(4, 6));
    REQUIRE_THROWS_WITH(graph::sorted::gatv2_attention(g, r, ws, wd, t2.constant(Matd::Random(1, 5)), 2, 0.2),
                        "gatv2_attention: source (5x6), destination (4x6) and attention (1x5) with 2 heads: need "
                        "(N_s, K*F), (N_d, K*F) and (1, K*F), K >= 1");
    REQUIRE_THROWS_WITH(graph::sorted::gatv2_attention(g, r, wd, wd, t2.constant(Matd::Random(1, 6)), 2, 0.2),
                        "gatv2_attention: source features of (user, buys, item) is (4x6) but needs 5 rows");
}

namespace {
// Every parameter of ps and the two inputs, for gradcheck.
std::vector<Parameter<double>*> probe_of(ParamStore<double>& ps, Parameter<double>& a, Parameter<double>& b) {
    std::vector<Parameter<double>*> probe = {&a, &b};
    for (auto& p : ps) probe.push_back(&p);
    return probe;
}
}  // namespace

TEST_CASE("SAGEConv with the pooling aggregator: against its equation, and gradcheck", "[hetero_conv][grad]") {
    HeteroGraph g = two_type_graph(12);
    const int r = g.schema().edge_type("user", "buys", "item");
    ParamStore<double> ps;
    Rng rng(2);
    SAGEConv<double> conv(ps, "sp", 3, 2, 4, rng, SAGEAggregate::pool);
    Parameter<double> hu("hu", Matd::Random(5, 3)), hi("hi", Matd::Random(4, 2));
    Tape<double> t;
    const Matd out = conv.forward(t, g, r, t.constant(hu.value), t.constant(hi.value)).value();
    const Matd P = ((hu.value * ps.find("sp.pool.W")->value).rowwise() + ps.find("sp.pool.b")->value.row(0)).cwiseMax(0.0);
    const EdgeList el = given_edges(g, r);
    Matd pooled = Matd::Zero(4, 3);
    std::vector<bool> any(4, false);
    for (size_t e = 0; e < el.src.size(); ++e) {
        const int j = el.dst[e];
        if (any[size_t(j)]) pooled.row(j) = pooled.row(j).cwiseMax(P.row(el.src[e]));
        else pooled.row(j) = P.row(el.src[e]);
        any[size_t(j)] = true;
    }
    const Matd want = (hi.value * ps.find("sp.self.W")->value).rowwise() + ps.find("sp.self.b")->value.row(0);
    REQUIRE((out - (want + pooled * ps.find("sp.neigh.W")->value)).cwiseAbs().maxCoeff() < 1e-12);
    REQUIRE(!any[3]);  // the item nobody buys: its self term only
    auto res = gradcheck([&](Tape<double>& tp) { return conv.forward(tp, g, r, tp.param(hu), tp.param(hi)); }, probe_of(ps, hu, hi));
    INFO(res.message);
    REQUIRE(res.ok);
}

TEST_CASE("GCNConv: the symmetric normalisation edge by edge, and gradcheck", "[hetero_conv][grad]") {
    HeteroGraph g = two_type_graph(13);
    const int r = g.schema().edge_type("user", "buys", "item");
    ParamStore<double> ps;
    Rng rng(3);
    GCNConv<double> conv(ps, "gcn", 3, 4, rng);
    ps.find("gcn.b")->value.setRandom();
    Parameter<double> hu("hu", Matd::Random(5, 3)), hi("hi", Matd::Random(4, 2));
    Tape<double> t;
    const Matd out = conv.forward(t, g, r, t.constant(hu.value), t.constant(hi.value)).value();
    const EdgeList el = given_edges(g, r);
    std::vector<int> d_out(5, 0), d_in(4, 0);
    for (size_t e = 0; e < el.src.size(); ++e) ++d_out[size_t(el.src[e])], ++d_in[size_t(el.dst[e])];
    const Matd X = hu.value * ps.find("gcn.lin.W")->value;
    Matd want = ps.find("gcn.b")->value.replicate(4, 1);
    for (size_t e = 0; e < el.src.size(); ++e)
        want.row(el.dst[e]) += X.row(el.src[e]) / std::sqrt(double(d_out[size_t(el.src[e])]) * d_in[size_t(el.dst[e])]);
    REQUIRE((out - want).cwiseAbs().maxCoeff() < 1e-12);
    REQUIRE(out.row(3).isApprox(ps.find("gcn.b")->value));
    auto res = gradcheck([&](Tape<double>& tp) { return conv.forward(tp, g, r, tp.param(hu), tp.param(hi)); }, probe_of(ps, hu, hi));
    INFO(res.message);
    REQUIRE(res.ok);
}

TEST_CASE("GINConv: MLP((1 + eps) h_j + sum of the sources), gradcheck, one width refused otherwise", "[hetero_conv][grad]") {
    HeteroGraph g = two_type_graph(14);
    const int r = g.schema().edge_type("item", "similar", "item");
    for (bool learn : {true, false}) {
        ParamStore<double> ps;
        Rng rng(4);
        GINConv<double> conv(ps, "gin", 3, 5, 2, rng, learn);
        REQUIRE((ps.find("gin.eps") != nullptr) == learn);
        if (learn) ps.find("gin.eps")->value(0, 0) = 0.3;
        Parameter<double> hs("hs", Matd::Random(4, 3)), hd("hd", Matd::Random(4, 3));
        Tape<double> t;
        const Matd out = conv.forward(t, g, r, t.constant(hs.value), t.constant(hd.value)).value();
        const EdgeList el = given_edges(g, r);
        Matd z = (1.0 + (learn ? 0.3 : 0.0)) * hd.value;
        for (size_t e = 0; e < el.src.size(); ++e) z.row(el.dst[e]) += hs.value.row(el.src[e]);
        const Matd hid = ((z * ps.find("gin.fc1.W")->value).rowwise() + ps.find("gin.fc1.b")->value.row(0)).cwiseMax(0.0);
        const Matd want = (hid * ps.find("gin.fc2.W")->value).rowwise() + ps.find("gin.fc2.b")->value.row(0);
        REQUIRE((out - want).cwiseAbs().maxCoeff() < 1e-12);
        auto res = gradcheck([&](Tape<double>& tp) { return conv.forward(tp, g, r, tp.param(hs), tp.param(hd)); }, probe_of(ps, hs, hd));
        INFO(res.message);
        REQUIRE(res.ok);
        REQUIRE_THROWS_WITH(conv.forward(t, g, r, t.constant(Matd::Ones(4, 2)), t.constant(hd.value)),
                            "GINConv 'gin': sources and destinations must both be 3 wide, got 2 and 3");
    }
}

TEST_CASE("R-GCN with a width per node type, and only the types asked for", "[rgcn][grad]") {
    HeteroGraph g = two_type_graph(7);
    RGCNConfig cfg;
    cfg.in_dims = {{"user", 3}, {"item", 2}};
    cfg.out_dims = {{"user", 4}, {"item", 5}};
    ParamStore<double> ps;
    Rng rng(3);
    RGCNLayer<double> layer(ps, "rgcn", g.schema_ptr(), cfg, rng);
    REQUIRE(ps.find("rgcn.W.user-buys-item")->value.rows() == 3);
    REQUIRE(ps.find("rgcn.W.user-buys-item")->value.cols() == 5);
    std::vector<Matd> h = {Matd::Random(5, 3), Matd::Random(4, 2)};
    Tape<double> t;
    const NodeData<double> out = layer.forward(t, g, NodeData<double>{{"user", t.constant(h[0])}, {"item", t.constant(h[1])}});
    const std::vector<Matd> want = naive_rgcn(layer, ps, g, h);
    REQUIRE((out.at("user").value() - want[0]).cwiseAbs().maxCoeff() < 1e-12);
    REQUIRE((out.at("item").value() - want[1]).cwiseAbs().maxCoeff() < 1e-12);
    Parameter<double> hu("hu", h[0]), hi("hi", h[1]);
    std::vector<Parameter<double>*> probe = {&hu, &hi};
    for (auto& p : ps) probe.push_back(&p);
    for (const char* type : {"user", "item"}) {
        auto res = gradcheck([&](Tape<double>& tp) {
            return layer.forward(tp, g, NodeData<double>{{"user", tp.param(hu)}, {"item", tp.param(hi)}}).at(type);
        }, probe);
        INFO(type << ": " << res.message);
        REQUIRE(res.ok);
    }
    // only the item rows: the same values, no user output
    RGCNConfig items = cfg;
    items.only = {"item"};
    ParamStore<double> ps2;
    Rng rng2(3);
    RGCNLayer<double> item_layer(ps2, "rgcn", g.schema_ptr(), items, rng2);
    const NodeData<double> only = item_layer.forward(t, g, NodeData<double>{{"user", t.constant(h[0])}, {"item", t.constant(h[1])}});
    REQUIRE(only.size() == 1);
    REQUIRE((only.at("item").value() - want[1]).cwiseAbs().maxCoeff() < 1e-12);
    // without a self term, the users' rows read only the items: the user input may be absent
    RGCNConfig users = cfg;
    users.only = {"user"};
    users.self_loop = false;
    RGCNLayer<double> user_layer(ps2, "users", g.schema_ptr(), users, rng2);
    REQUIRE(user_layer.forward(t, g, NodeData<double>{{"item", t.constant(h[1])}}).at("user").cols() == 4);
    REQUIRE_THROWS_WITH(user_layer.forward(t, g, NodeData<double>{{"user", t.constant(h[0])}}),
                        "R-GCN 'users': the input of node type 'item' is missing, need (4x2)");
    // refusals
    RGCNConfig bad = cfg;
    bad.num_bases = 2;
    REQUIRE_THROWS_WITH(RGCNLayer<double>(ps2, "b", g.schema_ptr(), bad, rng2),
                        "R-GCN 'b': num_bases needs one width for every node type ('user' has its own); use num_bases = 0");
    bad = cfg;
    bad.only = {"shop"};
    REQUIRE_THROWS_WITH(RGCNLayer<double>(ps2, "c", g.schema_ptr(), bad, rng2),
                        "R-GCN 'c': only names 'shop', no node type of the schema");
    bad = cfg;
    bad.out_dims["item"] = 0;
    REQUIRE_THROWS_WITH(RGCNLayer<double>(ps2, "d", g.schema_ptr(), bad, rng2),
                        "R-GCN 'd': out_dims['item'] = 0 must be positive");
}

TEST_CASE("Edge features: GINEConv and GATConv(edge_dim) against their equations edge by edge, gradcheck, HeteroConv's refusals",
          "[hetero_conv][grad]") {
    HeteroGraph g = two_type_graph(13);
    const int buys = g.schema().edge_type("user", "buys", "item");
    const int E = g.num_edges(buys);
    const EdgeList el = given_edges(g, buys);
    Parameter<double> hu("hu", Matd::Random(5, 3)), hi("hi", Matd::Random(4, 3)), ef("ef", Matd::Random(E, 2));
    ParamStore<double> ps;
    Rng rng(6);
    GINEConv<double> gine(ps, "gine", 3, 2, 4, 2, rng);
    GATConv<double> gat(ps, "gat", 3, 3, 2, 2, rng, 0.2, 2);
    auto P = [&](const std::string& n) { return ps.find(n)->value; };
    Tape<double> t;
    {  // GINE: MLP((1 + eps) h_j + sum_u relu(h_u + e W_e + b_e))
        ps.find("gine.eps")->value(0, 0) = 0.3;
        const Matd out = gine.forward_with_edges(t, g, buys, t.constant(hu.value), t.constant(hi.value), t.constant(ef.value)).value();
        Matd agg = 1.3 * hi.value;
        for (int e = 0; e < E; ++e) {
            Matd m = hu.value.row(el.src[size_t(e)]) + ef.value.row(e) * P("gine.edge.W") + P("gine.edge.b");
            agg.row(el.dst[size_t(e)]) += m.cwiseMax(0.0);
        }
        Matd h1 = agg * P("gine.fc1.W");
        h1.rowwise() += P("gine.fc1.b").row(0);
        Matd want = h1.cwiseMax(0.0) * P("gine.fc2.W");
        want.rowwise() += P("gine.fc2.b").row(0);
        REQUIRE(out.isApprox(want, 1e-12));
    }
    {  // GAT with edges: alpha = softmax_j leaky_relu(<a_s, W_s h_u> + <a_d, W_d h_j> + <a_e, W_e e_uj>) per head
        const Matd out = gat.forward_with_edges(t, g, buys, t.constant(hu.value), t.constant(hi.value), t.constant(ef.value)).value();
        const Matd xs = hu.value * P("gat.src.W"), xd = hi.value * P("gat.dst.W"), xe = ef.value * P("gat.edge.W");
        const Matd as = P("gat.a_src"), ad = P("gat.a_dst"), ae = P("gat.a_edge");
        Matd want = P("gat.b").replicate(4, 1);
        for (int j = 0; j < 4; ++j)
            for (int k = 0; k < 2; ++k) {
                std::vector<std::pair<int, double>> sc;
                for (int e = 0; e < E; ++e) {
                    if (el.dst[size_t(e)] != j) continue;
                    double s = 0;
                    for (int f = 0; f < 2; ++f) {
                        const int c = k * 2 + f;
                        s += as(0, c) * xs(el.src[size_t(e)], c) + ad(0, c) * xd(j, c) + ae(0, c) * xe(e, c);
                    }
                    sc.push_back({el.src[size_t(e)], s > 0 ? s : 0.2 * s});
                }
                double mx = -1e300, den = 0;
                for (auto& [u, s] : sc) mx = std::max(mx, s);
                for (auto& [u, s] : sc) den += std::exp(s - mx);
                for (auto& [u, s] : sc)
                    for (int f = 0; f < 2; ++f) want(j, k * 2 + f) += std::exp(s - mx) / den * xs(u, k * 2 + f);
            }
        REQUIRE(out.isApprox(want, 1e-12));
    }
    std::vector<Parameter<double>*> probe = {&hu, &hi, &ef};
    for (auto& p : ps) probe.push_back(&p);
    auto r = gradcheck([&](Tape<double>& tp) {
        return concat_cols<double>({gine.forward_with_edges(tp, g, buys, tp.param(hu), tp.param(hi), tp.param(ef)),
                                    gat.forward_with_edges(tp, g, buys, tp.param(hu), tp.param(hi), tp.param(ef))});
    }, probe);
    INFO(r.message);
    REQUIRE(r.ok);
    // HeteroConv: the features reach the layer that reads them, and are refused elsewhere
    ParamStore<float> pf;
    HeteroConv<float> conv(g.schema_ptr(), Aggregate::sum);
    conv.add("user", "buys", "item", std::make_shared<GINEConv<float>>(pf, "g", 3, 2, 4, 4, rng));
    conv.add("item", "similar", "item", std::make_shared<SAGEConv<float>>(pf, "s", 3, 3, 4, rng));
    conv.skip("item", "bought_by", "user");
    Tape<float> tf;
    const NodeData<float> x{{"user", tf.constant(Matf::Ones(5, 3))}, {"item", tf.constant(Matf::Ones(4, 3))}};
    const int sim = g.schema().edge_type("item", "similar", "item");
    REQUIRE(conv.forward(tf, g, x, {{buys, tf.constant(Matf::Ones(E, 2))}}).at("item").cols() == 4);
    REQUIRE_THROWS_WITH(conv.forward(tf, g, x),
                        "HeteroConv: the layer of (user, buys, item) reads 2 edge features per edge; none given");
    REQUIRE_THROWS_WITH(conv.forward(tf, g, x, {{buys, tf.constant(Matf::Ones(E, 3))}}),
                        "HeteroConv: the edge features of (user, buys, item) are (" + std::to_string(E) + "x3), need (" +
                            std::to_string(E) + "x2) (one row per edge, as given)");
    REQUIRE_THROWS_WITH(conv.forward(tf, g, x, {{buys, tf.constant(Matf::Ones(E, 2))}, {sim, tf.constant(Matf::Ones(5, 2))}}),
                        "HeteroConv: edge features given for (item, similar, item), whose layer reads none");
    REQUIRE_THROWS_WITH(conv.forward(tf, g, x, {{buys, tf.constant(Matf::Ones(E, 2))}, {9, tf.constant(Matf::Ones(1, 1))}}),
                        Catch::Contains("edge type id 9, outside [0, 3)"));
    REQUIRE_THROWS_WITH(GINEConv<float>(pf, "bad", 3, 0, 4, 4, rng), Catch::Contains("edge_dim must be positive"));
    REQUIRE(pf.find("bad.edge.W") == nullptr);  // refused before any parameter was added
    REQUIRE_THROWS_WITH(GINEConv<float>(pf, "g2", 3, 2, 4, 4, rng).forward(tf, g, buys, x.at("user"), x.at("item")),
                        Catch::Contains("needs relation (user, buys, item)'s edge features"));
}
