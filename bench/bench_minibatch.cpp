// bench/bench_minibatch.cpp — a sampled mini-batch training step, as a user trains a GNN
// on a graph too big for full-batch training: sample the 2-hop neighbourhood of 1024
// seeds (fanouts 10 then 5 per relation), gather their input features, two layers, a
// classification loss on the seeds, backward, one Adam step. Sampling included.
//
// Graph: bench_sampling.cpp's (types a and b, 1 M nodes each, 4 relations, 10 M
// edges); 32 input features per node; 8 classes on b. The same model two ways, side
// by side in one run:
//   blocks    sample_blocks: each layer computes only the rows the next one reads
//   subgraph  sample_neighbors: both layers compute every sampled node
// Models: R-GCN (32 -> 32 -> 8, 2 bases) and HetGAT (32 -> 4 heads x 8 -> 8).
// Checked first: one output row per seed, a finite loss, a gradient that is not zero.
#include "bench/suites.h"

#include "autograd/ops.h"
#include "autograd/optim.h"
#include "graph/sampling.h"
#include "layers/hetgat.h"
#include "layers/rgcn.h"

#include <cmath>
#include <functional>
#include <map>
#include <stdexcept>

namespace hn::bench {
namespace {

using Layers = std::function<graph::NodeData<float>(Tape<float>&, const graph::HeteroGraph&, const graph::HeteroGraph&,
                                                    const graph::NodeData<float>&)>;

}  // namespace

void run_minibatch_suite(Report& report, const BenchOptions& opt) {
    const int N = opt.quick ? 20000 : 1000000, kSeeds = 1024, kIn = 32, kClasses = 8;
    const std::vector<std::string> models = {"rgcn", "hetgat"}, kinds = {"blocks", "subgraph"};
    bool any = false;
    for (const auto& m : models)
        for (const auto& k : kinds) any = any || opt.selected("minibatch_" + m + "_" + k);
    if (!any) return;
    const graph::HeteroGraph g = sampling_graph(N);
    Rng data_rng(11);
    std::vector<Matf> x;  // per type: (N, 32) input features
    for (int t = 0; t < 2; ++t) {
        Matf m(N, kIn);
        for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = float(data_rng.uniform(-1, 1));
        x.push_back(std::move(m));
    }
    std::vector<int> label(static_cast<size_t>(N));  // of the b nodes
    for (int& l : label) l = int(data_rng.below(kClasses));
    const std::vector<std::vector<int>> fanouts = {std::vector<int>(4, 10), std::vector<int>(4, 5)};

    for (const std::string& model : models) {
        ParamStore<float> ps;
        Rng init(5);
        layers::RGCNLayer<float> r1, r2;
        layers::HetGATLayer<float> h1, h2;
        Layers layers;
        if (model == "rgcn") {
            r1 = layers::RGCNLayer<float>(ps, "r1", g.schema_ptr(), {kIn, 32, 2, true, layers::Activation::relu}, init);
            r2 = layers::RGCNLayer<float>(ps, "r2", g.schema_ptr(), {32, kClasses, 2, true, layers::Activation::none}, init);
            layers = [&](Tape<float>& t, const graph::HeteroGraph& g1, const graph::HeteroGraph& g2,
                         const graph::NodeData<float>& h) { return r2.forward(t, g2, r1.forward(t, g1, h)); };
        } else {
            h1 = layers::HetGATLayer<float>(ps, "h1", g.schema_ptr(),
                                            {{kIn, kIn}, {8, 8}, 4, layers::HeadMerge::concat, layers::Activation::elu, 0.2}, init);
            h2 = layers::HetGATLayer<float>(ps, "h2", g.schema_ptr(),
                                            {{32, 32}, {kClasses, kClasses}, 1, layers::HeadMerge::concat,
                                             layers::Activation::none, 0.2},
                                            init);
            layers = [&](Tape<float>& t, const graph::HeteroGraph& g1, const graph::HeteroGraph& g2,
                         const graph::NodeData<float>& h) { return h2.forward(t, g2, h1.forward(t, g1, h)); };
        }
        std::map<int, double> blocks_ms;  // per thread count
        for (const std::string& kind : kinds) {
            const std::string name = "minibatch_" + model + "_" + kind;
            if (!opt.selected(name)) continue;
            for (int threads : opt.threads) {
                set_threads(threads);
                Adam<float> adam;
                adam.lr = 1e-3;
                Tape<float> tape;
                Rng rng(7);
                long sampled = 0, steps = 0;
                float last_loss = 0;
                auto step = [&] {
                    const std::vector<int> seeds = random_seeds(N, kSeeds, rng);
                    tape.clear();
                    ps.zero_grad();
                    auto inputs = [&](const std::vector<std::vector<int>>& ids) {
                        return graph::NodeData<float>{{"a", gather_rows(tape.borrow(x[0]), ids[0])},
                                                      {"b", gather_rows(tape.borrow(x[1]), ids[1])}};
                    };
                    Var<float> out;  // (1024, 8): the seeds' logits
                    if (kind == "blocks") {
                        const graph::Blocks b = graph::sample_blocks(g, {{"b", seeds}}, fanouts, rng);
                        sampled += b.blocks[0].total_edges() + b.blocks[1].total_edges();
                        out = layers(tape, b.blocks[0], b.blocks[1], inputs(b.input_ids())).at("b");
                    } else {
                        const graph::Sample s = graph::sample_neighbors(g, {{"b", seeds}}, fanouts, rng);
                        sampled += s.graph.total_edges();
                        out = slice_rows(layers(tape, s.graph, s.graph, inputs(s.node_ids)).at("b"), 0, kSeeds);
                    }
                    std::vector<int> y;
                    for (int id : seeds) y.push_back(label[size_t(id)]);
                    Var<float> loss = scale(sum(pick_cols(log_softmax_rows(out), y)), -1.0f / float(kSeeds));
                    tape.backward(loss);
                    adam.step(ps);
                    last_loss = loss.value()(0, 0);
                    ++steps;
                    if (out.rows() != kSeeds)
                        throw std::runtime_error(name + ": the output has " + std::to_string(out.rows()) +
                                                 " rows, not one per seed");
                };
                step();  // the check
                double gnorm = 0;
                for (const Parameter<float>& p : ps) gnorm += double(p.grad.squaredNorm());
                if (!std::isfinite(last_loss) || !(gnorm > 0))
                    throw std::runtime_error(name + ": the loss is not finite or the gradient is zero");
                sampled = steps = 0;
                const Timing tm = time_runs(step, opt.timing);
                const double ms = tm.median_s * 1e3;
                std::vector<std::pair<std::string, double>> metrics = {
                    {"ms_per_step", ms},
                    {"sampled_edges_per_step", double(sampled) / double(std::max(1L, steps))},
                    {"runs", double(tm.runs)}};
                if (kind == "blocks") blocks_ms[threads] = ms;
                else if (blocks_ms.count(threads)) metrics.push_back({"slower_than_blocks", ms / blocks_ms[threads]});
                report.add({"minibatch", name, {{"threads", std::to_string(threads)}, {"seeds", "1024"}, {"fanouts", "10,5"}},
                            metrics});
            }
        }
    }
}

}  // namespace hn::bench
