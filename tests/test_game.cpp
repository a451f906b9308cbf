// The environment interface (env/game.h): teams, starts, start files, the registry, VecEnv on
// any game, and FireCommander behind it (its committed evaluation set, its search team).
#include "env/fire_game.h"
#include "env/grid_game.h"
#include "env/policies.h"
#include "env/presets.h"
#include "env/render.h"
#include "io/file.h"
#include "rl/eval/evaluate.h"
#include "rl/train/config.h"

#include <catch2/catch.hpp>

#include <sstream>

using namespace hn;
using namespace hn::env;

namespace {

Team two_classes() { return Team{{{"P", 2, 29, 5}, {"A", 1, 29, 6}}}; }

// Every observation row of a batch, step after step, under random actions.
std::vector<float> trace(VecEnv& venv, int steps) {
    RandomPolicy pol;
    std::vector<int> actions;
    std::vector<float> out;
    for (int t = 0; t < steps; ++t) {
        pol.act(venv, actions);
        venv.step(actions);
        for (int c = 0; c < venv.team().n_classes(); ++c)
            out.insert(out.end(), venv.obs(c).data(), venv.obs(c).data() + venv.obs(c).size());
        for (int b = 0; b < venv.batch(); ++b) out.push_back(venv.rewards()(b, 0));
    }
    return out;
}

}  // namespace

TEST_CASE("team: index helpers, equality and the refusals of validate", "[game]") {
    const Team t = two_classes();
    REQUIRE(t.n_agents() == 3);
    REQUIRE(t.first_agent(1) == 2);
    REQUIRE(t.class_of(0) == 0);
    REQUIRE(t.class_of(2) == 1);
    REQUIRE_THROWS_AS(t.class_of(3), std::out_of_range);
    REQUIRE(t == GridGame(EnvConfig::pcp()).team());  // 5x5, vision 0: 29 floats, 5 and 6 actions
    Team other = t;
    other.classes[1].n_actions = 5;
    REQUIRE(t != other);
    REQUIRE_NOTHROW(t.validate());
    auto refused = [](Team x, const char* why) {
        INFO(why);
        REQUIRE_THROWS_WITH(x.validate(), Catch::Contains(why));
    };
    refused(Team{}, "no agent class");
    refused(Team{{{"P", 0, 3, 2}}}, "no agent in any class");
    refused(Team{{{"P", 1, 3, 2}, {"P", 1, 3, 2}}}, "appears twice");
    refused(Team{{{"S", 1, 3, 2}}}, "state node");
    refused(Team{{{"a b", 1, 3, 2}}}, "letters, digits and '_'");
    refused(Team{{{"P", 1, 0, 2}}}, "obs_width = 0");
    refused(Team{{{"P", 1, 3, 0}}}, "n_actions = 0");
}

TEST_CASE("VecEnv on the grid game plays exactly the grid world's rules", "[game][env]") {
    const EnvConfig cfg = EnvConfig::pcp();
    VecEnv venv(GridGame(cfg), 4, 3, /*auto_reset=*/false);
    std::vector<World> ref;
    for (int b = 0; b < 4; ++b) ref.push_back(as_grid(venv.world(b), "test").world());
    RandomPolicy pol;
    std::vector<int> actions;
    std::vector<float> r(3), row;
    std::vector<unsigned char> counts;
    for (int t = 0; t < 30; ++t) {
        pol.act(venv, actions);
        venv.step(actions);
        for (int b = 0; b < 4; ++b) {
            World& w = ref[size_t(b)];
            if (!w.over) step_world(w, cfg, actions.data() + 3 * b, r.data());
            count_agents(w, cfg, counts);
            for (int i = 0; i < 3; ++i) {
                const int c = cfg.class_of(i);
                row.assign(size_t(cfg.obs_width(c)), 0.0f);
                encode_obs(w, cfg, counts, i, row.data());
                const float* got = venv.obs(c).row(b * cfg.count(c) + i - cfg.first_agent(c)).data();
                REQUIRE(std::equal(row.begin(), row.end(), got));
                REQUIRE(venv.done(b, i) == (w.done[size_t(i)] != 0));
            }
            REQUIRE(venv.over(b) == w.over);
        }
    }
}

TEST_CASE("VecEnv: a copy is a snapshot (stepping one leaves the other), any game", "[game][env]") {
    for (const char* name : {"pcp", "fc"}) {
        INFO(name);
        const GamePtr game = preset(name).game();
        VecEnv a(*game, 3, 7);
        VecEnv b = a;  // the PPO replays keep such copies
        const std::vector<float> ta = trace(a, 25);
        const std::vector<float> tb = trace(b, 25);
        REQUIRE(ta == tb);  // the copy replays the same worlds with the same generators
        VecEnv c = a;
        trace(a, 5);
        REQUIRE(trace(c, 5) != trace(a, 5));  // c did not move when a did
    }
}

TEST_CASE("fire game: a start is every random draw; the file round trip replays the episode", "[game][fire]") {
    const FireGame game(fire::FireConfig{});
    const std::vector<Start> starts = game.eval_starts(20);
    REQUIRE(starts.size() == 20u);
    REQUIRE(starts[0].size() == game.start_columns().size());
    REQUIRE(starts[0].size() == size_t(2 * 3 + 2 + 2 + 25 + 5 + 5 + 1));
    const std::vector<Start> back = game.parse_starts(game.starts_csv(starts), "mem");
    REQUIRE(back == starts);  // %.17g: every double exactly
    VecEnv x(game, 20, 1, false), y(game, 20, 99, false);  // different generators: the starts decide
    x.reset(starts);
    y.reset(back);
    REQUIRE(trace(x, 0) == trace(y, 0));
    for (int t = 0; t < 40; ++t) {
        std::vector<int> acts(60, fire::STAY);
        for (int b = 0; b < 20; ++b) acts[size_t(3 * b + (t % 3))] = t % 5;  // some moves, the same in both
        x.step(acts);
        y.step(acts);
        REQUIRE(x.obs(0) == y.obs(0));
        REQUIRE(x.rewards() == y.rewards());
    }
}

TEST_CASE("fire game: bad start files are refused at the line and column", "[game][fire][errors]") {
    const FireGame game(fire::FireConfig{});
    const std::string good = game.starts_csv(game.eval_starts(2));
    auto line2 = [&](auto edit) {
        std::istringstream in(good);
        std::string header, l1;
        std::getline(in, header);
        std::getline(in, l1);
        std::vector<std::string> cells;
        std::stringstream ss(l1);
        std::string c;
        while (std::getline(ss, c, ',')) cells.push_back(c);
        edit(cells);
        std::string out;
        for (size_t k = 0; k < cells.size(); ++k) out += (k ? "," : "") + cells[k];
        return header + "\n" + out + "\n";
    };
    REQUIRE_THROWS_WITH(game.parse_starts(line2([](auto& c) { c.pop_back(); }), "f.csv"),
                        Catch::StartsWith("f.csv: line 2: 46 columns, expected 47"));
    REQUIRE_THROWS_WITH(game.parse_starts(line2([](auto& c) { c[1] = "x"; }), "f.csv"),
                        "f.csv: line 2, column 2: 'x' is not a finite number");
    REQUIRE_THROWS_WITH(game.parse_starts(line2([](auto& c) { c[1] = "5"; }), "f.csv"),
                        Catch::StartsWith("f.csv: line 2, column 2: 5 is not a cell index of the 5x5 grid"));
    REQUIRE_THROWS_WITH(game.parse_starts(line2([](auto& c) { c[3] = c[1], c[4] = c[2]; }), "f.csv"),
                        Catch::Contains("column 4: two agents or fires share the cell"));
    REQUIRE_THROWS_WITH(game.parse_starts(line2([](auto& c) { c[11] = "7"; }), "f.csv"),
                        Catch::Contains("column 12: a spread rate is in (0, 7), not 7"));
    REQUIRE_THROWS_WITH(game.parse_starts(line2([](auto& c) { c.back() = "0.5"; }), "f.csv"),
                        Catch::Contains("column 47: the fire seed is a whole number"));
    REQUIRE_THROWS_WITH(game.parse_starts("episode\n", "f.csv"), "f.csv: no start configurations in it");
    // the episode column counts the rows from 0: a row moved or repeated is refused
    REQUIRE_THROWS_WITH(game.parse_starts(line2([](auto& c) { c[0] = "3"; }), "f.csv"),
                        "f.csv: line 2, column 1: episode '3', expected 0 (episodes numbered from 0, one row each, in order)");
    const std::string both = game.starts_csv(game.eval_starts(2));
    const std::string first_twice = both.substr(0, both.rfind('\n', both.size() - 2) + 1) +
                                    both.substr(both.find('\n') + 1, both.find('\n', both.find('\n') + 1) - both.find('\n'));
    REQUIRE_THROWS_WITH(game.parse_starts(first_twice, "f.csv"), Catch::Contains("line 3, column 1: episode '0', expected 1"));
    REQUIRE_THROWS_WITH(load_starts(game, "published"), Catch::Contains("the fire game has no published start set"));
}

TEST_CASE("fire game: the committed evaluation set is what the generator draws", "[game][fire][evalset]") {
    const GamePtr game = preset("fc").game();
    const std::string committed = io::read_file(std::string(HETNET_SOURCE_DIR) + "/env/eval_sets/fc_5x5.csv");
    const std::vector<Start> starts = game->parse_starts(committed, "fc_5x5.csv");
    REQUIRE(starts.size() == 100u);
    REQUIRE(committed == game->starts_csv(game->eval_starts(100)));
    REQUIRE(load_starts(*game, "ours") == starts);
}

TEST_CASE("fire game: the search team puts out every fire of the set; random rarely does", "[game][fire][search]") {
    const GamePtr game = preset("fc").game();
    const auto starts = load_starts(*game, "ours");
    FireSearchPolicy search;
    RandomPolicy random;
    const rl::EvalResult s = rl::evaluate(*game, search, starts, 1, "fc", "ours");
    const rl::EvalResult s2 = rl::evaluate(*game, search, starts, 2, "fc", "ours");
    const rl::EvalResult r = rl::evaluate(*game, random, starts, 1, "fc", "ours");
    REQUIRE(s.success_rate == 1.0);
    REQUIRE(s.avg_steps == s2.avg_steps);  // deterministic
    REQUIRE(s.avg_steps < 30.0);
    REQUIRE(r.success_rate < 0.3);
    REQUIRE(r.avg_steps > 5 * s.avg_steps);
    // and the names: search on fc is this team; the oracle is the grid's only
    REQUIRE(reference_policy("search", *game)->name() == "search");
    REQUIRE_THROWS_WITH(reference_policy("oracle", *game), Catch::Contains("reference policies are search, random"));
    OraclePolicy oracle;
    REQUIRE_THROWS_WITH(rl::evaluate(*game, oracle, 2, 1, "fc"), Catch::Contains("the oracle plays the grid world"));
}

TEST_CASE("fire game: a rendered episode shows the fire, its discovery and the douse", "[game][fire][render]") {
    const GamePtr game = preset("fc").game();
    FireSearchPolicy search;
    const EpisodeRecord rec = record_episode(*game, game->eval_starts(1)[0], search, 1);
    std::ostringstream os;
    render_episode(rec, os);
    const std::string text = os.str();
    REQUIRE(rec.success);
    REQUIRE(text.find("DOUSE") != std::string::npos);
    REQUIRE(text.find("burning 0") != std::string::npos);
    REQUIRE(text.find("success after " + std::to_string(rec.steps) + " steps") != std::string::npos);
    REQUIRE(rec.frames.size() == size_t(rec.steps) + 1);
}

TEST_CASE("games by kind: settings round-trip through metadata; unknown kinds and names are refused", "[game]") {
    for (const char* name : {"pcp", "pcp10", "fc"}) {
        INFO(name);
        rl::TrainConfig c;
        c.game = preset(name).game();
        c.env_name = name;
        const auto m = c.to_metadata();
        REQUIRE(m.at("env.game") == c.game->kind());
        const rl::TrainConfig d = rl::TrainConfig::from_metadata(m);
        REQUIRE(d.game->kind() == c.game->kind());
        REQUIRE(d.game->settings() == c.game->settings());
        REQUIRE(d.game->team() == c.game->team());
        REQUIRE(d.env_name == name);
    }
    // a checkpoint from before games had kinds holds a grid world
    rl::TrainConfig c;
    auto m = c.to_metadata();
    m.erase("env.game");
    REQUIRE(rl::TrainConfig::from_metadata(m).game->kind() == "grid");
    m["env.game"] = "chess";
    REQUIRE_THROWS_WITH(rl::TrainConfig::from_metadata(m),
                        Catch::StartsWith("checkpoint: environment: unknown game 'chess' (known: grid, fire"));
    auto f = rl::TrainConfig{}.to_metadata();
    f["env.game"] = "fire";  // a grid's settings under the fire kind: the fire's own keys are missing
    REQUIRE_THROWS_WITH(rl::TrainConfig::from_metadata(f), Catch::Contains("metadata has no 'env.perception'"));
    REQUIRE_THROWS_WITH(register_game("grid", nullptr), Catch::Contains("the name of a built-in game"));
    REQUIRE_THROWS_WITH(make_game("nope", {}), Catch::Contains("needs env::register_game first"));
}
