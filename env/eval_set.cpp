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

namespace {

std::string entity_name(const EnvConfig& cfg, int k) {  // k = 0: prey, else agent k-1
    if (k == 0) return "the prey";
    const int i = k - 1, c = cfg.class_of(i);
    return std::string(cfg.class_name(c)) + std::to_string(i - cfg.first_agent(c));
}

}  // namespace

std::vector<StartConfig> parse_starts_csv(const std::string& text, const EnvConfig& cfg, const std::string& source) {
    cfg.validate();
    const int n = cfg.n_agents(), columns = 3 + 2 * n;
    std::vector<StartConfig> starts;
    for_each_start_row(text, source, [&](const std::vector<std::string>& cells, const StartRowFail& fail) {
        if (int(cells.size()) != columns)
            fail(0, std::to_string(cells.size()) + " columns, expected " + std::to_string(columns) +
                        " (episode, prey row and column, then row and column of each of the " + std::to_string(n) +
                        " agents of this team)");
        std::vector<long> v;
        for (int k = 0; k < columns; ++k) {
            const std::string& c = cells[size_t(k)];
            long long x = 0;
            if (!io::parse_long(c, x) || x < -1000000000LL || x > 1000000000LL)
                fail(k + 1, io::quote(c) + " is not a whole number");
            v.push_back(long(x));
        }
        StartConfig s;
        std::vector<Cell> cells_of(size_t(n) + 1);
        for (int k = 0; k <= n; ++k) {
            for (int d = 0; d < 2; ++d) {
                const long x = v[size_t(1 + 2 * k + d)];
                if (x < 0 || x >= cfg.dim)
                    fail(2 + 2 * k + d, std::to_string(x) + " is outside the " + std::to_string(cfg.dim) + "x" +
                                            std::to_string(cfg.dim) + " grid (0.." + std::to_string(cfg.dim - 1) +
                                            ") for " + entity_name(cfg, k));
            }
            cells_of[size_t(k)] = {int(v[size_t(1 + 2 * k)]), int(v[size_t(2 + 2 * k)])};
            for (int o = 0; o < k; ++o)
                if (cells_of[size_t(o)] == cells_of[size_t(k)])
                    fail(2 + 2 * k, entity_name(cfg, o) + " and " + entity_name(cfg, k) + " share the cell (" +
                                        std::to_string(cells_of[size_t(k)][0]) + ", " +
                                        std::to_string(cells_of[size_t(k)][1]) + ")");
        }
        s.prey = cells_of[0];
        s.agents.assign(cells_of.begin() + 1, cells_of.end());
        starts.push_back(std::move(s));
    });
    return starts;
}

}  // namespace hn::env
