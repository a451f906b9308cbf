// HetGAT against a naive per-edge implementation written from the equations.
#include "autograd/gradcheck.h"
#include "layers/hetgat.h"
#include "rl/policy/team_graph.h"

#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>

using namespace hn;
using namespace hn::graph;
using namespace hn::layers;

namespace {

// Three agent classes X, Y, Z plus S; random partial connectivity so some nodes have no incoming edges.
HeteroGraph three_class_graph(uint64_t seed) {
    rl::TeamLayout L{{"X", "Y", "Z"}, {3, 2, 1}, true, false};
    auto s = rl::team_schema(L);
    std::vector<std::array<int, 2>> pos;
    Rng rng(seed);
    for (int i = 0; i < 2 * 6; ++i) pos.push_back({int(rng.below(4)), int(rng.below(4))});
    return rl::team_graphs(s, L, 2, pos, 1.0);
}

Matd row_block(const Matd& m, Eigen::Index r, Eigen::Index c0, Eigen::Index w) { return m.block(r, c0, 1, w); }

// out[t] computed edge by edge, straight from the equations in layers/hetgat.h. Binary
// relations (cfg.binary): the decoded bits of the source, the bits deterministic (ste: e > 0;
// gumbel without noise: (w1 - w0) e + (b1 - b0) > 0); the bits sent go to *sent when given.
std::vector<Matd> naive_hetgat(ParamStore<double>& ps, const std::string& name, const HeteroGraph& g,
                               const HetGATConfig& cfg, const std::vector<Matd>& h, std::vector<Matd>* sent = nullptr) {
    const Schema& s = g.schema();
    const int K = cfg.heads;
    std::vector<Matd> out(size_t(s.num_node_types()));
    if (sent) sent->assign(size_t(s.num_node_types()), Matd());
    auto lin = [&](const std::string& n, const Matd& x) {
        return Matd((x * ps.find(n + ".W")->value).rowwise() + ps.find(n + ".b")->value.row(0));
    };
    auto leaky = [&](double v) { return v > 0 ? v : cfg.negative_slope * v; };
    for (int t = 0; t < s.num_node_types(); ++t) {
        if (cfg.in_dim[size_t(t)] == 0) continue;
        const int F = cfg.out_dim[size_t(t)];
        const std::string tn = name + "." + s.node_type_name(t);
        Matd self = lin(tn + ".self", h[size_t(t)]);
        Matd z = self;
        for (int r : s.edge_types_into(t)) {
            const EdgeType& et = s.edge_type(r);
            if (cfg.in_dim[size_t(et.src)] == 0) continue;
            const std::string rn = name + "." + s.node_type_name(et.src) + "-" + et.name + "-" + s.node_type_name(t);
            const bool binary = std::find(cfg.binary.relations.begin(), cfg.binary.relations.end(), r) !=
                                cfg.binary.relations.end() && cfg.binary.bits > 0;
            Matd Wh;
            if (binary) {
                Matd e = lin(name + "." + s.node_type_name(et.src) + ".bits.encoder", h[size_t(et.src)]);
                if (cfg.binary.method == Binarize::gumbel) {
                    const Matd& w = ps.find(name + ".bits.gumbel.W")->value;
                    const Matd& b = ps.find(name + ".bits.gumbel.b")->value;
                    e = ((w(0, 1) - w(0, 0)) * e.array() + (b(0, 1) - b(0, 0))).matrix();
                }
                const Matd bits = e.unaryExpr([](double v) { return v > 0 ? 1.0 : 0.0; });
                if (sent) (*sent)[size_t(et.src)] = bits;
                Wh = cfg.binary.decoder_hidden > 0  // Linear, ReLU, Linear
                         ? lin(tn + ".bits.decoder", lin(tn + ".bits.decoder_hidden", bits).cwiseMax(0.0))
                         : lin(tn + ".bits.decoder", bits);
            } else {
                Wh = lin(rn + ".W", h[size_t(et.src)]);
            }
            const Matd& as = ps.find(rn + ".a_src")->value;
            const Matd& ad = ps.find(rn + ".a_dst")->value;
            const Relation& rel = g.relation(r);
            for (int j = 0; j < g.num_nodes(t); ++j)
                for (int k = 0; k < K; ++k) {
                    std::vector<int> us;
                    std::vector<double> sc;
                    for (size_t e = 0; e < rel.dst.size(); ++e)  // scan all edges: no CSR
                        if (rel.dst[e] == j) {
                            const int u = rel.src[e];
                            us.push_back(u);
                            sc.push_back(leaky((row_block(ad, 0, k * F, F) * row_block(self, j, k * F, F).transpose())(0, 0) +
                                               (row_block(as, 0, k * F, F) * row_block(Wh, u, k * F, F).transpose())(0, 0)));
                        }
                    if (us.empty()) continue;
                    double m = *std::max_element(sc.begin(), sc.end()), tot = 0;
                    for (double& v : sc) tot += (v = std::exp(v - m));
                    for (size_t i = 0; i < us.size(); ++i)
                        z.block(j, k * F, 1, F) += (sc[i] / tot) * row_block(Wh, us[i], k * F, F);
                }
        }
        if (cfg.merge == HeadMerge::mean) {
            Matd avg = Matd::Zero(z.rows(), F);
            for (int k = 0; k < K; ++k) avg += z.middleCols(k * F, F) / K;
            z = avg;
        }
        if (cfg.activation == Activation::elu) z = z.unaryExpr([](double v) { return v > 0 ? v : std::exp(v) - 1; });
        out[size_t(t)] = z;
    }
    return out;
}

// A scalar per node type for gradcheck: each type's output weighted by a fixed random matrix
// (drawn from seed + type), summed.
Var<double> weighted_outputs(Tape<double>& t, const std::vector<Var<double>>& out, uint64_t seed) {
    std::vector<Var<double>> parts;
    for (size_t k = 0; k < out.size(); ++k) {
        Rng wr(seed + k);
        Matd W(out[k].rows(), out[k].cols());
        for (Eigen::Index i = 0; i < W.size(); ++i) W.data()[i] = wr.uniform(-1, 1);
        parts.push_back(sum(mul(out[k], t.constant(W))));
    }
    return concat_cols(parts);
}

// The agent-to-agent relations of a team schema: every edge type but those into S.
std::vector<int> agent_channels(const Schema& sc) {
    std::vector<int> channels;
    for (int r = 0; r < sc.num_edge_types(); ++r)
        if (sc.edge_type(r).dst != sc.node_type("S")) channels.push_back(r);
    return channels;
}

// The small layer the gradchecks build on three_class_graph's four types.
HetGATConfig grad_config() {
    HetGATConfig cfg;
    cfg.in_dim = {3, 2, 2, 2};
    cfg.out_dim = {2, 2, 2, 1};
    cfg.heads = 2;
    cfg.activation = Activation::tanh;
    return cfg;
}

// gradcheck of the layer's weighted outputs on g (weights drawn from `seed`), the inputs fed as
// parameters, at the parameters in `probe`.
GradCheckResult layer_gradcheck(const HetGATLayer<double>& layer, const HeteroGraph& g,
                                std::vector<Parameter<double>>& inputs, const std::vector<Parameter<double>*>& probe,
                                uint64_t seed) {
    return gradcheck([&](Tape<double>& t) {
        std::vector<Var<double>> hv;
        for (auto& p : inputs) hv.push_back(t.param(p));
        return weighted_outputs(t, layer.forward(t, g, hv), seed);
    }, probe);
}

}  // namespace

TEST_CASE("HetGAT equals a naive per-edge implementation on a three-class schema", "[hetgat]") {
    HeteroGraph g = three_class_graph(3);
    const int NT = g.schema().num_node_types();  // X, Y, Z, S
    // some node has no incoming edges at all in this graph
    bool isolated = false;
    for (int t = 0; t < 3; ++t)
        for (int j = 0; j < g.num_nodes(t); ++j) {
            int deg = 0;
            for (int r : g.schema().edge_types_into(t)) deg += g.relation(r).in_degree(j);
            isolated = isolated || deg == 0;
        }
    REQUIRE(isolated);
    for (HeadMerge merge : {HeadMerge::concat, HeadMerge::mean}) {
        HetGATConfig cfg;
        cfg.in_dim = {5, 4, 3, 2};
        cfg.out_dim = {3, 2, 4, 2};
        cfg.heads = 3;
        cfg.merge = merge;
        cfg.activation = Activation::elu;
        ParamStore<double> ps;
        Rng rng(1);
        HetGATLayer<double> layer(ps, "gat", g.schema(), cfg, rng);
        std::vector<Matd> h;
        for (int t = 0; t < NT; ++t) h.push_back(Matd::Random(g.num_nodes(t), cfg.in_dim[size_t(t)]));
        Tape<double> tape;
        std::vector<Var<double>> hv;
        for (auto& m : h) hv.push_back(tape.constant(m));
        auto out = layer.forward(tape, g, hv);
        auto expect = naive_hetgat(ps, "gat", g, cfg, h);
        for (int t = 0; t < NT; ++t) {
            INFO("node type " << g.schema().node_type_name(t));
            REQUIRE(out[size_t(t)].cols() == layer.out_width(t));
            REQUIRE(out[size_t(t)].value().isApprox(expect[size_t(t)], 1e-12));
        }
    }
}

TEST_CASE("binary HetGAT: the receivers read exactly 0s and 1s, decoded; the other relations stay real", "[hetgat][binary]") {
    HeteroGraph g = three_class_graph(3);
    const Schema& sc = g.schema();
    const int NT = sc.num_node_types(), S = sc.node_type("S");
    const std::vector<int> channels = agent_channels(sc);  // bits; the relations into S stay real
    for (Binarize method : {Binarize::ste, Binarize::gumbel})
    for (int D : {0, 3}) {
        INFO("binarize " << (method == Binarize::ste ? "ste" : "gumbel") << ", decoder_hidden " << D);
        HetGATConfig cfg;
        cfg.in_dim = {5, 4, 3, 2};
        cfg.out_dim = {3, 2, 4, 2};
        cfg.heads = 2;
        cfg.activation = Activation::elu;
        cfg.binary = {6, method, 1.0, channels, D};
        ParamStore<double> ps;
        Rng rng(2);
        HetGATLayer<double> layer(ps, "gat", sc, cfg, rng);
        // a binary relation has no W of its own (the decoder replaces it); a relation into S keeps its W
        REQUIRE(ps.find("gat.X-x2y-Y.W.W") == nullptr);
        REQUIRE(ps.find("gat.X-x2s-S.W.W") != nullptr);
        REQUIRE(ps.find("gat.Y.bits.decoder.W") != nullptr);
        REQUIRE(ps.find("gat.Y.bits.decoder.W")->value.rows() == (D > 0 ? D : 6));
        REQUIRE((ps.find("gat.Y.bits.decoder_hidden.W") != nullptr) == (D > 0));
        REQUIRE(ps.find("gat.S.bits.encoder.W") == nullptr);  // S sends nothing
        REQUIRE((ps.find("gat.bits.gumbel.W") != nullptr) == (method == Binarize::gumbel));
        std::vector<Matd> h;
        for (int t = 0; t < NT; ++t) h.push_back(Matd::Random(g.num_nodes(t), cfg.in_dim[size_t(t)]));
        Tape<double> tape;
        std::vector<Var<double>> hv;
        for (auto& m : h) hv.push_back(tape.constant(m));
        std::vector<Var<double>> sent;
        auto out = layer.forward(tape, g, hv, nullptr, &sent);
        std::vector<Matd> expect_sent;
        auto expect = naive_hetgat(ps, "gat", g, cfg, h, &expect_sent);
        for (int t = 0; t < NT; ++t) {
            INFO("node type " << sc.node_type_name(t));
            REQUIRE(out[size_t(t)].value().isApprox(expect[size_t(t)], 1e-12));
            if (t == S) {
                REQUIRE_FALSE(sent[size_t(t)].valid());
                continue;
            }
            const Matd& b = sent[size_t(t)].value();  // what this type's decoders read
            REQUIRE(b.rows() == g.num_nodes(t));
            REQUIRE(b.cols() == 6);
            for (Eigen::Index i = 0; i < b.size(); ++i) REQUIRE((b.data()[i] == 0.0 || b.data()[i] == 1.0));
            REQUIRE(b == expect_sent[size_t(t)]);
            REQUIRE(b.sum() > 0);
            REQUIRE(b.sum() < double(b.size()));  // both values occur: not a constant
        }
        // the bandwidth: per sender, 6 bits if it has an edge on a channel; into S nothing counted
        const auto bits = layer.sent_bits(g, channels);
        const auto real = layer.sent_bits(g, channels, true);
        for (int t = 0; t < 3; ++t)
            for (int u = 0; u < g.num_nodes(t); ++u) {
                double out_deg = 0, real_bits = 0;
                for (int r : channels)
                    if (sc.edge_type(r).src == t) {
                        const auto& src = g.relation(r).src;
                        const bool has = std::find(src.begin(), src.end(), u) != src.end();
                        out_deg += has;
                        real_bits += has * 32.0 * cfg.heads * cfg.out_dim[size_t(sc.edge_type(r).dst)];
                    }
                REQUIRE(bits[size_t(t)][size_t(u)] == (out_deg > 0 ? 6.0 : 0.0));
                REQUIRE(real[size_t(t)][size_t(u)] == real_bits);
            }
    }
}

TEST_CASE("binary HetGAT: bad settings are refused by name", "[hetgat][binary][errors]") {
    HeteroGraph g = three_class_graph(3);
    HetGATConfig cfg;
    cfg.in_dim = {5, 4, 3, 2};
    cfg.out_dim = {3, 2, 4, 2};
    ParamStore<double> ps;
    Rng rng(2);
    cfg.binary = {65, Binarize::gumbel, 1.0, {0}};
    REQUIRE_THROWS_WITH(HetGATLayer<double>(ps, "gat", g.schema(), cfg, rng),
                        "HetGAT 'gat': binary.bits = 65 is outside 0..64 (0 = real-valued messages)");
    cfg.binary = {8, Binarize::gumbel, 0.0, {0}};
    REQUIRE_THROWS_WITH(HetGATLayer<double>(ps, "gat", g.schema(), cfg, rng),
                        Catch::Contains("binary.tau = 0.000000 (need a positive finite"));
    cfg.binary = {8, Binarize::gumbel, 1.0, {99}};
    REQUIRE_THROWS_WITH(HetGATLayer<double>(ps, "gat", g.schema(), cfg, rng),
                        Catch::Contains("binary relation 99 is not an edge type of the schema"));
    cfg.binary = {8, Binarize::gumbel, 1.0, {0}, -1};
    REQUIRE_THROWS_WITH(HetGATLayer<double>(ps, "gat", g.schema(), cfg, rng),
                        Catch::Contains("binary.decoder_hidden = -1 is outside 0..4096"));
}

TEST_CASE("binary HetGAT: the decoders, Linear or MLP, and everything after the bits pass gradcheck",
          "[hetgat][binary][grad]") {
    HeteroGraph g = three_class_graph(5);
    const Schema& sc = g.schema();
    const std::vector<int> channels = agent_channels(sc);
    for (int D : {0, 3}) {
        INFO("decoder_hidden " << D);
        HetGATConfig cfg = grad_config();
        cfg.binary = {4, Binarize::ste, 1.0, channels, D};
        ParamStore<double> ps;
        Rng rng(3);
        HetGATLayer<double> layer(ps, "gat", sc, cfg, rng);
        // biases start at 0, so a sender whose bits are all 0 would put the hidden ReLU on its kink
        for (auto& p : ps)
            if (p.name.find(".bits.decoder_hidden.b") != std::string::npos) p.value.setRandom();
        std::vector<Parameter<double>> inputs;
        for (int t = 0; t < 4; ++t) inputs.emplace_back("h" + std::to_string(t), Matd::Random(g.num_nodes(t), cfg.in_dim[size_t(t)]));
        // the bits are a step function of the inputs and encoders (their gradient is ste_bits' own
        // test): probe every parameter the bits feed
        std::vector<Parameter<double>*> probe;
        for (auto& p : ps)
            if (p.name.find(".bits.encoder") == std::string::npos) probe.push_back(&p);
        REQUIRE(std::any_of(probe.begin(), probe.end(),
                            [&](const Parameter<double>* p) { return p->name.find(".bits.decoder") != std::string::npos; }));
        auto r = layer_gradcheck(layer, g, inputs, probe, 60);
        INFO(r.message);
        REQUIRE(r.ok);
    }
}

// The four node types of three_class_graph, each with its own input and head width.
static HetGATConfig four_type_config() {
    HetGATConfig cfg;
    cfg.in_dim = {5, 4, 3, 2};
    cfg.out_dim = {3, 2, 4, 2};
    return cfg;
}

TEST_CASE("HetGAT refuses a graph of another schema, naming both; a graph of an equal schema is fine", "[hetgat][errors]") {
    HeteroGraph g = three_class_graph(3);
    const HetGATConfig cfg = four_type_config();
    ParamStore<double> ps;
    Rng rng(1);
    HetGATLayer<double> layer(ps, "gat", g.schema(), cfg, rng);
    Tape<double> t;
    std::vector<Var<double>> h;
    for (int ty = 0; ty < 4; ++ty) h.push_back(t.constant(Matd::Ones(g.num_nodes(ty), cfg.in_dim[size_t(ty)])));
    REQUIRE_NOTHROW(layer.forward(t, three_class_graph(4), h));  // a new graph on an equal (rebuilt) schema
    rl::TeamLayout L{{"X", "Y"}, {3, 2}, true, false};  // another schema
    HeteroGraph other = rl::team_graphs(rl::team_schema(L), L, 2);
    REQUIRE_THROWS_WITH(layer.forward(t, other, h),
                        Catch::StartsWith("HetGAT 'gat': the graph's schema (node types X, Y, S;") &&
                            Catch::Contains("is not the one the layer was built for (node types X, Y, Z, S;"));
    REQUIRE_THROWS_WITH(layer.forward(t, HeteroGraph(), h), Catch::Contains("the graph is empty"));
}

TEST_CASE("HetGAT passes gradcheck for every parameter and input", "[hetgat][grad]") {
    HeteroGraph g = three_class_graph(5);
    const HetGATConfig cfg = grad_config();
    ParamStore<double> ps;
    Rng rng(2);
    HetGATLayer<double> layer(ps, "gat", g.schema(), cfg, rng);
    std::vector<Parameter<double>> inputs;
    for (int t = 0; t < 4; ++t) inputs.emplace_back("h" + std::to_string(t), Matd::Random(g.num_nodes(t), cfg.in_dim[size_t(t)]));
    std::vector<Parameter<double>*> probe;
    for (auto& p : inputs) probe.push_back(&p);
    for (auto& p : ps) probe.push_back(&p);
    auto r = layer_gradcheck(layer, g, inputs, probe, 40);
    INFO(r.message);
    REQUIRE(r.ok);
}

TEST_CASE("HetGAT inputs by node-type name: unknown names, missing types and wrong row counts are refused",
          "[hetgat][errors]") {
    HeteroGraph g = three_class_graph(3);
    const HetGATConfig cfg = four_type_config();
    ParamStore<double> ps;
    Rng rng(1);
    HetGATLayer<double> layer(ps, "gat", g.schema_ptr(), cfg, rng);
    const Schema& s = g.schema();
    Tape<double> t;
    graph::NodeData<double> h;
    std::vector<Var<double>> hv;
    for (int ty = 0; ty < 4; ++ty) {
        hv.push_back(t.constant(Matd::Random(g.num_nodes(ty), cfg.in_dim[size_t(ty)])));
        h[s.node_type_name(ty)] = hv.back();
    }
    // by name = by position, output keyed by type name
    graph::NodeData<double> named = layer.forward(t, g, h);
    std::vector<Var<double>> positional = layer.forward(t, g, hv);
    REQUIRE(named.size() == 4);
    for (int ty = 0; ty < 4; ++ty) REQUIRE(named.at(s.node_type_name(ty)).value() == positional[size_t(ty)].value());
    // two types swapped: by position it has the wrong shape (caught); by name it cannot happen
    std::vector<Var<double>> swapped = hv;
    std::swap(swapped[0], swapped[1]);
    REQUIRE_THROWS_WITH(layer.forward(t, g, swapped),
                        Catch::StartsWith("HetGAT 'gat': the input of node type '" + s.node_type_name(0) + "' is (") &&
                            Catch::Contains("the graph's"));
    graph::NodeData<double> unknown = h;
    unknown["Q"] = hv[0];
    REQUIRE_THROWS_WITH(layer.forward(t, g, unknown), Catch::StartsWith("schema: unknown node type 'Q' (known: "));
    graph::NodeData<double> missing = h;
    missing.erase(s.node_type_name(2));
    REQUIRE_THROWS_WITH(layer.forward(t, g, missing),
                        "HetGAT 'gat': the input of node type '" + s.node_type_name(2) + "' is missing (it has in_dim 3)");
    graph::NodeData<double> short_rows = h;
    short_rows[s.node_type_name(1)] = t.constant(Matd::Random(g.num_nodes(1) + 1, 4));
    REQUIRE_THROWS_WITH(layer.forward(t, g, short_rows),
                        "HetGAT 'gat': the tensor for node type '" + s.node_type_name(1) + "' has " +
                            std::to_string(g.num_nodes(1) + 1) + " rows, the graph has " +
                            std::to_string(g.num_nodes(1)) + " nodes of that type");
}

TEST_CASE("binary HetGAT: detach_input stops the bits' gradient at their encoder; the forward is unchanged",
          "[hetgat][binary][grad]") {
    HeteroGraph g = three_class_graph(5);
    const Schema& sc = g.schema();
    const std::vector<int> channels = agent_channels(sc);
    std::vector<Matd> h;
    for (int t = 0; t < 4; ++t) h.push_back(Matd::Random(g.num_nodes(t), 3));
    // the gradient of a weighted sum of the outputs with respect to the inputs and the encoders
    struct Grads {
        std::vector<Matd> out, input;
        Matd encoder;
    };
    auto run = [&](bool detach) {
        HetGATConfig cfg;
        cfg.in_dim = {3, 3, 3, 3};
        cfg.out_dim = {2, 2, 2, 1};
        cfg.heads = 2;
        cfg.binary = {4, Binarize::ste, 1.0, channels, 0, detach};
        ParamStore<double> ps;
        Rng rng(3);
        HetGATLayer<double> layer(ps, "gat", sc, cfg, rng);
        std::vector<Parameter<double>> inputs;
        for (int t = 0; t < 4; ++t) inputs.emplace_back("h" + std::to_string(t), h[size_t(t)]);
        Tape<double> tape;
        std::vector<Var<double>> hv;
        for (auto& p : inputs) hv.push_back(tape.param(p));
        auto out = layer.forward(tape, g, hv);
        tape.backward(sum(weighted_outputs(tape, out, 70)));
        Grads r;
        for (auto& o : out) r.out.push_back(o.value());
        for (auto& p : inputs) r.input.push_back(p.grad);
        r.encoder = ps.find("gat.X.bits.encoder.W")->grad;
        return r;
    };
    const Grads through = run(false), stopped = run(true);
    for (size_t t = 0; t < 4; ++t) REQUIRE(through.out[t] == stopped.out[t]);
    // the encoders learn either way (ste passes the gradient straight to them)
    REQUIRE(stopped.encoder.norm() > 0);
    REQUIRE(stopped.encoder.isApprox(through.encoder, 1e-12));
    // the inputs lose exactly the part that came through the encoders: what is left is the
    // self transforms', the real relations' and the attention's, and it differs for senders
    double differ = 0;
    for (size_t t = 0; t < 3; ++t) differ += (through.input[t] - stopped.input[t]).norm();
    REQUIRE(differ > 1e-6);
    REQUIRE(stopped.input[3].isApprox(through.input[3], 1e-12));  // S sends no bits
}
