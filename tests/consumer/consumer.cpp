// Fits y = 3x with one Linear layer through the installed package.
#include <autograd/ops.h>
#include <autograd/nn.h>
#include <autograd/optim.h>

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
    return loss < 1e-3f ? 0 : 1;
}
