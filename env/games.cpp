// The built-in games by kind, for make_game (env/game.h).
#include "env/fire_game.h"
#include "env/grid_game.h"

namespace hn::env {

GamePtr make_builtin_game(const std::string& kind, const std::map<std::string, std::string>& m, const std::string& prefix) {
    if (kind == "grid") return GridGame::make(grid_config(m, prefix));
    if (kind == "fire") return FireGame::make(fire_config(m, prefix));
    return nullptr;
}

}  // namespace hn::env
