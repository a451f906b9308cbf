#include "graph/schema.h"

#include <stdexcept>

namespace hn::graph {

int Schema::find_node_type(const std::string& name) const {
    const auto it = node_index_.find(name);
    return it == node_index_.end() ? -1 : it->second;
}

std::string Schema::edge_key(int src, const std::string& relation, int dst) {
    return std::to_string(src) + ' ' + std::to_string(dst) + ' ' + relation;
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
    node_index_[name] = int(node_types_.size()) - 1;
    into_.emplace_back();
    return num_node_types() - 1;
}

int Schema::node_type(const std::string& name) const {
    const int t = find_node_type(name);
    if (t >= 0) return t;
    std::string known;
    for (size_t i = 0; i < node_types_.size() && i < 20; ++i) known += (known.empty() ? "" : ", ") + node_types_[i];
    if (node_types_.size() > 20) known += ", ... (" + std::to_string(node_types_.size()) + " in all)";
    throw std::invalid_argument("schema: unknown node type '" + name + "' (known: " + (known.empty() ? "none" : known) +
                                ")");
}

int Schema::add_edge_type(const std::string& src, const std::string& relation, const std::string& dst) {
    require_open("edge type (" + src + ", " + relation + ", " + dst + ")");
    const int s = node_type(src), d = node_type(dst);
    if (relation.empty()) throw std::invalid_argument("schema: an edge type needs a relation name");
    if (edge_index_.count(edge_key(s, relation, d)))
        throw std::invalid_argument("schema: edge type (" + src + ", " + relation + ", " + dst + ") already exists");
    edge_types_.push_back({s, relation, d});
    edge_index_[edge_key(s, relation, d)] = int(edge_types_.size()) - 1;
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
    const auto it = edge_index_.find(edge_key(s, relation, d));
    if (it != edge_index_.end()) return it->second;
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
