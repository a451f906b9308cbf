// examples/your_own_game.cpp — a game of your own, trained by the project's trainer.
//
// "Doors": a corridor of K doors and a team of two classes. The scout knows which door hides
// the treasure but cannot move; the runner is blind (it knows only which door it stands at)
// and moves LEFT, RIGHT or OPENs. The runner must be told where to go: HetNet learns to tell
// it, over the scout -> runner edges of its communication graph.
//
// Implementing env::Game (env/game.h) is all it takes: the rules of one world. VecEnv, the
// trainer, evaluation, checkpoints and rendering work on it unchanged. register_game lets a
// checkpoint of the game be loaded again (rl::load_model rebuilds the game from its settings).
// Run: example-your-own-game [--epochs N] [--doors K]  (exit 1 if the team did not beat random play).
#include "cli/validators.h"
#include "env/policies.h"
#include "env/render.h"
#include "rl/eval/evaluate.h"
#include "rl/policy/learned_policy.h"
#include "rl/train/checkpoint.h"
#include "io/metadata.h"
#include "rl/train/trainer.h"

#include <CLI/CLI.hpp>

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>

namespace {

using namespace hn;

class Doors : public env::Game {
public:
    explicit Doors(int doors) : k_(doors) {
        team_.classes = {{"scout", 1, k_, 1}, {"runner", 1, k_, 3}};  // name, count, obs width, actions
    }
    std::string kind() const override { return "doors"; }
    std::map<std::string, std::string> settings() const override { return {{"doors", std::to_string(k_)}}; }
    const env::Team& team() const override { return team_; }
    int max_steps() const override { return 3 * k_; }
    std::unique_ptr<env::Game> clone() const override { return std::make_unique<Doors>(*this); }

    // a start: the treasure's door and the runner's
    env::Start draw_start(Rng& rng) const override { return {double(rng.below(k_)), double(rng.below(k_))}; }
    std::vector<std::string> start_columns() const override { return {"treasure", "runner"}; }
    void check_start(const env::Start& s) const override {
        env::Game::check_start(s);  // two numbers
        for (int i = 0; i < 2; ++i)
            if (s[size_t(i)] != int(s[size_t(i)]) || s[size_t(i)] < 0 || s[size_t(i)] >= k_)
                throw env::StartError(i, "a door is 0.." + std::to_string(k_ - 1));
    }

    void reset(const env::Start& s) override {
        treasure_ = int(s[0]), runner_ = int(s[1]), t_ = 0, found_ = false;
    }
    void step(const int* actions, float* rewards) override {
        const int a = actions[1];  // the scout's one action is to wait
        if (a == 0) runner_ = std::max(0, runner_ - 1);
        if (a == 1) runner_ = std::min(k_ - 1, runner_ + 1);
        if (a == 2 && runner_ == treasure_) found_ = true;
        ++t_;
        rewards[0] = rewards[1] = found_ ? 1.0f : -0.1f;
    }
    void observe(int agent, float* row) const override {
        for (int i = 0; i < k_; ++i) row[i] = 0;
        row[agent == 0 ? treasure_ : runner_] = 1;  // the scout sees the treasure, the runner itself
    }
    bool done(int) const override { return found_; }
    bool over() const override { return found_ || t_ >= max_steps(); }
    bool success() const override { return found_; }
    int steps() const override { return t_; }
    std::string render() const override {
        std::string s;
        for (int i = 0; i < k_; ++i) s += i == runner_ ? (i == treasure_ ? "[R$]" : "[R ]") : (i == treasure_ ? "[ $]" : "[  ]");
        return s + "\n";
    }
    std::string action_name(int cls, int a) const override {
        return cls == 0 ? "wait" : a == 0 ? "LEFT" : a == 1 ? "RIGHT" : "OPEN";
    }

private:
    int k_;
    env::Team team_;
    int treasure_ = 0, runner_ = 0, t_ = 0;
    bool found_ = false;
};

}  // namespace

int main(int argc, char** argv) {
    int epochs = 60, doors = 6;
    CLI::App app("example-your-own-game: a game of your own (Doors), trained by the project's trainer");
    cli::one_line_errors(app, "example-your-own-game");
    app.add_option("--epochs", epochs, "training epochs")->capture_default_str()->check(CLI::Range(1, 100000));
    app.add_option("--doors", doors, "doors in the corridor")->capture_default_str()->check(CLI::Range(2, 64));
    cli::decimal_integers(app);
    CLI11_PARSE(app, argc, argv);
    try {
        env::register_game("doors", [](const std::map<std::string, std::string>& s) {  // settings() read back
            return std::make_shared<Doors>(int(io::meta_int(s, "doors", 2, 64)));
        });
        rl::TrainConfig cfg;  // HetNet with per-class critics, the project's defaults otherwise
        cfg.game = std::make_shared<Doors>(doors);
        cfg.env_name = "doors";
        cfg.epochs = epochs;
        cfg.batch = 32;
        cfg.lr = 3e-3;
        cfg.model.hetnet.encoder_hidden = 32;
        rl::Trainer trainer(cfg);
        for (int e = 0; e < epochs; ++e) {
            const rl::EpochStats st = trainer.epoch();
            if (e % 10 == 9 || e + 1 == epochs)
                std::printf("epoch %3d  avg steps %.2f  success %.0f%%\n", st.epoch, st.mean.avg_steps, 100 * st.mean.success);
        }
        const std::string path = (std::filesystem::temp_directory_path() / "doors_checkpoint.safetensors").string();
        trainer.save_checkpoint(path);

        // a fresh process would do this: the game comes back from the checkpoint's settings
        rl::LoadedModel lm = rl::load_model(path);
        rl::LearnedPolicy learned(*lm.model, 1, /*greedy=*/true);
        env::RandomPolicy random;
        const rl::EvalResult a = rl::evaluate(*lm.cfg.game, learned, 200, 1, "doors");
        const rl::EvalResult b = rl::evaluate(*lm.cfg.game, random, 200, 1, "doors");
        std::printf("%s\n%s\n", a.summary().c_str(), b.summary().c_str());
        env::render_episode(env::record_episode(*lm.cfg.game, lm.cfg.game->eval_starts(1)[0], learned, 1), std::cout);
        std::remove(path.c_str());
        return a.avg_steps < b.avg_steps - 1.0 ? 0 : 1;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "example-your-own-game: %s\n", e.what());
        return 2;
    }
}
