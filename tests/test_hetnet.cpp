// Team graphs, the HetNet policy and its critics.
#include "autograd/ops.h"
#include "env/grid_game.h"
#include "io/safetensors.h"
#include "rl/policy/hetnet.h"
#include "rl/policy/team_graph.h"

#include <cstdio>
#include <filesystem>

#include <catch2/catch.hpp>

using namespace hn;
using namespace hn::rl;
using hn::graph::HeteroGraph;
using hn::graph::Relation;

namespace {

std::vector<Matf> run_policy(HetNetPolicy& pol, const env::VecEnv& venv, bool with_state, int steps = 2) {
    Tape<float> tape;
    PolicyMemory mem = pol.initial_memory(tape, venv.batch());
    PolicyOutput out;
    for (int s = 0; s < steps; ++s) out = pol.forward(tape, venv, mem, with_state);
    std::vector<Matf> lp;
    for (auto& v : out.log_probs) lp.push_back(v.value());
    return lp;
}

}  // namespace

// ---------------------------------------------------------------- team graphs
TEST_CASE("team graphs: fully connected between distinct agents, one-way into the state node", "[graph][team]") {
    TeamLayout L{{"P", "A"}, {2, 1}, true, false};
    auto s = team_schema(L);
    REQUIRE(s->num_node_types() == 3);
    REQUIRE(s->edge_type_str(s->edge_type_between(0, 1)) == "(P, p2a, A)");
    REQUIRE(s->edge_types_into(s->node_type("P")).size() == 2);  // S never sends
    HeteroGraph g = team_graphs(s, L, 4);
    REQUIRE(g.num_nodes(0) == 8);
    REQUIRE(g.num_nodes(1) == 4);
    REQUIRE(g.num_nodes(2) == 4);
    REQUIRE(g.num_edges(s->edge_type("P", "p2p", "P")) == 4 * 2);  // 2 ordered pairs per team, no self edges
    REQUIRE(g.num_edges(s->edge_type("P", "p2a", "A")) == 4 * 2);
    REQUIRE(g.num_edges(s->edge_type("A", "a2p", "P")) == 4 * 2);
    REQUIRE(g.num_edges(s->edge_type("A", "a2a", "A")) == 0);      // a single capture agent talks to no other A
    REQUIRE(g.num_edges(s->edge_type("P", "p2s", "S")) == 4 * 2);
    const Relation& p2p = g.relation(s->edge_type("P", "p2p", "P"));
    for (int e = 0; e < p2p.num_edges(); ++e) {
        REQUIRE(p2p.src[size_t(e)] != p2p.dst[size_t(e)]);
        REQUIRE(p2p.src[size_t(e)] / 2 == p2p.dst[size_t(e)] / 2);  // same team
    }
    // one state node per class: P feeds S 2b, A feeds S 2b+1
    TeamLayout L2{{"P", "A"}, {2, 1}, true, true};
    HeteroGraph g2 = team_graphs(team_schema(L2), L2, 3);
    REQUIRE(g2.num_nodes(2) == 6);
    REQUIRE(g2.relation(g2.schema().edge_type("A", "a2s", "S")).dst == std::vector<int>{1, 3, 5});
}

TEST_CASE("team graphs by communication range keep only agents within reach", "[graph][team]") {
    TeamLayout L{{"P", "A"}, {2, 1}, false, false};
    auto s = team_schema(L);
    // team 0: P0 (0,0), P1 (0,1), A0 (4,4); team 1: all within 1
    std::vector<std::array<int, 2>> pos = {{0, 0}, {0, 1}, {4, 4}, {2, 2}, {2, 3}, {3, 2}};
    HeteroGraph g = team_graphs(s, L, 2, pos, 1.0);
    REQUIRE(g.num_edges(s->edge_type("P", "p2p", "P")) == 4);  // both teams' P pairs are adjacent
    const Relation& p2a = g.relation(s->edge_type("P", "p2a", "A"));
    REQUIRE(p2a.num_edges() == 1);  // team 1: P0 (2,2) -> A (3,2) only; (2,3)-(3,2) is sqrt(2) away
    REQUIRE(p2a.src[0] == 2);
    REQUIRE(p2a.dst[0] == 1);
    REQUIRE_THROWS_WITH(team_graphs(s, L, 2, {}, 1.0), "team graph: need 6 agent positions for range edges, got 0");
}

TEST_CASE("HetNet: per-class policies and every critic have the documented shapes", "[hetnet]") {
    for (CriticKind ck : {CriticKind::centralized, CriticKind::per_class, CriticKind::per_agent}) {
        INFO("critic " << to_string(ck));
        env::VecEnv venv(env::GridGame(env::EnvConfig::pcp()), 4, 1);
        ParamStore<float> ps;
        Rng rng(1);
        HetNetConfig cfg;
        cfg.critic = ck;
        HetNetPolicy pol(ps, venv.team(), cfg, rng);
        Tape<float> tape;
        PolicyMemory mem = pol.initial_memory(tape, 4);
        PolicyOutput out = pol.forward(tape, venv, mem);
        out = pol.forward(tape, venv, mem);  // a second step, so the recurrent weights matter too
        REQUIRE(out.log_probs[0].rows() == 8);
        REQUIRE(out.log_probs[0].cols() == 5);
        REQUIRE(out.log_probs[1].rows() == 4);
        REQUIRE(out.log_probs[1].cols() == 6);
        for (auto& lp : out.log_probs)
            REQUIRE(lp.value().array().exp().rowwise().sum().isApprox(Eigen::ArrayXf::Ones(lp.rows()), 1e-5f));
        if (ck == CriticKind::centralized) {
            REQUIRE(out.values.size() == 1);
            REQUIRE(out.values[0].rows() == 4);
        } else if (ck == CriticKind::per_class) {
            REQUIRE(out.values.size() == 2);
            REQUIRE(out.values[1].rows() == 4);
        } else {
            REQUIRE(out.values[0].rows() == 8);
            REQUIRE(out.values[1].rows() == 4);
        }
        // every parameter receives a gradient from policy + critic
        std::vector<Var<float>> terms;
        for (auto& v : out.log_probs) terms.push_back(sum(v));
        for (auto& v : out.values) terms.push_back(sum(v));
        ps.zero_grad();
        tape.backward(sum(concat_cols(terms)));
        for (auto& p : ps) {
            INFO(p.name);
            if (p.name.find(".A-a2a-A.") != std::string::npos) continue;  // one capture agent: no a2a edges
            // a softmax over a single incoming edge is constant 1: relations whose destinations all have
            // in-degree 1 (p2p and a2p into each predator, a2s) give their attention vectors no gradient
            const bool attention = p.name.find(".a_src") != std::string::npos || p.name.find(".a_dst") != std::string::npos;
            if (attention && (p.name.find("P-p2p-P") != std::string::npos || p.name.find("A-a2p-P") != std::string::npos ||
                              p.name.find("A-a2s-S") != std::string::npos))
                continue;
            REQUIRE(p.grad.cwiseAbs().maxCoeff() > 0.0f);
        }
    }
}

TEST_CASE("HetNet: dropping the state summary node leaves every action distribution unchanged", "[hetnet]") {
    for (int layers : {2, 3}) {
        env::VecEnv venv(env::GridGame(env::EnvConfig::pcp()), 6, 3);
        ParamStore<float> ps;
        Rng rng(2);
        HetNetConfig cfg;
        cfg.layers = layers;
        HetNetPolicy pol(ps, venv.team(), cfg, rng);
        auto with = run_policy(pol, venv, true);
        auto without = run_policy(pol, venv, false);
        REQUIRE(with.size() == without.size());
        for (size_t c = 0; c < with.size(); ++c) REQUIRE(with[c] == without[c]);  // bit for bit
    }
}

TEST_CASE("HetNet: agents communicate over the graph, and a range of 0 cuts them off", "[hetnet]") {
    env::EnvConfig ec = env::EnvConfig::pcp();
    const env::GridGame game(ec);
    env::VecEnv a(game, 1, 5), b(game, 1, 5);
    // same start except the capture agent's cell
    env::StartConfig s1{{0, 0}, {{0, 4}, {1, 4}, {4, 0}}}, s2{{0, 0}, {{0, 4}, {1, 4}, {4, 1}}};
    a.reset({env::GridGame::to_start(s1)});
    b.reset({env::GridGame::to_start(s2)});
    for (double range : {-1.0, 0.0}) {
        ParamStore<float> ps;
        Rng rng(4);
        HetNetConfig cfg;
        cfg.comm_range = range;
        HetNetPolicy pol(ps, game.team(), cfg, rng);
        auto la = run_policy(pol, a, true, 1), lb = run_policy(pol, b, true, 1);
        // predator 0's own observation is identical in both (prey and capture agent are outside its window)
        REQUIRE(a.obs(0).row(0) == b.obs(0).row(0));
        if (range < 0)
            REQUIRE_FALSE(la[0].row(0).isApprox(lb[0].row(0)));  // it heard about the capture agent
        else
            REQUIRE(la[0].row(0) == lb[0].row(0));  // no edges: nothing reaches it
    }
}

TEST_CASE("HetNet without communication: no agent hears another, while the critic still hears all", "[hetnet]") {
    env::EnvConfig ec = env::EnvConfig::pcp();
    const env::GridGame game(ec);
    env::VecEnv a(game, 1, 5), b(game, 1, 5);
    env::StartConfig s1{{0, 0}, {{0, 4}, {1, 4}, {4, 0}}}, s2{{0, 0}, {{0, 4}, {1, 4}, {4, 1}}};
    a.reset({env::GridGame::to_start(s1)});
    b.reset({env::GridGame::to_start(s2)});
    for (bool comm : {true, false}) {
        ParamStore<float> ps;
        Rng rng(4);
        HetNetConfig cfg;
        cfg.comm = comm;
        HetNetPolicy pol(ps, game.team(), cfg, rng);
        Tape<float> tape;
        PolicyMemory ma = pol.initial_memory(tape, 1);
        PolicyOutput oa = pol.forward(tape, a, ma);
        PolicyMemory mb = pol.initial_memory(tape, 1);
        PolicyOutput ob = pol.forward(tape, b, mb);
        REQUIRE(a.obs(0).row(0) == b.obs(0).row(0));
        if (comm) REQUIRE_FALSE(oa.log_probs[0].value().row(0).isApprox(ob.log_probs[0].value().row(0)));
        else REQUIRE(oa.log_probs[0].value().row(0) == ob.log_probs[0].value().row(0));
        // the capture agent's own view changed; the A-class state node's value follows it either way
        REQUIRE_FALSE(oa.values[1].value().isApprox(ob.values[1].value()));
    }
}

TEST_CASE("HetNet runs on PP (no capture agents) and refuses a mismatched environment", "[hetnet][errors]") {
    env::VecEnv pp(env::GridGame(env::EnvConfig::pp()), 3, 1);
    ParamStore<float> ps;
    Rng rng(1);
    HetNetPolicy pol(ps, pp.team(), HetNetConfig{}, rng);
    auto lp = run_policy(pol, pp, true);
    REQUIRE(lp[0].rows() == 9);
    REQUIRE(lp[1].rows() == 0);
    env::VecEnv pcp(env::GridGame(env::EnvConfig::pcp()), 3, 1);
    Tape<float> tape;
    PolicyMemory mem = pol.initial_memory(tape, 3);
    REQUIRE_THROWS_WITH(pol.forward(tape, pcp, mem), "HetNet: the environment's team or observation size differs from the model's");
    HetNetConfig bad;
    bad.layers = 4;
    ParamStore<float> ps2;
    REQUIRE_THROWS_WITH(HetNetPolicy(ps2, pp.team(), bad, rng), "HetNet: layers = 4 is not allowed (2 or 3)");
}

TEST_CASE("HetNet: a saved checkpoint restores the same policy bit for bit", "[hetnet][checkpoint]") {
    env::VecEnv venv(env::GridGame(env::EnvConfig::pcp()), 3, 9);
    ParamStore<float> a, b;
    Rng r1(1), r2(2);
    HetNetPolicy pa(a, venv.team(), HetNetConfig{}, r1), pb(b, venv.team(), HetNetConfig{}, r2);
    const std::string path = (std::filesystem::temp_directory_path() / "hetnet-test-policy.safetensors").string();
    io::save_params(path, a);
    REQUIRE_FALSE(run_policy(pa, venv, true)[0] == run_policy(pb, venv, true)[0]);
    io::load_params(path, b);
    auto la = run_policy(pa, venv, true), lb = run_policy(pb, venv, true);
    for (size_t c = 0; c < la.size(); ++c) REQUIRE(la[c] == lb[c]);
    std::remove(path.c_str());
}
