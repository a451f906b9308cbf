// Suite "aggregation": per-edge-type aggregation throughput of the fused
// u_mul_e_sum, against the machine's STREAM-triad bandwidth measured in the
// same process.
//
// Graph: node types "src" and "dst" with N nodes each; R relations src -> dst
// sharing E = 10 N edges (uniform random endpoints, average in-degree 10
// in total); source features X (N, d) shared by the relations; one weight
// per edge (K = 1). out[j] = sum_r sum_{e in r into j} a_r[e] X[src e].
// Minimum bytes moved: per edge 4d (the source row) + 8 (its index and
// weight), plus 4d per destination row written.
// The reference for graphs in DRAM is random_gather: the same number of
// random source rows of the same width read from a table of the same size
// (huge pages, 12 rows prefetched ahead, as the kernel does) and summed ten at
// a time into sequential output rows: the bandwidth a random row stream gets
// from this machine, which bounds any gather kernel (STREAM reads sequentially).
// Every case is first checked against the reference: the composed
// graph::reference version where it fits in memory, else 256 sampled
// destination rows summed straight from the edge lists.
#include "autograd/random.h"
#include "bench/suites.h"
#include "graph/reference.h"
#include "rl/policy/team_graph.h"

#include <omp.h>

#include <cmath>
#include <map>
#include <stdexcept>

namespace hn::bench {
namespace {

// GB/s of summing E = 10 N random rows of X (N, d) into N output rows, ten
// each: bytes = E (4d + 4) + 4 N d (rows and indices read, outputs written).
double random_gather_gbs(int N, int d, int threads, const TimingOptions& timing) {
    set_threads(threads);
    const long E = 10L * N;
    Matf X(N, d), out(N, d);
    advise_huge_pages(X);
    Rng rng(5);
    for (Eigen::Index i = 0; i < X.size(); ++i) X.data()[i] = float(rng.uniform(-1, 1));
    std::vector<int> idx(static_cast<size_t>(E));
    for (int& v : idx) v = int(rng.below(uint64_t(N)));
    const int ahead = 12;
    Timing t = time_runs([&] {
#pragma omp parallel for schedule(static)
        for (int j = 0; j < N; ++j) {
            float* y = out.data() + Eigen::Index(j) * d;
            for (int f = 0; f < d; ++f) y[f] = 0;
            for (long e = 10L * j; e < 10L * j + 10; ++e) {
                if (e + ahead < E) {
                    const char* p = reinterpret_cast<const char*>(X.data() + Eigen::Index(idx[size_t(e + ahead)]) * d);
                    for (int b = 0; b < d * 4; b += 64) __builtin_prefetch(p + b);
                }
                const float* x = X.data() + Eigen::Index(idx[size_t(e)]) * d;
#pragma omp simd
                for (int f = 0; f < d; ++f) y[f] += x[f];
            }
        }
    }, timing);
    // a check that the loop ran: row 0 is the sum of its ten rows
    Eigen::RowVectorXf r0 = Eigen::RowVectorXf::Zero(d);
    for (int e = 0; e < 10; ++e) r0 += X.row(idx[size_t(e)]);
    if ((r0 - out.row(0)).cwiseAbs().maxCoeff() > 1e-4f * (1.0f + r0.cwiseAbs().maxCoeff()))
        throw std::runtime_error("random gather: wrong sum");
    return (double(E) * (4.0 * d + 4.0) + 4.0 * double(N) * d) / t.median_s / 1e9;
}

struct Case {
    std::shared_ptr<graph::Schema> schema;
    graph::HeteroGraph g;
    Matf X;                  // (N, d)
    std::vector<Matf> a;     // (E_r, 1) per relation
    std::vector<int> rels;
};

Case make_case(int N, int R, int d, uint64_t seed) {
    Case c;
    c.schema = std::make_shared<graph::Schema>();
    c.schema->add_node_type("src");
    c.schema->add_node_type("dst");
    for (int r = 0; r < R; ++r) c.rels.push_back(c.schema->add_edge_type("src", "r" + std::to_string(r), "dst"));
    Rng rng(seed);
    const long E = 10L * N;
    std::vector<graph::EdgeList> edges(static_cast<size_t>(R));
    for (int r = 0; r < R; ++r) {
        edges[size_t(r)].edge_type = r;
        const long Er = E / R + (r < E % R ? 1 : 0);
        edges[size_t(r)].src.resize(size_t(Er));
        edges[size_t(r)].dst.resize(size_t(Er));
        for (long e = 0; e < Er; ++e) {
            edges[size_t(r)].src[size_t(e)] = int(rng.below(uint64_t(N)));
            edges[size_t(r)].dst[size_t(e)] = int(rng.below(uint64_t(N)));
        }
        graph::sort_by_destination(edges[size_t(r)]);  // the internal order: per-edge weights need no permutation
    }
    c.g = graph::HeteroGraph(c.schema, {N, N}, std::move(edges));
    c.X.resize(N, d);
    advise_huge_pages(c.X);  // before the first write, so the pages are huge from the start
    for (Eigen::Index i = 0; i < c.X.size(); ++i) c.X.data()[i] = float(rng.uniform(-1, 1));
    for (int r = 0; r < R; ++r) {
        Matf w(c.g.num_edges(r), 1);
        for (Eigen::Index i = 0; i < w.size(); ++i) w.data()[i] = float(rng.uniform(0, 1));
        c.a.push_back(std::move(w));
    }
    return c;
}

Var<float> fused(Tape<float>& t, const Case& c) {
    std::vector<Var<float>> X(c.rels.size(), t.borrow(c.X)), a;
    for (const Matf& w : c.a) a.push_back(t.borrow(w));
    return graph::u_mul_e_sum(c.g, c.rels, X, a);
}

void verify(const Case& c, const Matf& out) {
    const long E = c.g.total_edges();
    const float tol = 1e-4f;
    if (E * c.X.cols() <= 40'000'000L) {
        Tape<float> t;
        std::vector<Var<float>> X(c.rels.size(), t.borrow(c.X)), a;
        for (const Matf& w : c.a) a.push_back(t.borrow(w));
        const Matf ref = graph::reference::u_mul_e_sum(c.g, c.rels, X, a).value();
        const float err = (ref - out).cwiseAbs().maxCoeff(), scale = 1.0f + ref.cwiseAbs().maxCoeff();
        if (err > tol * scale) throw std::runtime_error("aggregation bench: fused result differs from the reference");
        return;
    }
    const int N = c.g.num_nodes(1);
    Rng rng(5);
    std::vector<int> slot(static_cast<size_t>(N), -1), rows;
    for (int k = 0; k < 256; ++k) {
        int j = int(rng.below(uint64_t(N)));
        if (slot[size_t(j)] < 0) {
            slot[size_t(j)] = int(rows.size());
            rows.push_back(j);
        }
    }
    Matf expect = Matf::Zero(Eigen::Index(rows.size()), c.X.cols());
    for (size_t i = 0; i < c.rels.size(); ++i) {
        const graph::Relation& rel = c.g.relation(c.rels[i]);
        for (int e = 0; e < rel.num_edges(); ++e)
            if (slot[size_t(rel.dst[size_t(e)])] >= 0)
                expect.row(slot[size_t(rel.dst[size_t(e)])]) += c.a[i](e, 0) * c.X.row(rel.src[size_t(e)]);
    }
    for (size_t k = 0; k < rows.size(); ++k) {
        const float err = (expect.row(Eigen::Index(k)) - out.row(rows[k])).cwiseAbs().maxCoeff();
        if (err > tol * (1.0f + expect.row(Eigen::Index(k)).cwiseAbs().maxCoeff()))
            throw std::runtime_error("aggregation bench: fused result differs from the sampled reference");
    }
}

}  // namespace

void run_aggregation_suite(Report& report, const BenchOptions& opt) {
    const std::vector<int> dims = opt.quick ? std::vector<int>{16, 64} : std::vector<int>{16, 64, 256};
    const std::vector<int> relcounts = opt.quick ? std::vector<int>{1, 6} : std::vector<int>{1, 6, 50, 200};
    const std::vector<int> sizes = opt.quick ? std::vector<int>{20000} : std::vector<int>{20000, 1000000};
    std::vector<double> stream(opt.threads.size());
    for (size_t i = 0; i < opt.threads.size(); ++i) {
        stream[i] = stream_triad_gbs(opt.threads[i]);
        report.add({"aggregation", "stream_triad", {{"threads", std::to_string(opt.threads[i])}},
                    {{"GB_per_s", stream[i]}}});
    }
    std::map<std::pair<int, int>, double> gather;  // (d, threads) -> random-gather GB/s at N = 1M
    for (int N : sizes)
        for (int R : relcounts)
            for (int d : dims) {
                const std::string name = "u_mul_e_sum_N" + std::to_string(N) + "_R" + std::to_string(R) + "_d" +
                                         std::to_string(d);
                if (!opt.selected(name)) continue;
                Case c = make_case(N, R, d, uint64_t(N) * 31 + uint64_t(R));
                const bool dram = N >= 1000000;  // beyond the caches: the random-gather reference applies
                const double E = double(c.g.total_edges());
                const double bytes = E * (4.0 * d + 8.0) + double(N) * 4.0 * d;
                for (size_t ti = 0; ti < opt.threads.size(); ++ti) {
                    set_threads(opt.threads[ti]);
                    Tape<float> tape;
                    verify(c, fused(tape, c).value());
                    Timing t = time_runs([&] {
                        tape.clear();
                        fused(tape, c);
                    }, opt.timing);
                    const double gbs = bytes / t.median_s / 1e9;
                    Row row{"aggregation", name,
                            {{"N", std::to_string(N)}, {"R", std::to_string(R)}, {"d", std::to_string(d)},
                             {"threads", std::to_string(opt.threads[ti])}},
                            {{"median_ms", t.median_s * 1e3},
                             {"cold_ms", t.cold_s * 1e3},
                             {"Medges_per_s", E / t.median_s / 1e6},
                             {"GB_per_s", gbs},
                             {"of_stream", gbs / stream[ti]}}};
                    if (dram) {
                        auto key = std::pair{d, opt.threads[ti]};
                        if (!gather.count(key)) {
                            gather[key] = random_gather_gbs(N, d, opt.threads[ti], opt.timing);
                            report.add({"aggregation", "random_gather_N" + std::to_string(N) + "_d" + std::to_string(d),
                                        {{"N", std::to_string(N)}, {"d", std::to_string(d)},
                                         {"threads", std::to_string(opt.threads[ti])}},
                                        {{"GB_per_s", gather[key]}, {"of_stream", gather[key] / stream[ti]}}});
                        }
                        row.values.push_back({"of_random_gather", gbs / gather[key]});
                    }
                    report.add(std::move(row));
                }
            }
    // the RL case: 500 batched team graphs, everything that flows into the predators
    for (auto [nP, nA] : {std::pair{2, 1}, {6, 4}}) {
        const int B = 500, d = 64;
        const std::string name = "team_B500_agents" + std::to_string(nP + nA) + "_d64";
        if (!opt.selected(name)) continue;
        rl::TeamLayout L{{"P", "A"}, {nP, nA}, false, false};
        auto schema = rl::team_schema(L);
        graph::HeteroGraph g = rl::team_graphs(schema, L, B);
        Rng rng(9);
        auto rnd = [&](Eigen::Index r, Eigen::Index c) {
            Matf m(r, c);
            for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = float(rng.uniform(-1, 1));
            return m;
        };
        const std::vector<Matf> X = {rnd(B * nP, d), rnd(B * nA, d)};
        const std::vector<int> rels = schema->edge_types_into(0);
        std::vector<Matf> a;
        double E = 0, bytes = double(B * nP) * 4.0 * d;
        for (int r : rels) {
            a.push_back(rnd(g.num_edges(r), 1));
            E += g.num_edges(r);
        }
        bytes += E * (4.0 * d + 8.0);
        auto run = [&](Tape<float>& t) {
            std::vector<Var<float>> xs, as;
            for (size_t i = 0; i < rels.size(); ++i) {
                xs.push_back(t.borrow(X[size_t(schema->edge_type(rels[i]).src)]));
                as.push_back(t.borrow(a[i]));
            }
            return std::pair{graph::u_mul_e_sum(g, rels, xs, as), graph::reference::u_mul_e_sum(g, rels, xs, as)};
        };
        for (int threads : opt.threads) {
            set_threads(threads);
            Tape<float> tape;
            auto [f, ref] = run(tape);
            if ((f.value() - ref.value()).cwiseAbs().maxCoeff() > 1e-4f * (1.0f + ref.value().cwiseAbs().maxCoeff()))
                throw std::runtime_error("aggregation bench: team case differs from the reference");
            Timing t = time_runs([&] {
                tape.clear();
                std::vector<Var<float>> xs, as;
                for (size_t i = 0; i < rels.size(); ++i) {
                    xs.push_back(tape.borrow(X[size_t(schema->edge_type(rels[i]).src)]));
                    as.push_back(tape.borrow(a[i]));
                }
                graph::u_mul_e_sum(g, rels, xs, as);
            }, opt.timing);
            const double gbs = bytes / t.median_s / 1e9;
            report.add({"aggregation", name,
                        {{"N", std::to_string(B * nP)}, {"R", std::to_string(rels.size())}, {"d", std::to_string(d)},
                         {"threads", std::to_string(threads)}},
                        {{"median_ms", t.median_s * 1e3},
                         {"cold_ms", t.cold_s * 1e3},
                         {"Medges_per_s", E / t.median_s / 1e6},
                         {"GB_per_s", gbs},
                         {"of_stream", gbs / stream[0]}}});
        }
    }
}

}  // namespace hn::bench
