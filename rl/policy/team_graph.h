// rl/policy/team_graph.h — communication graphs of agent teams, batched.
//
// A team has agent classes c = 0..C-1 (node type = the class name) and,
// optionally, state summary nodes (node type "S"). Edge types:
//   (X, "x2y", Y) between every ordered pair of classes, incl. X == Y;
//   (X, "x2s", S) from every class into S (S never sends).
// Within a batch of B teams, agent j of class c in team b is node b*n_c + j of
// type c (so rows line up with env::VecEnv's per-class observation rows), and
// team b's state node is node b of S, or node b*C + c when there is one state
// node per class (fed only by class c, as the published code's per-class critic).
// Edges join distinct agents of the same team only (never a self edge):
// all of them, or, with comm_range >= 0, those whose cells are within
// Euclidean distance comm_range.
#pragma once

#include "graph/hetero_graph.h"

#include <array>
#include <memory>
#include <string>
#include <vector>

namespace hn::rl {

struct TeamLayout {
    std::vector<std::string> classes;   // node type names, e.g. {"P", "A"}
    std::vector<int> agents_per_class;  // per team
    bool state_node = true;
    bool state_per_class = false;       // one S per class instead of one per team
    int n_agents() const;
    int first_agent(int cls) const;     // team-local index of the class's first agent
};

std::shared_ptr<graph::Schema> team_schema(const TeamLayout& layout);

// positions: (B * n_agents) cells, team-major, agents in class order; may be
// empty when comm_range < 0.
graph::HeteroGraph team_graphs(const std::shared_ptr<const graph::Schema>& schema, const TeamLayout& layout, int B,
                        const std::vector<std::array<int, 2>>& positions = {}, double comm_range = -1.0);

}  // namespace hn::rl
