#include "graph/hetero_graph.h"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace hn::graph {
namespace {

// Fills r's dst-sorted edge arrays and both CSR indexes from unsorted lists.
void index_relation(Relation& r, const std::vector<int>& src, const std::vector<int>& dst, int n_src, int n_dst) {
    const size_t E = src.size();
    r.in_ptr.assign(static_cast<size_t>(n_dst) + 1, 0);
    for (int j : dst) ++r.in_ptr[static_cast<size_t>(j) + 1];
    for (size_t j = 0; j < static_cast<size_t>(n_dst); ++j) r.in_ptr[j + 1] += r.in_ptr[j];
    r.src.resize(E);
    r.dst.resize(E);
    r.input_order.resize(E);
    std::vector<int> fill(r.in_ptr.begin(), r.in_ptr.end() - 1);
    for (size_t e = 0; e < E; ++e) {  // counting sort: stable
        const int pos = fill[static_cast<size_t>(dst[e])]++;
        r.src[static_cast<size_t>(pos)] = src[e];
        r.dst[static_cast<size_t>(pos)] = dst[e];
        r.input_order[static_cast<size_t>(pos)] = static_cast<int>(e);
    }
    r.position.resize(E);
    r.given_sorted = true;
    for (size_t e = 0; e < E; ++e) {
        r.position[static_cast<size_t>(r.input_order[e])] = static_cast<int>(e);
        if (r.input_order[e] != static_cast<int>(e)) r.given_sorted = false;
    }
    r.out_ptr.assign(static_cast<size_t>(n_src) + 1, 0);
    for (int u : r.src) ++r.out_ptr[static_cast<size_t>(u) + 1];
    for (size_t u = 0; u < static_cast<size_t>(n_src); ++u) r.out_ptr[u + 1] += r.out_ptr[u];
    r.out_eid.resize(E);
    std::vector<int> ofill(r.out_ptr.begin(), r.out_ptr.end() - 1);
    for (size_t e = 0; e < E; ++e) r.out_eid[static_cast<size_t>(ofill[static_cast<size_t>(r.src[e])]++)] = static_cast<int>(e);
    r.out_dst.resize(E);
    for (size_t p = 0; p < E; ++p) r.out_dst[p] = r.dst[static_cast<size_t>(r.out_eid[p])];
}

}  // namespace

void sort_by_destination(EdgeList& el) {
    if (el.src.size() != el.dst.size())
        throw std::invalid_argument("sort_by_destination: " + std::to_string(el.src.size()) + " sources but " +
                                    std::to_string(el.dst.size()) + " destinations");
    int n = 0;
    for (int j : el.dst) {
        if (j < 0) throw std::invalid_argument("sort_by_destination: negative destination " + std::to_string(j));
        n = std::max(n, j + 1);
    }
    std::vector<int> ptr(static_cast<size_t>(n) + 1, 0);
    for (int j : el.dst) ++ptr[static_cast<size_t>(j) + 1];
    for (size_t j = 0; j < static_cast<size_t>(n); ++j) ptr[j + 1] += ptr[j];
    std::vector<int> src(el.src.size()), dst(el.dst.size());
    for (size_t e = 0; e < el.src.size(); ++e) {  // counting sort: stable
        const size_t pos = static_cast<size_t>(ptr[static_cast<size_t>(el.dst[e])]++);
        src[pos] = el.src[e];
        dst[pos] = el.dst[e];
    }
    el.src = std::move(src);
    el.dst = std::move(dst);
}

void HeteroGraph::require_built(const char* who) const {
    if (!d_)
        throw std::invalid_argument(std::string(who) +
                                    ": the graph is empty (default-constructed or moved-from); build it from a "
                                    "schema, node counts and edge lists");
}

HeteroGraph::HeteroGraph(std::shared_ptr<const Schema> schema, std::vector<int> num_nodes, std::vector<EdgeList> edges)
    : HeteroGraph(std::move(schema), num_nodes, num_nodes, std::move(edges)) {}

HeteroGraph HeteroGraph::block(std::shared_ptr<const Schema> schema, std::vector<int> num_src, std::vector<int> num_dst,
                               std::vector<EdgeList> edges) {
    HeteroGraph g(std::move(schema), std::move(num_src), std::move(num_dst), std::move(edges));
    g.d_->is_block = true;
    return g;
}

HeteroGraph::HeteroGraph(std::shared_ptr<const Schema> schema, std::vector<int> num_nodes, std::vector<int> num_dst,
                         std::vector<EdgeList> edges)
    : d_(std::make_shared<Data>()) {
    Data& d = *d_;
    d.schema = std::move(schema);
    d.num_nodes = std::move(num_nodes);
    d.num_dst = std::move(num_dst);
    if (!d.schema) throw std::invalid_argument("graph: no schema");
    const Schema& s = *d.schema;
    s.freeze();  // the indexes below are shaped by it
    if (static_cast<int>(d.num_nodes.size()) != s.num_node_types())
        throw std::invalid_argument("graph: got " + std::to_string(d.num_nodes.size()) + " node counts for " +
                                    std::to_string(s.num_node_types()) + " node types");
    if (d.num_dst.size() != d.num_nodes.size())
        throw std::invalid_argument("block: got " + std::to_string(d.num_dst.size()) + " destination counts for " +
                                    std::to_string(s.num_node_types()) + " node types");
    for (int t = 0; t < s.num_node_types(); ++t) {
        if (d.num_nodes[static_cast<size_t>(t)] < 0)
            throw std::invalid_argument("graph: negative node count for type " + s.node_type_name(t));
        if (d.num_dst[static_cast<size_t>(t)] < 0 || d.num_dst[static_cast<size_t>(t)] > d.num_nodes[static_cast<size_t>(t)])
            throw std::invalid_argument("block: type " + s.node_type_name(t) + " has " +
                                        std::to_string(d.num_dst[static_cast<size_t>(t)]) +
                                        " destination nodes; allowed: 0 to its " +
                                        std::to_string(d.num_nodes[static_cast<size_t>(t)]) +
                                        " source nodes (the destinations are a prefix of the sources)");
    }
    std::vector<const EdgeList*> given(static_cast<size_t>(s.num_edge_types()), nullptr);
    for (const EdgeList& el : edges) {
        if (el.edge_type < 0 || el.edge_type >= s.num_edge_types())
            throw std::invalid_argument("graph: unknown edge type id " + std::to_string(el.edge_type) + " (the schema has " +
                                        std::to_string(s.num_edge_types()) + ")");
        if (given[static_cast<size_t>(el.edge_type)])
            throw std::invalid_argument("graph: edges of " + s.edge_type_str(el.edge_type) + " given twice");
        if (el.src.size() != el.dst.size())
            throw std::invalid_argument("graph: " + s.edge_type_str(el.edge_type) + " has " +
                                        std::to_string(el.src.size()) + " sources but " +
                                        std::to_string(el.dst.size()) + " destinations");
        given[static_cast<size_t>(el.edge_type)] = &el;
    }
    static const EdgeList kEmpty;
    d.relations.resize(static_cast<size_t>(s.num_edge_types()));
    const char* dst_word = d.num_dst == d.num_nodes ? "destination" : "destination (of the block's)";
    for (int r = 0; r < s.num_edge_types(); ++r) {
        const EdgeType& et = s.edge_type(r);
        const EdgeList& el = given[static_cast<size_t>(r)] ? *given[static_cast<size_t>(r)] : kEmpty;
        const int ns = d.num_nodes[static_cast<size_t>(et.src)], nd = d.num_dst[static_cast<size_t>(et.dst)];
        for (size_t e = 0; e < el.src.size(); ++e) {
            auto check = [&](int id, int n, const char* end, int type) {
                if (id < 0 || id >= n)
                    throw std::invalid_argument("graph: edge " + std::to_string(e) + " of " + s.edge_type_str(r) + ": " +
                                                end + " " + std::to_string(id) + " is not a node of type " +
                                                s.node_type_name(type) + " (it has " + std::to_string(n) + ")");
            };
            check(el.src[e], ns, "source", et.src);
            check(el.dst[e], nd, dst_word, et.dst);
        }
        Relation& rel = d.relations[static_cast<size_t>(r)];
        rel.src_type = et.src;
        rel.dst_type = et.dst;
        index_relation(rel, el.src, el.dst, ns, nd);
    }
    d.into.resize(d.num_nodes.size());
    for (int t = 0; t < s.num_node_types(); ++t) {
        DstIndex& ix = d.into[static_cast<size_t>(t)];
        const std::vector<int>& rels = s.edge_types_into(t);
        const int n = d.num_dst[static_cast<size_t>(t)];
        ix.ptr.assign(static_cast<size_t>(n) + 1, 0);
        for (int j = 0; j < n; ++j) {
            int deg = 0;
            for (int r : rels) deg += d.relations[static_cast<size_t>(r)].in_degree(j);
            ix.ptr[static_cast<size_t>(j) + 1] = ix.ptr[static_cast<size_t>(j)] + deg;
        }
        ix.slot.reserve(static_cast<size_t>(ix.ptr.back()));
        for (int j = 0; j < n; ++j)
            for (size_t k = 0; k < rels.size(); ++k) {
                const Relation& rel = d.relations[static_cast<size_t>(rels[k])];
                for (int e = rel.in_ptr[static_cast<size_t>(j)]; e < rel.in_ptr[static_cast<size_t>(j) + 1]; ++e) {
                    ix.slot.push_back(static_cast<int>(k));
                    ix.eid.push_back(e);
                    ix.src.push_back(rel.src[static_cast<size_t>(e)]);
                }
            }
    }
    d.offsets = {std::vector<int>(d.num_nodes.size(), 0), d.num_nodes};
}

const UsedSources& HeteroGraph::used_sources(int r) const {
    const Data& d = data();
    if (r < 0 || r >= static_cast<int>(d.relations.size()))
        throw std::invalid_argument("used_sources: edge type id " + std::to_string(r) + " is outside [0, " +
                                    std::to_string(d.relations.size()) + ")");
    const Relation& rel = d.relations[static_cast<size_t>(r)];
    std::lock_guard<std::mutex> lock(d.used_mutex);
    if (d.used.empty()) d.used.resize(d.relations.size());
    std::unique_ptr<const UsedSources>& slot = d.used[static_cast<size_t>(r)];
    if (!slot) {
        auto us = std::make_unique<UsedSources>();
        const int ns = static_cast<int>(rel.out_ptr.size()) - 1;
        us->local.resize(rel.src.size());
        us->out_ptr.push_back(0);
        for (int u = 0; u < ns; ++u) {
            const int lo = rel.out_ptr[static_cast<size_t>(u)], hi = rel.out_ptr[static_cast<size_t>(u) + 1];
            if (lo == hi) continue;
            for (int p = lo; p < hi; ++p) us->local[static_cast<size_t>(rel.out_eid[static_cast<size_t>(p)])] = us->size();
            us->ids.push_back(u);
            us->out_ptr.push_back(hi);
        }
        slot = std::move(us);
    }
    return *slot;
}

long long HeteroGraph::total_edges() const {
    long long n = 0;
    for (const Relation& r : data().relations) n += r.num_edges();
    return n;
}

EdgeList given_edges(const HeteroGraph& g, int r) {
    const Relation& rel = g.relation(r);
    EdgeList el{r, {}, {}};
    el.src.reserve(rel.src.size());
    el.dst.reserve(rel.dst.size());
    for (int i = 0; i < rel.num_edges(); ++i) {
        const size_t e = static_cast<size_t>(rel.position[static_cast<size_t>(i)]);
        el.src.push_back(rel.src[e]);
        el.dst.push_back(rel.dst[e]);
    }
    return el;
}

void require_schema(const HeteroGraph& g, const std::shared_ptr<const Schema>& built_for, const std::string& who) {
    g.require_built(who.c_str());
    if (g.schema_ptr() != built_for && !(g.schema() == *built_for))
        throw std::invalid_argument(who + ": the graph's schema (" + g.schema().str() +
                                    ") is not the one the layer was built for (" + built_for->str() + ")");
}

void require_graph(const HeteroGraph& g, const char* who) {
    g.require_built(who);
    if (g.is_block())
        throw std::invalid_argument(std::string(who) +
                                    ": needs a whole graph, not a block (a block's destination nodes are not all "
                                    "its nodes); give the graph the block was sampled from");
}

HeteroGraph batch(const std::vector<const HeteroGraph*>& graphs) {
    for (const HeteroGraph* g : graphs)
        if (g) require_graph(*g, "graph batch");
    if (graphs.empty() || !graphs[0]) throw std::invalid_argument(graphs.empty() ? "graph batch: no graphs" : "graph batch: a null graph");
    const auto& schema = graphs[0]->schema_ptr();
    const size_t T = static_cast<size_t>(schema->num_node_types());
    std::vector<std::vector<int>> offsets(1, std::vector<int>(T, 0));
    for (const HeteroGraph* g : graphs) {
        if (!g) throw std::invalid_argument("graph batch: a null graph");
        if (g->schema_ptr() != schema)
            throw std::invalid_argument("graph batch: the graphs have different schemas");
        std::vector<int> next = offsets.back();
        for (size_t t = 0; t < T; ++t) next[t] += g->num_nodes(static_cast<int>(t));
        offsets.push_back(next);
    }
    std::vector<EdgeList> edges(static_cast<size_t>(schema->num_edge_types()));
    for (int r = 0; r < schema->num_edge_types(); ++r) {
        EdgeList& el = edges[static_cast<size_t>(r)];
        el.edge_type = r;
        const EdgeType& et = schema->edge_type(r);
        for (size_t i = 0; i < graphs.size(); ++i) {
            const int so = offsets[i][static_cast<size_t>(et.src)], d_o = offsets[i][static_cast<size_t>(et.dst)];
            const EdgeList part = given_edges(*graphs[i], r);  // in the order graph i was given
            for (size_t e = 0; e < part.src.size(); ++e) {
                el.src.push_back(part.src[e] + so);
                el.dst.push_back(part.dst[e] + d_o);
            }
        }
    }
    HeteroGraph out(schema, offsets.back(), std::move(edges));
    out.d_->offsets = std::move(offsets);
    return out;
}

}  // namespace hn::graph
