// examples/your_own_gnn.cpp — from a typed edge list to a trained, saved and reloaded model.
// Users and items; a user's label is the group of the items it buys. Exit 0 when the reloaded
// model predicts exactly as the trained one and beats chance by far (a test runs this).
#include "autograd/optim.h"
#include "cli/validators.h"
#include "graph/graph_file.h"
#include "graph/transform.h"
#include "io/safetensors.h"
#include "layers/rgcn.h"

#include <algorithm>
#include <cstdio>

using namespace hn;

int main(int argc, char** argv) {
    CLI::App app("example-your-own-gnn: from a typed edge list to a trained, saved and reloaded R-GCN (users and items); it takes no options");
    cli::one_line_errors(app, "example-your-own-gnn");
    CLI11_PARSE(app, argc, argv);
    const int U = 2000, I = 200, D = 16;
    Rng rng(1);
    auto schema = std::make_shared<graph::Schema>();                  // 1. the types
    schema->add_node_type("user");
    schema->add_node_type("item");
    const int buys = schema->add_edge_type("user", "buys", "item");
    const int bought = schema->add_edge_type("item", "bought_by", "user");
    graph::EdgeList b{buys, {}, {}}, bb{bought, {}, {}};               // 2. a typed edge list
    std::vector<int> label(U);
    for (int u = 0; u < U; ++u) {
        label[size_t(u)] = u % 4;
        for (int k = 0; k < 6; ++k) {  // items of the user's group (i % 4), mostly
            const int i = int(rng.below(I / 4)) * 4 + (rng.uniform() < 0.8 ? label[size_t(u)] : int(rng.below(4)));
            b.src.push_back(u), b.dst.push_back(i), bb.src.push_back(i), bb.dst.push_back(u);
        }
    }
    graph::save_graph("/tmp/users_items.graph", graph::HeteroGraph(schema, {U, I}, {b, bb}));
    const graph::HeteroGraph g = graph::load_graph("/tmp/users_items.graph");  // 3. saved, reloaded
    auto build = [&](ParamStore<float>& ps, Rng& r) {                 // 4. a model: two R-GCN layers
        layers::RGCNConfig c{D, D, 2, true, layers::Activation::relu};
        std::vector<layers::RGCNLayer<float>> m{{ps, "l1", g.schema_ptr(), c, r}};
        c.out_dim = 4, c.activation = layers::Activation::none, c.in_dim = D;
        m.emplace_back(ps, "l2", g.schema_ptr(), c, r);
        return m;
    };
    const Matf xu = Matf::Random(U, D), xi = Matf::Random(I, D);      // featureless: random inputs
    auto predict = [&](Tape<float>& t, const std::vector<layers::RGCNLayer<float>>& m) {
        graph::NodeData<float> h = {{"user", t.borrow(xu)}, {"item", t.borrow(xi)}};
        for (const auto& layer : m) h = layer.forward(t, g, h);
        return log_softmax_rows(h.at("user"));
    };
    ParamStore<float> ps;
    auto model = build(ps, rng);
    graph::Split split = graph::split_ids(U, 0.5, 0.0, rng);
    std::vector<int> y;
    for (int u : split.train) y.push_back(label[size_t(u)]);
    Adam<float> opt;
    opt.lr = 0.02;
    Tape<float> tape;
    for (int epoch = 0; epoch < 60; ++epoch) {                         // 5. training
        tape.clear(), ps.zero_grad();
        tape.backward(scale(mean(pick_cols(gather_rows(predict(tape, model), split.train), y)), -1.0f));
        opt.step(ps);
    }
    io::save_params("/tmp/users_items.safetensors", ps);              // 6. saved by name, reloaded
    ParamStore<float> ps2;
    Rng other(99);
    auto reloaded = build(ps2, other);
    io::load_params("/tmp/users_items.safetensors", ps2);
    Tape<float> t1, t2;
    const Matf a = predict(t1, model).value(), r = predict(t2, reloaded).value();
    int ok = 0;
    for (int u : split.test) ok += int(std::max_element(&a(u, 0), &a(u, 0) + 4) - &a(u, 0)) == label[size_t(u)];
    const double acc = double(ok) / double(split.test.size());
    std::printf("held-out accuracy %.3f (chance 0.25); reloaded model %s\n", acc, a == r ? "identical" : "DIFFERS");
    return a == r && acc > 0.6 ? 0 : 1;
}
