// examples/debian_links.cpp — link prediction with neighbour sampling and
// negatives on the Debian package archive (graph::EdgeLoader, graph::metrics):
// which packages does a package depend on?
//
//   apt-cache dumpavail > archive.txt
//   build/example-debian-links archive.txt [--steps N] [--batch B] [--seed S] [--threads T]
//
// The graph (examples/debian_archive.h) with 10% of the `depends` edges held
// out for validation and 10% for test; those edges and their reverses
// (`depended_by`) are removed from the graph the models see. Training: each
// step is a batch of the edge loader: B training edges (u depends on v, each
// once per epoch, shuffled) and B negatives (u, v') with v' uniform among the
// packages u does not depend on, and the 2-hop neighbourhood of their end points
// as two blocks (fanouts 10 then 5 per relation; each layer computes only the
// rows the next one reads) without the batch's B true edges and their reverses
// (so the encoder never reads the edge it is asked to score); a pair's score is
// DistMult, <h_u, r, h_v> with a learned relation vector r, under binary
// cross-entropy with logits. Evaluation: every test edge (u, v) ranks v among v
// and 100 uniform non-edges (u, v') of the whole archive; MRR and Hits@10
// (graph::metrics::ranking, a tie counted against the edge), with the encoder
// run once over the whole graph in NoGrad mode.
//   R-GCN   the encoder: a 64-wide input per type (a Linear of the package
//           features; an embedding per maintainer and per tag), then two R-GCN
//           layers (4 bases)
//   MLP     the baseline: the same Linear of the package features and one more
//           layer, no graph; the same decoder, batches, steps and negatives
#include "autograd/ops.h"
#include "autograd/optim.h"
#include "cli/validators.h"
#include "examples/debian_archive.h"

#include "graph/loader.h"
#include "graph/metrics.h"
#include "graph/transform.h"
#include "layers/rgcn.h"

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <set>
#include <string>

using namespace hn;

namespace {

constexpr int kWidth = 64;

struct Pairs {
    std::vector<int> u, v;
};

// Scores of (u, v) pairs from node embeddings H (rows = package ids): <H[u], r, H[v]>.
Var<float> distmult(const Var<float>& H, const std::vector<int>& u, const std::vector<int>& v, const Var<float>& r) {
    return sum_rows(mul(mul(gather_rows(H, u), gather_rows(H, v)), r));  // (B, 1)
}

// A training step's embeddings: (tape, the batch) -> (the batch's package seeds, width), rows
// in the order of b.seeds.seeds["package"].
using Embed = std::function<Var<float>(Tape<float>&, const graph::EdgeBatch&)>;

struct Ranking {
    double mrr = 0, hits10 = 0;
};

}  // namespace

int main(int argc, char** argv) {
    std::string path;
    int steps = 300, batch = 512, threads = 1;
    uint64_t seed = 1;
    CLI::App app("example-debian-links: link prediction (which package depends on which) on the Debian archive");
    hn::cli::one_line_errors(app, "example-debian-links");
    app.add_option("archive", path, "the output of `apt-cache dumpavail`")->required()->check(CLI::ExistingFile);
    app.add_option("--steps", steps, "training steps")->capture_default_str()->check(CLI::Range(1, 1000000));
    app.add_option("--batch", batch, "positive edges per step")->capture_default_str()->check(CLI::Range(1, 1000000));
    app.add_option("--seed", seed, "seed of the split, the sampling and the initialisation")
        ->capture_default_str()
        ->check(hn::cli::seed_value());
    app.add_option("--threads", threads, "OpenMP threads")->capture_default_str()->check(CLI::Range(1, 256));
    hn::cli::decimal_integers(app);
    CLI11_PARSE(app, argc, argv);
    const debian::Archive a = debian::start_example("example-debian-links", path, threads);
    const graph::HeteroGraph& full = a.graph;
    const graph::Schema& s = full.schema();
    const int P = full.num_nodes(0);
    const int depends = s.edge_type("package", "depends", "package");
    const int depended_by = s.edge_type("package", "depended_by", "package");
    Rng rng(seed);
    // ---- split the depends edges; the graph the models see lacks the held-out ones and their reverses
    const graph::Relation& dep = full.relation(depends);
    const graph::Split split = graph::split_ids(dep.num_edges(), 0.8, 0.1, rng);
    auto pairs_of = [&](const std::vector<int>& ids) {
        Pairs p;
        for (int e : ids) p.u.push_back(dep.src[size_t(e)]), p.v.push_back(dep.dst[size_t(e)]);
        return p;
    };
    const Pairs valid = pairs_of(split.validation), test = pairs_of(split.test);
    std::set<std::pair<int, int>> held;
    for (const Pairs* p : {&valid, &test})
        for (size_t k = 0; k < p->u.size(); ++k) held.insert({p->u[k], p->v[k]});
    // a training edge whose pair is also held out (the archive lists some dependencies twice)
    // leaves the graph with it, and does not train
    Pairs train;
    for (const Pairs& p : {pairs_of(split.train)})
        for (size_t k = 0; k < p.u.size(); ++k)
            if (!held.count({p.u[k], p.v[k]})) train.u.push_back(p.u[k]), train.v.push_back(p.v[k]);
    std::vector<graph::EdgeList> edges;
    for (int r = 0; r < s.num_edge_types(); ++r) {
        const graph::Relation& rel = full.relation(r);
        graph::EdgeList el{r, {}, {}};
        for (int e = 0; e < rel.num_edges(); ++e) {
            const int u = rel.src[size_t(e)], v = rel.dst[size_t(e)];
            if ((r == depends && held.count({u, v})) || (r == depended_by && held.count({v, u}))) continue;
            el.src.push_back(u), el.dst.push_back(v);
        }
        edges.push_back(std::move(el));
    }
    const graph::HeteroGraph g(full.schema_ptr(), full.num_nodes(), std::move(edges));
    std::printf("archive %s: %d packages, %lld edges; depends: %zu train, %zu validation, %zu test edges\n",
                path.c_str(), P, g.total_edges(), train.u.size(), valid.u.size(), test.u.size());
    if (train.u.empty() || test.u.empty()) {
        std::fprintf(stderr, "example-debian-links: too few depends edges\n");
        return 1;
    }
    // ---- the two encoders
    ParamStore<float> rg_params, mlp_params;
    Linear<float> rg_in(rg_params, "rgcn.in.package", debian::kFeatures, kWidth, rng);
    Embedding<float> rg_maint(rg_params, "rgcn.in.maintainer", std::max(1, a.maintainers), kWidth, rng);
    Embedding<float> rg_tag(rg_params, "rgcn.in.tag", std::max(1, a.tags), kWidth, rng);
    layers::RGCNConfig rc{kWidth, kWidth, 4, true, layers::Activation::relu};
    layers::RGCNLayer<float> rg1(rg_params, "rgcn1", g.schema_ptr(), rc, rng);
    rc.activation = layers::Activation::none;
    layers::RGCNLayer<float> rg2(rg_params, "rgcn2", g.schema_ptr(), rc, rng);
    Parameter<float>& rg_rel = rg_params.add("rgcn.decoder.r", Matf::Ones(1, kWidth));
    Linear<float> mlp1(mlp_params, "mlp.fc1", debian::kFeatures, kWidth, rng), mlp2(mlp_params, "mlp.fc2", kWidth, kWidth, rng);
    Parameter<float>& mlp_rel = mlp_params.add("mlp.decoder.r", Matf::Ones(1, kWidth));
    // node_ids[t]: the full-graph ids of the graph's nodes of type t (identity for the whole graph)
    auto rgcn = [&](Tape<float>& t, const graph::HeteroGraph& sub, const std::vector<std::vector<int>>& node_ids) {
        graph::NodeData<float> h = {{"package", rg_in.forward(t, gather_rows(t.borrow(a.package_x), node_ids[0]))},
                                    {"maintainer", rg_maint.forward(t, node_ids[1])},
                                    {"tag", rg_tag.forward(t, node_ids[2])}};
        return rg2.forward(t, sub, rg1.forward(t, sub, h)).at("package");
    };
    // the same encoder on sampled blocks: rows = blocks.back()'s destinations, the seeds in order
    auto rgcn_blocks = [&](Tape<float>& t, const graph::Blocks& b) {
        const std::vector<std::vector<int>>& ids = b.input_ids();
        graph::NodeData<float> h = {{"package", rg_in.forward(t, gather_rows(t.borrow(a.package_x), ids[0]))},
                                    {"maintainer", rg_maint.forward(t, ids[1])},
                                    {"tag", rg_tag.forward(t, ids[2])}};
        return rg2.forward(t, b.blocks[1], rg1.forward(t, b.blocks[0], h)).at("package");
    };
    auto mlp = [&](Tape<float>& t, const graph::HeteroGraph&, const std::vector<std::vector<int>>& node_ids) {
        return mlp2.forward(t, relu(mlp1.forward(t, gather_rows(t.borrow(a.package_x), node_ids[0]))));
    };
    std::vector<std::vector<int>> all_ids(3);
    for (int t = 0; t < 3; ++t)
        for (int i = 0; i < g.num_nodes(t); ++i) all_ids[size_t(t)].push_back(i);
    // ---- ranking: each (u, v) against 100 non-edges (u, v') of the archive, on embeddings of the whole graph
    auto rank = [&](const std::function<Var<float>(Tape<float>&, const graph::HeteroGraph&, const std::vector<std::vector<int>>&)>& enc,
                    Parameter<float>& rel, const Pairs& eval, uint64_t eval_seed) {
        Tape<float> t;
        NoGrad<float> no_grad(t);
        const Matf H = enc(t, g, all_ids).value();
        graph::EdgeLoaderOptions o;
        o.batch_size = int(eval.u.size());
        o.shuffle = o.prefetch = false;
        o.negatives = 100;
        o.seed = eval_seed;
        const graph::EdgeBatch b = graph::EdgeLoader(full, depends, eval.u, eval.v, {}, o).batch(0, 0);
        auto score = [&](int u, int v) { return (H.row(u).array() * rel.value.row(0).array() * H.row(v).array()).sum(); };
        const size_t Q = eval.u.size();
        std::vector<float> pos(Q);
        Matf neg(Eigen::Index(Q), 100);
        for (size_t q = 0; q < Q; ++q) {
            pos[q] = score(b.positives.src[q], b.positives.dst[q]);
            for (int k = 0; k < 100; ++k) neg(Eigen::Index(q), k) = score(b.negatives.src[q * 100 + size_t(k)], b.negatives.dst[q * 100 + size_t(k)]);
        }
        const graph::metrics::RankScores r = graph::metrics::ranking(pos, neg, {10});
        return Ranking{r.mrr, r.hits.at(10)};
    };
    // ---- training: the same batches and negatives for both models (loaders of one seed)
    // fanouts: none for the MLP (no blocks); sampled_edges: the count of the blocks' edges
    auto fit = [&](const char* name, ParamStore<float>& params, Parameter<float>& rel, const Embed& embed,
                   const std::vector<std::vector<int>>& fanouts, long* sampled_edges) {
        Adam<float> opt;
        opt.lr = 0.005;
        Tape<float> t;
        graph::EdgeLoaderOptions o;
        o.batch_size = batch;
        o.seed = seed + 100;
        graph::EdgeLoader loader(g, depends, train.u, train.v, fanouts, o);
        const auto t0 = std::chrono::steady_clock::now();
        int step = 0;
        for (int epoch = 0; step < steps; ++epoch)
            for (loader.start_epoch(epoch); step < steps;) {
                const std::optional<graph::EdgeBatch> b = loader.next();
                if (!b) break;
                ++step;
                const int B = int(b->positives.src.size());
                std::vector<int> su = b->seeds.src_row[0], sv = b->seeds.dst_row[0];  // positives, then negatives
                su.insert(su.end(), b->seeds.src_row[1].begin(), b->seeds.src_row[1].end());
                sv.insert(sv.end(), b->seeds.dst_row[1].begin(), b->seeds.dst_row[1].end());
                std::vector<float> y(size_t(2 * B), 0.0f);
                std::fill(y.begin(), y.begin() + B, 1.0f);
                if (sampled_edges)
                    for (const graph::HeteroGraph& blk : b->blocks.blocks) *sampled_edges += blk.total_edges();
                t.clear();
                params.zero_grad();
                Var<float> logits = distmult(embed(t, *b), su, sv, t.param(rel));
                Var<float> loss = mean(bce_with_logits(logits, t.constant(Eigen::Map<const Matf>(y.data(), Eigen::Index(y.size()), 1))));
                t.backward(loss);
                opt.step(params);
                if (step % std::max(1, steps / 5) == 0 || step == steps) {
                    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
                    std::printf("  %-6s step %4d  loss %.3f  (%.1f s, %.0f ms/step%s)\n", name, step, loss.value()(0, 0), sec,
                                1e3 * sec / step, sampled_edges ? (", " + std::to_string(*sampled_edges / step) + " sampled edges/step").c_str() : "");
                    std::fflush(stdout);
                }
            }
    };
    fit("MLP", mlp_params, mlp_rel,
        [&](Tape<float>& t, const graph::EdgeBatch& b) { return mlp(t, g, {b.seeds.seeds.at("package"), {}, {}}); }, {},
        nullptr);
    long sampled_edges = 0;
    const std::vector<int> fanout10(size_t(s.num_edge_types()), 10), fanout5(size_t(s.num_edge_types()), 5);
    fit("R-GCN", rg_params, rg_rel, [&](Tape<float>& t, const graph::EdgeBatch& b) { return rgcn_blocks(t, b.blocks); },
        {fanout10, fanout5}, &sampled_edges);
    const Ranking rm = rank(mlp, mlp_rel, test, seed + 7), rr = rank(rgcn, rg_rel, test, seed + 7);
    const Ranking vm = rank(mlp, mlp_rel, valid, seed + 8), vr = rank(rgcn, rg_rel, valid, seed + 8);
    std::printf("\n%zu test edges, each ranked against 100 non-edges; %d steps of %d positives + %d negatives, seed %llu\n",
                test.u.size(), steps, batch, batch, static_cast<unsigned long long>(seed));
    std::printf("%-34s %8s %8s   %8s %8s\n", "encoder", "MRR", "Hits@10", "val MRR", "val H@10");
    std::printf("%-34s %8.3f %8.3f   %8.3f %8.3f\n", "MLP on package features", rm.mrr, rm.hits10, vm.mrr, vm.hits10);
    std::printf("%-34s %8.3f %8.3f   %8.3f %8.3f\n", "R-GCN on sampled neighbourhoods", rr.mrr, rr.hits10, vr.mrr, vr.hits10);
    std::printf("(chance: MRR %.3f, Hits@10 %.3f)\n", [] { double m = 0; for (int k = 1; k <= 101; ++k) m += 1.0 / k; return m / 101; }(), 10.0 / 101);
    return 0;
}
