#include "env/render.h"

#include <sstream>

namespace hn::env {

std::string render_frame(const World& w, const EnvConfig& cfg) {
    std::ostringstream os;
    for (int r = 0; r < cfg.dim; ++r) {
        for (int c = 0; c < cfg.dim; ++c) {
            std::string cell;
            if (w.prey[0] == r && w.prey[1] == c) cell += 'X';
            for (int i = 0; i < cfg.n_agents(); ++i)
                if (w.pos[static_cast<size_t>(i)] == Cell{r, c})
                    cell += cfg.class_of(i) == 0 ? 'P' : (w.done[static_cast<size_t>(i)] ? '*' : 'A');
            if (cell.empty()) cell = ".";
            if (cell.size() > 4) cell = cell.substr(0, 3) + "+";  // more agents than fit
            os << cell << std::string(5 - cell.size(), ' ');
        }
        os << "\n";
    }
    return os.str();
}

void render_episode(const EpisodeRecord& rec, std::ostream& os) {
    for (size_t t = 0; t < rec.frames.size(); ++t) {
        os << "step " << t;
        if (t > 0) {
            os << "  actions:";
            for (const std::string& a : rec.actions[t - 1]) os << " " << a;
        }
        os << "\n" << rec.frames[t] << "\n";
    }
    os << (rec.success ? "success" : "failure") << " after " << rec.steps << " steps\n";
}

EpisodeRecord record_episode(const Game& game, const Start& start, Policy& policy, uint64_t seed) {
    VecEnv env(game, 1, seed, /*auto_reset=*/false);
    env.reset({start});
    policy.begin_episodes(env);
    EpisodeRecord rec;
    const Team& team = env.team();
    rec.frames.push_back(env.world(0).render());
    std::vector<int> actions;
    while (!env.all_over()) {
        policy.act(env, actions);
        env.step(actions);
        std::vector<std::string> named;
        for (int i = 0; i < team.n_agents(); ++i) named.push_back(env.world(0).action_name(team.class_of(i), actions[size_t(i)]));
        rec.actions.push_back(std::move(named));
        rec.frames.push_back(env.world(0).render());
    }
    rec.success = env.world(0).success();
    rec.steps = env.world(0).steps();
    return rec;
}

}  // namespace hn::env
