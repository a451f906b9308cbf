// graph/loader.h — mini-batches for sampled training: seed nodes (NodeLoader) or edges with
// their negatives (EdgeLoader), each with its sampled blocks (graph/sampling.h), shuffled per
// epoch, the next batch sampled on a second thread while the current one trains.
//
//   graph::NodeLoader nodes(g, "paper", train_ids, {fanout10, fanout5}, {.batch_size = 256, .seed = 7});
//   for (int epoch = 0; epoch < 20; ++epoch)
//       for (nodes.start_epoch(epoch); auto b = nodes.next();) {
//           NodeData<float> h = features of b->blocks.input_ids();
//           ... layers on b->blocks.blocks; the last one's rows are b->seeds, in order
//       }
//
//   graph::EdgeLoader edges(g, cites, train_edges, {fanout10, fanout5}, {.batch_size = 512, .negatives = 5});
//   for (edges.start_epoch(epoch); auto b = edges.next();)   // b->positives, b->negatives,
//       ...                                                    // b->seeds (their rows), b->blocks
//
// An empty fanouts list gives batches without blocks (an EdgeLoader's negatives for ranking
// on embeddings of the whole graph, say). What a batch holds is a function of (seed, epoch, batch index) alone: the same batches with
// prefetching on or off, at any thread count, whatever the consumer does between next() calls.
// Epoch e's order is a shuffle drawn from (seed, e) (or the order given, shuffle = false); the
// last, smaller batch is kept unless drop_last. Bad arguments (an unknown type or relation, ids
// out of range, an empty id list, batch_size < 1, negatives < 0, a fanout list of the wrong
// length) are refused at construction by name (std::invalid_argument); a source with no
// non-neighbour to corrupt its tail with is refused when its batch is drawn.
#pragma once

#include "graph/hetero_graph.h"
#include "graph/sampling.h"

#include <functional>
#include <future>
#include <optional>
#include <string>
#include <vector>

namespace hn::graph {

struct LoaderOptions {
    int batch_size = 256;
    bool shuffle = true;
    bool drop_last = false;
    uint64_t seed = 1;
    bool prefetch = true;  // sample the next batch on a second thread while this one trains
                           // (serially there: train on one thread fewer than the cores)
};

namespace detail {
// What both loaders share: batches_per_epoch, the epoch's order of the n items, and the next
// batch drawn ahead on a second thread. make(epoch, index, order) draws one batch. A loader
// holds it as its last member, so that it is destroyed first: it waits for a batch in flight
// while the members that batch reads still exist.
template <class Batch>
class BatchQueue {
public:
    using Make = std::function<Batch(int epoch, int index, const std::vector<int>& order)>;
    BatchQueue(const char* who, size_t n, const LoaderOptions& opt, Make make);
    ~BatchQueue();
    BatchQueue(const BatchQueue&) = delete;
    BatchQueue& operator=(const BatchQueue&) = delete;
    int batches_per_epoch() const;
    void start_epoch(int epoch);
    std::optional<Batch> next();
    Batch batch(int epoch, int index) const;

private:
    const char* who_;
    size_t n_;
    LoaderOptions opt_;
    Make make_;
    int epoch_ = -1, index_ = 0;
    std::vector<int> order_;  // epoch_'s order of the items
    std::future<Batch> ahead_;
};
}  // namespace detail

struct NodeBatch {
    int epoch = 0, index = 0;
    std::vector<int> seeds;  // full-graph ids of this batch's nodes (the last block's destinations)
    Blocks blocks;           // sample_blocks of the seeds
};

class NodeLoader {
public:
    // ids: the nodes of type `type` to iterate over (each once per epoch); fanouts: one list per
    // hop, as sample_blocks takes them.
    NodeLoader(const HeteroGraph& g, const std::string& type, std::vector<int> ids,
               std::vector<std::vector<int>> fanouts, LoaderOptions opt = {});

    int batches_per_epoch() const { return queue_.batches_per_epoch(); }
    // Begins epoch `epoch` (any order, any repeat: epoch e is always the same batches).
    void start_epoch(int epoch) { queue_.start_epoch(epoch); }
    // The epoch's next batch, or nothing at its end.
    std::optional<NodeBatch> next() { return queue_.next(); }
    // Batch `index` of epoch `epoch`, drawn here (what next() returns, without the thread).
    NodeBatch batch(int epoch, int index) const { return queue_.batch(epoch, index); }

private:
    HeteroGraph g_;
    std::string type_;
    std::vector<int> ids_;
    std::vector<std::vector<int>> fanouts_;
    LoaderOptions opt_;
    NodeBatch make(int epoch, int index, const std::vector<int>& order) const;
    detail::BatchQueue<NodeBatch> queue_;  // last: destroyed first
};

// How negatives are drawn for a positive edge (u, v) of the relation:
//   corrupt_tail  (u, v') with v' uniform over the destination type, not a neighbour of u
//                 (the ranking protocol: the query keeps its source)
//   uniform       (u', v') both uniform over their types, not an edge
enum class Negatives { corrupt_tail, uniform };

struct EdgeLoaderOptions : LoaderOptions {
    int negatives = 1;                       // per positive
    Negatives mode = Negatives::corrupt_tail;
    bool exclude_positives = true;           // the blocks hold neither the batch's edges nor their reverses
};

struct EdgeBatch {
    int epoch = 0, index = 0;
    EdgeList positives;  // the batch's edges (B)
    EdgeList negatives;  // (B * negatives): negative k of positive i at i * negatives + k
    PairSeeds seeds;     // pair_seeds of {positives, negatives}: src_row[0] / dst_row[0] the
                         // positives' rows, src_row[1] / dst_row[1] the negatives'
    Blocks blocks;       // sample_blocks of seeds.seeds
};

class EdgeLoader {
public:
    // edges: the relation's edges to iterate over (src[i], dst[i]: each once per epoch); they need
    // not be edges of g (held-out edges are not), but their ids must be in range.
    EdgeLoader(const HeteroGraph& g, int relation, std::vector<int> src, std::vector<int> dst,
               std::vector<std::vector<int>> fanouts, EdgeLoaderOptions opt = {});

    int batches_per_epoch() const { return queue_.batches_per_epoch(); }
    void start_epoch(int epoch) { queue_.start_epoch(epoch); }
    std::optional<EdgeBatch> next() { return queue_.next(); }
    EdgeBatch batch(int epoch, int index) const { return queue_.batch(epoch, index); }

private:
    HeteroGraph g_;
    int rel_;
    std::vector<int> src_, dst_;
    std::vector<std::vector<int>> fanouts_;
    EdgeLoaderOptions opt_;
    EdgeBatch make(int epoch, int index, const std::vector<int>& order) const;
    detail::BatchQueue<EdgeBatch> queue_;  // last: destroyed first
};

// Whether (u, v) is an edge of relation r of g (a scan of u's out-edges).
bool has_edge(const HeteroGraph& g, int r, int u, int v);

}  // namespace hn::graph
