// bench/bench_fullgraph.cpp — full-graph training of a 2-layer R-GCN on a graph the
// size and shape of the Debian package archive (`apt-cache dumpavail`, see
// examples/debian_archive.h), one step = forward over every node, cross-entropy on
// the training packages, backward, Adam.
//
// Graph (generated, seeded; the archive's counts of 2026-12): 64,000 packages, 2,250
// maintainers, 600 tags; depends 253 k, recommends 29 k, suggests 23 k edges between
// packages, each package maintained by one maintainer, 109 k tag edges, and every
// relation reversed (959 k edges in all). As in the archive, only some packages start
// edges of a relation (86% depend on something, 15% recommend, 16% suggest, 47% carry
// tags), uniformly among those, and targets follow Zipf's law (weight 1/rank^s, s = 1
// for dependencies, 0.9 for the rest): one package (libc6) receives 22 k dependencies,
// one maintainer 4-5 k packages, and 36 k of the 64 k packages are depended on.
// Package features: log(1 + degree) in each of the 7 relations a package starts or
// ends, and a constant (8 columns); maintainers and tags: learned 16-wide embeddings.
// Model: R-GCN 8|16|16 -> 64 (relu, every type) -> 50 classes (packages only), a full
// W_r per relation, the mean over in-edges, a self term per type. Labels: 50 classes
// (a function of the maintainer, so the task is learnable); 60% of packages train.
// Checked first: a finite loss, a gradient that is not zero, and the loss falling over
// ten steps. --dump DIR writes the graph, features and labels for
// bench/compare_torch_fullgraph.py, which times the same model in PyTorch.
#include "bench/suites.h"

#include "autograd/ops.h"
#include "autograd/optim.h"
#include "io/file.h"
#include "io/json.h"
#include "layers/rgcn.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace hn::bench {
namespace {

constexpr int kClasses = 50, kHidden = 64, kEmbed = 16, kPackageIn = 8;

// Draws ids 0..n-1 with weight 1/(rank+1)^s over a random ranking.
class Zipf {
public:
    Zipf(int n, double s_exp, Rng& rng) : rank_(size_t(n)), cum_(size_t(n)) {
        for (int i = 0; i < n; ++i) rank_[size_t(i)] = i;
        for (int i = n - 1; i > 0; --i) std::swap(rank_[size_t(i)], rank_[rng.below(uint64_t(i) + 1)]);
        double s = 0;
        for (int i = 0; i < n; ++i) cum_[size_t(i)] = s += std::pow(double(i + 1), -s_exp);
    }
    int operator()(Rng& rng) const {
        const double u = rng.uniform() * cum_.back();
        const size_t i = size_t(std::upper_bound(cum_.begin(), cum_.end(), u) - cum_.begin());
        return rank_[std::min(i, rank_.size() - 1)];
    }

private:
    std::vector<int> rank_;
    std::vector<double> cum_;
};

struct FullGraph {
    graph::HeteroGraph g;
    Matf package_x;            // (P, 8)
    std::vector<int> label;    // (P)
    std::vector<int> train;    // package ids with a training label
};

FullGraph debian_like_graph(int P, int maintainers, int tags) {
    auto schema = std::make_shared<graph::Schema>();
    for (const char* t : {"package", "maintainer", "tag"}) schema->add_node_type(t);
    struct Forward {
        const char *src, *name, *dst, *reverse;
        double per_package;  // edges per package
        double sources;      // the share of packages that start edges of it
        double zipf;         // the targets' exponent
    };
    const std::vector<Forward> forward = {{"package", "depends", "package", "depended_by", 3.95, 0.856, 1.0},
                                          {"package", "recommends", "package", "recommended_by", 0.46, 0.154, 0.9},
                                          {"package", "suggests", "package", "suggested_by", 0.365, 0.163, 0.9},
                                          {"package", "maintained_by", "maintainer", "maintains", 1.0, 1.0, 0.9},
                                          {"package", "tagged", "tag", "tags", 1.72, 0.466, 0.9}};
    for (const Forward& f : forward) schema->add_edge_type(f.src, f.name, f.dst);
    for (const Forward& f : forward) schema->add_edge_type(f.dst, f.reverse, f.src);
    Rng rng(17);
    const int R = int(forward.size());
    std::vector<graph::EdgeList> edges(size_t(2 * R));
    std::vector<int> maintainer_of(static_cast<size_t>(P));
    for (int r = 0; r < R; ++r) {
        graph::EdgeList& el = edges[size_t(r)];
        el.edge_type = r;
        const Forward& f = forward[size_t(r)];
        const std::string dst = f.dst;
        const Zipf target(dst == "package" ? P : dst == "maintainer" ? maintainers : tags, f.zipf, rng);
        if (dst == "maintainer") {  // exactly one each
            for (int p = 0; p < P; ++p) {
                el.src.push_back(p);
                el.dst.push_back(maintainer_of[size_t(p)] = target(rng));
            }
        } else {
            std::vector<int> from;  // the packages that start edges of r
            for (int p = 0; p < P; ++p)
                if (rng.uniform() < f.sources) from.push_back(p);
            const long E = std::lround(f.per_package * P);
            for (long e = 0; e < E; ++e) {
                el.src.push_back(from[rng.below(from.size())]);
                el.dst.push_back(target(rng));
            }
        }
        graph::EdgeList& rev = edges[size_t(R + r)];
        rev = {R + r, el.dst, el.src};
        graph::sort_by_destination(el);
        graph::sort_by_destination(rev);
    }
    FullGraph out;
    out.package_x = Matf::Zero(P, kPackageIn);
    for (int r = 0; r < 3; ++r) {  // in and out degrees between packages
        for (int s : edges[size_t(r)].src) out.package_x(s, 2 * r) += 1;
        for (int d : edges[size_t(r)].dst) out.package_x(d, 2 * r + 1) += 1;
    }
    for (int s : edges[4].src) out.package_x(s, 6) += 1;  // tags
    out.package_x = out.package_x.array().log1p().matrix();
    out.package_x.col(7).setOnes();
    out.label.resize(size_t(P));
    for (int p = 0; p < P; ++p)  // mostly the maintainer's class, a tenth of them random
        out.label[size_t(p)] = rng.uniform() < 0.9 ? int((uint64_t(maintainer_of[size_t(p)]) * 2654435761u) % kClasses)
                                                   : int(rng.below(kClasses));
    for (int p = 0; p < P; ++p)
        if (rng.uniform() < 0.6) out.train.push_back(p);
    out.g = graph::HeteroGraph(schema, {P, maintainers, tags}, std::move(edges));
    return out;
}

// fullgraph.json (node counts, widths, per relation its types, edge count and byte offset)
// and fullgraph.bin: per relation int32 src then dst (internal order), the package
// features (float32, row-major), the labels (int32, one per package), the training ids (int32).
void dump(const FullGraph& fg, const std::string& dir) {
    const graph::HeteroGraph& g = fg.g;
    std::string bin;
    std::vector<std::string> rels, counts;
    for (int r = 0; r < g.schema().num_edge_types(); ++r) {
        const graph::Relation& rel = g.relation(r);
        io::JsonObject o;
        o.add("name", g.schema().edge_type(r).name).add("src", rel.src_type).add("dst", rel.dst_type)
            .add("edges", rel.num_edges()).add("offset", int(bin.size()));
        rels.push_back(o.str(0));
        bin.append(reinterpret_cast<const char*>(rel.src.data()), rel.src.size() * sizeof(int));
        bin.append(reinterpret_cast<const char*>(rel.dst.data()), rel.dst.size() * sizeof(int));
    }
    for (int t = 0; t < g.schema().num_node_types(); ++t) counts.push_back(std::to_string(g.num_nodes(t)));
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> x = fg.package_x;
    const int features_at = int(bin.size());
    bin.append(reinterpret_cast<const char*>(x.data()), size_t(x.size()) * sizeof(float));
    const int labels_at = int(bin.size());
    bin.append(reinterpret_cast<const char*>(fg.label.data()), fg.label.size() * sizeof(int));
    const int train_at = int(bin.size());
    bin.append(reinterpret_cast<const char*>(fg.train.data()), fg.train.size() * sizeof(int));
    io::JsonObject top;
    top.add_raw("num_nodes", io::json_array(counts, 0)).add("package_in", kPackageIn).add("embed", kEmbed)
        .add("hidden", kHidden).add("classes", kClasses).add("features_offset", features_at)
        .add("labels_offset", labels_at).add("train_offset", train_at).add("train", int(fg.train.size()))
        .add_raw("relations", io::json_array(rels));
    io::write_file_atomic(dir + "/fullgraph.bin", bin);
    io::write_file_atomic(dir + "/fullgraph.json", top.str() + "\n");
}

}  // namespace

// The model: its parameters, freshly initialised (the same for every thread count).
struct Model {
    ParamStore<float> ps;
    Parameter<float>* emb_m = nullptr;
    Parameter<float>* emb_t = nullptr;
    layers::RGCNLayer<float> l1, l2;
    explicit Model(const graph::HeteroGraph& g) {
        Rng init(5);
        emb_m = &ps.add("embed.maintainer", xavier_uniform<float>(g.num_nodes(1), kEmbed, init));
        emb_t = &ps.add("embed.tag", xavier_uniform<float>(g.num_nodes(2), kEmbed, init));
        layers::RGCNConfig c1;
        c1.in_dim = kEmbed;
        c1.out_dim = kHidden;
        c1.in_dims = {{"package", kPackageIn}};
        l1 = layers::RGCNLayer<float>(ps, "rgcn1", g.schema_ptr(), c1, init);
        layers::RGCNConfig c2;
        c2.in_dim = kHidden;
        c2.out_dim = kClasses;
        c2.activation = layers::Activation::none;
        c2.only = {"package"};
        l2 = layers::RGCNLayer<float>(ps, "rgcn2", g.schema_ptr(), c2, init);
    }
};

void run_fullgraph_suite(Report& report, const BenchOptions& opt) {
    const std::string name = "fullgraph_rgcn";
    if (!opt.selected(name)) return;
    const FullGraph fg = opt.quick ? debian_like_graph(4000, 150, 40) : debian_like_graph(64000, 2250, 600);
    const graph::HeteroGraph& g = fg.g;
    if (!opt.dump_dir.empty()) dump(fg, opt.dump_dir);
    std::vector<int> train_label;
    for (int p : fg.train) train_label.push_back(fg.label[size_t(p)]);
    for (int threads : opt.threads) {
        set_threads(threads);
        Model m(g);
        Adam<float> adam;
        adam.lr = 0.01f;
        Tape<float> tape;
        float last_loss = 0;
        auto step = [&] {
            tape.clear();
            m.ps.zero_grad();
            const std::vector<Var<float>> h0 = {tape.borrow(fg.package_x), tape.param(*m.emb_m), tape.param(*m.emb_t)};
            const Var<float> logits = m.l2.forward(tape, g, m.l1.forward(tape, g, h0))[0];
            const Var<float> loss = cross_entropy_rows(gather_rows(logits, fg.train), train_label);
            tape.backward(loss);
            adam.step(m.ps);
            last_loss = loss.value()(0, 0);
        };
        step();  // the check: finite, a gradient, and learning
        const float first_loss = last_loss;
        double gnorm = 0;
        for (const Parameter<float>& p : m.ps) gnorm += double(p.grad.squaredNorm());
        for (int k = 0; k < 9; ++k) step();
        if (!std::isfinite(first_loss) || !(gnorm > 0) || !(last_loss < first_loss))
            throw std::runtime_error(name + ": the loss is not finite, the gradient is zero, or ten steps did not lower "
                                            "the loss (" + std::to_string(first_loss) + " -> " + std::to_string(last_loss) + ")");
        const float tenth_loss = last_loss;
        const Timing tm = time_runs(step, opt.timing);
        const std::vector<Gemm> gemms = tape_gemms(tape);  // the last step's products, timed alone
        const Timing floor = time_gemms(gemms, opt.timing);
        const double ms = tm.median_s * 1e3;
        report.add({"fullgraph", name,
                    {{"threads", std::to_string(threads)}, {"nodes", std::to_string(g.num_nodes(0) + g.num_nodes(1) + g.num_nodes(2))},
                     {"edges", std::to_string(g.total_edges())}},
                    {{"ms_per_step", ms}, {"cold_ms", tm.cold_s * 1e3}, {"loss_first", double(first_loss)},
                     {"loss_tenth", double(tenth_loss)},
                     {"gemm_gflop", gemm_gflop(gemms)}, {"gemm_floor_ms", floor.median_s * 1e3},
                     {"floor_share", floor.median_s * 1e3 / ms}, {"runs", double(tm.runs)}}});
        op_profile(report, "fullgraph_profile", name, threads, tape, step);
    }
}

}  // namespace hn::bench
