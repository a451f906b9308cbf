// env/grid_game.h — the grid world of Predator-Prey and Predator-Capture-Prey behind the
// environment interface (env/game.h): one World under the rules of env/grid_world.h.
//
// Its start is the prey's cell, then each agent's: (prey_row, prey_col, P0_row, P0_col, ...),
// the layout of the start files in env/eval_sets/ (env/eval_set.h), whose fixed evaluation
// set and published sets it uses. Settings: dim, vision, predators, capture, max_steps,
// reward, capture_vision.
#pragma once

#include "env/game.h"
#include "env/grid_world.h"

namespace hn::env {

class GridGame : public Game {
public:
    explicit GridGame(const EnvConfig& cfg);  // validated
    static GamePtr make(const EnvConfig& cfg) { return std::make_shared<GridGame>(cfg); }

    std::string kind() const override { return "grid"; }
    std::map<std::string, std::string> settings() const override;
    const Team& team() const override { return team_; }
    int max_steps() const override { return cfg_.max_steps; }
    std::unique_ptr<Game> clone() const override { return std::make_unique<GridGame>(*this); }

    Start draw_start(Rng& rng) const override { return to_start(sample_start(cfg_, rng)); }
    std::vector<std::string> start_columns() const override;
    void check_start(const Start& s) const override;
    std::vector<Start> eval_starts(int episodes) const override;
    std::vector<Start> published_starts() const override;  // throws when this grid and team have none
    std::string starts_csv(const std::vector<Start>& starts) const override;

    void reset(const Start& start) override;
    void step(const int* actions, float* rewards) override;
    void observe(int agent, float* row) const override;
    bool done(int agent) const override { return w_.done[size_t(agent)] != 0; }
    bool over() const override { return w_.over; }
    bool success() const override { return env::success(w_); }
    int steps() const override { return w_.t; }
    bool position(int agent, Cell& out) const override { return out = w_.pos[size_t(agent)], true; }
    std::string render() const override;
    float size() const override { return float(cfg_.dim); }
    std::string action_name(int cls, int action) const override;
    // From another grid with the same window for cls: each cell's position one-hot takes the
    // cell of from's grid at the same relative place (r * from_dim / dim, likewise c), the four
    // class channels their own. Empty if from is not a grid or its window differs.
    std::vector<int> observation_map(const Game& from, int cls) const override;

    const EnvConfig& config() const { return cfg_; }
    const World& world() const { return w_; }
    static Start to_start(const StartConfig& s);
    StartConfig from_start(const Start& s) const;  // checked

private:
    EnvConfig cfg_;
    Team team_;
    World w_;
    std::vector<unsigned char> counts_;  // count_agents() of w_
};

// The grid settings of a game made by make_game("grid", ...), or of a GridGame.
// Throws std::invalid_argument when `game` is another game; `what` names who needs a grid.
const GridGame& as_grid(const Game& game, const std::string& what);
// The grid's EnvConfig read from settings (keys prefix + "dim", ...), checked.
EnvConfig grid_config(const std::map<std::string, std::string>& m, const std::string& prefix = "");

}  // namespace hn::env
