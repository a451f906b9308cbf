#include "graph/schema.h"

#include <stdexcept>

namespace hn::graph {

int Schema::find_node_type(const std::string& name) const {
    for (size_t i = 0; i < node_types_.size(); ++i)
        if (node_types_[i] == name) return static_cast<int>(i);
    return -1;
}

void Schema::require_open(const std::string& what) const {
    if (frozen_)
        throw std::invalid_argument("schema: cannot add " + what +
                                    ": a graph or layer is already built on this schema (build a new schema instead)");
}

bool Schema::operator==(const Schema& o) const {
    return node_types_ == o.node_types_ && edge_types_ == o.edge_types_;
}

std::string Schema::str() const {
    std::string s = "node types ";
    for (size_t t = 0; t < node_types_.size(); ++t) s += (t ? ", " : "") + node_types_[t];
    if (node_types_.empty()) s += "none";
    s += "; edge types ";
    for (int r = 0; r < num_edge_types(); ++r) s += (r ? ", " : "") + edge_type_str(r);
    if (edge_types_.empty()) s += "none";
    return s;
}

int Schema::add_node_type(const std::string& name) {
    require_open("node type '" + name + "'");
    if (name.empty()) throw std::invalid_argument("schema: a node type needs a name");
    if (find_node_type(name) >= 0) throw std::invalid_argument("schema: node type '" + name + "' already exists");
    node_types_.push_back(name);
    into_.emplace_back();
    return num_node_types() - 1;
}

int Schema::node_type(const std::string& name) const {
    const int t = find_node_type(name);
    if (t >= 0) return t;
    std::string known;
    for (const std::string& n : node_types_) known += (known.empty() ? "" : ", ") + n;
    throw std::invalid_argument("schema: unknown node type '" + name + "' (known: " + (known.empty() ? "none" : known) +
                                ")");
}

int Schema::add_edge_type(const std::string& src, const std::string& relation, const std::string& dst) {
    require_open("edge type (" + src + ", " + relation + ", " + dst + ")");
    const int s = node_type(src), d = node_type(dst);
    if (relation.empty()) throw std::invalid_argument("schema: an edge type needs a relation name");
    for (const EdgeType& e : edge_types_)
        if (e.src == s && e.dst == d && e.name == relation)
            throw std::invalid_argument("schema: edge type (" + src + ", " + relation + ", " + dst + ") already exists");
    edge_types_.push_back({s, relation, d});
    const int r = num_edge_types() - 1;
    into_[static_cast<size_t>(d)].push_back(r);
    return r;
}

void Schema::check_edge_type(const char* who, int r) const {
    if (r < 0 || r >= num_edge_types())
        throw std::invalid_argument(std::string(who) + ": edge type id " + std::to_string(r) + " is outside [0, " +
                                    std::to_string(num_edge_types()) + ")");
}

std::string Schema::edge_type_str(int r) const {
    const EdgeType& e = edge_type(r);
    return "(" + node_type_name(e.src) + ", " + e.name + ", " + node_type_name(e.dst) + ")";
}

int Schema::edge_type(const std::string& src, const std::string& relation, const std::string& dst) const {
    const int s = node_type(src), d = node_type(dst);
    for (int r = 0; r < num_edge_types(); ++r)
        if (edge_types_[static_cast<size_t>(r)].src == s && edge_types_[static_cast<size_t>(r)].dst == d &&
            edge_types_[static_cast<size_t>(r)].name == relation)
            return r;
    throw std::invalid_argument("schema: unknown edge type (" + src + ", " + relation + ", " + dst + ")");
}

int Schema::edge_type_between(int src, int dst) const {
    int found = -1;
    for (int r = 0; r < num_edge_types(); ++r) {
        const EdgeType& e = edge_types_[static_cast<size_t>(r)];
        if (e.src != src || e.dst != dst) continue;
        if (found >= 0)
            throw std::invalid_argument("schema: several edge types go from " + node_type_name(src) + " to " +
                                        node_type_name(dst) + "; name the relation");
        found = r;
    }
    if (found < 0)
        throw std::invalid_argument("schema: no edge type goes from " + node_type_name(src) + " to " +
                                    node_type_name(dst));
    return found;
}

}  // namespace hn::graph
