// graph/loader.h: every item once per epoch, batches a function of (seed, epoch, index) with
// prefetching on or off, negatives that are no edges, positives left out of their own blocks,
// and every refusal by name.
#include "graph/loader.h"
#include "graph/transform.h"

#include <catch2/catch.hpp>

#include <set>

using namespace hn;
using namespace hn::graph;

namespace {

// papers cite papers (with reverses), authors write papers
HeteroGraph papers(uint64_t seed) {
    auto s = std::make_shared<Schema>();
    s->add_node_type("paper");
    s->add_node_type("author");
    s->add_edge_type("paper", "cites", "paper");
    s->add_edge_type("author", "writes", "paper");
    Rng rng(seed);
    const int P = 60, A = 20;
    EdgeList cites{0, {}, {}}, writes{1, {}, {}};
    std::set<std::pair<int, int>> seen;
    while (cites.src.size() < 200) {
        const int u = int(rng.below(P)), v = int(rng.below(P));
        if (u != v && seen.insert({u, v}).second) cites.src.push_back(u), cites.dst.push_back(v);
    }
    for (int e = 0; e < 80; ++e) writes.src.push_back(int(rng.below(A))), writes.dst.push_back(int(rng.below(P)));
    return add_reverse_relations(HeteroGraph(s, {P, A}, {cites, writes}));
}

// What a batch's blocks hold, to compare two draws: every block's sources and edges.
std::vector<std::vector<int>> fingerprint(const Blocks& b) {
    std::vector<std::vector<int>> out;
    for (size_t k = 0; k < b.blocks.size(); ++k) {
        for (const auto& ids : b.src_ids[k]) out.push_back(ids);
        for (int r = 0; r < b.blocks[k].schema().num_edge_types(); ++r) {
            out.push_back(b.blocks[k].relation(r).src);
            out.push_back(b.blocks[k].relation(r).dst);
        }
    }
    return out;
}

std::string error_of(const std::function<void()>& f) {
    try {
        f();
    } catch (const std::exception& e) {
        return e.what();
    }
    return "accepted";
}

}  // namespace

TEST_CASE("node loader: each id once per epoch, shuffled per epoch, the same with or without prefetching",
          "[loader]") {
    const HeteroGraph g = papers(1);
    const int R = g.schema().num_edge_types();
    const std::vector<std::vector<int>> fan{std::vector<int>(size_t(R), 4), std::vector<int>(size_t(R), 3)};
    std::vector<int> ids;
    for (int i = 0; i < 60; i += 2) ids.push_back(i);  // 30 papers
    LoaderOptions opt;
    opt.batch_size = 8;
    opt.seed = 5;
    NodeLoader on(g, "paper", ids, fan, opt);
    opt.prefetch = false;
    NodeLoader off(g, "paper", ids, fan, opt);
    REQUIRE(on.batches_per_epoch() == 4);  // 8 + 8 + 8 + 6
    std::vector<int> first_order;
    for (int epoch = 0; epoch < 3; ++epoch) {
        std::vector<int> seen, sizes;
        on.start_epoch(epoch);
        off.start_epoch(epoch);
        for (int k = 0;; ++k) {
            auto a = on.next();
            auto b = off.next();
            REQUIRE(a.has_value() == b.has_value());
            if (!a) break;
            REQUIRE(a->index == k);
            REQUIRE(a->seeds == b->seeds);
            REQUIRE(fingerprint(a->blocks) == fingerprint(b->blocks));
            // the last block's destinations are the seeds, in order
            REQUIRE(a->blocks.blocks.back().num_dst_nodes(0) == int(a->seeds.size()));
            const std::vector<int>& last_src = a->blocks.src_ids.back()[0];
            REQUIRE(std::vector<int>(last_src.begin(), last_src.begin() + long(a->seeds.size())) == a->seeds);
            // batch() draws the same batch without the thread
            REQUIRE(fingerprint(on.batch(epoch, k).blocks) == fingerprint(a->blocks));
            sizes.push_back(int(a->seeds.size()));
            seen.insert(seen.end(), a->seeds.begin(), a->seeds.end());
        }
        REQUIRE(sizes == std::vector<int>{8, 8, 8, 6});
        std::vector<int> sorted = seen;
        std::sort(sorted.begin(), sorted.end());
        REQUIRE(sorted == ids);  // every id once
        if (epoch == 0) first_order = seen;
        else REQUIRE(seen != first_order);  // reshuffled
    }
    // an epoch is always the same batches, in any order of asking
    on.start_epoch(0);
    REQUIRE(on.next()->seeds == std::vector<int>(first_order.begin(), first_order.begin() + 8));
    // drop_last and no shuffle: the order given, whole batches only
    opt.shuffle = false;
    opt.drop_last = true;
    NodeLoader plain(g, "paper", ids, fan, opt);
    REQUIRE(plain.batches_per_epoch() == 3);
    plain.start_epoch(4);
    std::vector<int> got;
    while (auto b = plain.next()) got.insert(got.end(), b->seeds.begin(), b->seeds.end());
    REQUIRE(got == std::vector<int>(ids.begin(), ids.begin() + 24));
}

TEST_CASE("edge loader: negatives are no edges, corrupt-tail keeps the source, positives stay out of their blocks",
          "[loader]") {
    const HeteroGraph g = papers(2);
    const int cites = g.schema().edge_type("paper", "cites", "paper");
    const int rev = g.schema().edge_type("paper", "rev_cites", "paper");
    const int R = g.schema().num_edge_types();
    const std::vector<std::vector<int>> fan{std::vector<int>(size_t(R), -1), std::vector<int>(size_t(R), -1)};
    const Relation& rel = g.relation(cites);
    // half the edges to train on; two pairs that are no edges (held out) among them
    std::vector<int> u(rel.src.begin(), rel.src.begin() + 100), v(rel.dst.begin(), rel.dst.begin() + 100);
    int held_u = -1, held_v = -1;
    for (int a = 0; a < 60 && held_u < 0; ++a)
        for (int b = 0; b < 60 && held_u < 0; ++b)
            if (a != b && !has_edge(g, cites, a, b)) held_u = a, held_v = b;
    u.push_back(held_u), v.push_back(held_v);
    for (Negatives mode : {Negatives::corrupt_tail, Negatives::uniform}) {
        EdgeLoaderOptions opt;
        opt.batch_size = 16;
        opt.negatives = 3;
        opt.mode = mode;
        EdgeLoader on(g, cites, u, v, fan, opt);
        opt.prefetch = false;
        EdgeLoader off(g, cites, u, v, fan, opt);
        std::multiset<std::pair<int, int>> seen;
        on.start_epoch(1);
        off.start_epoch(1);
        while (auto b = on.next()) {
            auto c = off.next();
            REQUIRE(c);
            REQUIRE(b->positives.src == c->positives.src);
            REQUIRE(b->negatives.dst == c->negatives.dst);
            REQUIRE(fingerprint(b->blocks) == fingerprint(c->blocks));
            const size_t B = b->positives.src.size();
            REQUIRE(b->negatives.src.size() == 3 * B);
            for (size_t i = 0; i < B; ++i) {
                seen.insert({b->positives.src[i], b->positives.dst[i]});
                for (size_t k = 0; k < 3; ++k) {
                    const int nu = b->negatives.src[3 * i + k], nv = b->negatives.dst[3 * i + k];
                    REQUIRE_FALSE(has_edge(g, cites, nu, nv));
                    REQUIRE_FALSE((nu == b->positives.src[i] && nv == b->positives.dst[i]));
                    if (mode == Negatives::corrupt_tail) REQUIRE(nu == b->positives.src[i]);
                }
            }
            // the seed rows address each pair's end points
            const std::vector<int>& paper_seeds = b->seeds.seeds.at("paper");
            for (size_t i = 0; i < B; ++i) {
                REQUIRE(paper_seeds[size_t(b->seeds.src_row[0][i])] == b->positives.src[i]);
                REQUIRE(paper_seeds[size_t(b->seeds.dst_row[0][i])] == b->positives.dst[i]);
                REQUIRE(paper_seeds[size_t(b->seeds.dst_row[1][3 * i])] == b->negatives.dst[3 * i]);
            }
            // no block holds a positive edge or its reverse (every edge kept: fanout -1)
            std::set<std::pair<int, int>> pos;
            for (size_t i = 0; i < B; ++i) pos.insert({b->positives.src[i], b->positives.dst[i]});
            size_t kept = 0;
            for (size_t k = 0; k < b->blocks.blocks.size(); ++k) {
                const HeteroGraph& blk = b->blocks.blocks[k];
                const auto& src_ids = b->blocks.src_ids[k][0];
                for (int r : {cites, rev}) {
                    const Relation& br = blk.relation(r);
                    kept += br.src.size();
                    for (size_t e = 0; e < br.src.size(); ++e) {
                        const int s = src_ids[size_t(br.src[e])], d = src_ids[size_t(br.dst[e])];
                        REQUIRE(pos.count(r == cites ? std::make_pair(s, d) : std::make_pair(d, s)) == 0);
                    }
                }
            }
            REQUIRE(kept > 0);
        }
        REQUIRE(!off.next());
        REQUIRE(seen.size() == u.size());  // every training pair once, the held-out one too
        REQUIRE(seen.count({held_u, held_v}) == 1);
    }
}

TEST_CASE("loaders refuse bad arguments by name", "[loader][errors]") {
    const HeteroGraph g = papers(3);
    const int R = g.schema().num_edge_types();
    const std::vector<std::vector<int>> fan{std::vector<int>(size_t(R), 2)};
    LoaderOptions opt;
    REQUIRE(error_of([&] { NodeLoader(g, "venue", {0}, fan, opt); }) == "NodeLoader: no node type 'venue' in the schema");
    REQUIRE(error_of([&] { NodeLoader(g, "paper", {}, fan, opt); }) == "NodeLoader: nothing to iterate over (no ids)");
    REQUIRE(error_of([&] { NodeLoader(g, "paper", {3, 60}, fan, opt); }) == "NodeLoader: ids[1] = 60 is outside [0, 60)");
    REQUIRE(error_of([&] { NodeLoader(g, "paper", {3, 3}, fan, opt); }) == "NodeLoader: id 3 is given twice");
    REQUIRE(error_of([&] { NodeLoader(g, "paper", {3}, {{1, 2}}, opt); }) ==
            "NodeLoader: fanouts[0] has 2 entries, the schema has 4 edge types");
    opt.batch_size = 0;
    REQUIRE(error_of([&] { NodeLoader(g, "paper", {3}, fan, opt); }) ==
            "NodeLoader: batch_size = 0 is not allowed (at least 1)");
    REQUIRE(error_of([&] {
                NodeLoader l(g, "paper", {3}, fan, {});
                l.next();
            }) == "NodeLoader: next() before start_epoch()");
    EdgeLoaderOptions eo;
    eo.negatives = -1;
    REQUIRE(error_of([&] { EdgeLoader(g, 0, {1}, {2}, fan, eo); }) ==
            "EdgeLoader: negatives = -1 is not allowed (0 or more per positive)");
    REQUIRE(error_of([&] { EdgeLoader(g, 0, {1, 2}, {2}, fan, {}); }) == "EdgeLoader: 2 sources but 1 destinations");
    REQUIRE(error_of([&] { EdgeLoader(g, 1, {20}, {2}, fan, {}); }) == "EdgeLoader: src[0] = 20 is outside [0, 20)");
    REQUIRE(error_of([&] { EdgeLoader(g, 9, {1}, {2}, fan, {}); }).find("EdgeLoader") == 0);
    // a source linked to every destination has no tail to corrupt
    auto s = std::make_shared<Schema>();
    s->add_node_type("a");
    s->add_node_type("b");
    s->add_edge_type("a", "to", "b");
    const HeteroGraph full(s, {1, 3}, {{0, {0, 0, 0}, {0, 1, 2}}});
    EdgeLoader l(full, 0, {0}, {1}, {{-1}}, {});
    l.start_epoch(0);
    REQUIRE(error_of([&] { l.next(); }) == "EdgeLoader: source 0 of (a, to, b) is linked to every destination: no tail to corrupt");
}
