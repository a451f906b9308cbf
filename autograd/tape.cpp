#include "autograd/tape.h"

#include "autograd/gemm.h"

#include <atomic>
#include <cmath>
#include <chrono>
#include <cstdint>
#include <stdexcept>
#include <string>

namespace hn {

template <class T>
const Mat<T>& Var<T>::grad() const {
    const Node<T>& n = tape().node(id_);
    if (n.ext_grad) return *n.ext_grad;
    if (!n.grad_ready)
        throw ShapeError(std::string("Var::grad: no gradient reached this '") + n.op +
                         "' node (is it used by the loss, and does it require grad?)");
    return n.grad;
}

namespace {
double now_s() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
}  // namespace

template <class T>
void Tape<T>::clear() {
    if (profiling_) fold_profile();
    size_ = 0;
    folded_ = 0;
    ++gen_;
}

template <class T>
void Tape<T>::fold_profile() {
    const double now = now_s();
    for (size_t i = folded_; i < size_; ++i) {
        OpTime& o = profile_[nodes_[i].op];
        ++o.calls;
        // a node's forward runs from its push to the next push (or to backward's start)
        const double end = i + 1 < stamp_.size() && stamp_[i + 1] > 0.0 ? stamp_[i + 1] : now;
        if (i < stamp_.size() && stamp_[i] > 0.0) o.forward_s += end - stamp_[i];
        if (i < bwd_time_.size()) o.backward_s += bwd_time_[i];
    }
    folded_ = size_;
    stamp_.clear();
    bwd_time_.clear();
}

template <class T>
const std::map<std::string, typename Tape<T>::OpTime>& Tape<T>::profile() {
    if (profiling_) fold_profile();
    return profile_;
}

template <class T>
Node<T>& Tape<T>::next_node() {
    if (profiling_) {
        if (stamp_.size() < size_ + 2) stamp_.resize(size_ + 2, 0.0);
        stamp_[size_] = now_s();
        stamp_[size_ + 1] = 0.0;  // "not yet ended"
    }
    if (size_ == nodes_.size()) nodes_.emplace_back();
    Node<T>& n = nodes_[size_++];
    n.ext_value = nullptr;
    n.ext_grad = nullptr;
    n.in[0] = n.in[1] = n.in[2] = -1;
    n.in_list.clear();  // n.state is kept: the next op's save() reuses or replaces it
    n.backward = nullptr;
    n.requires_grad = false;
    n.grad_ready = false;
    return n;
}

template <class T>
void Tape<T>::check_owned(const Var<T>& v, const char* op) const {
    if (!v.valid()) throw ShapeError(std::string(op) + ": input is an empty handle");
    if (v.tape_unchecked() != this) throw ShapeError(std::string(op) + ": input belongs to another tape");
    if (v.generation_unchecked() != gen_ || static_cast<size_t>(v.id()) >= size_)
        throw ShapeError(std::string(op) + ": input was recorded before tape.clear() (a stale handle)");
}

template <class T>
Var<T> Tape<T>::constant(const Eigen::Ref<const Mat<T>>& m) {
    return leaf(m, false);
}

template <class T>
Var<T> Tape<T>::leaf(const Eigen::Ref<const Mat<T>>& m, bool requires_grad) {
    Node<T>& n = next_node();
    n.op = requires_grad ? "leaf" : "constant";
    n.value = m;
    n.requires_grad = requires_grad && grad_enabled_;
    return Var<T>(this, static_cast<int>(size_ - 1), gen_);
}

template <class T>
Var<T> Tape<T>::param(Parameter<T>& p) {
    if (p.grad.rows() != p.value.rows() || p.grad.cols() != p.value.cols())
        p.grad.setZero(p.value.rows(), p.value.cols());
    Node<T>& n = next_node();
    n.op = "param";
    n.ext_value = &p.value;
    n.ext_grad = grad_enabled_ ? &p.grad : nullptr;
    n.requires_grad = grad_enabled_;
    return Var<T>(this, static_cast<int>(size_ - 1), gen_);
}

template <class T>
Var<T> Tape<T>::borrow(const Mat<T>& m) {
    Node<T>& n = next_node();
    n.op = "borrow";
    n.ext_value = &m;
    return Var<T>(this, static_cast<int>(size_ - 1), gen_);
}

template <class T>
template <class It>
Node<T>& Tape<T>::append_op(const char* op, BackwardFn<T> backward, It first, It last) {
    bool rg = false;
    for (It v = first; v != last; ++v) {
        check_owned(*v, op);
        rg = rg || needs_grad(v->id());
    }
    Node<T>& n = next_node();
    n.op = op;
    n.backward = backward;
    n.requires_grad = rg && grad_enabled_;
    return n;
}

template <class T>
Var<T> Tape<T>::push(const char* op, BackwardFn<T> backward, std::initializer_list<Var<T>> inputs) {
    if (inputs.size() > 3) throw ShapeError(std::string(op) + ": push takes at most 3 inputs; use push_n");
    Node<T>& n = append_op(op, backward, inputs.begin(), inputs.end());
    int k = 0;
    for (const Var<T>& v : inputs) n.in[k++] = v.id();
    return Var<T>(this, static_cast<int>(size_ - 1), gen_);
}

template <class T>
Var<T> Tape<T>::push_n(const char* op, BackwardFn<T> backward, const std::vector<Var<T>>& inputs) {
    Node<T>& n = append_op(op, backward, inputs.begin(), inputs.end());
    for (const Var<T>& v : inputs) n.in_list.push_back(v.id());
    return Var<T>(this, static_cast<int>(size_ - 1), gen_);
}

template <class T>
Mat<T>& Tape<T>::grad_of(int id) {
    Node<T>& n = node(id);
    if (n.ext_grad) return *n.ext_grad;
    if (!n.grad_ready) {
        n.grad.setZero(n.val().rows(), n.val().cols());
        n.grad_ready = true;
    }
    return n.grad;
}

template <class T>
Mat<T>& Tape<T>::grad_slot(int id, bool& fresh) {
    Node<T>& n = node(id);
    if (n.ext_grad) {
        fresh = false;  // a parameter's grad persists across steps: always accumulate
        return *n.ext_grad;
    }
    fresh = !n.grad_ready;
    if (fresh) {
        n.grad.resize(n.val().rows(), n.val().cols());
        n.grad_ready = true;
    }
    return n.grad;
}

template <class T>
const Mat<T>& Tape<T>::nt_operand(int id) {
    const Node<T>& n = node(id);
    if (!n.ext_grad) {  // not a parameter: nothing says it stays as it is
        gemm::nt_operand(operand_scratch_, n.val());
        return operand_scratch_;
    }
    CachedOperand& c = operands_[n.ext_value];
    if (c.sweep != sweep_) {
        gemm::nt_operand(c.value, *n.ext_value);
        c.sweep = sweep_;
    }
    return c.value;
}

namespace {
std::atomic<int> anomaly_guards{0};

// "(2, 3) = nan"
template <class T>
std::string first_bad(const Mat<T>& m) {
    for (Eigen::Index c = 0; c < m.cols(); ++c)
        for (Eigen::Index r = 0; r < m.rows(); ++r)
            if (!std::isfinite(m(r, c)))
                return "(" + std::to_string(r) + ", " + std::to_string(c) + ") = " + std::to_string(double(m(r, c)));
    return "";
}
}  // namespace

DetectAnomaly::DetectAnomaly() { ++anomaly_guards; }
DetectAnomaly::~DetectAnomaly() { --anomaly_guards; }
bool DetectAnomaly::on() { return anomaly_guards.load(std::memory_order_relaxed) > 0; }

template <class T>
void Tape<T>::check_forward_finite(int last) const {
    for (int i = 0; i <= last; ++i) {
        const Node<T>& n = node(i);
        if (n.val().allFinite()) continue;
        const bool leaf = n.in[0] < 0 && n.in_list.empty();
        throw AnomalyError(std::string("anomaly: the forward value of node ") + std::to_string(i) + " '" + n.op + "' (" +
                           std::to_string(n.val().rows()) + "x" + std::to_string(n.val().cols()) + ") is not finite at " +
                           first_bad(n.val()) +
                           (leaf ? ": an input holds it" : "; its inputs are finite, so this op made it"));
    }
}

template <class T>
void Tape<T>::check_sent_finite(int id, const Node<T>& n) {
    auto check = [&](int k, int in) {
        if (in < 0) return;
        const Node<T>& x = node(in);
        const Mat<T>* g = x.ext_grad ? x.ext_grad : x.grad_ready ? &x.grad : nullptr;
        if (!g || g->allFinite()) return;
        throw AnomalyError(std::string("anomaly: the backward of node ") + std::to_string(id) + " '" + n.op +
                           "' sent a non-finite gradient to its input " + std::to_string(k) + " (node " +
                           std::to_string(in) + " '" + x.op + "'), at " + first_bad(*g) +
                           "; the gradient it received was finite");
    };
    for (int k = 0; k < 3; ++k) check(k, n.in[k]);
    for (size_t k = 0; k < n.in_list.size(); ++k) check(int(k), n.in_list[k]);
}

template <class T>
void Tape<T>::backward(const Var<T>& root) {
    check_owned(root, "backward");
    backward(root, Mat<T>::Ones(root.rows(), root.cols()));
}

template <class T>
void Tape<T>::backward(const Var<T>& root, const Eigen::Ref<const Mat<T>>& seed) {
    check_owned(root, "backward");
    if (seed.rows() != root.rows() || seed.cols() != root.cols())
        throw ShapeError("backward: seed " + shape_str(seed) + " does not match root " +
                         shape_str(root.value()));
    if (!needs_grad(root.id())) return;  // nothing on the path requires a gradient
    if (swept_gen_ == gen_)
        throw std::logic_error("backward: this tape was swept already since its last clear(); a second sweep would "
                               "add every gradient again (the intermediate nodes hold the first one's). Record the "
                               "forward again on a cleared tape for another backward");
    const bool anomaly = DetectAnomaly::on();
    if (anomaly) {
        check_forward_finite(root.id());
        if (!seed.allFinite()) throw AnomalyError("anomaly: backward's seed is not finite at " + first_bad(Mat<T>(seed)));
    }
    swept_gen_ = gen_;
    ++sweep_;  // the parameters' cached operands are remade once in this sweep
    grad_of(root.id()) += seed;
    if (profiling_) {
        if (stamp_.size() < size_ + 1) stamp_.resize(size_ + 1, 0.0);
        if (stamp_[size_] == 0.0) stamp_[size_] = now_s();  // the last forward ends here
        if (bwd_time_.size() < size_) bwd_time_.resize(size_, 0.0);
    }
    for (int i = root.id(); i >= 0; --i) {
        Node<T>& n = node(i);
        if (!(n.backward && n.requires_grad && n.grad_ready)) continue;
        if (profiling_) {
            const double t0 = now_s();
            n.backward(*this, n);
            bwd_time_[static_cast<size_t>(i)] += now_s() - t0;
        } else {
            n.backward(*this, n);
        }
        if (anomaly) check_sent_finite(i, n);
    }
}

template class Tape<float>;
template class Tape<double>;
template class Var<float>;
template class Var<double>;

}  // namespace hn
