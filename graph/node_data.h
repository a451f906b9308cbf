// graph/node_data.h — per-node-type tensors addressed by type name.
//
// Ops and layers take one tensor per node type in the schema's type order
// (std::vector<Var<T>>, index = type id). Written by position, two types with
// the same node count can be swapped without any error. NodeData names them:
//
//   graph::NodeData<float> h = {{"paper", tape.borrow(paper_x)}, {"author", tape.borrow(author_x)}};
//   auto out = gat.forward(tape, g, h);                    // checked: names and row counts
//   Var<float> papers = out.at("paper");
//
// by_type() turns it into the positional form, refusing an unknown type name
// (listing the known ones) and a tensor whose row count is not the graph's
// node count of its type; by_name() is the way back.
#pragma once

#include "autograd/tape.h"
#include "graph/hetero_graph.h"

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace hn::graph {

template <class T>
using NodeData = std::map<std::string, Var<T>>;

// One slot per node type of g's schema; types not in `data` get an empty Var.
template <class T>
std::vector<Var<T>> by_type(const HeteroGraph& g, const NodeData<T>& data, const std::string& who) {
    g.require_built(who.c_str());
    const Schema& s = g.schema();
    std::vector<Var<T>> out(static_cast<size_t>(s.num_node_types()));
    for (const auto& [name, v] : data) {
        const int t = s.find_node_type(name);
        if (t < 0) s.node_type(name);  // throws, naming the known types
        if (v.valid() && v.rows() != g.num_nodes(t))
            throw std::invalid_argument(who + ": the tensor for node type '" + name + "' has " +
                                        std::to_string(v.rows()) + " rows, the graph has " +
                                        std::to_string(g.num_nodes(t)) + " nodes of that type");
        out[static_cast<size_t>(t)] = v;
    }
    return out;
}

// The positional form back to names (empty Vars are left out).
template <class T>
NodeData<T> by_name(const Schema& s, const std::vector<Var<T>>& per_type) {
    NodeData<T> out;
    for (size_t t = 0; t < per_type.size() && t < static_cast<size_t>(s.num_node_types()); ++t)
        if (per_type[t].valid()) out[s.node_type_name(static_cast<int>(t))] = per_type[t];
    return out;
}

}  // namespace hn::graph
