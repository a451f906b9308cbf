// env/fire_game.h — FireCommander (env/fire_commander.h) behind the environment interface.
//
// Its start holds everything random about an episode: each agent's cell, each fire's cell,
// the mean wind (speed, direction), the spread rate of every cell, the pools of wind speeds
// and directions, and the fire seed (53 bits) that keys the fronts' draws, so a start file
// replays an episode exactly. Settings: dim, perception, action, fires, max_steps, vision.
#pragma once

#include "env/fire_commander.h"
#include "env/game.h"

namespace hn::env {

class FireGame : public Game {
public:
    explicit FireGame(const fire::FireConfig& cfg);  // validated
    static GamePtr make(const fire::FireConfig& cfg) { return std::make_shared<FireGame>(cfg); }

    std::string kind() const override { return "fire"; }
    std::map<std::string, std::string> settings() const override;
    const Team& team() const override { return team_; }
    int max_steps() const override { return cfg_.max_steps; }
    std::unique_ptr<Game> clone() const override { return std::make_unique<FireGame>(*this); }

    Start draw_start(Rng& rng) const override { return to_start(fire::sample_fire_start(cfg_, rng)); }
    std::vector<std::string> start_columns() const override;
    void check_start(const Start& s) const override;

    void reset(const Start& start) override;
    void step(const int* actions, float* rewards) override { fire::step_fire_world(w_, cfg_, actions, rewards); }
    void observe(int agent, float* row) const override { fire::encode_fire_obs(w_, cfg_, agent, row); }
    // An agent's part never ends before the episode does: the fire can always flare up again.
    bool done(int /*agent*/) const override { return false; }
    bool over() const override { return w_.over; }
    bool success() const override { return fire::fire_success(w_); }
    int steps() const override { return w_.t; }
    bool position(int agent, Cell& out) const override { return out = w_.pos[size_t(agent)], true; }
    // '.' nothing, 'F' a discovered burning cell, 'f' one not yet discovered, '*' a live front
    // on it, '~' wet; then 'P' and 'A' for the agents on the cell.
    std::string render() const override;
    float size() const override { return float(cfg_.dim); }
    std::string action_name(int cls, int action) const override;

    const fire::FireConfig& config() const { return cfg_; }
    const fire::FireWorld& world() const { return w_; }
    static Start to_start(const fire::FireStart& s);
    fire::FireStart from_start(const Start& s) const;  // checked

private:
    fire::FireConfig cfg_;
    Team team_;
    fire::FireWorld w_;
};

const FireGame& as_fire(const Game& game, const std::string& what);
fire::FireConfig fire_config(const std::map<std::string, std::string>& m, const std::string& prefix = "");

}  // namespace hn::env
