// layers/hgt.h: HGT against its equations edge by edge (the softmax over every relation into a
// type, the per-head relation matrices, the prior, the gated skip), gradcheck of every input
// and parameter, the same rows on a block as on the whole graph, and its refusals.
#include "autograd/gradcheck.h"
#include "autograd/ops.h"
#include "graph/sampling.h"
#include "layers/hgt.h"

#include <catch2/catch.hpp>

#include <cmath>

using namespace hn;
using namespace hn::graph;
using namespace hn::layers;

namespace {

HeteroGraph shop(uint64_t seed) {
    auto s = std::make_shared<Schema>();
    s->add_node_type("user");
    s->add_node_type("item");
    s->add_node_type("shop");  // no relation into it: not in the output
    s->add_edge_type("user", "buys", "item");
    s->add_edge_type("item", "bought_by", "user");
    s->add_edge_type("item", "similar", "item");
    s->add_edge_type("shop", "sells", "item");
    Rng rng(seed);
    EdgeList buys{0, {}, {}}, by{1, {}, {}}, sim{2, {}, {}}, sells{3, {}, {}};
    for (int e = 0; e < 9; ++e) {
        const int u = int(rng.below(5)), i = int(rng.below(3));  // item 3 gets no buyer
        buys.src.push_back(u), buys.dst.push_back(i), by.src.push_back(i), by.dst.push_back(u);
    }
    for (int e = 0; e < 5; ++e) sim.src.push_back(int(rng.below(4))), sim.dst.push_back(int(rng.below(3)));
    sells.src = {0, 1, 1}, sells.dst = {0, 2, 1};
    return HeteroGraph(s, {5, 4, 2}, {buys, by, sim, sells});
}

double gelu_ref(double x) { return 0.5 * x * std::erfc(-x / std::sqrt(2.0)); }

// The layer's output for node type t by its equations, one destination and head at a time.
Matd naive_hgt(ParamStore<double>& ps, const HeteroGraph& g, const std::vector<Matd>& h, int t, const HGTConfig& c,
               const std::string& name) {
    const Schema& s = g.schema();
    const int d = c.out_dim, K = c.heads, dk = d / K;
    auto P = [&](const std::string& n) { return ps.find(name + "." + n)->value; };
    auto lin = [&](const std::string& n, int ty, const Matd& x) {
        const std::string full = n + "." + s.node_type_name(ty);
        return Matd((x * P(full + ".W")).rowwise() + P(full + ".b").row(0));
    };
    const Matd Q = lin("q", t, h[size_t(t)]);
    Matd z = Matd::Zero(g.num_nodes(t), d);
    for (int j = 0; j < g.num_nodes(t); ++j)
        for (int i = 0; i < K; ++i) {
            std::vector<double> score;
            std::vector<Eigen::RowVectorXd> msg;
            for (int r : s.edge_types_into(t)) {
                const int src = s.edge_type(r).src;
                const Matd Kx = lin("k", src, h[size_t(src)]), Vx = lin("v", src, h[size_t(src)]);
                const Matd Wa = P("att." + std::to_string(r)).block(i * dk, i * dk, dk, dk);
                const Matd Wm = P("msg." + std::to_string(r)).block(i * dk, i * dk, dk, dk);
                const double mu = P("pri." + std::to_string(r))(0, i);
                const EdgeList el = given_edges(g, r);
                for (size_t e = 0; e < el.src.size(); ++e) {
                    if (el.dst[e] != j) continue;
                    const Eigen::RowVectorXd k = Kx.row(el.src[e]).segment(i * dk, dk) * Wa;
                    score.push_back(k.dot(Q.row(j).segment(i * dk, dk)) * mu / std::sqrt(double(dk)));
                    msg.push_back(Vx.row(el.src[e]).segment(i * dk, dk) * Wm);
                }
            }
            double mx = -1e300, den = 0;
            for (double v : score) mx = std::max(mx, v);
            for (double v : score) den += std::exp(v - mx);
            for (size_t q = 0; q < score.size(); ++q) z.row(j).segment(i * dk, dk) += std::exp(score[q] - mx) / den * msg[q];
        }
    Matd o = lin("a", t, z.unaryExpr([](double v) { return gelu_ref(v); }));
    if (c.skip) {
        const double beta = 1.0 / (1.0 + std::exp(-P("skip." + s.node_type_name(t))(0, 0)));
        o = beta * o + (1.0 - beta) * h[size_t(t)];
    }
    return o;
}

}  // namespace

TEST_CASE("HGT: its equations edge by edge, with and without the skip", "[hgt]") {
    const HeteroGraph g = shop(1);
    for (bool skip : {true, false}) {
        HGTConfig c{4, skip ? 4 : 6, 2, skip};
        ParamStore<double> ps;
        Rng rng(3);
        HGTLayer<double> layer(ps, "hgt", g.schema_ptr(), c, rng);
        for (auto& p : ps) p.value += 0.1 * Matd::Random(p.value.rows(), p.value.cols());  // the priors and skips too
        // the masked relation matrices: the blocks off the diagonal must not matter
        ps.find("hgt.att.0")->value(0, 3) = 5.0;
        std::vector<Matd> h = {Matd::Random(5, 4), Matd::Random(4, 4), Matd::Random(2, 4)};
        Tape<double> t;
        const NodeData<double> out =
            layer.forward(t, g, {{"user", t.constant(h[0])}, {"item", t.constant(h[1])}, {"shop", t.constant(h[2])}});
        REQUIRE(out.size() == 2);
        REQUIRE(out.count("shop") == 0);
        for (int ty : {0, 1}) {
            INFO("type " << ty << ", skip " << skip);
            const Matd want = naive_hgt(ps, g, h, ty, c, "hgt");
            REQUIRE((out.at(g.schema().node_type_name(ty)).value() - want).cwiseAbs().maxCoeff() < 1e-12);
        }
    }
}

TEST_CASE("HGT: gradcheck of the inputs and every parameter", "[hgt][grad]") {
    const HeteroGraph g = shop(2);
    HGTConfig c{3, 3, 1, true};
    ParamStore<double> ps;
    Rng rng(4);
    HGTLayer<double> layer(ps, "hgt", g.schema_ptr(), c, rng);
    Parameter<double> hu("hu", Matd::Random(5, 3)), hi("hi", Matd::Random(4, 3)), hs("hs", Matd::Random(2, 3));
    std::vector<Parameter<double>*> probe = {&hu, &hi, &hs};
    for (auto& p : ps) probe.push_back(&p);
    auto res = gradcheck(
        [&](Tape<double>& t) {
            const NodeData<double> o = layer.forward(t, g, {{"user", t.param(hu)}, {"item", t.param(hi)}, {"shop", t.param(hs)}});
            return concat_rows<double>({o.at("user"), o.at("item")});
        },
        probe);
    INFO(res.message);
    REQUIRE(res.ok);
}

TEST_CASE("HGT: a block gives the seeds' rows of the whole graph", "[hgt][blocks]") {
    const HeteroGraph g = shop(3);
    HGTConfig c{4, 4, 2, true};
    ParamStore<double> ps;
    Rng rng(5);
    HGTLayer<double> layer(ps, "hgt", g.schema_ptr(), c, rng);
    std::vector<Matd> h = {Matd::Random(5, 4), Matd::Random(4, 4), Matd::Random(2, 4)};
    Tape<double> t;
    const NodeData<double> full =
        layer.forward(t, g, {{"user", t.constant(h[0])}, {"item", t.constant(h[1])}, {"shop", t.constant(h[2])}});
    Rng srng(1);
    const std::vector<int> all(size_t(g.schema().num_edge_types()), -1);  // every edge: nothing sampled away
    const Blocks b = sample_blocks(g, {{"item", {2, 0}}}, {all}, srng);
    NodeData<double> in;
    for (int ty = 0; ty < 3; ++ty)
        in[g.schema().node_type_name(ty)] = t.constant(Matd(h[size_t(ty)](b.input_ids()[size_t(ty)], Eigen::all)));
    const NodeData<double> part = layer.forward(t, b.blocks[0], in);
    REQUIRE(part.at("item").rows() == 2);
    REQUIRE((part.at("item").value().row(0) - full.at("item").value().row(2)).cwiseAbs().maxCoeff() < 1e-12);
    REQUIRE((part.at("item").value().row(1) - full.at("item").value().row(0)).cwiseAbs().maxCoeff() < 1e-12);
}

TEST_CASE("HGT: bad settings and inputs are refused by name", "[hgt][errors]") {
    const HeteroGraph g = shop(4);
    ParamStore<double> ps;
    Rng rng(6);
    REQUIRE_THROWS_WITH(HGTLayer<double>(ps, "x", g.schema_ptr(), {4, 6, 4, false}, rng),
                        "HGTLayer 'x': out_dim 6 is not a multiple of heads 4");
    REQUIRE_THROWS_WITH(HGTLayer<double>(ps, "y", g.schema_ptr(), {4, 6, 2, true}, rng),
                        "HGTLayer 'y': the skip connection needs in_dim == out_dim (got 4 and 6); set skip = false");
    REQUIRE_THROWS_WITH(HGTLayer<double>(ps, "z", g.schema_ptr(), {0, 4, 1, false}, rng),
                        "HGTLayer 'z': in_dim, out_dim and heads must be positive");
    HGTLayer<double> layer(ps, "hgt", g.schema_ptr(), {4, 4, 2, true}, rng);
    Tape<double> t;
    REQUIRE_THROWS_WITH(layer.forward(t, g, {{"user", t.constant(Matd::Ones(5, 4))}, {"item", t.constant(Matd::Ones(4, 4))}}),
                        "HGTLayer: (shop, sells, item) needs the input of node type 'shop'");
    REQUIRE_THROWS_WITH(layer.forward(t, g, {{"user", t.constant(Matd::Ones(5, 3))}, {"item", t.constant(Matd::Ones(4, 4))},
                                             {"shop", t.constant(Matd::Ones(2, 4))}}),
                        "HGTLayer: the input of 'user' is 3 wide, the layer takes 4");
}
