#include "graph/sampling.h"

#include "parallel/threads.h"

#include <algorithm>
#include <stdexcept>
#include <unordered_map>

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
    // Asks for id's entry ahead of its reach(): the map spans the whole graph's ids, so each
    // lookup is a random read from memory.
    void prefetch(int t, int id) const { __builtin_prefetch(map_[size_t(t)].data() + id, 1); }

private:
    static std::vector<std::vector<int>>& scratch() {
        thread_local std::vector<std::vector<int>> s;
        return s;
    }
    std::vector<std::vector<int>>& map_;
    std::vector<std::pair<int, int>> set_;  // (type, id) set since the last reset
};

// How many random reads ahead the samplers ask for (the in-edge ranges, the local-id entries).
constexpr int kAhead = 16;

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

// A list of node pairs given for a relation: a known edge type, as many sources as destinations.
void check_pairs(const char* who, const Schema& s, const EdgeList& el) {
    s.check_edge_type(who, el.edge_type);
    if (el.src.size() != el.dst.size())
        throw std::invalid_argument(std::string(who) + ": " + std::to_string(el.src.size()) + " sources but " +
                                    std::to_string(el.dst.size()) + " destinations for " + s.edge_type_str(el.edge_type));
}

// Per relation, the sorted internal ids of the edges a sample leaves out (see sampling.h),
// checked: ids in range, every pair an edge.
std::vector<std::vector<int>> excluded_ids(const char* who, const HeteroGraph& g, const std::vector<EdgeList>& exclude) {
    const Schema& s = g.schema();
    std::vector<std::vector<int>> out(static_cast<size_t>(s.num_edge_types()));
    for (const EdgeList& el : exclude) {
        check_pairs(who, s, el);
        const Relation& rel = g.relation(el.edge_type);
        for (size_t i = 0; i < el.src.size(); ++i) {
            const int u = el.src[i], v = el.dst[i];
            bool found = false;
            if (u >= 0 && u < g.num_nodes(rel.src_type) && v >= 0 && v < g.num_nodes(rel.dst_type))
                for (int e = rel.in_ptr[size_t(v)]; e < rel.in_ptr[size_t(v) + 1]; ++e)
                    if (rel.src[size_t(e)] == u) out[size_t(el.edge_type)].push_back(e), found = true;
            if (!found)
                throw std::invalid_argument(std::string(who) + ": excluded edge " + std::to_string(u) + " -> " +
                                            std::to_string(v) + " is not an edge of " + s.edge_type_str(el.edge_type));
        }
        auto& ids = out[size_t(el.edge_type)];
        std::sort(ids.begin(), ids.end());
        ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    }
    return out;
}

// Each of n nodes' in-edge range [first, second) in rel, id(k) the k-th node's full-graph id: the
// in_ptr reads are random, so each is asked for kAhead nodes ahead; the picking pass that follows
// then reads no in_ptr and can ask for its source ids early.
template <class Id>
void in_edge_ranges(const Relation& rel, size_t n, Id id, std::vector<std::pair<int, int>>& range) {
    range.resize(n);
    for (size_t k = 0; k < n; ++k) {
        if (k + kAhead < n) __builtin_prefetch(rel.in_ptr.data() + id(k + kAhead));
        const int j = id(k);
        range[k] = {rel.in_ptr[size_t(j)], rel.in_ptr[size_t(j) + 1]};
    }
}

// How many of the in-edges [lo, hi) of a node are excluded (`excluded`: sorted internal ids).
int excluded_within(int lo, int hi, const std::vector<int>& excluded) {
    if (excluded.empty()) return 0;
    auto first = std::lower_bound(excluded.begin(), excluded.end(), lo);
    return int(std::lower_bound(first, excluded.end(), hi) - first);
}

// Up to `fanout` (all when < 0 or when fewer) distinct edges among a node's in-edges [lo, hi),
// uniformly among those not excluded: a partial Fisher-Yates shuffle of the edge ids; calls
// take(edge id) for each. A hub with many more in-edges than it keeps (a power-law graph's
// libc6 has 22 k) is shuffled without copying its list: the positions swapped so far are kept
// aside (at most fanout of them), and the picks are the same as the copied list's.
template <class Take>
void pick_in_edges(int lo, int hi, int fanout, const std::vector<int>& excluded, Rng& rng, std::vector<int>& pick,
                   Take&& take) {
    const bool none_excluded = excluded_within(lo, hi, excluded) == 0;
    const int all = hi - lo;
    if (none_excluded && fanout >= 0 && fanout <= 64 && all > 8 * fanout) {
        thread_local std::vector<std::pair<int, int>> moved;  // (position, the edge now there)
        moved.clear();
        auto at = [&](int i) {
            for (const auto& [pos, edge] : moved)
                if (pos == i) return edge;
            return lo + i;
        };
        for (int e = 0; e < fanout; ++e) {
            const int other = e + static_cast<int>(rng.below(uint64_t(all - e)));
            const int chosen = at(other);
            if (other != e) {  // position e is never read again: only `other` keeps e's edge
                const int mine = at(e);
                bool found = false;
                for (auto& [pos, edge] : moved)
                    if (pos == other) edge = mine, found = true;
                if (!found) moved.push_back({other, mine});
            }
            take(chosen);
        }
        return;
    }
    pick.clear();
    if (none_excluded) {
        for (int e = lo; e < hi; ++e) pick.push_back(e);
    } else {
        for (int e = lo; e < hi; ++e)
            if (!std::binary_search(excluded.begin(), excluded.end(), e)) pick.push_back(e);
    }
    const int deg = int(pick.size());
    const int k = fanout < 0 ? deg : std::min(deg, fanout);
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
                        const std::vector<int>& fanout, int hops, Rng& rng, const std::vector<EdgeList>& exclude) {
    if (hops < 0) throw std::invalid_argument("sample_neighbors: negative hop count " + std::to_string(hops));
    return sample_neighbors(g, seeds, std::vector<std::vector<int>>(static_cast<size_t>(hops), fanout), rng, exclude);
}

Sample sample_neighbors(const HeteroGraph& g, const std::map<std::string, std::vector<int>>& seeds,
                        const std::vector<std::vector<int>>& fanouts, Rng& rng, const std::vector<EdgeList>& exclude) {
    require_graph(g, "sample_neighbors");
    const Schema& s = g.schema();
    const int NT = s.num_node_types(), R = s.num_edge_types();
    check_fanouts("sample_neighbors", fanouts, R);
    const std::vector<std::vector<int>> excluded = excluded_ids("sample_neighbors", g, exclude);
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
    std::vector<std::pair<int, int>> picked;  // (source node, destination local id), in pick order
    std::vector<std::pair<int, int>> range;   // per frontier node: its in-edges [first, second)
    for (const std::vector<int>& fanout : fanouts) {
        std::vector<std::vector<int>> next(static_cast<size_t>(NT));
        for (int t = 0; t < NT; ++t)
            for (int r : s.edge_types_into(t)) {
                const Relation& rel = g.relation(r);
                const std::vector<int>& front = frontier[size_t(t)];
                picked.clear();
                // the in-edge ranges first, then the picks, asking for each range's source ids
                // ahead: no read waits on another
                in_edge_ranges(rel, front.size(), [&](size_t k) { return out.node_ids[size_t(t)][size_t(front[k])]; }, range);
                for (size_t k = 0; k < front.size(); ++k) {
                    if (k + kAhead < front.size()) __builtin_prefetch(rel.src.data() + range[k + kAhead].first);
                    const int lj = front[k];
                    pick_in_edges(range[k].first, range[k].second, fanout[size_t(r)], excluded[size_t(r)], rng, pick,
                                  [&](int e) { picked.push_back({rel.src[size_t(e)], lj}); });
                }
                for (size_t k = 0; k < picked.size(); ++k) {  // local ids in the same order as picked
                    if (k + kAhead < picked.size()) local.prefetch(rel.src_type, picked[k + kAhead].first);
                    auto [lu, fresh] = local.reach(rel.src_type, picked[k].first, out.node_ids);
                    if (fresh) next[size_t(rel.src_type)].push_back(lu);
                    edges[size_t(r)].src.push_back(lu);
                    edges[size_t(r)].dst.push_back(picked[k].second);
                }
            }
        frontier = std::move(next);
    }
    out.graph = HeteroGraph(g.schema_ptr(), sizes(out.node_ids), std::move(edges));
    return out;
}

Blocks sample_blocks(const HeteroGraph& g, const std::map<std::string, std::vector<int>>& seeds,
                     const std::vector<std::vector<int>>& fanouts, Rng& rng, const std::vector<EdgeList>& exclude) {
    require_graph(g, "sample_blocks");
    const Schema& s = g.schema();
    const int NT = s.num_node_types(), R = s.num_edge_types();
    check_fanouts("sample_blocks", fanouts, R);
    const std::vector<std::vector<int>> excluded = excluded_ids("sample_blocks", g, exclude);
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
                std::vector<std::pair<int, int>> range;  // each destination's in-edges
                in_edge_ranges(rel, size_t(D), [&](size_t lj) { return dst[size_t(t)][lj]; }, range);
                std::vector<int> at(static_cast<size_t>(D) + 1, 0);  // picks of destination lj: [at[lj], at[lj+1])
                for (int lj = 0; lj < D; ++lj) {
                    const auto [lo, hi] = range[size_t(lj)];
                    const int deg = hi - lo - excluded_within(lo, hi, excluded[size_t(r)]);
                    at[size_t(lj) + 1] = at[size_t(lj)] + (f < 0 ? deg : std::min(deg, f));
                }
                std::vector<int> picked(static_cast<size_t>(at.back()));  // full-graph source ids
                hn::parallel_for_dynamic(D, 8L * at.back(), [&](int lj) {
                    if (lj + kAhead < D) __builtin_prefetch(rel.src.data() + range[size_t(lj + kAhead)].first);
                    thread_local std::vector<int> pick;
                    Rng own(hop_seed ^ (0x9E3779B97F4A7C15ULL * (uint64_t(r) * 0x100000001ULL + uint64_t(lj) + 1)));
                    int k = at[size_t(lj)];
                    pick_in_edges(range[size_t(lj)].first, range[size_t(lj)].second, f, excluded[size_t(r)], own, pick,
                                  [&](int e) { picked[size_t(k++)] = rel.src[size_t(e)]; });
                });
                EdgeList& el = edges[size_t(r)];
                el.edge_type = r;
                el.src.reserve(picked.size());
                el.dst.reserve(picked.size());
                const int P = at.back();
                for (int lj = 0; lj < D; ++lj)
                    for (int k = at[size_t(lj)]; k < at[size_t(lj) + 1]; ++k) {
                        if (k + kAhead < P) local.prefetch(rel.src_type, picked[size_t(k + kAhead)]);
                        el.src.push_back(local.reach(rel.src_type, picked[size_t(k)], src).first);
                        el.dst.push_back(lj);
                    }
            }
        out.blocks.push_back(HeteroGraph::block(g.schema_ptr(), sizes(src), sizes(dst), std::move(edges)));
        // the next hop's destinations are these sources, at the same local ids
        local.reset();
        std::vector<std::vector<int>> next(static_cast<size_t>(NT));
        for (int t = 0; t < NT; ++t) {
            const std::vector<int>& ids = src[size_t(t)];
            for (size_t k = 0; k < ids.size(); ++k) {
                if (k + kAhead < ids.size()) local.prefetch(t, ids[k + kAhead]);
                local.reach(t, ids[k], next);
            }
        }
        dst = std::move(next);
        out.src_ids.push_back(std::move(src));
    }
    std::reverse(out.blocks.begin(), out.blocks.end());
    std::reverse(out.src_ids.begin(), out.src_ids.end());
    return out;
}

PairSeeds pair_seeds(const HeteroGraph& g, const std::vector<EdgeList>& pairs) {
    const Schema& s = g.schema();
    PairSeeds out;
    std::vector<std::unordered_map<int, int>> row(static_cast<size_t>(s.num_node_types()));
    auto seed = [&](int t, int id) {
        if (id < 0 || id >= g.num_nodes(t))
            throw std::invalid_argument("pair_seeds: node " + std::to_string(id) + " is not a node of type " +
                                        s.node_type_name(t) + " (it has " + std::to_string(g.num_nodes(t)) + ")");
        std::vector<int>& list = out.seeds[s.node_type_name(t)];
        auto [it, fresh] = row[size_t(t)].try_emplace(id, int(list.size()));
        if (fresh) list.push_back(id);
        return it->second;
    };
    for (const EdgeList& el : pairs) {
        check_pairs("pair_seeds", s, el);
        const EdgeType& et = s.edge_type(el.edge_type);
        std::vector<int> src_row, dst_row;
        for (int u : el.src) src_row.push_back(seed(et.src, u));
        for (int v : el.dst) dst_row.push_back(seed(et.dst, v));
        out.src_row.push_back(std::move(src_row));
        out.dst_row.push_back(std::move(dst_row));
    }
    return out;
}

}  // namespace hn::graph
