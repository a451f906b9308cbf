// bench/bench_sampling.cpp — the neighbour sampler's throughput: sampled edges per
// second for mini-batches of seeds on a large random typed graph.
//
// Graph: two node types of N nodes each, 4 relations (a->b, b->a, a->a, b->b),
// 10 N edges in all, random ends. A case: 1024 seeds of type b, 2 hops with
// fanout 10 then 5 (as the usual GraphSAGE/R-GCN mini-batch), every run a
// new batch of seeds (the generator moves on). Checked first: no sampled node
// keeps more than 10 in-edges of a relation. Serial (one thread).
#include "bench/suites.h"

#include "graph/sampling.h"

#include <algorithm>

namespace hn::bench {

graph::HeteroGraph sampling_graph(int N) {
    auto schema = std::make_shared<graph::Schema>();
    schema->add_node_type("a");
    schema->add_node_type("b");
    const std::vector<std::pair<const char*, const char*>> ends = {{"a", "b"}, {"b", "a"}, {"a", "a"}, {"b", "b"}};
    std::vector<graph::EdgeList> edges;
    Rng rng(3);
    for (size_t r = 0; r < ends.size(); ++r) {
        schema->add_edge_type(ends[r].first, "r" + std::to_string(r), ends[r].second);
        graph::EdgeList el{int(r), {}, {}};
        for (long e = 0; e < 10L * N / 4; ++e) {
            el.src.push_back(int(rng.below(uint64_t(N))));
            el.dst.push_back(int(rng.below(uint64_t(N))));
        }
        graph::sort_by_destination(el);
        edges.push_back(std::move(el));
    }
    return graph::HeteroGraph(schema, {N, N}, std::move(edges));
}

std::vector<int> random_seeds(int N, int count, Rng& rng) {
    std::vector<int> seeds;
    while (int(seeds.size()) < count) {
        const int id = int(rng.below(uint64_t(N)));
        if (std::find(seeds.begin(), seeds.end(), id) == seeds.end()) seeds.push_back(id);
    }
    return seeds;
}

void run_sampling_suite(Report& report, const BenchOptions& opt) {
    const int N = opt.quick ? 20000 : 1000000;
    const std::string name = "sample_N" + std::to_string(N) + "_seeds1024_fanout10x5";
    if (!opt.selected(name)) return;
    const graph::HeteroGraph g = sampling_graph(N);
    const std::vector<std::vector<int>> fanout = {std::vector<int>(4, 10), std::vector<int>(4, 5)};  // per hop
    Rng batch_rng(7);
    long sampled = 0, runs = 0;
    auto one_batch = [&] {
        graph::Sample s = graph::sample_neighbors(g, {{"b", random_seeds(N, 1024, batch_rng)}}, fanout, batch_rng);
        sampled += s.graph.total_edges();
        ++runs;
        return s;
    };
    {  // the check
        graph::Sample s = one_batch();
        for (int r = 0; r < 4; ++r)
            for (int j = 0; j < s.graph.num_nodes(s.graph.relation(r).dst_type); ++j)
                if (s.graph.relation(r).in_degree(j) > 10) throw std::runtime_error("sampling: a node kept more than its fanout");
    }
    set_threads(1);
    sampled = runs = 0;
    Timing tm = time_runs([&] { one_batch(); }, opt.timing);
    const double per_batch = double(sampled) / double(std::max(1L, runs));
    report.add({"sampling", name, {{"threads", "1"}, {"edges_per_batch", std::to_string(long(per_batch))}},
                {{"ms_per_batch", tm.median_s * 1e3}, {"sampled_edges_per_s", per_batch / tm.median_s}, {"runs", double(tm.runs)}}});
}

}  // namespace hn::bench
