#include "rl/policy/team_graph.h"

#include <cctype>
#include <stdexcept>

namespace hn::rl {
namespace {
std::string lower(std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}
}  // namespace

int TeamLayout::n_agents() const {
    int n = 0;
    for (int k : agents_per_class) n += k;
    return n;
}

int TeamLayout::first_agent(int cls) const {
    int n = 0;
    for (int c = 0; c < cls; ++c) n += agents_per_class[static_cast<size_t>(c)];
    return n;
}

std::shared_ptr<graph::Schema> team_schema(const TeamLayout& layout) {
    if (layout.classes.empty() || layout.classes.size() != layout.agents_per_class.size())
        throw std::invalid_argument("team graph: need one agent count per class");
    auto s = std::make_shared<graph::Schema>();
    for (const std::string& c : layout.classes) s->add_node_type(c);
    for (const std::string& a : layout.classes)
        for (const std::string& b : layout.classes) s->add_edge_type(a, lower(a) + "2" + lower(b), b);
    if (layout.state_node) {
        s->add_node_type("S");
        for (const std::string& a : layout.classes) s->add_edge_type(a, lower(a) + "2s", "S");
    }
    return s;
}

graph::HeteroGraph team_graphs(const std::shared_ptr<const graph::Schema>& schema, const TeamLayout& layout, int B,
                        const std::vector<std::array<int, 2>>& positions, double comm_range) {
    const int C = static_cast<int>(layout.classes.size());
    const int n = layout.n_agents();
    if (B < 0) throw std::invalid_argument("team graph: negative batch");
    const bool by_range = comm_range >= 0;
    if (by_range && static_cast<int>(positions.size()) != B * n)
        throw std::invalid_argument("team graph: need " + std::to_string(B * n) + " agent positions for range edges, got " +
                                    std::to_string(positions.size()));
    std::vector<int> type(static_cast<size_t>(C));
    for (int c = 0; c < C; ++c) type[static_cast<size_t>(c)] = schema->node_type(layout.classes[static_cast<size_t>(c)]);
    const int S = layout.state_node ? schema->node_type("S") : -1;

    std::vector<int> num_nodes(static_cast<size_t>(schema->num_node_types()), 0);
    for (int c = 0; c < C; ++c) num_nodes[static_cast<size_t>(type[static_cast<size_t>(c)])] = B * layout.agents_per_class[static_cast<size_t>(c)];
    if (S >= 0) num_nodes[static_cast<size_t>(S)] = layout.state_per_class ? B * C : B;

    std::vector<graph::EdgeList> edges;
    const double r2 = comm_range * comm_range;
    for (int ca = 0; ca < C; ++ca)
        for (int cb = 0; cb < C; ++cb) {
            graph::EdgeList el;
            el.edge_type = schema->edge_type_between(type[static_cast<size_t>(ca)], type[static_cast<size_t>(cb)]);
            const int na = layout.agents_per_class[static_cast<size_t>(ca)], nb = layout.agents_per_class[static_cast<size_t>(cb)];
            for (int b = 0; b < B; ++b)  // destination-major: the graph's internal order, no permutation
                for (int j = 0; j < nb; ++j)
                    for (int i = 0; i < na; ++i) {
                        if (ca == cb && i == j) continue;  // no self edges
                        if (by_range) {
                            const auto& p = positions[static_cast<size_t>(b * n + layout.first_agent(ca) + i)];
                            const auto& q = positions[static_cast<size_t>(b * n + layout.first_agent(cb) + j)];
                            const double dr = p[0] - q[0], dc = p[1] - q[1];
                            if (dr * dr + dc * dc > r2) continue;
                        }
                        el.src.push_back(b * na + i);
                        el.dst.push_back(b * nb + j);
                    }
            edges.push_back(std::move(el));
        }
    if (S >= 0)
        for (int c = 0; c < C; ++c) {
            graph::EdgeList el;
            el.edge_type = schema->edge_type_between(type[static_cast<size_t>(c)], S);
            const int nc = layout.agents_per_class[static_cast<size_t>(c)];
            for (int b = 0; b < B; ++b)
                for (int i = 0; i < nc; ++i) {
                    el.src.push_back(b * nc + i);
                    el.dst.push_back(layout.state_per_class ? b * C + c : b);
                }
            edges.push_back(std::move(el));
        }
    return graph::HeteroGraph(schema, std::move(num_nodes), std::move(edges));
}

}  // namespace hn::rl
