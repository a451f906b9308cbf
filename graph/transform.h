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
//   in_degrees/out_degrees one relation's degree of every destination / source node
//   to_simple              each relation's parallel edges kept once (the first of each pair)
//   from_csr               one relation's edges from CSR arrays (indptr over sources)
//   from_named_edges       a graph from edge lists whose nodes are names (string ids), with
//                          the names of every node id kept, and the way back
//   metapath_graph         one relation per metapath (a chain of relations, as HAN reads a
//                          graph): u -> v once for every pair a walk along the chain joins
//   to_homogeneous         one node type and one relation holding every node and edge, with
//                          each one's type and id in g; to_heterogeneous the way back
#pragma once

#include "autograd/random.h"
#include "graph/hetero_graph.h"

#include <array>
#include <map>
#include <string>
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

// (num_nodes of r's destination type): edges of r into each node; (of its source type): out of each.
std::vector<int> in_degrees(const HeteroGraph& g, int r);
std::vector<int> out_degrees(const HeteroGraph& g, int r);

HeteroGraph to_simple(const HeteroGraph& g);

// Edges of relation r from CSR arrays over its sources: indptr (num_sources + 1, from 0, not
// decreasing), indices (indptr.back()) the destinations; every id checked against the counts.
EdgeList from_csr(int r, const std::vector<int>& indptr, const std::vector<int>& indices, int num_destinations);

struct NamedEdges {
    std::string src_type, relation, dst_type;
    std::vector<std::string> src, dst;  // (E) each: node names
};
struct NamedGraph {
    HeteroGraph graph;
    std::map<std::string, std::vector<std::string>> names;  // node type -> the name of each id
    // The id of a node by its type and name; std::invalid_argument naming both when unknown.
    int id(const std::string& type, const std::string& name) const;
    std::map<std::string, std::map<std::string, int>> index;  // node type -> name -> id
};
// Node ids in the order names are first met (sources before destinations, edge by edge); a
// node type appears when a relation names it. Types listed in `isolated` are added even
// without edges (with their names, if given there).
NamedGraph from_named_edges(const std::vector<NamedEdges>& relations,
                            const std::map<std::string, std::vector<std::string>>& isolated = {});

// A metapath: a name and the relations a walk follows, by name, in order (e.g. "PAP":
// {"written_by", "writes"}); each relation is the one of that name that starts where the
// previous one ended (the first: the one of that name, which must then be unique).
struct Metapath {
    std::string name;
    std::vector<std::string> relations;
};
// A graph with g's node types and node counts and one relation per metapath, (first source
// type, name, last destination type), holding u -> v once for every pair a walk from u along
// the metapath's relations reaches (u itself when a walk returns to it: HAN counts a node among
// its metapath neighbours). Edges ordered by destination, then source. std::invalid_argument
// names an unknown relation, a chain that does not join, an empty path, a repeated name.
HeteroGraph metapath_graph(const HeteroGraph& g, const std::vector<Metapath>& paths);

// g as one node type "node" and one relation (node, edge, node), for a homogeneous model:
// type t's nodes are ids [type_offset[t], type_offset[t+1]) in type order, node n of type t
// is type_offset[t] + n; the edges are relation 0's in the order given, then relation 1's, ...
struct Homogeneous {
    HeteroGraph graph;
    std::vector<int> type_offset;         // (node types + 1)
    std::vector<int> node_type, node_id;  // per node: its type in g and its id there
    std::vector<int> edge_type, edge_id;  // per edge (the order given): its relation in g and
                                          // its position in that relation's given order
};
Homogeneous to_homogeneous(const HeteroGraph& g);
// The way back: a graph of `schema` from a one-relation graph whose node n has type
// node_type[n] and edge i relation edge_type[i]; type t's nodes get ids in the order they
// come in `homogeneous`, each relation's edges the order given. std::invalid_argument names an
// edge whose ends are not of its relation's types, a type or relation id outside the schema,
// and labels of the wrong count. to_heterogeneous(h.graph, g.schema_ptr(), h.node_type,
// h.edge_type) of h = to_homogeneous(g) is g again.
HeteroGraph to_heterogeneous(const HeteroGraph& homogeneous, std::shared_ptr<const Schema> schema,
                             const std::vector<int>& node_type, const std::vector<int>& edge_type);

}  // namespace hn::graph
