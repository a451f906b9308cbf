// Blocks (graph/sampling.h, HeteroGraph::block): the structure sample_blocks
// promises, and layers on blocks computing exactly the seeds' rows (and the same
// gradients) of the same layers on the whole graph when nothing is left out.
#include "autograd/gradcheck.h"
#include "autograd/ops.h"
#include "graph/graph_file.h"
#include "graph/sampling.h"
#include "graph/transform.h"
#include "layers/hetero_conv.h"
#include "layers/hetgat.h"
#include "layers/rgcn.h"

#include <catch2/catch.hpp>
#include <omp.h>

#include <filesystem>
#include <functional>
#include <set>

using namespace hn;
using namespace hn::graph;
using namespace hn::layers;

namespace {

// papers cite papers, authors write papers, papers appear in venues; some papers cite
// nothing and one venue publishes nothing (nodes without incoming edges)
HeteroGraph library(uint64_t seed) {
    static const std::shared_ptr<Schema> s = [] {
        auto sc = std::make_shared<Schema>();
        sc->add_node_type("paper");
        sc->add_node_type("author");
        sc->add_node_type("venue");
        sc->add_edge_type("paper", "cites", "paper");
        sc->add_edge_type("author", "writes", "paper");
        sc->add_edge_type("paper", "written_by", "author");
        sc->add_edge_type("paper", "in", "venue");
        sc->add_edge_type("venue", "publishes", "paper");
        return sc;
    }();
    Rng rng(seed);
    const int P = 40, A = 25, V = 5;
    EdgeList cites{0, {}, {}}, writes{1, {}, {}}, by{2, {}, {}}, in{3, {}, {}}, pub{4, {}, {}};
    for (int e = 0; e < 120; ++e) cites.src.push_back(int(rng.below(P))), cites.dst.push_back(int(rng.below(P - 8)));
    for (int e = 0; e < 70; ++e) {
        const int a = int(rng.below(A)), p = int(rng.below(P));
        writes.src.push_back(a), writes.dst.push_back(p);
        by.src.push_back(p), by.dst.push_back(a);
    }
    for (int p = 0; p < P; ++p) {
        const int v = int(rng.below(V - 1));
        in.src.push_back(p), in.dst.push_back(v);
        pub.src.push_back(v), pub.dst.push_back(p);
    }
    return HeteroGraph(s, {P, A, V}, {cites, writes, by, in, pub});
}

Matd features(int rows, int cols, uint64_t seed) {
    Rng rng(seed);
    Matd m(rows, cols);
    for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = rng.uniform(-1, 1);
    return m;
}

// Per type: rows `ids` of m.
Matd rows_of(const Matd& m, const std::vector<int>& ids) {
    Matd out(Eigen::Index(ids.size()), m.cols());
    for (size_t i = 0; i < ids.size(); ++i) out.row(Eigen::Index(i)) = m.row(ids[i]);
    return out;
}

const std::map<std::string, std::vector<int>> kSeeds = {{"paper", {7, 3, 31}}, {"author", {2}}};

// A two-layer model on typed inputs: (tape, graph or block per layer, inputs) -> outputs by type.
using Model = std::function<NodeData<double>(Tape<double>&, const HeteroGraph&, const HeteroGraph&, const NodeData<double>&)>;

// The model on the whole graph (the seeds' rows picked at the end) and on two blocks with
// every edge kept: the same values, and the same parameter gradients of a loss on the seeds.
void require_blocks_equal_whole(const Model& model, ParamStore<double>& ps, int width) {
    const HeteroGraph g = library(3);
    const Schema& s = g.schema();
    Rng rng(11);
    const Blocks b = sample_blocks(g, kSeeds, {std::vector<int>(5, -1), std::vector<int>(5, -1)}, rng);
    std::vector<Matd> x;  // per type: (N_t, width) input features of the whole graph
    for (int t = 0; t < s.num_node_types(); ++t) x.push_back(features(g.num_nodes(t), width, 100 + uint64_t(t)));
    auto run = [&](bool blocks, std::map<std::string, Matd>& out, std::vector<Matd>& grads) {
        ps.zero_grad();
        Tape<double> tape;
        NodeData<double> h;
        for (int t = 0; t < s.num_node_types(); ++t)
            h[s.node_type_name(t)] = tape.constant(blocks ? rows_of(x[size_t(t)], b.input_ids()[size_t(t)]) : x[size_t(t)]);
        const NodeData<double> y = blocks ? model(tape, b.blocks[0], b.blocks[1], h) : model(tape, g, g, h);
        std::vector<Var<double>> terms;
        for (const auto& [name, ids] : kSeeds) {
            const Var<double> seeds = blocks ? y.at(name) : gather_rows(y.at(name), ids);
            REQUIRE(seeds.rows() == Eigen::Index(ids.size()));
            out[name] = seeds.value();
            terms.push_back(sum(mul(seeds, tape.constant(features(int(ids.size()), int(seeds.cols()), 7)))));
        }
        tape.backward(add_n(terms));
        for (const Parameter<double>& p : ps) grads.push_back(p.grad);
    };
    std::map<std::string, Matd> whole, block;
    std::vector<Matd> g_whole, g_block;
    run(false, whole, g_whole);
    run(true, block, g_block);
    for (const auto& [name, m] : whole) {
        INFO(name);
        REQUIRE((m - block.at(name)).cwiseAbs().maxCoeff() < 1e-12);
    }
    for (size_t i = 0; i < g_whole.size(); ++i) {
        INFO(ps[i].name);
        REQUIRE((g_whole[i] - g_block[i]).cwiseAbs().maxCoeff() < 1e-12 * (1 + g_whole[i].cwiseAbs().maxCoeff()));
    }
}

// Whether some relation of the block reads under 3/4 of its source type's nodes: HetGAT then
// transforms only the rows it uses (gather_rows of used_sources), the path under test.
bool uses_few_sources(const HeteroGraph& blk) {
    for (int r = 0; r < blk.schema().num_edge_types(); ++r)
        if (blk.num_edges(r) > 0 && 4 * blk.used_sources(r).size() < 3 * blk.num_nodes(blk.relation(r).src_type)) return true;
    return false;
}

}  // namespace

TEST_CASE("sample_blocks: seeds last, each block's destinations the next one's sources, real edges, fanouts kept",
          "[graph][sampling][blocks]") {
    const HeteroGraph g = library(1);
    const Schema& s = g.schema();
    const std::vector<std::vector<int>> fanouts = {{2, 1, -1, 3, 1}, {3, 0, 2, 1, -1}};  // hop 0 (the seeds), hop 1
    Rng rng(4);
    const Blocks b = sample_blocks(g, kSeeds, fanouts, rng);
    REQUIRE(b.blocks.size() == 2);
    REQUIRE(b.src_ids.size() == 2);
    // the last block's destinations are the seeds, in the order given
    const HeteroGraph& last = b.blocks.back();
    REQUIRE(last.is_block());
    REQUIRE(last.num_dst_nodes() == std::vector<int>{3, 1, 0});
    REQUIRE(std::vector<int>(b.src_ids[1][0].begin(), b.src_ids[1][0].begin() + 3) == kSeeds.at("paper"));
    REQUIRE(b.src_ids[1][1].front() == 2);
    // blocks[0]'s destinations are blocks[1]'s sources, the same ids in the same order
    REQUIRE(b.blocks[0].num_dst_nodes() == b.blocks[1].num_nodes());
    for (int t = 0; t < s.num_node_types(); ++t) {
        const auto& src1 = b.src_ids[1][size_t(t)];
        REQUIRE(std::vector<int>(b.src_ids[0][size_t(t)].begin(), b.src_ids[0][size_t(t)].begin() + Eigen::Index(src1.size())) == src1);
    }
    for (size_t k = 0; k < 2; ++k) {
        const HeteroGraph& blk = b.blocks[k];
        const std::vector<int>& fanout = fanouts[1 - k];  // blocks[1] is hop 0
        for (int t = 0; t < s.num_node_types(); ++t) {  // every source once
            const auto& ids = b.src_ids[k][size_t(t)];
            REQUIRE(std::set<int>(ids.begin(), ids.end()).size() == ids.size());
            REQUIRE(blk.num_nodes(t) == int(ids.size()));
        }
        for (int r = 0; r < s.num_edge_types(); ++r) {
            INFO("block " << k << ", " << s.edge_type_str(r));
            const Relation& sub = blk.relation(r);
            const Relation& full = g.relation(r);
            for (int e = 0; e < sub.num_edges(); ++e) {  // a real edge of the graph, into a destination
                REQUIRE(sub.dst[size_t(e)] < blk.num_dst_nodes(sub.dst_type));
                const int u = b.src_ids[k][size_t(sub.src_type)][size_t(sub.src[size_t(e)])];
                const int j = b.src_ids[k][size_t(sub.dst_type)][size_t(sub.dst[size_t(e)])];
                int found = 0;
                for (int f = full.in_ptr[size_t(j)]; f < full.in_ptr[size_t(j) + 1]; ++f) found += full.src[size_t(f)] == u;
                REQUIRE(found > 0);
            }
            for (int lj = 0; lj < blk.num_dst_nodes(sub.dst_type); ++lj) {  // min(fanout, degree) in-edges each
                const int j = b.src_ids[k][size_t(sub.dst_type)][size_t(lj)];
                const int f = fanout[size_t(r)];
                REQUIRE(sub.in_degree(lj) == (f < 0 ? full.in_degree(j) : std::min(f, full.in_degree(j))));
            }
        }
    }
    // deterministic for a generator state
    Rng again(4);
    const Blocks b2 = sample_blocks(g, kSeeds, fanouts, again);
    REQUIRE(b2.src_ids == b.src_ids);
    REQUIRE(b2.blocks[0].relation(0).src == b.blocks[0].relation(0).src);
}

TEST_CASE("sample_blocks: the same blocks on one thread and on two", "[graph][sampling][blocks][threads]") {
    auto schema = std::make_shared<Schema>();  // big enough for a hop to be sampled in parallel
    schema->add_node_type("a");
    schema->add_node_type("b");
    schema->add_edge_type("a", "ab", "b");
    schema->add_edge_type("b", "bb", "b");
    Rng gen(8);
    const int N = 4000;
    EdgeList ab{0, {}, {}}, bb{1, {}, {}};
    for (int e = 0; e < 12 * N; ++e) {
        ab.src.push_back(int(gen.below(N))), ab.dst.push_back(int(gen.below(N)));
        bb.src.push_back(int(gen.below(N))), bb.dst.push_back(int(gen.below(N)));
    }
    const HeteroGraph g(schema, {N, N}, {ab, bb});
    std::vector<int> seeds;
    for (int i = 0; i < 400; ++i) seeds.push_back(i * 7);
    auto sample = [&](int threads) {
        omp_set_num_threads(threads);
        Rng rng(21);
        return sample_blocks(g, {{"b", seeds}}, {{10, 10}, {5, 5}}, rng);
    };
    const Blocks one = sample(1), two = sample(2);
    omp_set_num_threads(omp_get_num_procs());
    REQUIRE(one.blocks[0].total_edges() > 4000);  // a hop of more than 2048 picks: a parallel one
    REQUIRE(one.src_ids == two.src_ids);
    for (size_t k = 0; k < 2; ++k)
        for (int r = 0; r < 2; ++r) {
            REQUIRE(one.blocks[k].relation(r).src == two.blocks[k].relation(r).src);
            REQUIRE(one.blocks[k].relation(r).dst == two.blocks[k].relation(r).dst);
        }
}

TEST_CASE("HetGAT on blocks computes the seeds' rows and gradients of HetGAT on the whole graph", "[layers][blocks]") {
    ParamStore<double> ps;
    Rng rng(2);
    const auto schema = library(3).schema_ptr();
    HetGATConfig c1{{6, 6, 6}, {4, 4, 4}, 2, HeadMerge::concat, Activation::elu, 0.2, {}};
    HetGATConfig c2{{8, 8, 8}, {3, 3, 3}, 2, HeadMerge::mean, Activation::none, 0.2, {}};
    HetGATLayer<double> l1(ps, "l1", schema, c1, rng), l2(ps, "l2", schema, c2, rng);
    Rng same(11);  // the blocks require_blocks_equal_whole samples
    const Blocks b = sample_blocks(library(3), kSeeds, {std::vector<int>(5, -1), std::vector<int>(5, -1)}, same);
    REQUIRE((uses_few_sources(b.blocks[0]) || uses_few_sources(b.blocks[1])));
    require_blocks_equal_whole(
        [&](Tape<double>& t, const HeteroGraph& g1, const HeteroGraph& g2, const NodeData<double>& h) {
            return l2.forward(t, g2, l1.forward(t, g1, h));
        },
        ps, 6);
}

TEST_CASE("R-GCN, HeteroConv(SAGE) and HeteroConv(GAT) on blocks compute the seeds' rows and gradients of the whole graph",
          "[layers][blocks]") {
    const auto schema = library(3).schema_ptr();
    {
        ParamStore<double> ps;
        Rng rng(3);
        RGCNLayer<double> l1(ps, "r1", schema, {5, 7, 2, true, Activation::relu}, rng);
        RGCNLayer<double> l2(ps, "r2", schema, {7, 4, 0, true, Activation::none}, rng);
        require_blocks_equal_whole(
            [&](Tape<double>& t, const HeteroGraph& g1, const HeteroGraph& g2, const NodeData<double>& h) {
                return l2.forward(t, g2, l1.forward(t, g1, h));
            },
            ps, 5);
    }
    // two HeteroConv layers with a relation layer per relation, make(store, name, in, out, rng)
    auto two_convs = [&](Aggregate a1, Aggregate a2, uint64_t seed, auto make) {
        ParamStore<double> ps;
        Rng rng(seed);
        HeteroConv<double> c1(schema, a1), c2(schema, a2);
        for (int r = 0; r < schema->num_edge_types(); ++r) {
            const EdgeType& et = schema->edge_type(r);
            const std::string src = schema->node_type_name(et.src), dst = schema->node_type_name(et.dst);
            c1.add(src, et.name, dst, make(ps, "c1." + et.name, 5, 6, rng));
            c2.add(src, et.name, dst, make(ps, "c2." + et.name, 6, 3, rng));
        }
        require_blocks_equal_whole(
            [&](Tape<double>& t, const HeteroGraph& g1, const HeteroGraph& g2, const NodeData<double>& h) {
                NodeData<double> mid = c1.forward(t, g1, h);
                for (auto& [name, v] : mid) v = relu(v);
                return c2.forward(t, g2, mid);
            },
            ps, 5);
    };
    two_convs(Aggregate::mean, Aggregate::sum, 4, [](ParamStore<double>& ps, const std::string& n, int in, int out, Rng& rng) {
        return std::make_shared<SAGEConv<double>>(ps, n, in, in, out, rng);
    });
    // GATConv: on a block it transforms only the sources each relation reads (graph::used_rows)
    two_convs(Aggregate::sum, Aggregate::mean, 5, [](ParamStore<double>& ps, const std::string& n, int in, int out, Rng& rng) {
        return std::make_shared<GATConv<double>>(ps, n, in, in, out == 6 ? 2 : 1, 3, rng);
    });
    // GATv2Conv: the attention after the nonlinearity, on every source row of the block
    two_convs(Aggregate::max, Aggregate::sum, 6, [](ParamStore<double>& ps, const std::string& n, int in, int out, Rng& rng) {
        return std::make_shared<GATv2Conv<double>>(ps, n, in, in, out == 6 ? 2 : 1, 3, rng);
    });
}

TEST_CASE("gradcheck: HetGAT on a sampled block, through its source features", "[layers][blocks][grad]") {
    const HeteroGraph g = library(5);
    Rng rng(6);
    const Blocks b = sample_blocks(g, kSeeds, {{2, 1, 1, 1, 1}}, rng);
    const HeteroGraph& blk = b.blocks[0];
    REQUIRE(uses_few_sources(blk));  // the gradient also flows through the used rows' gather
    ParamStore<double> ps;
    HetGATLayer<double> layer(ps, "l", g.schema_ptr(), {{3, 3, 3}, {2, 2, 2}, 2, HeadMerge::concat, Activation::tanh, 0.2, {}}, rng);
    std::vector<Parameter<double>> x;
    for (int t = 0; t < 3; ++t) x.emplace_back("x" + std::to_string(t), features(blk.num_nodes(t), 3, 40 + uint64_t(t)));
    std::vector<Parameter<double>*> check = {&x[0], &x[1], &x[2]};
    for (Parameter<double>& p : ps) check.push_back(&p);
    const Matd w = features(3, 4, 9);
    const GradCheckResult r = gradcheck(
        [&](Tape<double>& t) {
            std::vector<Var<double>> out = layer.forward(t, blk, {t.param(x[0]), t.param(x[1]), t.param(x[2])});
            REQUIRE(out[0].rows() == 3);  // the seeds' rows only
            return sum(mul(out[0], t.constant(w)));
        },
        check);
    INFO(r.message);
    REQUIRE(r.ok);
}

TEST_CASE("blocks: bad counts and edges are refused; whole-graph operations refuse a block", "[graph][blocks][errors]") {
    const HeteroGraph g = library(1);
    const auto s = g.schema_ptr();
    REQUIRE_THROWS_WITH(HeteroGraph::block(s, {4, 2, 1}, {5, 0, 0}, {}),
                        "block: type paper has 5 destination nodes; allowed: 0 to its 4 source nodes (the "
                        "destinations are a prefix of the sources)");
    REQUIRE_THROWS_WITH(HeteroGraph::block(s, {4, 2, 1}, {2, 0, 0}, {EdgeList{0, {3}, {2}}}),
                        Catch::Contains("destination (of the block's) 2 is not a node of type paper (it has 2)"));
    Rng rng(1);
    const Blocks b = sample_blocks(g, kSeeds, {std::vector<int>(5, 2)}, rng);
    const HeteroGraph& blk = b.blocks[0];
    const std::string not_block = "needs a whole graph, not a block";
    REQUIRE_THROWS_WITH(batch({&blk, &blk}), Catch::Contains("graph batch: " + not_block));
    REQUIRE_THROWS_WITH(add_reverse_relations(blk), Catch::Contains(not_block));
    REQUIRE_THROWS_WITH(sample_neighbors(blk, kSeeds, std::vector<int>(5, 1), 1, rng), Catch::Contains(not_block));
    REQUIRE_THROWS_WITH(sample_blocks(blk, kSeeds, {std::vector<int>(5, 1)}, rng), Catch::Contains(not_block));
    const std::string path = (std::filesystem::temp_directory_path() / "hetnet-test-block.graph").string();
    REQUIRE_THROWS_WITH(save_graph(path, blk), Catch::Contains("save_graph: " + not_block));
    REQUIRE_FALSE(std::filesystem::exists(path));
    REQUIRE_THROWS_WITH(sample_blocks(g, kSeeds, {}, rng), "sample_blocks: no hops (give one fanout list per layer)");
    REQUIRE_THROWS_WITH(sample_blocks(g, {{"paper", {1, 1}}}, {std::vector<int>(5, 1)}, rng),
                        "sample_blocks: seed 1 of type paper given twice");
    // a layer given a block's destinations' rows instead of its sources' is told the sources' count
    ParamStore<double> ps;
    HetGATLayer<double> layer(ps, "l", s, {{3, 3, 3}, {2, 2, 2}, 1, HeadMerge::concat, Activation::none, 0.2, {}}, rng);
    Tape<double> t;
    std::vector<Var<double>> h;
    for (int ty = 0; ty < 3; ++ty) h.push_back(t.constant(Matd::Zero(blk.num_dst_nodes(ty), 3)));
    REQUIRE_THROWS_WITH(layer.forward(t, blk, h), Catch::Contains("the graph's " + std::to_string(blk.num_nodes(0)) + " nodes"));
}
