// graph/hetero_graph.h — a heterogeneous graph: node counts per type and,
// per edge type, the edges with the indexes message passing needs.
//
// Legend: r = edge type (relation), E_r = its edge count, N_t = node count of
// type t. Node ids are per type, 0..N_t-1.
//
// Each relation stores its edges sorted by destination (stable, so among one
// destination the input order is kept): that is the internal edge id e.
// input_order[e] is the position the edge had in the list it was built from,
// position[i] the internal id of the i-th edge given. Per-edge tensors at the
// message-passing API are in the order the edges were given (see
// message_passing.h); edges given already sorted by destination
// (sort_by_destination) make the two orders equal and cost no permutation. Built once:
//   CSR by destination:  in_ptr (N_dst+1): edges into j are [in_ptr[j], in_ptr[j+1])
//   CSR by source:       out_ptr (N_src+1), out_eid (E_r): edges out of u are
//                        out_eid[out_ptr[u] .. out_ptr[u+1]) (for backward passes);
//                        out_dst (E_r) holds their destinations in the same order,
//                        so a source-ordered walk reads one array, not two in a chain
// Empty relations and nodes without incoming edges are ordinary cases.
// Construction validates every edge: an id outside its type's node count
// throws std::invalid_argument naming the relation, the edge and the bound.
//
// A block (HeteroGraph::block) is the bipartite graph one layer of a sampled
// mini-batch computes on: per type N_t source nodes, of which the first D_t
// are its destination nodes (D_t <= N_t), and edges from sources into
// destinations only. Message passing reads source-side tensors of N_t rows and
// writes destination-side tensors of D_t rows (num_dst_nodes), so a layer
// computes just the rows the next layer needs. A whole graph is the block
// with D_t = N_t for every type; operations that need a whole graph
// (batching, saving, the transforms) refuse a block.
#pragma once

#include "graph/schema.h"

#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace hn::graph {

// Edges of one relation as given by a user: parallel lists of node ids.
struct EdgeList {
    int edge_type = -1;
    std::vector<int> src, dst;  // (E) each
};

// Reorders el's edges by destination (stable: among one destination the order
// is kept), the graph's internal order, so per-edge tensors need no permutation.
void sort_by_destination(EdgeList& el);

struct Relation {
    int src_type = -1, dst_type = -1;
    std::vector<int> src, dst;       // (E_r), sorted by dst
    std::vector<int> input_order;    // (E_r): position of edge e in the list it was built from
    std::vector<int> position;       // (E_r): internal id of the i-th edge given (input_order's inverse)
    bool given_sorted = true;        // input_order is the identity: the given order is the internal one
    std::vector<int> in_ptr;         // (D_dst + 1): the destination type's destination nodes
    std::vector<int> out_ptr;        // (N_src + 1)
    std::vector<int> out_eid;        // (E_r)
    std::vector<int> out_dst;        // (E_r): dst[out_eid[p]]
    int num_edges() const { return static_cast<int>(src.size()); }
    int in_degree(int j) const { return in_ptr[static_cast<size_t>(j) + 1] - in_ptr[static_cast<size_t>(j)]; }
};

// All edges into one node type t, over every relation into it (the
// schema's edge_types_into(t), in that order): entries [ptr[j], ptr[j+1])
// are the edges into node j, grouped by relation. Lets a kernel that sums
// over relations walk one list per destination, whatever the relation count.
struct DstIndex {
    std::vector<int> ptr;   // (D_t + 1)
    std::vector<int> slot;  // (E_t): position of the edge's relation in edge_types_into(t)
    std::vector<int> eid;   // (E_t): the edge's id within its relation
    std::vector<int> src;   // (E_t): its source node
};

// The source nodes relation r uses (those with at least one edge of r), for the
// ops that take a source-side tensor with one row per used source instead of one
// per node of the source type (gat_attention, u_mul_e_sum): on a sampled block a
// type's sources serve several relations, each using a part of them, so a layer
// can transform per relation only the rows that relation reads.
struct UsedSources {
    std::vector<int> ids;      // (U_r) ascending: the used source nodes
    std::vector<int> local;    // (E_r) internal edge order: the position of src[e] in ids
    std::vector<int> out_ptr;  // (U_r + 1): the CSR by source over ids (with the relation's out_eid, out_dst)
    int size() const { return static_cast<int>(ids.size()); }
};

// A HeteroGraph is a cheap handle: its indexes live in one immutable block
// shared by every copy, so copying a graph (as an op does to keep it for its
// backward) costs two reference counts, not the edges. A default-constructed
// or moved-from graph is empty: every accessor refuses it with a clear error.
class HeteroGraph {
public:
    HeteroGraph() = default;
    // num_nodes: one count per node type of the schema. Relations not listed are empty.
    HeteroGraph(std::shared_ptr<const Schema> schema, std::vector<int> num_nodes, std::vector<EdgeList> edges);
    // A block: per type num_src nodes, the first num_dst of them destinations; every
    // edge's destination must be one of them.
    static HeteroGraph block(std::shared_ptr<const Schema> schema, std::vector<int> num_src, std::vector<int> num_dst,
                             std::vector<EdgeList> edges);

    bool empty() const { return d_ == nullptr; }
    // Throws std::invalid_argument naming `who` when the graph is empty.
    void require_built(const char* who) const;
    const Schema& schema() const { return *data().schema; }
    const std::shared_ptr<const Schema>& schema_ptr() const { return data().schema; }
    int num_nodes(int type) const { return data().num_nodes.at(static_cast<size_t>(type)); }
    const std::vector<int>& num_nodes() const { return data().num_nodes; }
    // Destination nodes of type t (rows of destination-side tensors): num_nodes(t) but in a block.
    int num_dst_nodes(int type) const { return data().num_dst.at(static_cast<size_t>(type)); }
    const std::vector<int>& num_dst_nodes() const { return data().num_dst; }
    bool is_block() const { return data().is_block; }
    const Relation& relation(int r) const { return data().relations.at(static_cast<size_t>(r)); }
    int num_edges(int r) const { return relation(r).num_edges(); }
    long long total_edges() const;
    const DstIndex& into(int type) const { return data().into.at(static_cast<size_t>(type)); }
    // Relation r's used sources: built on the first call (O(N_src + E_r), thread-safe), then
    // kept with the graph's indexes. When every source is used, ids is 0..N_src-1 and local == src.
    const UsedSources& used_sources(int r) const;

    // Batching: graphs[i]'s node n of type t becomes node node_offset(i, t) + n.
    // Only set on a graph made by batch(); a plain graph is one graph of itself.
    int num_graphs() const { return static_cast<int>(data().offsets.size()) - 1; }
    int node_offset(int graph, int type) const {
        return data().offsets.at(static_cast<size_t>(graph)).at(static_cast<size_t>(type));
    }

private:
    friend HeteroGraph batch(const std::vector<const HeteroGraph*>& graphs);
    HeteroGraph(std::shared_ptr<const Schema> schema, std::vector<int> num_nodes, std::vector<int> num_dst,
                std::vector<EdgeList> edges);
    struct Data {
        std::shared_ptr<const Schema> schema;
        std::vector<int> num_nodes;              // (num node types): source-side rows
        std::vector<int> num_dst;                // (num node types): destination-side rows (= num_nodes but in a block)
        bool is_block = false;
        std::vector<Relation> relations;         // (num edge types)
        std::vector<DstIndex> into;              // (num node types)
        std::vector<std::vector<int>> offsets;   // (num_graphs + 1) x (num node types)
        // built on demand (used_sources), the one part that changes after construction
        mutable std::mutex used_mutex;
        mutable std::vector<std::unique_ptr<const UsedSources>> used;  // (num edge types) or empty
    };
    const Data& data() const {
        if (!d_) require_built("HeteroGraph");
        return *d_;
    }
    std::shared_ptr<Data> d_;  // null: empty; never changed once built (but for the used-sources cache)
};

// Throws std::invalid_argument naming `who` unless g is a built, whole graph (not a block).
void require_graph(const HeteroGraph& g, const char* who);

// Relation r's edges in the order they were given (EdgeList's order), e.g. to build a new graph.
EdgeList given_edges(const HeteroGraph& g, int r);

// Throws std::invalid_argument "who: the graph's schema (...) is not the one the layer was
// built for (...)" unless g's schema is `built_for` (one pointer compare) or equal to it by names.
void require_schema(const HeteroGraph& g, const std::shared_ptr<const Schema>& built_for, const std::string& who);

// One graph holding all of `graphs` (same schema): node ids shifted per type,
// edges re-indexed; per relation, graph i's edges follow graph i-1's, each
// graph's in the order it was given. Empty input is an error.
HeteroGraph batch(const std::vector<const HeteroGraph*>& graphs);

}  // namespace hn::graph
