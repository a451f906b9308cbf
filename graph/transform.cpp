#include "graph/transform.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <unordered_set>

namespace hn::graph {
namespace {
// The edges of every relation in their given order, as lists to build a new graph from.
std::vector<EdgeList> all_given_edges(const HeteroGraph& g) {
    std::vector<EdgeList> out;
    for (int r = 0; r < g.schema().num_edge_types(); ++r) out.push_back(given_edges(g, r));
    return out;
}
}  // namespace

HeteroGraph add_reverse_relations(const HeteroGraph& g) {
    require_graph(g, "add_reverse_relations");
    const Schema& s = g.schema();
    auto ns = std::make_shared<Schema>();
    for (int t = 0; t < s.num_node_types(); ++t) ns->add_node_type(s.node_type_name(t));
    const int R = s.num_edge_types();
    for (int r = 0; r < R; ++r)
        ns->add_edge_type(s.node_type_name(s.edge_type(r).src), s.edge_type(r).name, s.node_type_name(s.edge_type(r).dst));
    std::vector<EdgeList> edges = all_given_edges(g);
    for (int r = 0; r < R; ++r) {
        const EdgeType& et = s.edge_type(r);
        const int rev = ns->add_edge_type(s.node_type_name(et.dst), kReversePrefix + et.name, s.node_type_name(et.src));
        edges.push_back(EdgeList{rev, edges[size_t(r)].dst, edges[size_t(r)].src});
    }
    return HeteroGraph(ns, g.num_nodes(), std::move(edges));
}

HeteroGraph add_self_loops(const HeteroGraph& g) {
    require_graph(g, "add_self_loops");
    std::vector<EdgeList> edges = all_given_edges(g);
    for (int r = 0; r < g.schema().num_edge_types(); ++r) {
        const Relation& rel = g.relation(r);
        if (rel.src_type != rel.dst_type) continue;
        for (int j = 0; j < g.num_nodes(rel.dst_type); ++j) {
            bool has = false;
            for (int e = rel.in_ptr[size_t(j)]; e < rel.in_ptr[size_t(j) + 1] && !has; ++e) has = rel.src[size_t(e)] == j;
            if (!has) {
                edges[size_t(r)].src.push_back(j);
                edges[size_t(r)].dst.push_back(j);
            }
        }
    }
    return HeteroGraph(g.schema_ptr(), g.num_nodes(), std::move(edges));
}

EdgePairs negative_edges(const HeteroGraph& g, int r, int count, Rng& rng, bool exclude_edges) {
    require_graph(g, "negative_edges");
    g.schema().check_edge_type("negative_edges", r);
    if (count < 0) throw std::invalid_argument("negative_edges: negative count " + std::to_string(count));
    const Relation& rel = g.relation(r);
    const int ns = g.num_nodes(rel.src_type), nd = g.num_nodes(rel.dst_type);
    if (count > 0 && (ns == 0 || nd == 0))
        throw std::invalid_argument("negative_edges: " + g.schema().edge_type_str(r) + " has an empty end type");
    auto is_edge = [&](int u, int j) {
        for (int e = rel.in_ptr[size_t(j)]; e < rel.in_ptr[size_t(j) + 1]; ++e)
            if (rel.src[size_t(e)] == u) return true;
        return false;
    };
    EdgePairs out;
    for (int k = 0; k < count; ++k) {
        int u = 0, j = 0, tries = 0;
        do {
            if (++tries > 100)
                throw std::runtime_error("negative_edges: 100 draws in a row were edges of " + g.schema().edge_type_str(r) +
                                         " (is it nearly complete?)");
            u = static_cast<int>(rng.below(uint64_t(ns)));
            j = static_cast<int>(rng.below(uint64_t(nd)));
        } while (exclude_edges && is_edge(u, j));
        out.src.push_back(u);
        out.dst.push_back(j);
    }
    return out;
}

Split split_ids(int n, double train, double validation, Rng& rng) {
    if (n < 0) throw std::invalid_argument("split_ids: negative count " + std::to_string(n));
    if (!(train >= 0 && validation >= 0 && train + validation <= 1.0 + 1e-12))
        throw std::invalid_argument("split_ids: fractions " + std::to_string(train) + " and " + std::to_string(validation) +
                                    " must be in [0, 1] and sum to at most 1");
    std::vector<int> ids(static_cast<size_t>(n));
    for (int i = 0; i < n; ++i) ids[size_t(i)] = i;
    for (size_t i = ids.size(); i > 1; --i) std::swap(ids[i - 1], ids[size_t(rng.below(i))]);
    const size_t n_tr = static_cast<size_t>(std::floor(train * n)), n_va = static_cast<size_t>(std::floor(validation * n));
    Split s;
    s.train.assign(ids.begin(), ids.begin() + long(n_tr));
    s.validation.assign(ids.begin() + long(n_tr), ids.begin() + long(n_tr + n_va));
    s.test.assign(ids.begin() + long(n_tr + n_va), ids.end());
    return s;
}

std::vector<EdgeList> with_reverses(const HeteroGraph& g, const std::vector<EdgeList>& edges) {
    const Schema& s = g.schema();
    std::vector<EdgeList> out = edges;
    for (const EdgeList& el : edges) {
        s.check_edge_type("with_reverses", el.edge_type);
        const EdgeType& et = s.edge_type(el.edge_type);
        const std::string prefix = kReversePrefix;
        const bool is_rev = et.name.rfind(prefix, 0) == 0;
        const std::string twin = is_rev ? et.name.substr(prefix.size()) : prefix + et.name;
        int r = -1;
        for (int k = 0; k < s.num_edge_types(); ++k)
            if (s.edge_type(k).src == et.dst && s.edge_type(k).dst == et.src && s.edge_type(k).name == twin) r = k;
        if (r >= 0) out.push_back({r, el.dst, el.src});
    }
    return out;
}

}  // namespace hn::graph

namespace hn::graph {

std::vector<int> in_degrees(const HeteroGraph& g, int r) {
    require_graph(g, "in_degrees");
    g.schema().check_edge_type("in_degrees", r);
    const Relation& rel = g.relation(r);
    std::vector<int> d(size_t(g.num_nodes(rel.dst_type)), 0);
    for (int j : rel.dst) ++d[size_t(j)];
    return d;
}

std::vector<int> out_degrees(const HeteroGraph& g, int r) {
    require_graph(g, "out_degrees");
    g.schema().check_edge_type("out_degrees", r);
    const Relation& rel = g.relation(r);
    std::vector<int> d(size_t(g.num_nodes(rel.src_type)), 0);
    for (int u : rel.src) ++d[size_t(u)];
    return d;
}

HeteroGraph to_simple(const HeteroGraph& g) {
    require_graph(g, "to_simple");
    std::vector<EdgeList> out;
    for (int r = 0; r < g.schema().num_edge_types(); ++r) {
        const EdgeList given = given_edges(g, r);
        EdgeList kept;
        kept.edge_type = r;
        std::unordered_set<uint64_t> seen;
        for (size_t e = 0; e < given.src.size(); ++e) {
            const uint64_t key = (uint64_t(uint32_t(given.src[e])) << 32) | uint32_t(given.dst[e]);
            if (!seen.insert(key).second) continue;
            kept.src.push_back(given.src[e]);
            kept.dst.push_back(given.dst[e]);
        }
        out.push_back(std::move(kept));
    }
    return HeteroGraph(g.schema_ptr(), g.num_nodes(), std::move(out));
}

EdgeList from_csr(int r, const std::vector<int>& indptr, const std::vector<int>& indices, int num_destinations) {
    auto bad = [](const std::string& what) { throw std::invalid_argument("from_csr: " + what); };
    if (indptr.empty() || indptr[0] != 0) bad("indptr must start at 0 (it has " + std::to_string(indptr.size()) + " entries)");
    if (num_destinations < 0) bad("a negative number of destinations");
    for (size_t u = 0; u + 1 < indptr.size(); ++u)
        if (indptr[u + 1] < indptr[u])
            bad("indptr decreases at source " + std::to_string(u) + " (" + std::to_string(indptr[u]) + " then " +
                std::to_string(indptr[u + 1]) + ")");
    if (size_t(indptr.back()) != indices.size())
        bad("indptr ends at " + std::to_string(indptr.back()) + " but there are " + std::to_string(indices.size()) + " indices");
    EdgeList el;
    el.edge_type = r;
    for (size_t u = 0; u + 1 < indptr.size(); ++u)
        for (int p = indptr[u]; p < indptr[u + 1]; ++p) {
            const int j = indices[size_t(p)];
            if (j < 0 || j >= num_destinations)
                bad("index " + std::to_string(p) + " is " + std::to_string(j) + ", outside [0, " +
                    std::to_string(num_destinations) + ")");
            el.src.push_back(int(u));
            el.dst.push_back(j);
        }
    return el;
}

int NamedGraph::id(const std::string& type, const std::string& name) const {
    const auto t = index.find(type);
    if (t == index.end()) throw std::invalid_argument("NamedGraph: no node type '" + type + "'");
    const auto n = t->second.find(name);
    if (n == t->second.end()) throw std::invalid_argument("NamedGraph: no node '" + name + "' of type '" + type + "'");
    return n->second;
}

NamedGraph from_named_edges(const std::vector<NamedEdges>& relations,
                            const std::map<std::string, std::vector<std::string>>& isolated) {
    NamedGraph out;
    auto schema = std::make_shared<Schema>();
    std::vector<std::string> type_order;
    auto type_of = [&](const std::string& t) {
        if (schema->find_node_type(t) < 0) {
            schema->add_node_type(t);
            type_order.push_back(t);
            out.names[t];
            out.index[t];
        }
        return t;
    };
    auto id_of = [&](const std::string& t, const std::string& name) {
        auto& idx = out.index[t];
        const auto it = idx.find(name);
        if (it != idx.end()) return it->second;
        const int id = int(out.names[t].size());
        idx.emplace(name, id);
        out.names[t].push_back(name);
        return id;
    };
    for (const auto& [t, names] : isolated) {
        type_of(t);
        for (const std::string& n : names) id_of(t, n);
    }
    std::vector<EdgeList> edges;
    for (const NamedEdges& ne : relations) {
        if (ne.src.size() != ne.dst.size())
            throw std::invalid_argument("from_named_edges: (" + ne.src_type + ", " + ne.relation + ", " + ne.dst_type + ") has " +
                                        std::to_string(ne.src.size()) + " sources and " + std::to_string(ne.dst.size()) +
                                        " destinations");
        type_of(ne.src_type);
        type_of(ne.dst_type);
        EdgeList el;
        el.edge_type = schema->add_edge_type(ne.src_type, ne.relation, ne.dst_type);  // refuses a repeat
        for (size_t e = 0; e < ne.src.size(); ++e) {
            el.src.push_back(id_of(ne.src_type, ne.src[e]));
            el.dst.push_back(id_of(ne.dst_type, ne.dst[e]));
        }
        edges.push_back(std::move(el));
    }
    std::vector<int> counts;
    for (const std::string& t : type_order) counts.push_back(int(out.names[t].size()));
    out.graph = HeteroGraph(schema, std::move(counts), std::move(edges));
    return out;
}

HeteroGraph metapath_graph(const HeteroGraph& g, const std::vector<Metapath>& paths) {
    require_graph(g, "metapath_graph");
    const Schema& sc = g.schema();
    auto bad = [](const std::string& what) { throw std::invalid_argument("metapath_graph: " + what); };
    if (paths.empty()) bad("no metapath given");
    auto schema = std::make_shared<Schema>();
    for (int t = 0; t < sc.num_node_types(); ++t) schema->add_node_type(sc.node_type_name(t));
    std::vector<std::vector<int>> chains;  // per metapath: its relation ids
    for (const Metapath& mp : paths) {
        if (mp.relations.empty()) bad("metapath '" + mp.name + "' has no relations");
        for (size_t k = 0; k < chains.size(); ++k)
            if (paths[k].name == mp.name) bad("two metapaths are named '" + mp.name + "'");
        std::vector<int> chain;
        int at = -1;  // the node type the walk is at (-1: anywhere, before the first relation)
        for (const std::string& rel : mp.relations) {
            std::vector<int> match;
            for (int r = 0; r < sc.num_edge_types(); ++r)
                if (sc.edge_type(r).name == rel && (at < 0 || sc.edge_type(r).src == at)) match.push_back(r);
            const std::string where = "metapath '" + mp.name + "': relation '" + rel + "'";
            if (match.empty()) {
                bool named = false;
                for (int r = 0; r < sc.num_edge_types(); ++r) named = named || sc.edge_type(r).name == rel;
                if (!named) bad(where + " is not in the schema (" + sc.str() + ")");
                bad(where + " does not start at " + sc.node_type_name(at) + ", where the walk is after '" +
                    sc.edge_type(chain.back()).name + "'");
            }
            if (match.size() > 1)
                bad(where + " names " + std::to_string(match.size()) + " edge types (" + sc.edge_type_str(match[0]) + ", " +
                    sc.edge_type_str(match[1]) + (match.size() > 2 ? ", ..." : "") + "); start the path where only one begins");
            chain.push_back(match[0]);
            at = sc.edge_type(match[0]).dst;
        }
        schema->add_edge_type(sc.node_type_name(sc.edge_type(chain.front()).src), mp.name,
                              sc.node_type_name(sc.edge_type(chain.back()).dst));
        chains.push_back(std::move(chain));
    }
    std::vector<EdgeList> edges;
    for (size_t m = 0; m < chains.size(); ++m) {
        const std::vector<int>& chain = chains[m];
        EdgeList el;
        el.edge_type = int(m);
        const int start = sc.edge_type(chain.front()).src;
        // per type a stamp per node: reached at step (u, k) when stamp == the step's number
        std::vector<std::vector<long>> stamp(size_t(sc.num_node_types()));
        for (int t = 0; t < sc.num_node_types(); ++t) stamp[size_t(t)].assign(size_t(g.num_nodes(t)), -1);
        long step = 0;
        std::vector<int> frontier, next;
        for (int u = 0; u < g.num_nodes(start); ++u) {
            frontier.assign(1, u);
            for (int r : chain) {
                const Relation& rel = g.relation(r);
                std::vector<long>& seen = stamp[size_t(rel.dst_type)];
                ++step;
                next.clear();
                for (int x : frontier)
                    for (int p = rel.out_ptr[size_t(x)]; p < rel.out_ptr[size_t(x) + 1]; ++p) {
                        const int v = rel.out_dst[size_t(p)];
                        if (seen[size_t(v)] != step) seen[size_t(v)] = step, next.push_back(v);
                    }
                frontier.swap(next);
                if (frontier.empty()) break;
            }
            std::sort(frontier.begin(), frontier.end());
            for (int v : frontier) el.src.push_back(u), el.dst.push_back(v);
        }
        sort_by_destination(el);  // stable: by destination, then source
        edges.push_back(std::move(el));
    }
    return HeteroGraph(schema, g.num_nodes(), std::move(edges));
}

Homogeneous to_homogeneous(const HeteroGraph& g) {
    require_graph(g, "to_homogeneous");
    const Schema& sc = g.schema();
    Homogeneous h;
    h.type_offset.assign(size_t(sc.num_node_types()) + 1, 0);
    for (int t = 0; t < sc.num_node_types(); ++t) {
        h.type_offset[size_t(t) + 1] = h.type_offset[size_t(t)] + g.num_nodes(t);
        for (int n = 0; n < g.num_nodes(t); ++n) h.node_type.push_back(t), h.node_id.push_back(n);
    }
    EdgeList all{0, {}, {}};
    for (int r = 0; r < sc.num_edge_types(); ++r) {
        const EdgeList el = given_edges(g, r);
        const int so = h.type_offset[size_t(sc.edge_type(r).src)], d0 = h.type_offset[size_t(sc.edge_type(r).dst)];
        for (size_t e = 0; e < el.src.size(); ++e) {
            all.src.push_back(so + el.src[e]);
            all.dst.push_back(d0 + el.dst[e]);
            h.edge_type.push_back(r);
            h.edge_id.push_back(int(e));
        }
    }
    auto schema = std::make_shared<Schema>();
    schema->add_node_type("node");
    schema->add_edge_type("node", "edge", "node");
    h.graph = HeteroGraph(schema, {h.type_offset.back()}, {std::move(all)});
    return h;
}

HeteroGraph to_heterogeneous(const HeteroGraph& homogeneous, std::shared_ptr<const Schema> schema,
                             const std::vector<int>& node_type, const std::vector<int>& edge_type) {
    require_graph(homogeneous, "to_heterogeneous");
    auto bad = [](const std::string& what) { throw std::invalid_argument("to_heterogeneous: " + what); };
    if (!schema) bad("no schema");
    const Schema& hs = homogeneous.schema();
    if (hs.num_node_types() != 1 || hs.num_edge_types() != 1)
        bad("the graph has " + std::to_string(hs.num_node_types()) + " node types and " + std::to_string(hs.num_edge_types()) +
            " relations; a homogeneous graph has one of each (" + hs.str() + ")");
    const int N = homogeneous.num_nodes(0);
    const EdgeList el = given_edges(homogeneous, 0);
    if (int(node_type.size()) != N)
        bad(std::to_string(node_type.size()) + " node types given for " + std::to_string(N) + " nodes");
    if (edge_type.size() != el.src.size())
        bad(std::to_string(edge_type.size()) + " relations given for " + std::to_string(el.src.size()) + " edges");
    std::vector<int> counts(static_cast<size_t>(schema->num_node_types()), 0), local(static_cast<size_t>(N));
    for (int n = 0; n < N; ++n) {
        const int t = node_type[size_t(n)];
        if (t < 0 || t >= schema->num_node_types())
            bad("node " + std::to_string(n) + " has type " + std::to_string(t) + ", outside [0, " +
                std::to_string(schema->num_node_types()) + ") (" + schema->str() + ")");
        local[size_t(n)] = counts[size_t(t)]++;
    }
    std::vector<EdgeList> edges(size_t(schema->num_edge_types()));
    for (int r = 0; r < schema->num_edge_types(); ++r) edges[size_t(r)].edge_type = r;
    for (size_t e = 0; e < el.src.size(); ++e) {
        const int r = edge_type[e];
        if (r < 0 || r >= schema->num_edge_types())
            bad("edge " + std::to_string(e) + " has relation " + std::to_string(r) + ", outside [0, " +
                std::to_string(schema->num_edge_types()) + ")");
        const EdgeType& et = schema->edge_type(r);
        const int u = el.src[e], v = el.dst[e];
        if (node_type[size_t(u)] != et.src || node_type[size_t(v)] != et.dst)
            bad("edge " + std::to_string(e) + " (" + std::to_string(u) + " -> " + std::to_string(v) + ") joins a " +
                schema->node_type_name(node_type[size_t(u)]) + " to a " + schema->node_type_name(node_type[size_t(v)]) +
                ", but its relation is " + schema->edge_type_str(r));
        edges[size_t(r)].src.push_back(local[size_t(u)]);
        edges[size_t(r)].dst.push_back(local[size_t(v)]);
    }
    return HeteroGraph(std::move(schema), counts, std::move(edges));
}

}  // namespace hn::graph
