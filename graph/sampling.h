// graph/sampling.h — neighbour sampling: the subgraph a mini-batch needs.
//
// A GNN of L layers computes a node's output from its L-hop in-neighbourhood.
// For a mini-batch of seed nodes, sample_neighbors walks L hops back from the
// seeds: at each hop, every node of the frontier keeps at most fanout[r] of its
// incoming edges of each relation r (uniformly, without replacement; all of
// them when it has fewer, or when fanout[r] < 0), and their sources form the
// next frontier. The result is a HeteroGraph on the same schema over just the
// nodes reached, with every sampled edge, and the maps back to the full graph:
//
//   graph::Sample s = graph::sample_neighbors(g, {{"paper", batch_ids}}, {{10, 10, 5}, {5, 5, 5}}, rng);
//   Var<float> x = gather_rows(tape.borrow(paper_x), s.node_ids[paper]);   // features of the sampled papers
//   auto h = model.forward(tape, s.graph, ...);                           // rows 0..seeds-1 are the seeds
//
// Per node type, the seeds are the first local ids, in the order given (so a
// model reads the seeds' outputs as the leading rows), then the nodes in the
// order they were reached. Deterministic for a given Rng state. Seed ids out
// of range, a repeated seed, a fanout list of the wrong length or a negative
// hop count are refused (std::invalid_argument naming them).
#pragma once

#include "autograd/random.h"
#include "graph/hetero_graph.h"

#include <map>
#include <string>
#include <vector>

namespace hn::graph {

struct Sample {
    HeteroGraph graph;                       // the sampled subgraph (same schema)
    std::vector<std::vector<int>> node_ids;  // per type: local id -> id in the full graph
    std::vector<int> num_seeds;              // per type: the first num_seeds[t] local ids are the seeds
};

// seeds: per node type name, ids in the full graph. fanout: one per edge type
// (schema order), the same at every hop; < 0 keeps every edge.
//
// exclude (both samplers): edges of the full graph the sample must not hold, as (relation,
// source ids, destination ids) lists; every edge of that relation between those two nodes is
// left out, and a node's fanout is drawn from its remaining in-edges. For link prediction
// this is the mini-batch's own positive edges (graph/transform.h's with_reverses adds their
// twins in the reverse relations), so a model never reads the edge it is asked to predict.
// An excluded pair that is no edge of its relation, or an id out of range, is refused naming it.
Sample sample_neighbors(const HeteroGraph& g, const std::map<std::string, std::vector<int>>& seeds,
                        const std::vector<int>& fanout, int hops, Rng& rng, const std::vector<EdgeList>& exclude = {});
// The same with a fanout list per hop (hop 0 expands the seeds): fanouts.size() hops,
// e.g. {{10, 10, 10}, {5, 5, 5}} for two layers sampled 10 then 5 per relation.
Sample sample_neighbors(const HeteroGraph& g, const std::map<std::string, std::vector<int>>& seeds,
                        const std::vector<std::vector<int>>& fanouts, Rng& rng, const std::vector<EdgeList>& exclude = {});

// ---------------------------------------------------------------- blocks
// The same walk as one bipartite block per layer, the form in which every layer
// computes only the rows the next one reads (DGL's MFGs):
//
//   graph::Blocks b = graph::sample_blocks(g, {{"paper", batch_ids}}, {{10, 10, 5}, {5, 5, 5}}, rng);
//   NodeData<float> h = gather features of b.input_ids();               // the first block's sources
//   h = layer1.forward(tape, b.blocks[0], h);                           // rows: blocks[0]'s destinations
//   h = layer2.forward(tape, b.blocks[1], h);                           // rows: the seeds, in order
//
// Hop k (fanouts[k]) samples, for each destination of its block, at most fanout[r]
// in-edges of every relation r (hop 0: the seeds' in-edges). A block's sources are
// its destinations first (in the same order: a layer's self term reads them as the
// leading rows), then the sources newly reached. The blocks come in layer order:
// blocks.back() is hop 0 (its destinations are the seeds, in the order given) and
// blocks[0] the last hop (its sources need the input features); blocks[i]'s
// destinations are blocks[i+1]'s sources, in the same order. Parallel over each
// hop's destinations (OpenMP), each with a generator of its own drawn from `rng`:
// the same blocks for a given Rng state at any thread count. Bad seeds and
// fanouts are refused as by sample_neighbors.
struct Blocks {
    std::vector<HeteroGraph> blocks;                    // in layer order (see above)
    std::vector<std::vector<std::vector<int>>> src_ids;  // per block, per type: local source id -> full-graph id
    // Per type: the full-graph ids of the first block's sources (whose features the first layer reads).
    const std::vector<std::vector<int>>& input_ids() const { return src_ids.front(); }
};

Blocks sample_blocks(const HeteroGraph& g, const std::map<std::string, std::vector<int>>& seeds,
                     const std::vector<std::vector<int>>& fanouts, Rng& rng, const std::vector<EdgeList>& exclude = {});

// Seeds from node pairs (link prediction: a batch's true edges and its negatives): per node
// type, every end point once, in the order met (list by list, each list's sources before its
// destinations), and each pair's two end points as rows of its type's seed list, which are the
// rows a model's output on the sample has them at. Pairs need not be edges of g; ids out of range
// or an unknown relation are refused naming them.
struct PairSeeds {
    std::map<std::string, std::vector<int>> seeds;  // by node type name: for sample_neighbors / sample_blocks
    std::vector<std::vector<int>> src_row, dst_row;  // per list given: each pair's end points' rows
};
PairSeeds pair_seeds(const HeteroGraph& g, const std::vector<EdgeList>& pairs);


}  // namespace hn::graph
