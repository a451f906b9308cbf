// graph/schema.h — names of node types and edge types, mapped to integer ids.
//
// An edge type (relation) is a triple (source node type, relation name,
// destination node type). Names are looked up once, when a model or graph is
// built; hot paths use the integer ids. The same relation name may connect
// different type pairs ("comm" for P->A and for A->P are two edge types).
// Lookups of unknown names throw std::invalid_argument listing the known ones.
// A schema is frozen once a graph or a layer is built on it (their indexes and
// parameters are shaped by it): adding a type afterwards throws.
#pragma once

#include <string>
#include <unordered_map>
#include <vector>

namespace hn::graph {

struct EdgeType {
    int src = -1;      // source node type id
    std::string name;  // relation name
    int dst = -1;      // destination node type id
    bool operator==(const EdgeType&) const = default;
};

class Schema {
public:
    int add_node_type(const std::string& name);
    int add_edge_type(const std::string& src, const std::string& relation, const std::string& dst);

    int num_node_types() const { return static_cast<int>(node_types_.size()); }
    int num_edge_types() const { return static_cast<int>(edge_types_.size()); }
    const std::string& node_type_name(int t) const { return node_types_.at(static_cast<size_t>(t)); }
    const EdgeType& edge_type(int r) const { return edge_types_.at(static_cast<size_t>(r)); }
    // "(P, p2a, A)"
    std::string edge_type_str(int r) const;
    // Throws std::invalid_argument "who: edge type id r is outside [0, N)" unless r is one of ours.
    void check_edge_type(const char* who, int r) const;

    int node_type(const std::string& name) const;  // throws when unknown
    int edge_type(const std::string& src, const std::string& relation, const std::string& dst) const;
    // The one edge type from src to dst (throws when there are none or several).
    int edge_type_between(int src, int dst) const;
    // -1 when absent (no throw).
    int find_node_type(const std::string& name) const;
    // Edge types whose destination is node type t, in id order.
    const std::vector<int>& edge_types_into(int t) const { return into_.at(static_cast<size_t>(t)); }

    // Called by what is built on the schema (HeteroGraph, layers); from then on add_* throws.
    void freeze() const { frozen_ = true; }
    bool frozen() const { return frozen_; }
    // Same node types and edge types, in the same order (ids mean the same in both).
    bool operator==(const Schema& o) const;
    // "node types P, A, S; edge types (P, p2p, P), (P, p2a, A)"
    std::string str() const;

private:
    void require_open(const std::string& what) const;
    mutable bool frozen_ = false;
    std::vector<std::string> node_types_;
    std::vector<EdgeType> edge_types_;
    // lookups by name in constant time (a schema read from a file may declare many types)
    std::unordered_map<std::string, int> node_index_;
    std::unordered_map<std::string, int> edge_index_;  // key: edge_key(src, relation, dst)
    static std::string edge_key(int src, const std::string& relation, int dst);
    std::vector<std::vector<int>> into_;
};

}  // namespace hn::graph
