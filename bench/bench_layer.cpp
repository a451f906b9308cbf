// Suite "layer": one HetGAT layer, forward + backward to every parameter.
//
//   hetgat_3types_20k  3 node types x 20k nodes, 6 relations (every ordered
//                      pair of distinct types), in-degree 10 per relation
//                      (1.2M edges), d_in 64, 4 heads x 16 concatenated, ReLU.
//   hetgat_pcp_B500    500 batched PCP teams (2 P + 1 A + a state node S;
//                      p2p, p2a, a2p, p2s, a2s edges), the same layer widths.
// Loss = sum over node types of sum(out_t .* R_t), fixed random R_t.
// Then whole policies (HetNet, CommNet, IC3Net: one forward from a fresh memory and a
// backward) on 500 batched PCP teams and on 32 (a training shard at the default batch),
// each with its per-op profile.
// Before timing, the float forward is checked against the same layer run in
// double (tests/test_hetgat.cpp checks the layer against a naive per-edge
// implementation). With --dump DIR the graphs are written for
// bench/compare_torch.py, which times the PyTorch reference on them.
#include "autograd/ops.h"
#include "bench/suites.h"
#include "env/grid_game.h"
#include "graph/message_passing.h"
#include "io/file.h"
#include "io/json.h"
#include "layers/hetgat.h"
#include "rl/policy/commnet.h"
#include "rl/policy/hetnet.h"
#include "rl/policy/team_graph.h"

#include <functional>
#include <map>

#include <stdexcept>

namespace hn::bench {
namespace {

struct LayerCase {
    std::string name;
    graph::HeteroGraph g;
    int d_in = 64, heads = 4, head_dim = 16;
};

LayerCase three_types(int n, uint64_t seed) {
    auto s = std::make_shared<graph::Schema>();
    for (const char* t : {"T0", "T1", "T2"}) s->add_node_type(t);
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b)
            if (a != b)
                s->add_edge_type("T" + std::to_string(a), "t" + std::to_string(a) + "t" + std::to_string(b),
                                 "T" + std::to_string(b));
    Rng rng(seed);
    std::vector<graph::EdgeList> edges;
    for (int r = 0; r < s->num_edge_types(); ++r) {
        graph::EdgeList el;
        el.edge_type = r;
        for (int j = 0; j < n; ++j)
            for (int k = 0; k < 10; ++k) {
                el.src.push_back(int(rng.below(uint64_t(n))));
                el.dst.push_back(j);
            }
        edges.push_back(std::move(el));
    }
    return {"hetgat_3types_" + std::to_string(n / 1000) + "k", graph::HeteroGraph(s, {n, n, n}, std::move(edges))};
}

LayerCase pcp_teams(int B) {
    rl::TeamLayout L{{"P", "A"}, {2, 1}, true, false};
    return {"hetgat_pcp_B" + std::to_string(B), rl::team_graphs(rl::team_schema(L), L, B)};
}

template <class T>
struct LayerRun {
    ParamStore<T> params;
    layers::HetGATLayer<T> layer;
    std::vector<Mat<T>> h, R;
    Tape<T> tape;

    LayerRun(const LayerCase& c, uint64_t seed) {
        const int NT = c.g.schema().num_node_types();
        layers::HetGATConfig cfg;
        cfg.in_dim.assign(size_t(NT), c.d_in);
        cfg.out_dim.assign(size_t(NT), c.head_dim);
        cfg.heads = c.heads;
        Rng rng(seed);
        layer = layers::HetGATLayer<T>(params, "gat", c.g.schema(), cfg, rng);
        for (int t = 0; t < NT; ++t) {
            Mat<T> x(c.g.num_nodes(t), c.d_in), r(c.g.num_nodes(t), c.heads * c.head_dim);
            for (Eigen::Index i = 0; i < x.size(); ++i) x.data()[i] = T(rng.uniform(-1, 1));
            for (Eigen::Index i = 0; i < r.size(); ++i) r.data()[i] = T(rng.uniform(-1, 1));
            h.push_back(std::move(x));
            R.push_back(std::move(r));
        }
    }
    std::vector<Var<T>> forward(const graph::HeteroGraph& g) {
        tape.clear();
        std::vector<Var<T>> hv;
        for (const Mat<T>& x : h) hv.push_back(tape.borrow(x));
        return layer.forward(tape, g, hv);
    }
    void step(const graph::HeteroGraph& g) {
        params.zero_grad();
        auto out = forward(g);
        std::vector<Var<T>> terms;
        for (size_t t = 0; t < out.size(); ++t) terms.push_back(sum(mul(out[t], tape.borrow(R[t]))));
        tape.backward(sum(concat_cols(terms)));
    }
};

// The case's graph for the PyTorch reference: CASE.json (sizes, relations and
// byte offsets) and CASE.bin (int32 src then dst of each relation, edge order).
void dump(const LayerCase& c, const std::string& dir) {
    std::string bin;
    std::vector<std::string> rels;
    const graph::Schema& s = c.g.schema();
    for (int r = 0; r < s.num_edge_types(); ++r) {
        const graph::Relation& rel = c.g.relation(r);
        io::JsonObject o;
        o.add("src", rel.src_type).add("dst", rel.dst_type).add("edges", rel.num_edges()).add("offset", int(bin.size()));
        rels.push_back(o.str(0));
        bin.append(reinterpret_cast<const char*>(rel.src.data()), rel.src.size() * sizeof(int));
        bin.append(reinterpret_cast<const char*>(rel.dst.data()), rel.dst.size() * sizeof(int));
    }
    std::vector<std::string> counts;
    for (int t = 0; t < s.num_node_types(); ++t) counts.push_back(std::to_string(c.g.num_nodes(t)));
    io::JsonObject top;
    top.add("name", c.name).add("d_in", c.d_in).add("heads", c.heads).add("head_dim", c.head_dim)
        .add_raw("node_counts", io::json_array(counts, 0)).add_raw("relations", io::json_array(rels));
    io::write_file_atomic(dir + "/" + c.name + ".bin", bin);
    io::write_file_atomic(dir + "/" + c.name + ".json", top.str() + "\n");
}

// What an ideal implementation of one layer step (forward + backward) must do,
// the roofline's two inputs:
//   GEMM FLOPs: every Linear (the self transform per type, W_r per relation),
//     forward, dX and dW: 3 x 2 N d (K F) each;
//   compulsory bytes: each tensor the step must produce or consume, touched
//     once (4 bytes an element, 4 an index): the inputs h (read; dh written),
//     per type self and output z (written, read back; dz read), per relation
//     W_r h (written, read by the aggregation, its gradient written), the edge
//     indices (src, dst: read in forward and backward) and the attention
//     weights (written, read back). Random row gathers are counted as if every
//     source row came from cache, which favours the ideal.
struct Ideal {
    double gflop = 0, mbytes = 0;
    double ms(double gemm_gflops, double stream_gbs) const { return gflop / gemm_gflops * 1e3 + mbytes / stream_gbs; }
};

Ideal ideal_step(const LayerCase& c) {
    const graph::Schema& s = c.g.schema();
    const double d = c.d_in, K = c.heads, KF = double(c.heads) * c.head_dim;
    double flop = 0, elems = 0;
    for (int t = 0; t < s.num_node_types(); ++t) {
        const double N = c.g.num_nodes(t);
        flop += 3 * 2 * N * d * KF;
        elems += 2 * N * d;   // h read, dh written
        elems += 5 * N * KF;  // self written and read, z written, dz read, dself written
    }
    for (int r = 0; r < s.num_edge_types(); ++r) {
        const double E = c.g.num_edges(r), Ns = c.g.num_nodes(s.edge_type(r).src);
        if (E == 0) continue;
        flop += 3 * 2 * Ns * d * KF;
        elems += 3 * Ns * KF;  // W_r h written, read, its gradient written
        elems += 4 * E;        // src and dst, forward and backward
        elems += 2 * E * K;    // attention written, read back
    }
    return {flop * 1e-9, elems * 4.0 * 1e-6};
}

// One policy step (forward from a fresh memory, loss on every output, backward).
template <class Policy>
void policy_step(Policy& pol, ParamStore<float>& params, Tape<float>& tape, const env::VecEnv& venv) {
    tape.clear();
    params.zero_grad();
    rl::PolicyMemory mem = pol.initial_memory(tape, venv.batch());
    rl::PolicyOutput out = pol.forward(tape, venv, mem);
    std::vector<Var<float>> terms;
    for (auto& v : out.log_probs) terms.push_back(sum(v));
    for (auto& v : out.values) terms.push_back(sum(v));
    tape.backward(sum(concat_cols(terms)));
}

template <class Policy>
void run_policy_case(Report& report, const BenchOptions& opt, const std::string& name, Policy& pol,
                     ParamStore<float>& params, const env::VecEnv& venv) {
    Tape<float> tape;
    {  // sanity before timing: every class's action distribution is a distribution
        rl::PolicyMemory mem = pol.initial_memory(tape, venv.batch());
        for (auto& lp : pol.forward(tape, venv, mem).log_probs)
            if (lp.rows() > 0 && !lp.value().array().exp().rowwise().sum().isApprox(Eigen::ArrayXf::Ones(lp.rows()), 1e-4f))
                throw std::runtime_error("layer bench: " + name + " produced rows that are not distributions");
    }
    for (int threads : opt.threads) {
        set_threads(threads);
        Timing t = time_runs([&] { policy_step(pol, params, tape, venv); }, opt.timing);
        const double share = op_profile(report, "layer_profile", name, threads, tape, [&] { policy_step(pol, params, tape, venv); });
        report.add({"layer", name, {{"threads", std::to_string(threads)}},
                    {{"fwd_bwd_ms", t.median_s * 1e3}, {"fwd_bwd_cold_ms", t.cold_s * 1e3}, {"graph_share", share}}});
    }
}

}  // namespace

void run_layer_suite(Report& report, const BenchOptions& opt) {
    std::vector<LayerCase> cases;
    cases.push_back(three_types(opt.quick ? 2000 : 20000, 3));
    cases.push_back(pcp_teams(500));
    std::map<int, std::pair<double, double>> peaks;  // threads -> (GEMM GFLOP/s, STREAM GB/s)
    for (const LayerCase& c : cases)
        if (opt.selected(c.name)) {
            for (int threads : opt.threads) {
                peaks[threads] = {gemm_peak_gflops(threads, opt.quick ? 128 : 512), stream_triad_gbs(threads)};
                report.add({"layer_peaks", "machine", {{"threads", std::to_string(threads)}},
                            {{"gemm_gflops", peaks[threads].first}, {"stream_GB_per_s", peaks[threads].second}}});
            }
            break;
        }
    for (LayerCase& c : cases) {
        if (!opt.selected(c.name)) continue;
        const Ideal ideal = ideal_step(c);
        if (!opt.dump_dir.empty()) dump(c, opt.dump_dir);
        LayerRun<float> run(c, 11);
        {  // oracle: the float forward agrees with the same layer in double
            LayerRun<double> ref(c, 11);
            auto a = run.forward(c.g);
            auto b = ref.forward(c.g);
            for (size_t t = 0; t < a.size(); ++t) {
                const double err = (a[t].value().template cast<double>() - b[t].value()).cwiseAbs().maxCoeff();
                if (!(err <= 1e-3 * (1.0 + b[t].value().cwiseAbs().maxCoeff())))
                    throw std::runtime_error("layer bench: float and double forward differ in " + c.name);
            }
        }
        // the weighted aggregation alone (d = 64, one weight per edge) on the same graph
        const graph::Schema& sc = c.g.schema();
        Rng arng(17);
        auto rnd = [&](Eigen::Index r, Eigen::Index cols) {
            Matf m(r, cols);
            for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = float(arng.uniform(0, 1));
            return m;
        };
        std::vector<Matf> aggX, aggW;
        for (int t = 0; t < sc.num_node_types(); ++t) aggX.push_back(rnd(c.g.num_nodes(t), 64));
        for (int r = 0; r < sc.num_edge_types(); ++r) aggW.push_back(rnd(c.g.num_edges(r), 1));
        Tape<float> agg_tape;
        auto aggregate = [&] {
            agg_tape.clear();
            for (int t = 0; t < sc.num_node_types(); ++t) {
                const std::vector<int>& rels = sc.edge_types_into(t);
                if (rels.empty()) continue;
                std::vector<Var<float>> xs, ws;
                for (int r : rels) {
                    xs.push_back(agg_tape.borrow(aggX[size_t(sc.edge_type(r).src)]));
                    ws.push_back(agg_tape.borrow(aggW[size_t(r)]));
                }
                graph::u_mul_e_sum(c.g, rels, xs, ws);
            }
        };
        for (int threads : opt.threads) {
            set_threads(threads);
            Timing agg = time_runs(aggregate, opt.timing);
            Timing fwd = time_runs([&] { run.forward(c.g); }, opt.timing);
            Timing step = time_runs([&] { run.step(c.g); }, opt.timing);
            const double share = op_profile(report, "layer_profile", c.name, threads, run.tape, [&] { run.step(c.g); });
            const double ideal_ms = ideal.ms(peaks[threads].first, peaks[threads].second);
            report.add({"layer_roofline", c.name, {{"threads", std::to_string(threads)}},
                        {{"ideal_gflop", ideal.gflop},
                         {"ideal_MB", ideal.mbytes},
                         {"ideal_ms", ideal_ms},
                         {"fwd_bwd_ms", step.median_s * 1e3},
                         {"of_roofline", ideal_ms / (step.median_s * 1e3)}}});
            report.add({"layer", c.name,
                        {{"edges", std::to_string(c.g.total_edges())}, {"threads", std::to_string(threads)}},
                        {{"fwd_ms", fwd.median_s * 1e3},
                         {"fwd_bwd_ms", step.median_s * 1e3},
                         {"fwd_bwd_cold_ms", step.cold_s * 1e3},
                         {"Medges_per_s", double(c.g.total_edges()) / step.median_s / 1e6},
                         {"graph_share", share},
                         {"agg_fwd_ms", agg.median_s * 1e3}}});
        }
    }
    // whole policies on 500 batched PCP teams, and on 32 (a training shard's worlds at the
    // default batch: there each op's fixed cost weighs most)
    for (int B : {500, 32}) {
        env::VecEnv venv(env::GridGame(env::EnvConfig::pcp()), B, 1);
        const std::string teams = "_policy_pcp_B" + std::to_string(B);
        if (opt.selected("hetnet" + teams)) {
            ParamStore<float> params;
            Rng rng(1);
            rl::HetNetPolicy pol(params, venv.team(), rl::HetNetConfig{}, rng);
            run_policy_case(report, opt, "hetnet" + teams, pol, params, venv);
        }
        for (bool gated : {false, true}) {
            const std::string name = (gated ? "ic3net" : "commnet") + teams;
            if (!opt.selected(name)) continue;
            ParamStore<float> params;
            Rng rng(1);
            rl::CommNetConfig cfg;
            cfg.gated = gated;
            rl::CommNetPolicy pol(params, venv.team(), cfg, rng);
            run_policy_case(report, opt, name, pol, params, venv);
        }
    }
}

}  // namespace hn::bench
