#include "graph/sampling.h"

#include <stdexcept>

namespace hn::graph {

Sample sample_neighbors(const HeteroGraph& g, const std::map<std::string, std::vector<int>>& seeds,
                        const std::vector<int>& fanout, int hops, Rng& rng) {
    if (hops < 0) throw std::invalid_argument("sample_neighbors: negative hop count " + std::to_string(hops));
    return sample_neighbors(g, seeds, std::vector<std::vector<int>>(static_cast<size_t>(hops), fanout), rng);
}

Sample sample_neighbors(const HeteroGraph& g, const std::map<std::string, std::vector<int>>& seeds,
                        const std::vector<std::vector<int>>& fanouts, Rng& rng) {
    g.require_built("sample_neighbors");
    const Schema& s = g.schema();
    const int NT = s.num_node_types(), R = s.num_edge_types();
    const int hops = static_cast<int>(fanouts.size());
    for (size_t h = 0; h < fanouts.size(); ++h)
        if (static_cast<int>(fanouts[h].size()) != R)
            throw std::invalid_argument("sample_neighbors: " + std::to_string(fanouts[h].size()) + " fanouts at hop " +
                                        std::to_string(h) + " for " + std::to_string(R) +
                                        " edge types (one per edge type, in schema order)");
    Sample out;
    out.node_ids.resize(size_t(NT));
    out.num_seeds.assign(size_t(NT), 0);
    // per type: full id -> local id (-1: not reached), a per-thread scratch kept between
    // calls (no allocation, no page faults per batch) and reset for the ids reached
    thread_local std::vector<std::vector<int>> local;
    if (local.size() < static_cast<size_t>(NT)) local.resize(static_cast<size_t>(NT));
    for (int t = 0; t < NT; ++t)
        if (local[size_t(t)].size() < static_cast<size_t>(g.num_nodes(t))) local[size_t(t)].assign(size_t(g.num_nodes(t)), -1);
    struct Reset {  // run() before returning; the destructor covers a throw (out is not moved yet then)
        std::vector<std::vector<int>>& local;
        const std::vector<std::vector<int>>& ids;
        bool done = false;
        void run() {
            for (size_t t = 0; t < ids.size(); ++t)
                for (int id : ids[t]) local[t][size_t(id)] = -1;
            done = true;
        }
        ~Reset() {
            if (!done) run();
        }
    } reset{local, out.node_ids};
    std::vector<std::vector<int>> frontier(static_cast<size_t>(NT));  // per type: local ids to expand
    auto reach = [&](int t, int id) {
        int& l = local[size_t(t)][size_t(id)];
        const bool fresh = l < 0;
        if (fresh) {
            l = static_cast<int>(out.node_ids[size_t(t)].size());
            out.node_ids[size_t(t)].push_back(id);
        }
        return std::pair{l, fresh};
    };
    for (const auto& [name, ids] : seeds) {
        const int t = s.node_type(name);  // throws naming the known types
        for (int id : ids) {
            if (id < 0 || id >= g.num_nodes(t))
                throw std::invalid_argument("sample_neighbors: seed " + std::to_string(id) + " is not a node of type " +
                                            name + " (it has " + std::to_string(g.num_nodes(t)) + ")");
            auto [lid, fresh] = reach(t, id);
            if (!fresh) throw std::invalid_argument("sample_neighbors: seed " + std::to_string(id) + " of type " + name + " given twice");
            frontier[size_t(t)].push_back(lid);
        }
        out.num_seeds[size_t(t)] = static_cast<int>(ids.size());
    }
    std::vector<EdgeList> edges(static_cast<size_t>(R));
    for (int r = 0; r < R; ++r) edges[size_t(r)].edge_type = r;
    std::vector<int> pick;
    for (int hop = 0; hop < hops; ++hop) {
        std::vector<std::vector<int>> next(static_cast<size_t>(NT));
        for (int t = 0; t < NT; ++t)
            for (int r : s.edge_types_into(t)) {
                const Relation& rel = g.relation(r);
                const int st = rel.src_type;
                for (int lj : frontier[size_t(t)]) {
                    const int j = out.node_ids[size_t(t)][size_t(lj)];
                    const int lo = rel.in_ptr[size_t(j)], deg = rel.in_degree(j);
                    const int f = fanouts[size_t(hop)][size_t(r)];
                    const int k = f < 0 ? deg : std::min(deg, f);
                    pick.resize(size_t(deg));
                    for (int e = 0; e < deg; ++e) pick[size_t(e)] = lo + e;
                    for (int e = 0; e < k; ++e) {  // a partial Fisher-Yates shuffle: k distinct edges
                        const int other = e + static_cast<int>(rng.below(uint64_t(deg - e)));
                        std::swap(pick[size_t(e)], pick[size_t(other)]);
                        const int u = rel.src[size_t(pick[size_t(e)])];
                        auto [lu, fresh] = reach(st, u);
                        if (fresh) next[size_t(st)].push_back(lu);
                        edges[size_t(r)].src.push_back(lu);
                        edges[size_t(r)].dst.push_back(lj);
                    }
                }
            }
        frontier = std::move(next);
    }
    std::vector<int> counts(static_cast<size_t>(NT));
    for (int t = 0; t < NT; ++t) counts[size_t(t)] = static_cast<int>(out.node_ids[size_t(t)].size());
    out.graph = HeteroGraph(g.schema_ptr(), std::move(counts), std::move(edges));
    reset.run();
    return out;
}

}  // namespace hn::graph
