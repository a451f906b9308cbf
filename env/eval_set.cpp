#include "env/eval_set.h"

#include "io/parse.h"

#include <cstdlib>
#include <sstream>
#include <stdexcept>

namespace hn::env {

std::vector<StartConfig> eval_starts(const EnvConfig& cfg, int episodes) {
    cfg.validate();
    if (episodes < 1 || episodes > kEvalSetSize)
        throw std::invalid_argument("evaluation: episodes = " + std::to_string(episodes) + " is not allowed (1.." +
                                    std::to_string(kEvalSetSize) + ")");
    const uint64_t shape = static_cast<uint64_t>(cfg.dim) * 1000003ULL +
                           static_cast<uint64_t>(cfg.n_predators) * 1009ULL + static_cast<uint64_t>(cfg.n_capture);
    Rng rng(kEvalSeed ^ (shape * 0x9E3779B97F4A7C15ULL));
    std::vector<StartConfig> starts;
    for (int k = 0; k < episodes; ++k) starts.push_back(sample_start(cfg, rng));
    return starts;
}

std::string eval_set_csv(const EnvConfig& cfg, const std::vector<StartConfig>& starts) {
    std::ostringstream os;
    os << "episode,prey_row,prey_col";
    for (int i = 0; i < cfg.n_agents(); ++i) {
        const std::string who = std::string(cfg.class_name(cfg.class_of(i))) + std::to_string(i - cfg.first_agent(cfg.class_of(i)));
        os << "," << who << "_row," << who << "_col";
    }
    os << "\n";
    for (size_t k = 0; k < starts.size(); ++k) {
        os << k << "," << starts[k].prey[0] << "," << starts[k].prey[1];
        for (const Cell& c : starts[k].agents) os << "," << c[0] << "," << c[1];
        os << "\n";
    }
    return os.str();
}

}  // namespace hn::env
