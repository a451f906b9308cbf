// Fits y = 3x with one Linear layer through the installed package, then runs
// one message-passing op on a two-type graph: HetNet::graph alone.
#include <autograd/ops.h>
#include <autograd/nn.h>
#include <autograd/optim.h>
#include <graph/hetero_graph.h>
#include <graph/message_passing.h>

#include <cstdio>

int main() {
    hn::Rng rng(1);
    hn::ParamStore<float> params;
    hn::Linear<float> lin(params, "lin", 1, 1, rng);
    hn::Adam<float> opt;
    opt.lr = 0.05;
    hn::Matf x(4, 1), y(4, 1);
    x << 1, 2, 3, 4;
    y = 3 * x;
    hn::Tape<float> tape;
    float loss = 0;
    for (int step = 0; step < 3000; ++step) {
        tape.clear();
        params.zero_grad();
        auto d = hn::sub(lin.forward(tape, tape.constant(x)), tape.constant(y));
        auto l = hn::mean(hn::mul(d, d));
        tape.backward(l);
        opt.step(params);
        loss = l.value()(0, 0);
    }
    std::printf("final loss %g, weight %g\n", loss, lin.weight().value(0, 0));
    // users -> items: item 0 hears users 0 and 1, item 1 hears user 1
    auto schema = std::make_shared<hn::graph::Schema>();
    schema->add_node_type("user");
    schema->add_node_type("item");
    const int r = schema->add_edge_type("user", "rates", "item");
    hn::graph::HeteroGraph g(schema, {2, 2}, {hn::graph::EdgeList{r, {0, 1, 1}, {0, 0, 1}}});
    hn::Matf feats(2, 1);
    feats << 10, 1;
    const hn::Matf sums = hn::graph::copy_u_sum(g, r, tape.constant(feats)).value();
    std::printf("item sums %g %g\n", sums(0, 0), sums(1, 0));
    return loss < 1e-3f && sums(0, 0) == 11 && sums(1, 0) == 1 ? 0 : 1;
}
