// Predator-Prey / Predator-Capture-Prey: every rule of docs/method.md section 6.
#include "env/eval_set.h"
#include "env/presets.h"
#include "env/policies.h"
#include "env/render.h"
#include "io/file.h"
#include "rl/eval/evaluate.h"

#include <catch2/catch.hpp>
#include <omp.h>

#include <deque>
#include <set>
#include <tuple>

using namespace hn;
using namespace hn::env;

namespace {

// The grid's starts by name (env::load_starts through the grid game), as cells.
std::vector<StartConfig> grid_load(const std::string& spec, const EnvConfig& cfg, int episodes = 0) {
    const GridGame game(cfg);
    std::vector<StartConfig> v;
    for (const Start& s : load_starts(game, spec, episodes)) v.push_back(game.from_start(s));
    return v;
}

rl::EvalResult eval_on(const EnvConfig& cfg, Policy& policy, const std::vector<StartConfig>& starts, uint64_t seed,
                       const std::string& name, const std::string& set) {
    std::vector<Start> v;
    for (const StartConfig& s : starts) v.push_back(GridGame::to_start(s));
    return rl::evaluate(GridGame(cfg), policy, v, seed, name, set);
}

// A PCP world (P0, P1, A0) with the given cells.
World make_world(const EnvConfig& cfg, Cell prey, std::vector<Cell> agents) {
    World w;
    reset_world(w, cfg, StartConfig{prey, std::move(agents)});
    return w;
}

std::vector<float> step(World& w, const EnvConfig& cfg, std::vector<int> actions) {
    team_of(cfg).check_actions(actions.data());
    std::vector<float> r(static_cast<size_t>(cfg.n_agents()));
    step_world(w, cfg, actions.data(), r.data());
    return r;
}

std::vector<float> observe(const World& w, const EnvConfig& cfg, int agent) {
    std::vector<unsigned char> counts;
    count_agents(w, cfg, counts);
    std::vector<float> row(static_cast<size_t>(cfg.obs_width(cfg.class_of(agent))));
    encode_obs(w, cfg, counts, agent, row.data());
    return row;
}

// The 4 class channels [capture, outside, prey, predators] of window cell (dr, dc) around the agent.
std::array<float, 4> class_channels(const std::vector<float>& row, const EnvConfig& cfg, int cls, int dr, int dc) {
    const int v = cfg.window_radius(cls);
    const int k = (dr + v) * (2 * v + 1) + (dc + v);
    const float* cell = row.data() + k * cfg.cell_width() + cfg.dim * cfg.dim;
    return {cell[0], cell[1], cell[2], cell[3]};
}

const float* position_block(const std::vector<float>& row, const EnvConfig& cfg, int cls, int dr, int dc) {
    const int v = cfg.window_radius(cls);
    return row.data() + ((dr + v) * (2 * v + 1) + (dc + v)) * cfg.cell_width();
}

}  // namespace

TEST_CASE("presets follow the paper: PP is 3 predators, PCP is 2 predators + 1 capture agent, 5x5, vision 0, 80 steps",
          "[env]") {
    EnvConfig pp = EnvConfig::pp(), pcp = EnvConfig::pcp();
    REQUIRE(pp.n_predators == 3);
    REQUIRE(pp.n_capture == 0);
    REQUIRE(pcp.n_predators == 2);
    REQUIRE(pcp.n_capture == 1);
    REQUIRE(pcp.dim == 5);
    REQUIRE(pp.vision == 0);
    REQUIRE(pcp.vision == 0);
    REQUIRE(pp.max_steps == 80);
    REQUIRE(pcp.max_steps == 80);
    REQUIRE(pcp.obs_width(0) == 1 * 29);  // a predator sees only its own cell
    REQUIRE(pcp.obs_width(1) == 1 * 29);
    REQUIRE(pcp.n_actions(0) == 5);
    REQUIRE(pcp.n_actions(1) == 6);
}

TEST_CASE("moves: UP/RIGHT/DOWN/LEFT/STAY, and moves off the grid leave the agent in place", "[env]") {
    EnvConfig cfg = EnvConfig::pcp();
    World w = make_world(cfg, {2, 2}, {{0, 0}, {4, 4}, {0, 4}});
    step(w, cfg, {UP, DOWN, RIGHT});  // all three push against a wall
    REQUIRE(w.pos[0] == Cell{0, 0});
    REQUIRE(w.pos[1] == Cell{4, 4});
    REQUIRE(w.pos[2] == Cell{0, 4});
    step(w, cfg, {LEFT, RIGHT, UP});
    REQUIRE(w.pos[0] == Cell{0, 0});
    REQUIRE(w.pos[1] == Cell{4, 4});
    REQUIRE(w.pos[2] == Cell{0, 4});
    step(w, cfg, {DOWN, UP, LEFT});
    REQUIRE(w.pos[0] == Cell{1, 0});
    REQUIRE(w.pos[1] == Cell{3, 4});
    REQUIRE(w.pos[2] == Cell{0, 3});
    step(w, cfg, {RIGHT, LEFT, STAY});
    REQUIRE(w.pos[0] == Cell{1, 1});
    REQUIRE(w.pos[1] == Cell{3, 3});
    REQUIRE(w.pos[2] == Cell{0, 3});
    step(w, cfg, {STAY, STAY, DOWN});
    REQUIRE(w.pos[2] == Cell{1, 3});
}

TEST_CASE("a predator that reaches the prey is done and ignores further actions", "[env]") {
    EnvConfig cfg = EnvConfig::pcp();
    World w = make_world(cfg, {2, 2}, {{2, 1}, {4, 4}, {0, 0}});
    step(w, cfg, {RIGHT, STAY, STAY});
    REQUIRE(w.pos[0] == Cell{2, 2});
    REQUIRE(w.done[0]);
    for (int a : {UP, RIGHT, DOWN, LEFT}) {
        step(w, cfg, {a, STAY, STAY});
        REQUIRE(w.pos[0] == Cell{2, 2});
    }
}

TEST_CASE("CAPTURE succeeds only on the prey's cell; a capture agent on the prey stays there", "[env]") {
    EnvConfig cfg = EnvConfig::pcp();
    World w = make_world(cfg, {2, 2}, {{0, 0}, {4, 4}, {2, 1}});
    step(w, cfg, {STAY, STAY, CAPTURE});  // next to the prey: nothing happens
    REQUIRE_FALSE(w.done[2]);
    REQUIRE(w.pos[2] == Cell{2, 1});
    step(w, cfg, {STAY, STAY, RIGHT});  // onto the prey: not done yet
    REQUIRE(w.pos[2] == Cell{2, 2});
    REQUIRE_FALSE(w.done[2]);
    step(w, cfg, {STAY, STAY, UP});  // moves are ignored on the prey
    REQUIRE(w.pos[2] == Cell{2, 2});
    REQUIRE_FALSE(w.done[2]);
    step(w, cfg, {STAY, STAY, CAPTURE});
    REQUIRE(w.done[2]);
}

TEST_CASE("a predator may not CAPTURE: its actions are 0..4", "[env][errors]") {
    EnvConfig cfg = EnvConfig::pcp();
    std::vector<int> bad = {CAPTURE, STAY, STAY};
    REQUIRE_THROWS_WITH(team_of(cfg).check_actions(bad.data()),
                        "environment: agent 0 (class P) got action 5; allowed 0..4");
    std::vector<int> bad2 = {STAY, STAY, 6};
    REQUIRE_THROWS_WITH(team_of(cfg).check_actions(bad2.data()),
                        "environment: agent 2 (class A) got action 6; allowed 0..5");
}

TEST_CASE("mixed rewards: -0.05 per agent per step until it is done, 0 from the step it is done", "[env]") {
    EnvConfig cfg = EnvConfig::pcp();
    World w = make_world(cfg, {2, 2}, {{2, 1}, {0, 0}, {2, 3}});
    auto r = step(w, cfg, {RIGHT, STAY, LEFT});  // P0 reaches; A0 onto the prey but not captured
    REQUIRE(r == std::vector<float>{0.0f, -0.05f, -0.05f});
    r = step(w, cfg, {STAY, STAY, CAPTURE});
    REQUIRE(r == std::vector<float>{0.0f, -0.05f, 0.0f});
    r = step(w, cfg, {STAY, DOWN, CAPTURE});
    REQUIRE(r == std::vector<float>{0.0f, -0.05f, 0.0f});
    REQUIRE(w.episode_reward[1] == Approx(-0.15f));
    REQUIRE(w.episode_reward[2] == Approx(-0.05f));
}

TEST_CASE("cooperative and competitive rewards pay agents on the prey", "[env]") {
    EnvConfig cfg = EnvConfig::pp();
    cfg.reward = RewardMode::cooperative;
    World w = make_world(cfg, {2, 2}, {{2, 1}, {2, 3}, {0, 0}});
    auto r = step(w, cfg, {RIGHT, LEFT, STAY});
    REQUIRE(r[0] == Approx(0.10f));  // 0.05 x 2 agents on the prey
    REQUIRE(r[1] == Approx(0.10f));
    REQUIRE(r[2] == Approx(-0.05f));
    cfg.reward = RewardMode::competitive;
    w = make_world(cfg, {2, 2}, {{2, 1}, {2, 3}, {0, 0}});
    r = step(w, cfg, {RIGHT, LEFT, STAY});
    REQUIRE(r[0] == Approx(0.025f));  // 0.05 shared by 2
    REQUIRE(r[2] == Approx(-0.05f));
}

TEST_CASE("the episode ends when every P reached the prey and every A captured", "[env]") {
    EnvConfig cfg = EnvConfig::pcp();
    World w = make_world(cfg, {2, 2}, {{2, 1}, {2, 3}, {1, 2}});
    step(w, cfg, {RIGHT, LEFT, DOWN});  // both predators done, A on the prey
    REQUIRE_FALSE(w.over);
    step(w, cfg, {STAY, STAY, CAPTURE});
    REQUIRE(w.over);
    REQUIRE(success(w));
    REQUIRE(w.t == 2);
}

TEST_CASE("a failed episode ends at max_steps and counts max_steps", "[env]") {
    EnvConfig cfg = EnvConfig::pcp();
    cfg.max_steps = 7;
    VecEnv venv(GridGame(cfg), 1, 3, /*auto_reset=*/false);
    std::vector<int> stay(3, STAY);
    int steps = 0;
    while (!venv.all_over()) {
        venv.step(stay);
        ++steps;
    }
    REQUIRE(steps == 7);
    REQUIRE(venv.finished().size() == 1);
    REQUIRE(venv.finished()[0].steps == 7);
    REQUIRE_FALSE(venv.finished()[0].success);
    REQUIRE(venv.finished()[0].mean_reward == Approx(-0.35f));
    venv.step(stay);  // an over env stays over and pays nothing
    REQUIRE(venv.rewards().isZero());
    REQUIRE(venv.finished().empty());
}

TEST_CASE("observation: position one-hots, counts, and outside padding", "[env][obs]") {
    EnvConfig cfg = EnvConfig::pcp();
    cfg.vision = 2;  // the easy variant: a 5x5 window
    // P0 in the corner (0,0); P1 at (1,1); A0 at (0,1); prey at (2,2)
    World w = make_world(cfg, {2, 2}, {{0, 0}, {1, 1}, {0, 1}});
    auto row = observe(w, cfg, 0);
    REQUIRE(row.size() == 725u);
    // window cell (-2,-2) is outside: no position, outside = 1
    const float* out_pos = position_block(row, cfg, 0, -2, -2);
    for (int k = 0; k < 25; ++k) REQUIRE(out_pos[k] == 0.0f);
    REQUIRE(class_channels(row, cfg, 0, -2, -2) == std::array<float, 4>{0, 1, 0, 0});
    REQUIRE(class_channels(row, cfg, 0, 0, -1) == std::array<float, 4>{0, 1, 0, 0});
    // the agent's own cell: position one-hot of cell 0, one predator (itself)
    const float* own = position_block(row, cfg, 0, 0, 0);
    REQUIRE(own[0] == 1.0f);
    for (int k = 1; k < 25; ++k) REQUIRE(own[k] == 0.0f);
    REQUIRE(class_channels(row, cfg, 0, 0, 0) == std::array<float, 4>{0, 0, 0, 1});
    REQUIRE(class_channels(row, cfg, 0, 0, 1) == std::array<float, 4>{1, 0, 0, 0});  // the capture agent
    REQUIRE(class_channels(row, cfg, 0, 1, 1) == std::array<float, 4>{0, 0, 0, 1});  // P1
    REQUIRE(class_channels(row, cfg, 0, 2, 2) == std::array<float, 4>{0, 0, 1, 0});  // the prey
    REQUIRE(position_block(row, cfg, 0, 2, 2)[2 * 5 + 2] == 1.0f);
    // two agents in one cell are counted
    World w2 = make_world(cfg, {4, 4}, {{1, 1}, {0, 0}, {0, 1}});
    step(w2, cfg, {UP, STAY, STAY});  // P0 onto (0,1) with A0
    auto row2 = observe(w2, cfg, 1);
    REQUIRE(class_channels(row2, cfg, 0, 0, 1) == std::array<float, 4>{1, 0, 0, 1});
}

TEST_CASE("blind capture agents keep position one-hots and see -1 in every class channel", "[env][obs]") {
    EnvConfig cfg = EnvConfig::pcp();
    cfg.vision = 2;  // the easy variant: a 5x5 window
    World w = make_world(cfg, {0, 2}, {{0, 0}, {1, 1}, {0, 1}});
    auto row = observe(w, cfg, 2);
    for (int dr = -2; dr <= 2; ++dr)
        for (int dc = -2; dc <= 2; ++dc) REQUIRE(class_channels(row, cfg, 1, dr, dc) == std::array<float, 4>{-1, -1, -1, -1});
    REQUIRE(position_block(row, cfg, 1, 0, 0)[1] == 1.0f);   // its own cell (0,1)
    REQUIRE(position_block(row, cfg, 1, 1, 1)[7] == 1.0f);   // (1,2)
    const float* outside = position_block(row, cfg, 1, -1, 0);
    for (int k = 0; k < 25; ++k) REQUIRE(outside[k] == 0.0f);
}

TEST_CASE("blinding does not leak into the predators' views", "[env][obs]") {
    EnvConfig cfg = EnvConfig::pcp();
    cfg.vision = 2;  // the easy variant: a 5x5 window
    World w = make_world(cfg, {0, 2}, {{0, 0}, {1, 1}, {0, 1}});
    VecEnv venv(GridGame(cfg), 1, 1, false);
    venv.reset({GridGame::to_start(StartConfig{{0, 2}, {{0, 0}, {1, 1}, {0, 1}}})});
    // the predators' rows in the batch are exactly the single-world encoding, which has no -1 anywhere
    for (int p = 0; p < 2; ++p) {
        auto row = observe(w, cfg, p);
        REQUIRE(*std::min_element(row.begin(), row.end()) == 0.0f);
        Eigen::Map<const Eigen::RowVectorXf> expect(row.data(), static_cast<Eigen::Index>(row.size()));
        REQUIRE(venv.obs(0).row(p) == expect);
    }
    REQUIRE(class_channels(observe(w, cfg, 0), cfg, 0, 0, 1) == std::array<float, 4>{1, 0, 0, 0});
    REQUIRE(venv.obs(1).minCoeff() == -1.0f);
}

TEST_CASE("a capture agent with vision sees normally, with its own window size", "[env][obs]") {
    EnvConfig cfg = EnvConfig::pcp();
    cfg.capture_vision = 1;
    REQUIRE(cfg.obs_width(1) == 9 * 29);
    World w = make_world(cfg, {0, 2}, {{0, 0}, {1, 1}, {0, 1}});
    auto row = observe(w, cfg, 2);
    REQUIRE(row.size() == 9u * 29u);
    REQUIRE(class_channels(row, cfg, 1, 0, 1) == std::array<float, 4>{0, 0, 1, 0});   // prey at (0,2)
    REQUIRE(class_channels(row, cfg, 1, -1, 0) == std::array<float, 4>{0, 1, 0, 0});  // outside
    REQUIRE(class_channels(row, cfg, 1, 0, 0) == std::array<float, 4>{1, 0, 0, 0});   // itself
}

TEST_CASE("start cells are distinct and uniformly drawn", "[env]") {
    EnvConfig cfg = EnvConfig::pcp();
    Rng rng(11);
    std::vector<int> prey_hits(25, 0);
    const int draws = 25000;
    for (int k = 0; k < draws; ++k) {
        StartConfig s = sample_start(cfg, rng);
        std::set<Cell> cells(s.agents.begin(), s.agents.end());
        cells.insert(s.prey);
        REQUIRE(cells.size() == 4u);
        ++prey_hits[static_cast<size_t>(s.prey[0] * 5 + s.prey[1])];
    }
    // each cell expects 1000 hits, sd ~31: allow 5 sd
    for (int h : prey_hits) REQUIRE(std::abs(h - 1000) < 160);
}

TEST_CASE("a batch gives identical results at 1 and 2 threads", "[env][determinism]") {
    auto run = [](int threads) {
        omp_set_num_threads(threads);
        EnvConfig cfg = EnvConfig::pcp();
        cfg.vision = 2;  // wide windows: more of each observation to compare
        VecEnv venv(GridGame(cfg), 64, 99);
        RandomPolicy pol;
        std::vector<int> actions;
        std::vector<float> trace;
        for (int t = 0; t < 300; ++t) {
            pol.act(venv, actions);
            venv.step(actions);
            for (const EpisodeStats& s : venv.finished()) {
                trace.push_back(static_cast<float>(s.env));
                trace.push_back(static_cast<float>(s.steps));
                trace.push_back(s.mean_reward);
            }
        }
        trace.insert(trace.end(), venv.obs(0).data(), venv.obs(0).data() + venv.obs(0).size());
        trace.insert(trace.end(), venv.obs(1).data(), venv.obs(1).data() + venv.obs(1).size());
        return trace;
    };
    auto one = run(1);
    auto two = run(2);
    omp_set_num_threads(1);
    REQUIRE(one.size() > 64u * 725u * 3u);  // episodes finished, and every observation compared
    REQUIRE(one == two);
}

TEST_CASE("auto-reset records the finished episode and starts a new one", "[env]") {
    EnvConfig cfg = EnvConfig::pp();
    cfg.max_steps = 3;
    VecEnv venv(GridGame(cfg), 2, 5, /*auto_reset=*/true);
    std::vector<int> stay(6, STAY);
    venv.step(stay);
    venv.step(stay);
    REQUIRE(venv.finished().empty());
    venv.step(stay);
    REQUIRE(venv.finished().size() == 2u);
    REQUIRE(venv.ended(0));
    REQUIRE(venv.time_step(0) == 0);  // already restarted
    REQUIRE_FALSE(venv.over(0));
    venv.step(stay);
    REQUIRE(venv.finished().empty());
    REQUIRE_FALSE(venv.ended(0));
}

TEST_CASE("bad input: wrong action count, bad config, bad start are refused with a reason", "[env][errors]") {
    VecEnv venv(GridGame(EnvConfig::pcp()), 2, 1);
    REQUIRE_THROWS_WITH(venv.step({0, 0, 0}), "environment: got 3 actions for 2 environments x 3 agents");
    EnvConfig c = EnvConfig::pcp();
    c.dim = 1;
    REQUIRE_THROWS_WITH(c.validate(), "environment: dim = 1 is not allowed (2..64)");
    c = EnvConfig::pcp();
    c.n_predators = 24;
    REQUIRE_THROWS_AS(c.validate(), std::invalid_argument);
    World w;
    REQUIRE_THROWS_WITH(reset_world(w, EnvConfig::pcp(), StartConfig{{1, 1}, {{1, 1}, {0, 0}, {2, 2}}}),
                        "environment: an agent starts on the prey's cell");
    REQUIRE_THROWS_AS(reset_world(w, EnvConfig::pcp(), StartConfig{{1, 1}, {{0, 0}}}), std::invalid_argument);
}

// ---------------------------------------------------------------- oracle and evaluation set
namespace {
// Shortest path length by breadth-first search over the 4-neighbour grid.
int bfs_distance(int dim, Cell from, Cell to) {
    std::vector<int> dist(static_cast<size_t>(dim * dim), -1);
    std::deque<Cell> q = {from};
    dist[static_cast<size_t>(from[0] * dim + from[1])] = 0;
    while (!q.empty()) {
        Cell c = q.front();
        q.pop_front();
        if (c == to) return dist[static_cast<size_t>(c[0] * dim + c[1])];
        for (auto [dr, dc] : {std::pair{-1, 0}, {1, 0}, {0, -1}, {0, 1}}) {
            Cell n{c[0] + dr, c[1] + dc};
            if (n[0] < 0 || n[0] >= dim || n[1] < 0 || n[1] >= dim) continue;
            int& d = dist[static_cast<size_t>(n[0] * dim + n[1])];
            if (d < 0) {
                d = dist[static_cast<size_t>(c[0] * dim + c[1])] + 1;
                q.push_back(n);
            }
        }
    }
    return -1;
}
}  // namespace

TEST_CASE("the oracle finishes every evaluation episode in the brute-force minimum", "[env][oracle]") {
    for (EnvConfig cfg : {EnvConfig::pp(), EnvConfig::pcp()}) {
        const auto starts = eval_starts(cfg, kEvalSetSize);
        double brute = 0;
        for (const StartConfig& s : starts) {
            int need = 0;  // every agent walks its shortest path; a capture agent then needs one CAPTURE
            for (int i = 0; i < cfg.n_agents(); ++i)
                need = std::max(need, bfs_distance(cfg.dim, s.agents[static_cast<size_t>(i)], s.prey) +
                                          (cfg.class_of(i) == 1 ? 1 : 0));
            brute += std::min(need, cfg.max_steps);
        }
        brute /= kEvalSetSize;
        OraclePolicy oracle;
        rl::EvalResult r = rl::evaluate(GridGame(cfg), oracle, kEvalSetSize, 1, env::preset_name(cfg));
        INFO(r.summary());
        REQUIRE(r.success_rate == 1.0);
        REQUIRE(r.avg_steps == Approx(brute).epsilon(1e-12));
        RandomPolicy random;
        rl::EvalResult rr = rl::evaluate(GridGame(cfg), random, 100, 1, env::preset_name(cfg));
        REQUIRE(rr.avg_steps > 3 * r.avg_steps);  // the two reference points are far apart
    }
}

TEST_CASE("the committed evaluation sets are what the generator produces", "[env][evalset]") {
    for (const Preset& p : presets()) {
        const EnvConfig& cfg = p.config;
        const std::string file = std::string(cfg.n_capture ? "pcp_" : "pp_") + std::to_string(cfg.dim) + "x" +
                                 std::to_string(cfg.dim) + ".csv";
        INFO(p.name << ": " << file);
        const std::string committed = io::read_file(std::string(HETNET_SOURCE_DIR) + "/env/eval_sets/" + file);
        REQUIRE(committed == eval_set_csv(cfg, eval_starts(cfg, kEvalSetSize)));
    }
    // and PP's and PCP's lists differ
    REQUIRE(eval_starts(EnvConfig::pp(), 5)[0].prey != eval_starts(EnvConfig::pcp(), 5)[0].prey);
}

TEST_CASE("render draws every frame of a recorded episode", "[env][render]") {
    EnvConfig cfg = EnvConfig::pcp();
    OraclePolicy oracle;
    EpisodeRecord rec =
        record_episode(GridGame(cfg), GridGame::to_start(StartConfig{{2, 2}, {{2, 0}, {0, 2}, {4, 2}}}), oracle, 1);
    REQUIRE(rec.frames.size() == 4u);  // start + 3 steps (A needs 2 moves + CAPTURE)
    REQUIRE(rec.frames[0] ==
            ".    .    P    .    .    \n"
            ".    .    .    .    .    \n"
            "P    .    X    .    .    \n"
            ".    .    .    .    .    \n"
            ".    .    A    .    .    \n");
    std::ostringstream os;
    render_episode(rec, os);
    REQUIRE(os.str().find("step 3  actions: STAY STAY CAPTURE") != std::string::npos);
    REQUIRE(os.str().find("XPP* ") != std::string::npos);  // the prey, both predators and the captor
    REQUIRE(os.str().find("success after 3 steps") != std::string::npos);
}

TEST_CASE("the search team finishes every episode, between the oracle and random", "[env][search]") {
    for (EnvConfig cfg : {EnvConfig::pp(), EnvConfig::pcp()}) {
        SearchPolicy search;
        OraclePolicy oracle;
        RandomPolicy random;
        const auto starts = eval_starts(cfg, 200);
        const rl::EvalResult s = eval_on(cfg, search, starts, 1, "x", "ours");
        const rl::EvalResult s2 = eval_on(cfg, search, starts, 2, "x", "ours");
        const rl::EvalResult o = eval_on(cfg, oracle, starts, 1, "x", "ours");
        const rl::EvalResult r = eval_on(cfg, random, starts, 1, "x", "ours");
        REQUIRE(s.success_rate == 1.0);
        REQUIRE(s.avg_steps == s2.avg_steps);  // deterministic
        REQUIRE(s.avg_steps > o.avg_steps + 1.0);  // it must search: vision 0 hides the prey
        REQUIRE(s.avg_steps < 0.25 * r.avg_steps);
        // with vision 2 a predator sees almost the whole grid: search is nearly the oracle
        EnvConfig wide = cfg;
        wide.vision = 2;
        const rl::EvalResult sw = eval_on(wide, search, starts, 1, "x", "ours");
        REQUIRE(sw.avg_steps < s.avg_steps);
        REQUIRE(sw.avg_steps < o.avg_steps + 1.0);
    }
}

TEST_CASE("the search team does not know where an unseen prey is", "[env][search]") {
    EnvConfig cfg = EnvConfig::pcp();  // vision 0
    // the same agents; the prey in one of two cells nobody stands on
    const GridGame game(cfg);
    VecEnv a(game, 1, 1, false), b(game, 1, 1, false);
    a.reset({GridGame::to_start(StartConfig{{4, 4}, {{0, 0}, {0, 4}, {2, 2}}})});
    b.reset({GridGame::to_start(StartConfig{{4, 0}, {{0, 0}, {0, 4}, {2, 2}}})});
    SearchPolicy sa, sb;
    sa.begin_episodes(a);
    sb.begin_episodes(b);
    std::vector<int> xa, xb;
    sa.act(a, xa);
    sb.act(b, xb);
    REQUIRE(xa == xb);
    // once a predator's window covers the prey, everyone heads there
    EnvConfig seeing = cfg;
    seeing.vision = 1;
    VecEnv c(GridGame(seeing), 1, 1, false);
    c.reset({GridGame::to_start(StartConfig{{0, 1}, {{0, 0}, {4, 4}, {2, 1}}})});
    SearchPolicy sc;
    sc.begin_episodes(c);
    std::vector<int> xc;
    sc.act(c, xc);
    REQUIRE(xc == std::vector<int>{RIGHT, UP, UP});
}

TEST_CASE("start files: our CSV round-trips, the published sets load, bad rows are named", "[env][evalset][errors]") {
    const EnvConfig cfg = EnvConfig::pcp();
    const auto ours = eval_starts(cfg, 50);
    const GridGame game(cfg);
    const auto back = game.parse_starts(eval_set_csv(cfg, ours), "mem");
    REQUIRE(back.size() == ours.size());
    for (size_t k = 0; k < ours.size(); ++k) {
        REQUIRE(game.from_start(back[k]).prey == ours[k].prey);
        REQUIRE(game.from_start(back[k]).agents == ours[k].agents);
    }
    REQUIRE(grid_load("ours", cfg).size() == 100);
    for (EnvConfig c : {EnvConfig::pp(), EnvConfig::pcp()}) {
        const auto pub = grid_load("published", c);
        REQUIRE(pub.size() == 100);
        // as the source says: no two entities share a row or a column; the oracle's 5.77 / 5.33
        for (const StartConfig& s : pub) {
            std::vector<Cell> all = s.agents;
            all.push_back(s.prey);
            for (size_t i = 0; i < all.size(); ++i)
                for (size_t j = 0; j < i; ++j) {
                    REQUIRE(all[i][0] != all[j][0]);
                    REQUIRE(all[i][1] != all[j][1]);
                }
        }
        OraclePolicy oracle;
        const double want = c.n_capture ? 5.77 : 5.33;
        REQUIRE(eval_on(c, oracle, pub, 1, "x", "published").avg_steps == Approx(want).margin(0.005));
    }
    auto bad = [&](const std::string& text) {
        try {
            game.parse_starts(text, "f.csv");
        } catch (const std::invalid_argument& e) {
            return std::string(e.what());
        }
        return std::string("accepted");
    };
    REQUIRE(bad("0,1,1,2,2,3,3\n") == "f.csv: line 1: 7 columns, expected 9 (episode, then the 8 numbers of a grid "
                                      "start: prey_row .. A0_col)");
    REQUIRE(bad("episode\n0,1,1,2,2,3,3,4,4\n1,1,1,2,2,3,3,4,4.5\n") == "f.csv: line 3, column 9: 4.5 is not a whole number");
    REQUIRE(bad("0,1,1,2,2,3,3,4,\n") == "f.csv: line 1, column 9: '' is not a finite number");
    REQUIRE(bad("0,1,1,2,2,3,3,4,5\n") == "f.csv: line 1, column 9: 5 is outside the 5x5 grid (0..4) for A0");
    REQUIRE(bad("0,1,-1,2,2,3,3,4,4\n") == "f.csv: line 1, column 3: -1 is outside the 5x5 grid (0..4) for the prey");
    REQUIRE(bad("0,1,1,2,2,2,2,4,4\n") == "f.csv: line 1, column 6: P0 and P1 share the cell (2, 2)");
    REQUIRE(bad("episode,prey_row\n") == "f.csv: no start configurations in it");
    REQUIRE(bad("0,1,1,2,2,3,3,4,4\r\n") == "accepted");  // Windows line ends are fine
    REQUIRE_THROWS_WITH(grid_load("published", EnvConfig::pcp(), 101), Catch::Contains("has 100"));
    EnvConfig big = cfg;
    big.dim = 6;
    REQUIRE_THROWS_WITH(grid_load("published", big), Catch::Contains("not for a 6x6 grid with 2 predators + 1 capture"));
}

TEST_CASE("presets: one table, every name round-trips, unknown names are refused with the list", "[env][presets]") {
    REQUIRE(presets().size() == 7);
    for (const Preset& p : presets()) {
        INFO(p.name);
        REQUIRE(preset_name(*p.game()) == p.name);
        if (!p.grid()) continue;  // fc: FireCommander
        REQUIRE_NOTHROW(p.config.validate());
        REQUIRE(preset_name(p.config) == p.name);
        REQUIRE(&preset(p.name) == &p);
        REQUIRE(p.config.vision == 0);
        REQUIRE(p.config.capture_vision == -1);
    }
    REQUIRE(preset("pcp10").config.n_predators == 3);
    REQUIRE(preset("pcp10").config.n_capture == 2);
    REQUIRE(preset("pcp20").config.max_steps == 200);
    REQUIRE(preset("pp20").config.n_predators == 10);
    EnvConfig odd = EnvConfig::pcp();
    odd.dim = 7;
    REQUIRE(preset_name(odd) == "custom");
    REQUIRE(find_preset("pcp30") == nullptr);
    REQUIRE_THROWS_WITH(preset("pcp30"), "unknown environment 'pcp30' (known: pp, pcp, pp10, pcp10, pp20, pcp20 or fc)");
}

TEST_CASE("the published 10x10 and 20x20 sets: 100 starts in distinct rows and columns, read by both teams",
          "[env][evalset][presets]") {
    for (const char* name : {"pcp10", "pcp20"}) {
        const EnvConfig& cfg = preset(name).config;
        EnvConfig all_p = cfg;  // the PP team of the same size reads the capture agents as predators
        all_p.n_predators = cfg.n_agents();
        all_p.n_capture = 0;
        REQUIRE(preset_name(all_p) == "pp" + std::string(name).substr(3));  // pp10, pp20
        const auto pub = grid_load("published", cfg);
        const auto pub_p = grid_load("published", all_p);
        REQUIRE(pub.size() == 100);
        REQUIRE(pub_p.size() == 100);
        for (size_t k = 0; k < pub.size(); ++k) {
            REQUIRE(pub[k].prey == pub_p[k].prey);
            REQUIRE(pub[k].agents == pub_p[k].agents);
            std::vector<Cell> all = pub[k].agents;
            all.push_back(pub[k].prey);
            REQUIRE(int(all.size()) == cfg.n_agents() + 1);
            for (size_t i = 0; i < all.size(); ++i)
                for (size_t j = 0; j < i; ++j) {
                    REQUIRE(all[i][0] != all[j][0]);
                    REQUIRE(all[i][1] != all[j][1]);
                }
        }
    }
    // the first published 10x10 start, as the source file has it (entity order P0 P1 P2 A0 A1, prey)
    const auto first = grid_load("published", preset("pcp10").config, 1)[0];
    REQUIRE(first.prey == Cell{4, 4});
    REQUIRE(first.agents == std::vector<Cell>{{9, 6}, {1, 1}, {6, 5}, {7, 9}, {5, 0}});
    // a team of another size has no published set, and says which sizes do
    EnvConfig four = preset("pcp10").config;
    four.n_capture = 1;
    REQUIRE_THROWS_WITH(grid_load("published", four), Catch::Contains("10x10 with 5 agents") &&
                                                            Catch::Contains("not for a 10x10 grid with 3 predators + 1 capture"));
}

TEST_CASE("the search team on the published large sets: as the published reference team, every episode finished",
          "[env][search][presets]") {
    // the reference: a greedy perfectly-communicating search team averages 27.78 +- 0.91 steps on the
    // 10x10 set and 55.55 +- 1.81 on the 20x20 set; ours must agree within that standard error
    for (auto [name, want, se] : {std::tuple{"pcp10", 27.78, 0.91}, {"pcp20", 55.55, 1.81}}) {
        const EnvConfig& cfg = preset(name).config;
        SearchPolicy search;
        OraclePolicy oracle;
        const auto starts = grid_load("published", cfg);
        const rl::EvalResult s = eval_on(cfg, search, starts, 1, name, "published");
        const rl::EvalResult o = eval_on(cfg, oracle, starts, 1, name, "published");
        INFO(name << ": search " << s.avg_steps << ", oracle " << o.avg_steps);
        REQUIRE(s.success_rate == 1.0);
        REQUIRE(o.success_rate == 1.0);
        REQUIRE(s.avg_steps == Approx(want).margin(se));
        REQUIRE(o.avg_steps < 0.5 * s.avg_steps);  // vision 0 on a big grid: the search is most of the episode
    }
}
