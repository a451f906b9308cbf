// Suite "autograd": the tape's overhead on the model's dense building block.
//
// One step = Linear(in -> H) -> ReLU -> LSTMCell(H -> H) forward, loss =
// sum(h' .* R), backward to every weight. "tape" records it on hn::Tape;
// "eigen" is the same arithmetic with forward and backward written out by
// hand in Eigen (no tape, no per-op buffers). Both produce the same weight
// gradients, which is checked before anything is timed.
#include "autograd/nn.h"
#include "bench/suites.h"

#include <cstdio>
#include <stdexcept>

namespace hn::bench {
namespace {

constexpr Eigen::Index kIn = 64, kHidden = 64;

struct Model {
    ParamStore<float> store;
    Linear<float> fc;
    LSTMCell<float> cell;
    explicit Model(Rng& rng) : fc(store, "fc", kIn, kHidden, rng), cell(store, "cell", kHidden, kHidden, rng) {}
};

struct Batch {
    Matf x, h, c, R;  // (N, in), (N, H), (N, H), (N, H)
    Batch(Eigen::Index n, Rng& rng) : x(n, kIn), h(n, kHidden), c(n, kHidden), R(n, kHidden) {
        for (Matf* m : {&x, &h, &c, &R})
            for (Eigen::Index i = 0; i < m->size(); ++i) m->data()[i] = static_cast<float>(rng.uniform(-1, 1));
    }
};

void tape_step(Model& m, Tape<float>& tape, const Batch& b) {
    tape.clear();
    m.store.zero_grad();
    auto a = relu(m.fc.forward(tape, tape.constant(b.x)));
    auto s = m.cell.forward(tape, a, {tape.constant(b.h), tape.constant(b.c)});
    tape.backward(s.h, b.R);
}

// Hand-written forward + backward; gradients land in grads[] in the store's order.
struct Direct {
    Matf z, a, G, sg, tc, dG, da;           // activations and their gradients, reused across steps
    Matf cn, dc;
    std::vector<Matf> grads;                // fc.W, fc.b, cell.Wx, cell.Wh, cell.b
    void step(const Model& m, const Batch& b) {
        const Matf& W1 = m.store[0].value;
        const Matf& b1 = m.store[1].value;
        const Matf& Wx = m.store[2].value;
        const Matf& Wh = m.store[3].value;
        const Matf& bl = m.store[4].value;
        const Eigen::Index H = kHidden;
        grads.resize(5);
        z.noalias() = b.x * W1;
        z.rowwise() += b1.row(0);
        a = z.cwiseMax(0.0f);
        G.noalias() = a * Wx;
        G.noalias() += b.h * Wh;
        G.rowwise() += bl.row(0);
        // sg holds activated gates [i f g o]
        sg.resize(G.rows(), 4 * H);
        sg.leftCols(2 * H) = (1.0f + (-G.leftCols(2 * H).array()).exp()).inverse();
        sg.middleCols(2 * H, H) = G.middleCols(2 * H, H).array().tanh();
        sg.rightCols(H) = (1.0f + (-G.rightCols(H).array()).exp()).inverse();
        cn = sg.middleCols(H, H).cwiseProduct(b.c) + sg.leftCols(H).cwiseProduct(sg.middleCols(2 * H, H));
        tc = cn.array().tanh();
        // backward from dh' = R
        dc = (b.R.array() * sg.rightCols(H).array() * (1.0f - tc.array().square())).matrix();
        dG.resize(G.rows(), 4 * H);
        auto i = sg.leftCols(H).array(), f = sg.middleCols(H, H).array(), g = sg.middleCols(2 * H, H).array(),
             o = sg.rightCols(H).array();
        dG.leftCols(H) = (dc.array() * g * i * (1.0f - i)).matrix();
        dG.middleCols(H, H) = (dc.array() * b.c.array() * f * (1.0f - f)).matrix();
        dG.middleCols(2 * H, H) = (dc.array() * i * (1.0f - g.square())).matrix();
        dG.rightCols(H) = (b.R.array() * tc.array() * o * (1.0f - o)).matrix();
        grads[2].noalias() = a.transpose() * dG;
        grads[3].noalias() = b.h.transpose() * dG;
        grads[4] = dG.colwise().sum();
        da.noalias() = dG * Wx.transpose();
        da = (z.array() > 0.0f).select(da, 0.0f);
        grads[0].noalias() = b.x.transpose() * da;
        grads[1] = da.colwise().sum();
    }
};

}  // namespace

void run_autograd_suite(Report& report, const BenchOptions& opt) {
    const std::vector<Eigen::Index> batches = opt.quick ? std::vector<Eigen::Index>{8, 64}
                                                        : std::vector<Eigen::Index>{8, 64, 512};
    for (int threads : opt.threads) {
        set_threads(threads);
        for (Eigen::Index n : batches) {
            const std::string name = "linear_lstm_b" + std::to_string(n);
            if (!opt.selected(name)) continue;
            Rng rng(42);
            Model model(rng);
            Batch batch(n, rng);
            Tape<float> tape;
            Direct direct;
            // oracle: both paths give the same gradients
            tape_step(model, tape, batch);
            direct.step(model, batch);
            for (size_t k = 0; k < model.store.size(); ++k) {
                const Matf& gt = model.store[k].grad;
                const float scale = std::max(1.0f, gt.cwiseAbs().maxCoeff());
                if (!gt.isApprox(direct.grads[k], 1e-4f) && (gt - direct.grads[k]).cwiseAbs().maxCoeff() > 1e-4f * scale)
                    throw std::runtime_error("autograd bench: tape and hand-written gradients differ for " +
                                             model.store[k].name);
            }
            Timing tt = time_runs([&] { tape_step(model, tape, batch); }, opt.timing);
            Timing te = time_runs([&] { direct.step(model, batch); }, opt.timing);
            report.add({"autograd", name,
                        {{"batch", std::to_string(n)}, {"threads", std::to_string(threads)}},
                        {{"tape_us", tt.median_s * 1e6},
                         {"eigen_us", te.median_s * 1e6},
                         {"overhead_x", tt.median_s / te.median_s},
                         {"tape_cold_us", tt.cold_s * 1e6},
                         {"runs", static_cast<double>(tt.runs)}}});
        }
    }
}

}  // namespace hn::bench
