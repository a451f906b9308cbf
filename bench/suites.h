// bench/suites.h — the benchmark suites of hetnet-bench, one function each.
#pragma once

#include "bench/harness.h"
#include "graph/hetero_graph.h"
#include "autograd/random.h"

#include <string>
#include <vector>

namespace hn::bench {

struct BenchOptions {
    std::vector<int> threads = {1, 2};  // every case runs at each count
    std::string filter;                 // substring a case name must contain ("" = all)
    bool quick = false;                 // smaller sizes, fewer runs (a smoke run)
    std::string dump_dir;               // where suites that support it write their graphs (for compare_torch.py)
    int train_batch = 32;               // the train suite's worlds per update (the training default)
    TimingOptions timing;
    bool selected(const std::string& case_name) const {
        return filter.empty() || case_name.find(filter) != std::string::npos;
    }
};

struct Suite {
    const char* name;
    const char* what;
    void (*run)(Report&, const BenchOptions&);
};

void run_autograd_suite(Report& report, const BenchOptions& opt);
void run_env_suite(Report& report, const BenchOptions& opt);
void run_aggregation_suite(Report& report, const BenchOptions& opt);
void run_layer_suite(Report& report, const BenchOptions& opt);
void run_train_suite(Report& report, const BenchOptions& opt);
void run_sampling_suite(Report& report, const BenchOptions& opt);
void run_minibatch_suite(Report& report, const BenchOptions& opt);
void run_fullgraph_suite(Report& report, const BenchOptions& opt);

// The sampling suites' graph: types a and b of N nodes each, relations a->b, b->a,
// a->a, b->b with 2.5 N random edges each (10 N in all); and `count` distinct random ids < N.
graph::HeteroGraph sampling_graph(int N);
std::vector<int> random_seeds(int N, int count, Rng& rng);

inline const std::vector<Suite>& all_suites() {
    static const std::vector<Suite> suites = {
        {"autograd", "Linear + LSTMCell forward+backward: tape vs the same arithmetic in plain Eigen",
         run_autograd_suite},
        {"aggregation", "fused per-edge-type u_mul_e_sum: edges/s and GB/s against STREAM triad", run_aggregation_suite},
        {"layer", "one HetGAT layer forward + backward: 3 types x 20k nodes, and 500 batched PCP teams", run_layer_suite},
        {"env", "environment throughput: B = 512 worlds stepped together, random actions", run_env_suite},
        {"train", "the whole training update (learning included), per phase, every model, vision 0 and 2, "
                  "both rollout kinds; GEMM FLOPs per env-step against a measured GEMM peak",
         run_train_suite},
        {"sampling", "the neighbour sampler: 1024 seeds, 2 hops, fanouts 10 then 5, on a 1 M-node, 10 M-edge typed graph: "
                     "sampled edges/s",
         run_sampling_suite},
        {"minibatch", "a sampled mini-batch training step (sampling, 2 layers, loss, backward, Adam): R-GCN, HetGAT, "
                      "HGT and GATv2 on blocks and on the sampled subgraph, 1024 seeds, fanouts 10 then 5, 10 M edges",
         run_minibatch_suite},
        {"fullgraph", "full-graph R-GCN training (forward, loss, backward, Adam) on a Debian-archive-sized graph: "
                      "67 k nodes, 959 k edges, 10 relations, hidden 64",
         run_fullgraph_suite},
    };
    return suites;
}

}  // namespace hn::bench
