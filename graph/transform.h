// graph/transform.h — new graphs from old ones, and the splits and negatives a
// training loop needs. Every function returns a new graph (graphs are
// immutable); edges keep the order they were given in, new ones follow.
//
//   add_reverse_relations  each relation (s, r, d) gains a twin (d, "rev_" + r, s) holding the
//                          same edges reversed (a new schema: the old one is frozen)
//   add_self_loops         every relation from a type to itself gains an edge j -> j for each
//                          node j that lacks one
//   negative_edges         k uniform (source, destination) pairs of relation r per positive
//                          edge given, optionally none that is an edge of r
//   split_ids              a seeded shuffle of 0..n-1 cut into train / validation / test
#pragma once

#include "autograd/random.h"
#include "graph/hetero_graph.h"

#include <array>
#include <vector>

namespace hn::graph {

// The name of (d, r, s)'s twin made by add_reverse_relations is kReversePrefix + r.
inline constexpr const char* kReversePrefix = "rev_";
HeteroGraph add_reverse_relations(const HeteroGraph& g);
// edges and, for each, its twin in the reverse relation of g's schema (made by
// add_reverse_relations: (d, "rev_" + r, s) for (s, r, d), and back); a relation without a
// twin contributes only itself. For the samplers' `exclude` (graph/sampling.h).
std::vector<EdgeList> with_reverses(const HeteroGraph& g, const std::vector<EdgeList>& edges);
HeteroGraph add_self_loops(const HeteroGraph& g);

struct EdgePairs {
    std::vector<int> src, dst;  // (E) each
};
// count pairs of uniformly random (source, destination) node ids of r's types;
// exclude_edges: redraw a pair that is an edge of r (gives up with an error
// after 100 redraws of one pair: a relation that is nearly complete).
EdgePairs negative_edges(const HeteroGraph& g, int r, int count, Rng& rng, bool exclude_edges = true);

struct Split {
    std::vector<int> train, validation, test;
};
// fractions: train and validation (test gets the rest); each in [0, 1], summing to at most 1.
Split split_ids(int n, double train, double validation, Rng& rng);

}  // namespace hn::graph
