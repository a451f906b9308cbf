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
//   fixed     one batch of blocks sampled once and its input features gathered once,
//             trained on every step (no sampling, no feature gather): the step
//             bench/compare_torch_minibatch.py times in PyTorch (--dump DIR writes that batch)
//   loader    blocks from a graph::NodeLoader over every b node (batches of 1024, shuffled,
//             drop_last): the next batch is sampled on the loader's own thread while this one
//             trains, so a step costs about the longer of the two, not their sum (the
//             threads column counts the model's threads; the loader's is one more)
// Models: R-GCN (32 -> 32 -> 8, 2 bases), HetGAT (32 -> 4 heads x 8 -> 8), HGT (32 -> 32, 4
// heads, gated skip -> 8) and GATv2 per relation summed (HeteroConv, 32 -> 4 heads x 8, elu -> 8).
// Checked first: one output row per seed, a finite loss, a gradient that is not zero.
#include "bench/suites.h"

#include "autograd/ops.h"
#include "autograd/optim.h"
#include "io/file.h"
#include "io/json.h"
#include "graph/loader.h"
#include "graph/sampling.h"
#include "layers/hetero_conv.h"
#include "layers/hetgat.h"
#include "layers/hgt.h"
#include "layers/rgcn.h"

#include <cmath>
#include <functional>
#include <map>
#include <memory>
#include <numeric>
#include <optional>
#include <stdexcept>

namespace hn::bench {
namespace {

using Layers = std::function<graph::NodeData<float>(Tape<float>&, const graph::HeteroGraph&, const graph::HeteroGraph&,
                                                    const graph::NodeData<float>&)>;

// One batch for the PyTorch reference (bench/compare_torch_minibatch.py): minibatch.json
// (sizes; per block its source and destination counts and relations with byte offsets)
// and minibatch.bin: per block and relation int32 src then dst (internal order), then
// the first block's input features per type (float32, row-major), then the seeds' labels (int32).
void dump(const graph::Blocks& b, const std::vector<Matf>& inputs, const std::vector<int>& labels, int in, int classes,
          const std::string& dir) {
    std::string bin;
    std::vector<std::string> blocks;
    for (const graph::HeteroGraph& blk : b.blocks) {
        std::vector<std::string> rels, src, dst;
        for (int r = 0; r < blk.schema().num_edge_types(); ++r) {
            const graph::Relation& rel = blk.relation(r);
            io::JsonObject o;
            o.add("src", rel.src_type).add("dst", rel.dst_type).add("edges", rel.num_edges()).add("offset", int(bin.size()));
            rels.push_back(o.str(0));
            bin.append(reinterpret_cast<const char*>(rel.src.data()), rel.src.size() * sizeof(int));
            bin.append(reinterpret_cast<const char*>(rel.dst.data()), rel.dst.size() * sizeof(int));
        }
        for (int t = 0; t < blk.schema().num_node_types(); ++t) {
            src.push_back(std::to_string(blk.num_nodes(t)));
            dst.push_back(std::to_string(blk.num_dst_nodes(t)));
        }
        io::JsonObject o;
        o.add_raw("num_src", io::json_array(src, 0)).add_raw("num_dst", io::json_array(dst, 0)).add_raw("relations", io::json_array(rels));
        blocks.push_back(o.str());
    }
    const int features_at = int(bin.size());
    for (const Matf& x : inputs) bin.append(reinterpret_cast<const char*>(x.data()), size_t(x.size()) * sizeof(float));
    const int labels_at = int(bin.size());
    bin.append(reinterpret_cast<const char*>(labels.data()), labels.size() * sizeof(int));
    io::JsonObject top;
    top.add("in", in).add("classes", classes).add("seeds", int(labels.size())).add("features_offset", features_at)
        .add("labels_offset", labels_at).add_raw("blocks", io::json_array(blocks));
    io::write_file_atomic(dir + "/minibatch.bin", bin);
    io::write_file_atomic(dir + "/minibatch.json", top.str() + "\n");
}

}  // namespace

void run_minibatch_suite(Report& report, const BenchOptions& opt) {
    const int N = opt.quick ? 20000 : 1000000, kSeeds = 1024, kIn = 32, kClasses = 8;
    // fixed: one batch of blocks sampled once and trained on again and again (no sampling in
    // the step): what the PyTorch reference times on the same dumped batch
    const std::vector<std::string> models = {"rgcn", "hetgat", "hgt", "gatv2"}, kinds = {"blocks", "subgraph", "fixed", "loader"};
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
    Rng fixed_rng(13);
    const std::vector<int> fixed_seeds = random_seeds(N, kSeeds, fixed_rng);
    const graph::Blocks fixed = graph::sample_blocks(g, {{"b", fixed_seeds}}, fanouts, fixed_rng);
    std::vector<int> fixed_labels;
    for (int id : fixed_seeds) fixed_labels.push_back(label[size_t(id)]);
    // the fixed batch's input features, gathered once: the fixed step is the model's step on one
    // batch, as PyTorch's side times it (its features come gathered in the dump)
    std::vector<Matf> fixed_in;
    for (int t = 0; t < 2; ++t) {
        Matf m(Eigen::Index(fixed.input_ids()[size_t(t)].size()), kIn);
        for (size_t i = 0; i < fixed.input_ids()[size_t(t)].size(); ++i) m.row(Eigen::Index(i)) = x[size_t(t)].row(fixed.input_ids()[size_t(t)][i]);
        fixed_in.push_back(std::move(m));
    }
    if (!opt.dump_dir.empty()) dump(fixed, fixed_in, fixed_labels, kIn, kClasses, opt.dump_dir);

    for (const std::string& model : models) {
        ParamStore<float> ps;
        Rng init(5);
        layers::RGCNLayer<float> r1, r2;
        layers::HetGATLayer<float> h1, h2;
        std::unique_ptr<layers::HGTLayer<float>> t1, t2;
        std::unique_ptr<layers::HeteroConv<float>> v1, v2;
        Layers layers;
        if (model == "hgt") {
            t1 = std::make_unique<layers::HGTLayer<float>>(ps, "t1", g.schema_ptr(), layers::HGTConfig{kIn, 32, 4, true}, init);
            t2 = std::make_unique<layers::HGTLayer<float>>(ps, "t2", g.schema_ptr(), layers::HGTConfig{32, kClasses, 4, false},
                                                           init);
            layers = [&](Tape<float>& t, const graph::HeteroGraph& g1, const graph::HeteroGraph& g2,
                         const graph::NodeData<float>& h) { return t2->forward(t, g2, t1->forward(t, g1, h)); };
        } else if (model == "gatv2") {
            v1 = std::make_unique<layers::HeteroConv<float>>(g.schema_ptr(), layers::Aggregate::sum);
            v2 = std::make_unique<layers::HeteroConv<float>>(g.schema_ptr(), layers::Aggregate::sum);
            for (int r = 0; r < g.schema().num_edge_types(); ++r) {
                const graph::EdgeType& et = g.schema().edge_type(r);
                const std::string src = g.schema().node_type_name(et.src), dst = g.schema().node_type_name(et.dst);
                v1->add(src, et.name, dst, std::make_shared<layers::GATv2Conv<float>>(ps, "v1." + et.name, kIn, kIn, 4, 8, init));
                v2->add(src, et.name, dst, std::make_shared<layers::GATv2Conv<float>>(ps, "v2." + et.name, 32, 32, 1, kClasses, init));
            }
            layers = [&](Tape<float>& t, const graph::HeteroGraph& g1, const graph::HeteroGraph& g2,
                         const graph::NodeData<float>& h) {
                graph::NodeData<float> mid = v1->forward(t, g1, h);
                for (auto& [type, x] : mid) x = elu(x);
                return v2->forward(t, g2, mid);
            };
        } else if (model == "rgcn") {
            r1 = layers::RGCNLayer<float>(ps, "r1", g.schema_ptr(), {kIn, 32, 2, true, layers::Activation::relu}, init);
            r2 = layers::RGCNLayer<float>(ps, "r2", g.schema_ptr(), {32, kClasses, 2, true, layers::Activation::none}, init);
            layers = [&](Tape<float>& t, const graph::HeteroGraph& g1, const graph::HeteroGraph& g2,
                         const graph::NodeData<float>& h) { return r2.forward(t, g2, r1.forward(t, g1, h)); };
        } else {
            h1 = layers::HetGATLayer<float>(ps, "h1", g.schema_ptr(),
                                            {{kIn, kIn}, {8, 8}, 4, layers::HeadMerge::concat, layers::Activation::elu, 0.2, {}}, init);
            h2 = layers::HetGATLayer<float>(ps, "h2", g.schema_ptr(),
                                            {{32, 32}, {kClasses, kClasses}, 1, layers::HeadMerge::concat,
                                             layers::Activation::none, 0.2, {}},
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
                std::unique_ptr<graph::NodeLoader> loader;
                int epoch = 0;
                if (kind == "loader") {
                    std::vector<int> every(static_cast<size_t>(N));
                    std::iota(every.begin(), every.end(), 0);
                    graph::LoaderOptions lo;
                    lo.batch_size = kSeeds;
                    lo.drop_last = true;
                    lo.seed = 7;
                    loader = std::make_unique<graph::NodeLoader>(g, "b", std::move(every), fanouts, lo);
                    loader->start_epoch(epoch);
                }
                auto step = [&] {
                    std::optional<graph::NodeBatch> batch;
                    if (loader) {
                        batch = loader->next();
                        if (!batch) loader->start_epoch(++epoch), batch = loader->next();
                    }
                    const std::vector<int> seeds =
                        kind == "fixed" ? fixed_seeds : loader ? batch->seeds : random_seeds(N, kSeeds, rng);
                    tape.clear();
                    ps.zero_grad();
                    auto inputs = [&](const std::vector<std::vector<int>>& ids) {
                        return graph::NodeData<float>{{"a", gather_rows(tape.borrow(x[0]), ids[0])},
                                                      {"b", gather_rows(tape.borrow(x[1]), ids[1])}};
                    };
                    Var<float> out;  // (1024, 8): the seeds' logits
                    if (kind != "subgraph") {
                        graph::Blocks fresh;  // the fixed batch is used in place, not copied every step
                        const graph::Blocks& b = kind == "fixed" ? fixed
                                                 : loader        ? batch->blocks
                                                                 : (fresh = graph::sample_blocks(g, {{"b", seeds}}, fanouts, rng));
                        sampled += b.blocks[0].total_edges() + b.blocks[1].total_edges();
                        const graph::NodeData<float> in =
                            kind == "fixed" ? graph::NodeData<float>{{"a", tape.borrow(fixed_in[0])}, {"b", tape.borrow(fixed_in[1])}}
                                            : inputs(b.input_ids());
                        out = layers(tape, b.blocks[0], b.blocks[1], in).at("b");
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
                if (kind == "fixed") {  // the step's own products, timed alone: its floor with these products
                    const std::vector<Gemm> gemms = tape_gemms(tape);  // the last step's tape
                    const Timing floor = time_gemms(gemms, opt.timing);
                    metrics.push_back({"gemm_gflop", gemm_gflop(gemms)});
                    metrics.push_back({"gemm_floor_ms", floor.median_s * 1e3});
                    metrics.push_back({"floor_share", floor.median_s * 1e3 / ms});
                }
                if (kind == "blocks") blocks_ms[threads] = ms;
                else if (kind == "subgraph" && blocks_ms.count(threads))
                    metrics.push_back({"slower_than_blocks", ms / blocks_ms[threads]});
                else if (kind == "loader" && blocks_ms.count(threads))
                    metrics.push_back({"speedup_over_blocks", blocks_ms[threads] / ms});
                report.add({"minibatch", name, {{"threads", std::to_string(threads)}, {"seeds", "1024"}, {"fanouts", "10,5"}},
                            metrics});
                // where the model's step goes, op by op (the step PyTorch is timed on)
                if (kind == "fixed") op_profile(report, "minibatch_profile", name, threads, tape, step);
            }
        }
    }
}

}  // namespace hn::bench
