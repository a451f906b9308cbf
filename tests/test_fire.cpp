// FireCommander's rules (env/fire_commander.h), each against a hand computation.
#include "env/fire_commander.h"

#include <catch2/catch.hpp>

#include <cmath>

using namespace hn;
using hn::env::Cell;
using namespace hn::env::fire;

namespace {

// A 5x5 world, 2 P + 1 A, one fire at `fire`, the agents where given, spread rate R everywhere,
// and pools that make every front draw (U, Theta).
FireWorld world(const FireConfig& cfg, std::vector<Cell> agents, Cell fire, double R, double U, double Theta) {
    FireStart s;
    s.agents = std::move(agents);
    s.fires = {fire};
    s.spread.assign(size_t(cfg.dim * cfg.dim), R);
    s.speeds.assign(size_t(cfg.dim), U);
    s.directions.assign(size_t(cfg.dim), Theta);
    s.fire_seed = 7;
    FireWorld w;
    reset_fire_world(w, cfg, s);
    return w;
}

int idx(const FireConfig& cfg, Cell c) { return c[0] * cfg.dim + c[1]; }

// The paper's step length written as it is printed: C = 0.5 (R - R / HB).
double hand_step(double R, double U) {
    const double LB = 0.936 * std::exp(0.2566 * U) + 0.461 * std::exp(-0.1548 * U) - 0.397;
    const double s = std::sqrt(std::fabs(LB * LB - 1));
    const double HB = (LB + s) / (LB - s);
    return 0.5 * (R - R / HB);
}

}  // namespace

TEST_CASE("a front moves by C = 0.5 (R - R / HB) along its drawn direction, clamped inside the grid", "[fire]") {
    for (auto [R, U, Theta] : {std::tuple{3.0, 2.0, 0.3}, {6.5, -1.5, 2.0}, {0.4, 0.7, -1.0}, {5.0, 4.0, 3.9}}) {
        Front f{2.5, 2.5, true};
        move_front(f, R, U, Theta, 5);
        const double C = hand_step(R, U);
        REQUIRE(C > 0);
        REQUIRE(f.x == Approx(2.5 + C * std::sin(Theta)).margin(1e-12));
        REQUIRE(f.y == Approx(2.5 + C * std::cos(Theta)).margin(1e-12));
    }
    // U = 0: LB = 1 (up to rounding), s = 0, HB = 1: the front stays where it is
    Front still{1.5, 3.5, true};
    move_front(still, 4.0, 0.0, 1.0, 5);
    REQUIRE(still.x == Approx(1.5).margin(1e-6));
    REQUIRE(still.y == Approx(3.5).margin(1e-6));
    // out through the bottom edge: x stops just inside, y still moves (it slides along the border)
    Front edge{4.5, 2.5, true};
    const double theta = 1.2, C = hand_step(6.0, 3.0);
    move_front(edge, 6.0, 3.0, theta, 5);
    REQUIRE(edge.x < 5.0);
    REQUIRE(int(edge.x) == 4);
    REQUIRE(edge.y == Approx(2.5 + C * std::cos(theta)).margin(1e-12));
    // and through the top-left corner: both coordinates at 0, never negative
    Front corner{0.2, 0.3, true};
    move_front(corner, 6.0, 3.0, -2.3, 5);
    REQUIRE(corner.x == 0.0);
    REQUIRE(corner.y == 0.0);
}

TEST_CASE("fire: a front ignites where it lands, burning cells keep burning, a wet cell stops a front", "[fire]") {
    FireConfig cfg;
    const int stay[3] = {STAY, STAY, STAY};
    float r[3];
    // Theta = pi/2: the front moves along +x (down the rows) by C per step
    const double C = hand_step(2.0, 2.0);
    REQUIRE(C > 0.5);
    REQUIRE(C < 1.0);
    FireWorld w = world(cfg, {{0, 4}, {4, 4}, {0, 0}}, {1, 1}, 2.0, 2.0, M_PI / 2);
    step_fire_world(w, cfg, stay, r);
    const Cell landed{int(1.5 + C), 1};
    REQUIRE(landed == Cell{2, 1});
    REQUIRE(w.burning[size_t(idx(cfg, {1, 1}))] == 1);  // the start cell keeps burning
    REQUIRE(w.burning[size_t(idx(cfg, landed))] == 1);
    REQUIRE(w.burning_cells() == 2);
    // a wet cell on the front's path: the front dies there and the cell stays dry
    FireWorld v = world(cfg, {{0, 4}, {4, 4}, {0, 0}}, {1, 1}, 2.0, 2.0, M_PI / 2);
    v.wet[size_t(idx(cfg, {2, 1}))] = 1;
    step_fire_world(v, cfg, stay, r);
    REQUIRE_FALSE(v.fronts[0].alive);
    REQUIRE(v.burning[size_t(idx(cfg, {2, 1}))] == 0);
    REQUIRE(v.burning_cells() == 1);
    step_fire_world(v, cfg, stay, r);  // a dead front moves no more
    REQUIRE(v.burning_cells() == 1);
}

TEST_CASE("fire: a douse works only on a discovered fire; rewards per agent as the rules say", "[fire]") {
    FireConfig cfg;  // vision 1
    float r[3];
    // still fire (U = 0) at (2, 2); the A agent stands on it; the P agents far away: undiscovered
    FireWorld w = world(cfg, {{0, 0}, {4, 0}, {2, 2}}, {2, 2}, 3.0, 0.0, 0.0);
    REQUIRE(w.discovered[size_t(idx(cfg, {2, 2}))] == 0);
    const int douse[3] = {STAY, STAY, DOUSE};
    step_fire_world(w, cfg, douse, r);
    REQUIRE(w.burning[size_t(idx(cfg, {2, 2}))] == 1);  // a false water drop: nothing happens
    REQUIRE(r[0] == Approx(-0.1f));                      // one burning cell
    REQUIRE(r[1] == Approx(-0.1f));
    REQUIRE(r[2] == Approx(-0.2f));                      // and the drop
    // P0 walks next to the fire (Chebyshev distance 1): discovered after that step
    const int p_right[3] = {DOWN, STAY, STAY};
    step_fire_world(w, cfg, p_right, r);  // P0 to (1, 0): distance 2, not yet
    REQUIRE(w.discovered[size_t(idx(cfg, {2, 2}))] == 0);
    const int p_right2[3] = {RIGHT, STAY, STAY};
    step_fire_world(w, cfg, p_right2, r);  // P0 to (1, 1): distance 1
    REQUIRE(w.discovered[size_t(idx(cfg, {2, 2}))] == 1);
    // now the douse puts it out: the cell is wet, the front gone, +10 to the A agent; the episode won
    step_fire_world(w, cfg, douse, r);
    REQUIRE(w.burning_cells() == 0);
    REQUIRE(w.wet[size_t(idx(cfg, {2, 2}))] == 1);
    REQUIRE_FALSE(w.fronts[0].alive);
    REQUIRE(r[2] == Approx(10.0f));
    REQUIRE(r[0] == Approx(0.0f));  // no cell burns after the step
    REQUIRE(w.over);
    REQUIRE(fire_success(w));
    REQUIRE(w.t == 4);
    REQUIRE(w.episode_reward[2] == Approx(-0.2f - 0.1f - 0.1f + 10.0f));
    REQUIRE_THROWS_AS(step_fire_world(w, cfg, douse, r), std::logic_error);
}

TEST_CASE("fire: dousing a burning cell without its front pays 0, and the front burns on", "[fire]") {
    FireConfig cfg;
    float r[3];
    const double C = hand_step(2.0, 2.0);
    // the front moves down from (1, 1) to (2, 1); the A agent waits at (1, 1), the P agent beside it
    FireWorld w = world(cfg, {{1, 2}, {4, 4}, {1, 1}}, {1, 1}, 2.0, 2.0, M_PI / 2);
    const int stay[3] = {STAY, STAY, STAY};
    step_fire_world(w, cfg, stay, r);
    REQUIRE(w.discovered[size_t(idx(cfg, {1, 1}))] == 1);
    REQUIRE(w.discovered[size_t(idx(cfg, {2, 1}))] == 1);
    const int douse[3] = {STAY, STAY, DOUSE};
    step_fire_world(w, cfg, douse, r);  // (1, 1) out; the front, now at (2 + C..., 1), moves on
    REQUIRE(w.wet[size_t(idx(cfg, {1, 1}))] == 1);
    REQUIRE(w.fronts[0].alive);
    REQUIRE(r[2] == Approx(0.0f));
    const int burning = w.burning_cells();
    REQUIRE(r[0] == Approx(-0.1f * float(burning)));
    REQUIRE(w.fronts[0].x == Approx(std::min(1.5 + 2 * C, 5.0 - 1e-9)).margin(1e-9));
}

TEST_CASE("fire: the episode fails at max_steps while a fire burns", "[fire]") {
    FireConfig cfg;
    cfg.max_steps = 3;
    float r[3];
    FireWorld w = world(cfg, {{0, 0}, {0, 1}, {0, 2}}, {4, 4}, 3.0, 0.0, 0.0);
    const int stay[3] = {STAY, STAY, STAY};
    for (int t = 0; t < 3; ++t) {
        REQUIRE_FALSE(w.over);
        step_fire_world(w, cfg, stay, r);
    }
    REQUIRE(w.over);
    REQUIRE_FALSE(fire_success(w));
    REQUIRE(w.episode_reward[0] == Approx(-0.3f));
}

TEST_CASE("fire: P agents see their window (fire included), A agents only where they are", "[fire]") {
    FireConfig cfg;  // 5x5, vision 1: 9 cells x 29
    REQUIRE(cfg.obs_width(0) == 9 * 29);
    FireWorld w = world(cfg, {{0, 0}, {2, 2}, {2, 3}}, {1, 2}, 3.0, 0.0, 0.0);
    std::vector<float> row(size_t(cfg.obs_width(0)));
    auto block = [&](int k) { return row.data() + size_t(k) * 29; };
    encode_fire_obs(w, cfg, 1, row.data());  // P1 at (2, 2): the fire at (1, 2) is window cell 1
    REQUIRE(block(1)[1 * 5 + 2] == 1.0f);    // its grid position
    REQUIRE(block(1)[25 + 2] == 1.0f);       // fire
    REQUIRE(block(4)[25 + 3] == 1.0f);       // itself in the centre, a P agent
    REQUIRE(block(5)[25 + 0] == 1.0f);       // the A agent at (2, 3)
    REQUIRE(w.discovered[size_t(idx(cfg, {1, 2}))] == 1);  // seen at the start
    encode_fire_obs(w, cfg, 0, row.data());  // P0 at the corner: outside cells show only that
    for (int k : {0, 1, 2, 3, 6}) {
        for (int j = 0; j < 25; ++j) REQUIRE(block(k)[j] == 0.0f);
        REQUIRE(block(k)[25 + 1] == 1.0f);
        REQUIRE(block(k)[25 + 0] + block(k)[25 + 2] + block(k)[25 + 3] == 0.0f);
    }
    encode_fire_obs(w, cfg, 2, row.data());  // A at (2, 3): blind, position one-hots kept
    REQUIRE(block(4)[2 * 5 + 3] == 1.0f);
    for (int k = 0; k < 9; ++k)
        for (int ch = 0; ch < 4; ++ch) REQUIRE(block(k)[25 + ch] == 0.0f);
}

TEST_CASE("fire: starts are distinct cells with the supplement's draws; the same seed, the same episode", "[fire]") {
    FireConfig cfg;
    Rng a(11), b(11);
    for (int k = 0; k < 200; ++k) {
        const FireStart s = sample_fire_start(cfg, a), t = sample_fire_start(cfg, b);
        REQUIRE(s.agents == t.agents);
        REQUIRE(s.spread == t.spread);
        std::vector<Cell> all = s.agents;
        all.insert(all.end(), s.fires.begin(), s.fires.end());
        for (size_t i = 0; i < all.size(); ++i)
            for (size_t j = 0; j < i; ++j) REQUIRE(all[i] != all[j]);
        REQUIRE(s.wind_speed >= 0.0);
        REQUIRE(s.wind_speed < 1.0);  // U[0, dim / 5)
        REQUIRE(s.wind_direction >= 0.0);
        REQUIRE(s.wind_direction < 2 * M_PI);
        for (double r : s.spread) REQUIRE((r > 0.0 && r < 7.0));
        REQUIRE(int(s.speeds.size()) == cfg.dim);
        REQUIRE(int(s.directions.size()) == cfg.dim);
    }
    // an episode's fire is a function of its start: two worlds from one start burn alike
    Rng c(5);
    const FireStart s = sample_fire_start(cfg, c);
    FireWorld w1, w2;
    reset_fire_world(w1, cfg, s);
    reset_fire_world(w2, cfg, s);
    const int stay[3] = {STAY, STAY, STAY};
    float r[3];
    for (int t = 0; t < 40 && !w1.over; ++t) {
        step_fire_world(w1, cfg, stay, r);
        step_fire_world(w2, cfg, stay, r);
        REQUIRE(w1.burning == w2.burning);
        REQUIRE(w1.fronts[0].x == w2.fronts[0].x);
    }
}

TEST_CASE("fire: bad configurations and actions are refused by name", "[fire][errors]") {
    FireConfig cfg;
    cfg.n_fires = 0;
    REQUIRE_THROWS_WITH(cfg.validate(), "fire commander: fires = 0 is not allowed (1..64)");
    cfg = FireConfig{};
    cfg.n_perception = 20;
    cfg.n_action = 5;
    REQUIRE_THROWS_WITH(cfg.validate(), Catch::StartsWith("fire commander: agents + fires = 26 is not allowed"));
    FireConfig ok;
    const int bad[3] = {STAY, DOUSE, STAY};  // a P agent cannot douse
    REQUIRE_THROWS_WITH(env::team_of(ok).check_actions(bad, "fire commander"),
                        "fire commander: agent 1 (class P) got action 5; allowed 0..4");
}
