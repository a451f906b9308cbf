// examples/minibatch_gnn.cpp — mini-batch training on sampled blocks: a node loader, a metric
// and early stopping. Users and items; a user's label is the group of the items it buys.
// Exit 0 when the restored best model beats chance by far on held-out users (a test runs this).
#include "autograd/optim.h"
#include "cli/validators.h"
#include "autograd/schedule.h"
#include "graph/loader.h"
#include "graph/metrics.h"
#include "graph/transform.h"
#include "layers/rgcn.h"

#include <cstdio>

using namespace hn;

int main(int argc, char** argv) {
    CLI::App app("example-minibatch-gnn: mini-batch R-GCN training on sampled blocks with a node loader, a metric and early stopping; it takes no options");
    cli::one_line_errors(app, "example-minibatch-gnn");
    CLI11_PARSE(app, argc, argv);
    const int U = 2000, I = 200, D = 16;
    Rng rng(1);
    auto schema = std::make_shared<graph::Schema>();
    schema->add_node_type("user");
    schema->add_node_type("item");
    graph::EdgeList buys{schema->add_edge_type("user", "buys", "item"), {}, {}};
    std::vector<int> label(U);
    for (int u = 0; u < U; ++u) {
        label[size_t(u)] = u % 4;
        for (int k = 0; k < 6; ++k)  // items of the user's group (i % 4), mostly
            buys.src.push_back(u), buys.dst.push_back(int(rng.below(I / 4)) * 4 + (rng.uniform() < 0.8 ? u % 4 : int(rng.below(4))));
    }
    const graph::HeteroGraph g = graph::add_reverse_relations(graph::HeteroGraph(schema, {U, I}, {buys}));
    const graph::Split split = graph::split_ids(U, 0.5, 0.2, rng);
    const Matf x[2] = {Matf::Random(U, D), Matf::Random(I, D)};  // featureless: random inputs
    ParamStore<float> ps;
    layers::RGCNConfig c{D, D, 2, true, layers::Activation::relu};
    layers::RGCNLayer<float> l1(ps, "l1", g.schema_ptr(), c, rng);
    c.out_dim = 4, c.activation = layers::Activation::none;
    layers::RGCNLayer<float> l2(ps, "l2", g.schema_ptr(), c, rng);
    // the user rows' log-probabilities on a graph or block pair: inputs `ids` (per type)
    auto predict = [&](Tape<float>& t, const graph::HeteroGraph& g1, const graph::HeteroGraph& g2,
                       const std::vector<std::vector<int>>& ids) {
        graph::NodeData<float> h = {{"user", gather_rows(t.borrow(x[0]), ids[0])}, {"item", gather_rows(t.borrow(x[1]), ids[1])}};
        return log_softmax_rows(l2.forward(t, g2, l1.forward(t, g1, h)).at("user"));
    };
    const std::vector<int> fanout(size_t(g.schema().num_edge_types()), 8);
    graph::NodeLoader loader(g, "user", split.train, {fanout, fanout}, {.batch_size = 128, .seed = 7});
    std::vector<std::vector<int>> every(2);  // every node of each type: the whole graph's inputs
    for (int t = 0; t < 2; ++t)
        for (int k = 0; k < g.num_nodes(t); ++k) every[size_t(t)].push_back(k);
    auto scores = [&](const std::vector<int>& users) {  // on the whole graph
        Tape<float> t;
        std::vector<int> y;
        for (int u : users) y.push_back(label[size_t(u)]);
        const Matf lp = predict(t, g, g, every).value();
        return graph::metrics::classification(graph::metrics::argmax_rows(lp(users, Eigen::all)), y, 4);
    };
    Adam<float> opt;
    opt.lr = 0.01;
    EarlyStopping<float> stop(/*patience=*/5);
    Tape<float> tape;
    for (int epoch = 0; epoch < 100; ++epoch) {
        for (loader.start_epoch(epoch); auto b = loader.next();) {
            std::vector<int> y;
            for (int u : b->seeds) y.push_back(label[size_t(u)]);
            tape.clear(), ps.zero_grad();
            const Var<float> lp = predict(tape, b->blocks.blocks[0], b->blocks.blocks[1], b->blocks.input_ids());
            tape.backward(scale(mean(pick_cols(lp, y)), -1.0f));
            opt.step(ps);
        }
        const double val = scores(split.validation).accuracy;
        std::printf("epoch %2d  validation accuracy %.3f\n", epoch, val);
        if (stop.update(val, ps)) break;
    }
    stop.restore(ps);
    const graph::metrics::ClassScores test = scores(split.test);
    std::printf("best epoch %d; test accuracy %.3f, macro-F1 %.3f (chance 0.25)\n", stop.best_call(), test.accuracy, test.macro_f1);
    return test.accuracy > 0.6 ? 0 : 1;
}
