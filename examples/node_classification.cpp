// examples/node_classification.cpp — the template for a heterogeneous GNN
// task of your own: a typed graph, a two-layer HetGAT (or, with the argument
// `hgt`, two HGT layers and a linear read-out), Adam, full-batch training.
// Nothing here is specific to multi-agent RL.
//
// The task is generated with a planted signal: papers belong to one of 3
// topics, but a paper's own features are pure noise; each author's features
// carry the topic most of their papers have. So a paper's topic can only be
// read off its authors (and, weaker, the papers it cites): a model must pass
// messages across node types to beat chance (1/3).
//
//   node types: paper (P nodes, 8 features), author (A nodes, 8 features)
//   edge types: (author, writes, paper), (paper, written_by, author), (paper, cites, paper)
//
// Exit status 0 when the held-out accuracy reaches 0.8 (a test runs this).
#include "autograd/ops.h"
#include "autograd/optim.h"
#include "cli/validators.h"
#include "layers/hetgat.h"
#include "layers/hgt.h"

#include <cstdio>
#include <string>

using namespace hn;

int main(int argc, char** argv) {
    std::string layer = "hetgat";
    CLI::App app("example-node-classification: paper topics read off their authors by a two-layer heterogeneous GNN");
    cli::one_line_errors(app, "example-node-classification");
    app.add_option("layer", layer, "the layers: hetgat (the default) or hgt")->check(CLI::IsMember({"hetgat", "hgt"}));
    CLI11_PARSE(app, argc, argv);
    const bool hgt = layer == "hgt";
    const int P = 3000, A = 300, D = 8, topics = 3;
    Rng rng(7);
    // ---- the data
    auto schema = std::make_shared<graph::Schema>();
    schema->add_node_type("paper");
    schema->add_node_type("author");
    const int writes = schema->add_edge_type("author", "writes", "paper");
    const int written_by = schema->add_edge_type("paper", "written_by", "author");
    const int cites = schema->add_edge_type("paper", "cites", "paper");
    std::vector<int> author_topic(A), paper_topic(P);
    Matf author_x(A, D), paper_x(P, D);
    for (int a = 0; a < A; ++a) {
        author_topic[size_t(a)] = int(rng.below(topics));
        for (int k = 0; k < D; ++k) author_x(a, k) = float(rng.normal()) + (k == author_topic[size_t(a)] ? 3.0f : 0.0f);
    }
    graph::EdgeList w{writes, {}, {}}, wb{written_by, {}, {}}, c{cites, {}, {}};
    for (int p = 0; p < P; ++p) {
        paper_topic[size_t(p)] = int(rng.below(topics));
        for (int k = 0; k < D; ++k) paper_x(p, k) = float(rng.normal());  // no signal of its own
        for (int n = 0; n < 5; ++n) {  // five authors, mostly of the paper's topic
            int a;
            do a = int(rng.below(A));
            while (rng.uniform() < 0.85 && author_topic[size_t(a)] != paper_topic[size_t(p)]);
            w.src.push_back(a), w.dst.push_back(p);
            wb.src.push_back(p), wb.dst.push_back(a);
        }
        for (int n = 0; n < 2; ++n) c.src.push_back(int(rng.below(P))), c.dst.push_back(p);
    }
    graph::HeteroGraph g(schema, {P, A}, {w, wb, c});
    std::vector<int> train, test;
    for (int p = 0; p < P; ++p) (p % 5 == 0 ? test : train).push_back(p);

    // ---- the model: two HetGAT layers, then per-paper log-probabilities
    ParamStore<float> params;
    layers::HetGATConfig l1, l2;
    l1.in_dim = {D, D};
    l1.out_dim = {8, 8};
    l1.heads = 4;
    l1.activation = layers::Activation::elu;
    l2.in_dim = {32, 32};
    l2.out_dim = {topics, topics};
    l2.heads = 4;
    l2.merge = layers::HeadMerge::mean;
    l2.activation = layers::Activation::none;
    layers::HetGATLayer<float> gat1(params, "gat1", *schema, l1, rng), gat2(params, "gat2", *schema, l2, rng);
    // or: two HGT layers (16 wide, 4 heads; the second with its gated skip), then a Linear per paper
    ParamStore<float> hgt_params;
    layers::HGTLayer<float> hgt1(hgt_params, "hgt1", g.schema_ptr(), {D, 16, 4, false}, rng),
        hgt2(hgt_params, "hgt2", g.schema_ptr(), {16, 16, 4, true}, rng);
    Linear<float> readout(hgt_params, "readout", 16, topics, rng);
    ParamStore<float>& trained = hgt ? hgt_params : params;
    Adam<float> opt;
    opt.lr = 0.01;

    Tape<float> tape;
    auto predict = [&] {
        // inputs and outputs named by node type: checked against the schema and the node counts
        const graph::NodeData<float> x = {{"paper", tape.borrow(paper_x)}, {"author", tape.borrow(author_x)}};
        if (hgt) return log_softmax_rows(readout.forward(tape, hgt2.forward(tape, g, hgt1.forward(tape, g, x)).at("paper")));
        return log_softmax_rows(gat2.forward(tape, g, gat1.forward(tape, g, x)).at("paper"));  // (P, topics)
    };
    auto accuracy = [&](const Matf& lp, const std::vector<int>& idx) {
        int ok = 0;
        for (int p : idx) {
            Eigen::Index best;
            lp.row(p).maxCoeff(&best);
            ok += int(best) == paper_topic[size_t(p)];
        }
        return double(ok) / double(idx.size());
    };
    std::vector<int> train_topic;
    for (int p : train) train_topic.push_back(paper_topic[size_t(p)]);
    double test_acc = 0;
    for (int epoch = 1; epoch <= 60; ++epoch) {
        tape.clear();
        trained.zero_grad();
        Var<float> lp = predict();
        Var<float> loss = scale(mean(pick_cols(gather_rows(lp, train), train_topic)), -1.0f);  // NLL
        tape.backward(loss);
        opt.step(trained);
        if (epoch % 10 == 0) {
            test_acc = accuracy(lp.value(), test);
            std::printf("epoch %3d  loss %.4f  train acc %.3f  test acc %.3f\n", epoch, loss.value()(0, 0),
                        accuracy(lp.value(), train), test_acc);
        }
    }
    std::printf("%s: held-out accuracy %.3f (chance %.3f)\n", hgt ? "HGT" : "HetGAT", test_acc, 1.0 / topics);
    return test_acc >= 0.8 ? 0 : 1;
}
