#include "graph/sampling.h"

#include "autograd/parallel.h"

#include <algorithm>
#include <stdexcept>

namespace hn::graph {
namespace {

// Full-graph id -> local id, per node type, over a per-thread scratch kept between
// calls (no allocation and no page faults per mini-batch); every id it sets goes
// back to -1 on reset() or when it is destroyed (also when a refusal throws).
class LocalIds {
public:
    explicit LocalIds(const HeteroGraph& g) : map_(scratch()) {
        const size_t NT = static_cast<size_t>(g.schema().num_node_types());
        if (map_.size() < NT) map_.resize(NT);
        for (size_t t = 0; t < NT; ++t)
            if (map_[t].size() < static_cast<size_t>(g.num_nodes(int(t)))) map_[t].assign(size_t(g.num_nodes(int(t))), -1);
    }
    ~LocalIds() { reset(); }
    LocalIds(const LocalIds&) = delete;
    LocalIds& operator=(const LocalIds&) = delete;

    // id's local index among ids[t], appended there when new: {local, fresh}
    std::pair<int, bool> reach(int t, int id, std::vector<std::vector<int>>& ids) {
        int& l = map_[size_t(t)][size_t(id)];
        if (l >= 0) return {l, false};
        l = static_cast<int>(ids[size_t(t)].size());
        ids[size_t(t)].push_back(id);
        set_.push_back({t, id});
        return {l, true};
    }
    void reset() {
        for (auto [t, id] : set_) map_[size_t(t)][size_t(id)] = -1;
        set_.clear();
    }

private:
    static std::vector<std::vector<int>>& scratch() {
        thread_local std::vector<std::vector<int>> s;
        return s;
    }
    std::vector<std::vector<int>>& map_;
    std::vector<std::pair<int, int>> set_;  // (type, id) set since the last reset
};

void check_fanouts(const char* who, const std::vector<std::vector<int>>& fanouts, int R) {
    for (size_t h = 0; h < fanouts.size(); ++h)
        if (static_cast<int>(fanouts[h].size()) != R)
            throw std::invalid_argument(std::string(who) + ": " + std::to_string(fanouts[h].size()) + " fanouts at hop " +
                                        std::to_string(h) + " for " + std::to_string(R) +
                                        " edge types (one per edge type, in schema order)");
}

// The seeds reached in `ids` (per type, in the order given), checked: known type
// names, ids in range, none twice. Returns the seed count per type.
std::vector<int> reach_seeds(const char* who, const HeteroGraph& g, const std::map<std::string, std::vector<int>>& seeds,
                             LocalIds& local, std::vector<std::vector<int>>& ids) {
    const Schema& s = g.schema();
    std::vector<int> count(size_t(s.num_node_types()), 0);
    for (const auto& [name, list] : seeds) {
        const int t = s.node_type(name);  // throws naming the known types
        for (int id : list) {
            if (id < 0 || id >= g.num_nodes(t))
                throw std::invalid_argument(std::string(who) + ": seed " + std::to_string(id) + " is not a node of type " +
                                            name + " (it has " + std::to_string(g.num_nodes(t)) + ")");
            if (!local.reach(t, id, ids).second)
                throw std::invalid_argument(std::string(who) + ": seed " + std::to_string(id) + " of type " + name +
                                            " given twice");
        }
        count[size_t(t)] = static_cast<int>(list.size());
    }
    return count;
}

// Up to `fanout` (all when < 0 or when fewer) distinct in-edges of node j in
// relation rel, uniformly: a partial Fisher-Yates shuffle of its in-edge ids;
// calls take(edge id) for each.
template <class Take>
void pick_in_edges(const Relation& rel, int j, int fanout, Rng& rng, std::vector<int>& pick, Take&& take) {
    const int lo = rel.in_ptr[size_t(j)], deg = rel.in_degree(j);
    const int k = fanout < 0 ? deg : std::min(deg, fanout);
    pick.resize(size_t(deg));
    for (int e = 0; e < deg; ++e) pick[size_t(e)] = lo + e;
    for (int e = 0; e < k; ++e) {
        const int other = e + static_cast<int>(rng.below(uint64_t(deg - e)));
        std::swap(pick[size_t(e)], pick[size_t(other)]);
        take(pick[size_t(e)]);
    }
}

std::vector<int> sizes(const std::vector<std::vector<int>>& ids) {
    std::vector<int> n;
    for (const auto& v : ids) n.push_back(static_cast<int>(v.size()));
    return n;
}

}  // namespace

Sample sample_neighbors(const HeteroGraph& g, const std::map<std::string, std::vector<int>>& seeds,
                        const std::vector<int>& fanout, int hops, Rng& rng) {
    if (hops < 0) throw std::invalid_argument("sample_neighbors: negative hop count " + std::to_string(hops));
    return sample_neighbors(g, seeds, std::vector<std::vector<int>>(static_cast<size_t>(hops), fanout), rng);
}

Sample sample_neighbors(const HeteroGraph& g, const std::map<std::string, std::vector<int>>& seeds,
                        const std::vector<std::vector<int>>& fanouts, Rng& rng) {
    require_graph(g, "sample_neighbors");
    const Schema& s = g.schema();
    const int NT = s.num_node_types(), R = s.num_edge_types();
    check_fanouts("sample_neighbors", fanouts, R);
    Sample out;
    out.node_ids.resize(size_t(NT));
    LocalIds local(g);
    out.num_seeds = reach_seeds("sample_neighbors", g, seeds, local, out.node_ids);
    std::vector<std::vector<int>> frontier(static_cast<size_t>(NT));  // per type: local ids to expand
    for (int t = 0; t < NT; ++t)
        for (int l = 0; l < out.num_seeds[size_t(t)]; ++l) frontier[size_t(t)].push_back(l);
    std::vector<EdgeList> edges(static_cast<size_t>(R));
    for (int r = 0; r < R; ++r) edges[size_t(r)].edge_type = r;
    std::vector<int> pick;
    for (const std::vector<int>& fanout : fanouts) {
        std::vector<std::vector<int>> next(static_cast<size_t>(NT));
        for (int t = 0; t < NT; ++t)
            for (int r : s.edge_types_into(t)) {
                const Relation& rel = g.relation(r);
                for (int lj : frontier[size_t(t)])
                    pick_in_edges(rel, out.node_ids[size_t(t)][size_t(lj)], fanout[size_t(r)], rng, pick, [&](int e) {
                        auto [lu, fresh] = local.reach(rel.src_type, rel.src[size_t(e)], out.node_ids);
                        if (fresh) next[size_t(rel.src_type)].push_back(lu);
                        edges[size_t(r)].src.push_back(lu);
                        edges[size_t(r)].dst.push_back(lj);
                    });
            }
        frontier = std::move(next);
    }
    out.graph = HeteroGraph(g.schema_ptr(), sizes(out.node_ids), std::move(edges));
    return out;
}

Blocks sample_blocks(const HeteroGraph& g, const std::map<std::string, std::vector<int>>& seeds,
                     const std::vector<std::vector<int>>& fanouts, Rng& rng) {
    require_graph(g, "sample_blocks");
    const Schema& s = g.schema();
    const int NT = s.num_node_types(), R = s.num_edge_types();
    check_fanouts("sample_blocks", fanouts, R);
    if (fanouts.empty()) throw std::invalid_argument("sample_blocks: no hops (give one fanout list per layer)");
    Blocks out;
    LocalIds local(g);
    std::vector<std::vector<int>> dst(static_cast<size_t>(NT));  // this hop's destinations, full ids
    reach_seeds("sample_blocks", g, seeds, local, dst);
    for (const std::vector<int>& fanout : fanouts) {
        // Two passes per relation. 1 (parallel over destinations): each destination picks its
        // in-edges with a generator of its own, seeded from one draw of `rng` per hop, so the
        // sample is the same at any thread count. 2 (serial, destination order): the picked
        // sources get their local ids, the destinations' own first, then the new ones.
        const uint64_t hop_seed = rng.next_u64();
        std::vector<std::vector<int>> src = dst;
        std::vector<EdgeList> edges(static_cast<size_t>(R));
        for (int t = 0; t < NT; ++t)
            for (int r : s.edge_types_into(t)) {
                const Relation& rel = g.relation(r);
                const int D = static_cast<int>(dst[size_t(t)].size()), f = fanout[size_t(r)];
                std::vector<int> at(static_cast<size_t>(D) + 1, 0);  // picks of destination lj: [at[lj], at[lj+1])
                for (int lj = 0; lj < D; ++lj) {
                    const int deg = rel.in_degree(dst[size_t(t)][size_t(lj)]);
                    at[size_t(lj) + 1] = at[size_t(lj)] + (f < 0 ? deg : std::min(deg, f));
                }
                std::vector<int> picked(static_cast<size_t>(at.back()));  // full-graph source ids
                hn::parallel_for_dynamic(D, 8L * at.back(), [&](int lj) {
                    thread_local std::vector<int> pick;
                    Rng own(hop_seed ^ (0x9E3779B97F4A7C15ULL * (uint64_t(r) * 0x100000001ULL + uint64_t(lj) + 1)));
                    int k = at[size_t(lj)];
                    pick_in_edges(rel, dst[size_t(t)][size_t(lj)], f, own, pick,
                                  [&](int e) { picked[size_t(k++)] = rel.src[size_t(e)]; });
                });
                EdgeList& el = edges[size_t(r)];
                el.edge_type = r;
                el.src.reserve(picked.size());
                el.dst.reserve(picked.size());
                for (int lj = 0; lj < D; ++lj)
                    for (int k = at[size_t(lj)]; k < at[size_t(lj) + 1]; ++k) {
                        el.src.push_back(local.reach(rel.src_type, picked[size_t(k)], src).first);
                        el.dst.push_back(lj);
                    }
            }
        out.blocks.push_back(HeteroGraph::block(g.schema_ptr(), sizes(src), sizes(dst), std::move(edges)));
        // the next hop's destinations are these sources, at the same local ids
        local.reset();
        std::vector<std::vector<int>> next(static_cast<size_t>(NT));
        for (int t = 0; t < NT; ++t)
            for (int id : src[size_t(t)]) local.reach(t, id, next);
        dst = std::move(next);
        out.src_ids.push_back(std::move(src));
    }
    std::reverse(out.blocks.begin(), out.blocks.end());
    std::reverse(out.src_ids.begin(), out.src_ids.end());
    return out;
}

}  // namespace hn::graph
