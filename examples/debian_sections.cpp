// examples/debian_sections.cpp — node classification on a real heterogeneous
// graph that every Debian machine has: predict each package's Section (libs,
// python, games, ... ) from the package archive's graph.
//
//   apt-cache dumpavail > archive.txt
//   build/example-debian-sections archive.txt [--epochs N] [--mlp-epochs M] [--seed S] [--threads T] [--min-gain X]
//
// The graph (examples/debian_archive.h): packages, maintainers and debtags;
// depends / recommends / suggests / maintained-by / tagged and their reverses.
// A random 60/20/20 split of the labelled packages (seeded); three predictors,
// each scored on the test packages by accuracy and macro-F1 (the mean F1 over
// the sections that occur in the test set or the predictions):
//   majority   the most common section of the training packages
//   MLP        two Linear layers on the package features alone
//   HetGAT     two HetGAT layers over the whole graph: the package features,
//              and a learned 16-wide embedding per maintainer and per tag
// Both networks: Adam (lr 0.01), full-batch, the test score at the epoch of
// the best validation accuracy; HetGAT for --epochs (default 100), the MLP,
// whose epoch costs a twentieth of HetGAT's and which learns slower, for
// --mlp-epochs (default 1000), so that both reach their plateau. --min-gain X exits 1 unless HetGAT's test
// accuracy beats the MLP's by X or more (the tests run a small sample with 0).
#include "autograd/ops.h"
#include "autograd/optim.h"
#include "cli/validators.h"
#include "examples/debian_archive.h"
#include "graph/metrics.h"
#include "layers/hetgat.h"

#include <CLI/CLI.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <functional>
#include <string>

using namespace hn;

namespace {

struct Score {
    double accuracy = 0, macro_f1 = 0;
};

// Accuracy and macro-F1 on the rows idx (graph/metrics.h).
Score score(const std::vector<int>& pred, const std::vector<int>& truth, const std::vector<int>& idx, int classes) {
    std::vector<int> p, t;
    for (int i : idx) p.push_back(pred[size_t(i)]), t.push_back(truth[size_t(i)]);
    const graph::metrics::ClassScores s = graph::metrics::classification(p, t, classes);
    return {s.accuracy, s.macro_f1};
}

using graph::metrics::argmax_rows;

// Full-batch training of `logits` (tape -> (P, classes)) on the train rows; returns the
// test score at the epoch of the best validation accuracy.
Score train(const char* name, ParamStore<float>& params, const std::function<Var<float>(Tape<float>&)>& logits,
            const std::vector<int>& label, const std::vector<int>& tr, const std::vector<int>& va,
            const std::vector<int>& te, int classes, int epochs) {
    Adam<float> opt;
    opt.lr = 0.01;
    Tape<float> tape;
    std::vector<int> y_tr;
    for (int i : tr) y_tr.push_back(label[size_t(i)]);
    double best_val = -1;
    Score at_best;
    const auto t0 = std::chrono::steady_clock::now();
    for (int epoch = 1; epoch <= epochs; ++epoch) {
        tape.clear();
        params.zero_grad();
        Var<float> out = logits(tape);
        Var<float> lp = log_softmax_rows(gather_rows(out, tr));
        Var<float> loss = scale(mean(pick_cols(lp, y_tr)), -1.0f);
        tape.backward(loss);
        opt.step(params);
        const std::vector<int> pred = argmax_rows(out.value());  // this epoch's parameters, before the step
        const Score v = score(pred, label, va, classes);
        if (v.accuracy > best_val) {
            best_val = v.accuracy;
            at_best = score(pred, label, te, classes);
        }
        if (epoch % std::max(10, epochs / 10) == 0 || epoch == epochs) {
            const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            std::printf("  %-7s epoch %3d  loss %.3f  val acc %.3f  (%.1f s)\n", name, epoch, loss.value()(0, 0),
                        v.accuracy, s);
            std::fflush(stdout);
        }
    }
    return at_best;
}

}  // namespace

int main(int argc, char** argv) {
    std::string path;
    int epochs = 100, mlp_epochs = 1000, threads = 1;
    uint64_t seed = 1;
    double min_gain = -1.0;
    CLI::App app("example-debian-sections: predict each Debian package's Section from the archive's graph");
    hn::cli::one_line_errors(app, "example-debian-sections");
    app.add_option("archive", path, "the output of `apt-cache dumpavail`")->required()->check(CLI::ExistingFile);
    app.add_option("--epochs", epochs, "HetGAT's epochs")->capture_default_str()->check(CLI::Range(1, 1000000));
    app.add_option("--mlp-epochs", mlp_epochs, "the MLP's epochs")->capture_default_str()->check(CLI::Range(1, 1000000));
    app.add_option("--seed", seed, "seed of the split and the initialisation")
        ->capture_default_str()
        ->check(hn::cli::seed_value());
    app.add_option("--threads", threads, "OpenMP threads")->capture_default_str()->check(CLI::Range(1, 256));
    app.add_option("--min-gain", min_gain, "exit 1 unless HetGAT's test accuracy beats the MLP's by this much (< 0: no check)")
        ->capture_default_str()
        ->check(hn::cli::finite_in(-1.0, 1.0));
    hn::cli::decimal_integers(app);
    CLI11_PARSE(app, argc, argv);
    const debian::Archive a = debian::start_example("example-debian-sections", path, threads);
    const graph::HeteroGraph& g = a.graph;
    const int P = g.num_nodes(0), C = static_cast<int>(a.sections.size());
    std::printf("archive %s: %d packages, %d maintainers, %d tags, %lld edges in %d relations, %d sections "
                "(%lld dependencies on names that are not packages skipped)\n",
                path.c_str(), P, a.maintainers, a.tags, g.total_edges(), g.schema().num_edge_types(), C,
                a.skipped_dependencies);
    // ---- the split: labelled packages, shuffled with the seed, 60 / 20 / 20
    std::vector<int> labelled;
    for (int p = 0; p < P; ++p)
        if (a.section[size_t(p)] >= 0) labelled.push_back(p);
    Rng rng(seed);
    for (size_t i = labelled.size(); i > 1; --i) std::swap(labelled[i - 1], labelled[size_t(rng.below(i))]);
    const size_t n_tr = labelled.size() * 6 / 10, n_va = labelled.size() * 2 / 10;
    const std::vector<int> tr(labelled.begin(), labelled.begin() + long(n_tr));
    const std::vector<int> va(labelled.begin() + long(n_tr), labelled.begin() + long(n_tr + n_va));
    const std::vector<int> te(labelled.begin() + long(n_tr + n_va), labelled.end());
    if (tr.empty() || te.empty()) {
        std::fprintf(stderr, "example-debian-sections: too few labelled packages (%zu)\n", labelled.size());
        return 1;
    }
    // ---- majority class
    std::vector<int> count(size_t(C), 0);
    for (int p : tr) ++count[size_t(a.section[size_t(p)])];
    const int major = int(std::max_element(count.begin(), count.end()) - count.begin());
    const Score maj = score(std::vector<int>(size_t(P), major), a.section, te, C);
    // ---- MLP on the package features
    ParamStore<float> mlp_params;
    Linear<float> fc1(mlp_params, "mlp.fc1", debian::kFeatures, 64, rng), fc2(mlp_params, "mlp.fc2", 64, C, rng);
    const Score mlp = train("MLP", mlp_params, [&](Tape<float>& t) {
        return fc2.forward(t, elu(fc1.forward(t, t.borrow(a.package_x))));
    }, a.section, tr, va, te, C, mlp_epochs);
    // ---- HetGAT over the graph
    ParamStore<float> gat_params;
    Embedding<float> maint_emb(gat_params, "emb.maintainer", std::max(1, a.maintainers), 16, rng);
    Embedding<float> tag_emb(gat_params, "emb.tag", std::max(1, a.tags), 16, rng);
    layers::HetGATConfig l1, l2;
    l1.in_dim = {debian::kFeatures, 16, 16};
    l1.out_dim = {16, 16, 16};
    l1.heads = 4;
    l1.activation = layers::Activation::elu;
    l2.in_dim = {64, 64, 64};
    l2.out_dim = {C, 1, 1};  // only the packages' output is used
    l2.heads = 1;
    l2.activation = layers::Activation::none;
    layers::HetGATLayer<float> gat1(gat_params, "gat1", g.schema_ptr(), l1, rng), gat2(gat_params, "gat2", g.schema_ptr(), l2, rng);
    std::vector<int> all_m(size_t(a.maintainers)), all_t(size_t(a.tags));
    for (int i = 0; i < a.maintainers; ++i) all_m[size_t(i)] = i;
    for (int i = 0; i < a.tags; ++i) all_t[size_t(i)] = i;
    const Score gat = train("HetGAT", gat_params, [&](Tape<float>& t) {
        graph::NodeData<float> h = {{"package", t.borrow(a.package_x)},
                                    {"maintainer", maint_emb.forward(t, all_m)},
                                    {"tag", tag_emb.forward(t, all_t)}};
        return gat2.forward(t, g, gat1.forward(t, g, h)).at("package");
    }, a.section, tr, va, te, C, epochs);
    std::printf("\ntest packages: %zu (train %zu, validation %zu), HetGAT %d epochs, MLP %d, seed %llu\n", te.size(),
                tr.size(), va.size(), epochs, mlp_epochs, static_cast<unsigned long long>(seed));
    std::printf("%-28s %9s %9s\n", "predictor", "accuracy", "macro-F1");
    std::printf("%-28s %9.3f %9.3f\n", ("majority (" + a.sections[size_t(major)] + ")").c_str(), maj.accuracy, maj.macro_f1);
    std::printf("%-28s %9.3f %9.3f\n", "MLP on package features", mlp.accuracy, mlp.macro_f1);
    std::printf("%-28s %9.3f %9.3f\n", "HetGAT on the graph", gat.accuracy, gat.macro_f1);
    if (min_gain >= 0 && gat.accuracy < mlp.accuracy + min_gain) {
        std::printf("HetGAT's accuracy is not %.3f above the MLP's\n", min_gain);
        return 1;
    }
    return 0;
}
