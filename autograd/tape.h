// autograd/tape.h — the tape: an arena of nodes in creation order.
//
// How it works, in four lines:
//   * every op appends one Node (its output value, its inputs, its backward fn);
//   * creation order is a topological order, so backward is a reverse loop
//     (no recursion, no sort, any depth);
//   * gradients accumulate with += into the inputs' grad, allocated lazily;
//   * clear() rewinds the arena but keeps every node's buffers, so the next
//     step of the same shapes allocates nothing.
//
// Worked example (y = relu(x W), dy/dW):
//
//   hn::Tape<float> tape;
//   hn::Parameter<float> W("W", hn::Matf::Random(4, 3));
//   auto x = tape.constant(input);                 // (N, 4), no gradient
//   auto y = hn::sum(hn::relu(hn::matmul(x, tape.param(W))));  // (1, 1)
//   tape.backward(y);                              // W.grad is now dy/dW
//   tape.clear();                                  // ready for the next step
//
// Parameters live outside the tape (their value and grad persist across
// steps); tape.param(p) puts a leaf on the tape that reads p.value in place
// and accumulates into p.grad. The tape does not own parameters, does not
// zero their gradients (the optimizer or ParamStore does) and is not
// thread-safe: use one tape per thread.
#pragma once

#include "autograd/op_state.h"
#include "autograd/tensor.h"

#include <deque>
#include <initializer_list>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <unordered_map>
#include <vector>

namespace hn {

template <class T> class Tape;
template <class T> struct Node;

// A backward function reads n.grad (dL/d output) and accumulates dL/d input
// into t.grad_of(n.in[k]) for every input that t.needs_grad().
template <class T>
using BackwardFn = void (*)(Tape<T>& t, Node<T>& n);

// A trainable tensor with a persistent gradient of the same shape.
template <class T>
struct Parameter {
    std::string name;
    Mat<T> value;  // (rows, cols)
    Mat<T> grad;   // (rows, cols), zeroed by ParamStore::zero_grad
    Parameter() = default;
    Parameter(std::string n, Mat<T> v)
        : name(std::move(n)), value(std::move(v)), grad(Mat<T>::Zero(value.rows(), value.cols())) {}
};

template <class T>
struct Node {
    const char* op = "";
    Mat<T> value;                       // (rows, cols): the op's output (unused for parameter leaves)
    Mat<T> grad;                        // same shape as val() once grad_ready
    const Mat<T>* ext_value = nullptr;  // parameter leaf: the parameter's value, read in place
    Mat<T>* ext_grad = nullptr;         // parameter leaf: gradient accumulates here
    int in[3] = {-1, -1, -1};           // input node ids of push (-1 = unused)
    std::vector<int> in_list;           // input node ids of push_n, in order
    OpState state;                      // what the op saved for backward (see op_state.h)
    BackwardFn<T> backward = nullptr;
    bool requires_grad = false;
    bool grad_ready = false;

    const Mat<T>& val() const { return ext_value ? *ext_value : value; }
    // Forward: the op's state struct S (fields hold last step's values: set them all).
    template <class S>
    S& save() { return state.template save<S>(); }
    // Backward: the state the forward saved.
    template <class S>
    const S& saved() const { return state.template saved<S>(op); }
};

// A handle to one node of one tape: cheap to copy, valid until tape.clear().
template <class T>
class Var {
public:
    Var() = default;
    // gen: the tape's generation when the node was recorded (see Tape::generation)
    Var(Tape<T>* tape, int id, uint32_t gen) : tape_(tape), id_(id), gen_(gen) {}

    bool valid() const { return tape_ != nullptr && id_ >= 0; }
    Tape<T>& tape() const;
    int id() const { return id_; }
    const Mat<T>& value() const;
    // dL/d this after tape.backward(); throws if no gradient reached it.
    const Mat<T>& grad() const;
    Eigen::Index rows() const { return value().rows(); }
    Eigen::Index cols() const { return value().cols(); }
    bool requires_grad() const;
    // For the tape's own checks: the handle's parts, without checking them.
    const Tape<T>* tape_unchecked() const { return tape_; }
    uint32_t generation_unchecked() const { return gen_; }

private:
    Tape<T>* tape_ = nullptr;
    int id_ = -1;
    uint32_t gen_ = 0;
};

// An op produced, or sent back, a non-finite value while anomaly detection was on.
struct AnomalyError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

// Anomaly detection, for every tape in the process while one of these lives (off by default;
// off, it costs backward() one atomic load):
//   { hn::DetectAnomaly on; ... tape.backward(loss); }  // throws AnomalyError naming the op
// backward() first checks the forward's values in the order they were recorded and names the
// first node whose value is not finite (an input leaf holding a NaN, or the op that made one
// from finite inputs); then, during the sweep, the first op whose backward sends a non-finite
// gradient to one of its inputs (a parameter's included). For debugging: each check reads
// every value and gradient once.
class DetectAnomaly {
public:
    DetectAnomaly();
    ~DetectAnomaly();
    DetectAnomaly(const DetectAnomaly&) = delete;
    DetectAnomaly& operator=(const DetectAnomaly&) = delete;
    static bool on();
};

template <class T>
class Tape {
public:
    Tape() = default;
    Tape(const Tape&) = delete;  // Vars point at their tape: it must not move
    Tape& operator=(const Tape&) = delete;

    // Leaves.
    Var<T> constant(const Eigen::Ref<const Mat<T>>& m);           // copied, no gradient
    Var<T> leaf(const Eigen::Ref<const Mat<T>>& m, bool requires_grad = true);  // copied
    Var<T> param(Parameter<T>& p);                                // read in place, grad into p.grad
    Var<T> borrow(const Mat<T>& m);  // read in place, no gradient; m must stay unchanged until backward()

    // For op authors: append a node computed from `inputs`. The caller fills
    // node(result.id()).value (and any payload). requires_grad is true when any
    // input requires it. Throws if an input is invalid or from another tape.
    Var<T> push(const char* op, BackwardFn<T> backward, std::initializer_list<Var<T>> inputs);
    // Same, for a variable number of inputs (their ids are stored in node.in_list).
    Var<T> push_n(const char* op, BackwardFn<T> backward, const std::vector<Var<T>>& inputs);

    Node<T>& node(int id) { return nodes_[static_cast<size_t>(id)]; }
    const Node<T>& node(int id) const { return nodes_[static_cast<size_t>(id)]; }
    const Mat<T>& value(int id) const { return node(id).val(); }
    bool needs_grad(int id) const { return id >= 0 && node(id).requires_grad; }
    // dL/d(node id) += expr, for an expr (matrix or array) of the node's shape.
    // The first contribution is assigned, so no buffer is zero-filled only to
    // be added to. Use this in backward functions whenever the update covers
    // the whole tensor.
    template <class Expr>
    void accumulate(int id, const Expr& expr);
    // The gradient buffer of node `id`, zero-initialised on first use: for
    // partial updates (a column block, scattered rows).
    Mat<T>& grad_of(int id);
    // The gradient buffer for a whole-tensor update, sized but left unzeroed
    // when it holds no contribution yet (then `fresh` is true: assign, don't add).
    Mat<T>& grad_slot(int id, bool& fresh);

    // For a backward function: the transpose of node id's value, as the operand
    // gemm::nt_with wants (gemm::nt_operand). A parameter leaf's is made once per
    // backward() and shared by every node that reads the parameter (parameters do
    // not change during a backward); any other node's is made again at each call. Valid until the next
    // call for a non-parameter node, until the backward ends for a parameter.
    const Mat<T>& nt_operand(int id);

    // Reverse-mode sweep from `root`, seeded with ones (the usual case: a
    // (1,1) loss) or with an explicit seed of root's shape. One sweep per recording:
    // a second backward() before clear() throws std::logic_error (it would add every
    // gradient again: the intermediate nodes still hold the first sweep's).
    void backward(const Var<T>& root);
    void backward(const Var<T>& root, const Eigen::Ref<const Mat<T>>& seed);

    // Inference mode: while off, parameters enter as plain values and no op
    // requires a gradient, so the nodes hold values only (no backward runs,
    // backward() sends nothing, parameter gradients stay untouched). Use NoGrad.
    void set_grad_enabled(bool on) { grad_enabled_ = on; }
    bool grad_enabled() const { return grad_enabled_; }

    // Rewind: all Vars become invalid (using one throws), node buffers are kept for reuse.
    void clear();
    size_t size() const { return size_; }
    // Bumped by every clear(): a Var remembers the generation it was made in.
    uint32_t generation() const { return gen_; }

    // Profiling (off by default; costs one clock read per op when on): time
    // per op name, forward (from one push to the next) and backward,
    // accumulated over steps until reset_profile().
    struct OpTime {
        long calls = 0;
        double forward_s = 0, backward_s = 0;
    };
    void set_profiling(bool on) { profiling_ = on; }
    // Folds the current step in and returns the totals by op name.
    const std::map<std::string, OpTime>& profile();
    void reset_profile() { profile_.clear(); }

    void check_owned(const Var<T>& v, const char* op) const;

private:
    Node<T>& next_node();
    void fold_profile();
    // Checks the inputs and appends a node for them (requires_grad if any input does).
    template <class It>
    Node<T>& append_op(const char* op, BackwardFn<T> backward, It first, It last);
    std::deque<Node<T>> nodes_;  // deque: node references stay valid while the tape grows
    size_t size_ = 0;
    uint32_t gen_ = 1;
    bool grad_enabled_ = true;
    bool profiling_ = false;
    std::vector<double> stamp_;     // (size_): clock at each push, when profiling
    std::vector<double> bwd_time_;  // (size_): seconds in each node's backward, when profiling
    size_t folded_ = 0;             // nodes of this step already in profile_
    std::map<std::string, OpTime> profile_;
    struct CachedOperand {
        Mat<T> value;
        uint64_t sweep = 0;  // the backward() it was made in
    };
    std::unordered_map<const Mat<T>*, CachedOperand> operands_;  // by parameter value
    Mat<T> operand_scratch_;  // a non-parameter node's operand
    uint64_t sweep_ = 0;      // backward() calls so far
    uint32_t swept_gen_ = 0;  // the generation the last backward() swept
    void check_forward_finite(int last) const;            // DetectAnomaly: nodes 0..last
    void check_sent_finite(int id, const Node<T>& n);     // DetectAnomaly: n's inputs' gradients
};

// Turns gradients off on a tape for its scope (inference), and back to what they were:
//   { hn::NoGrad<float> no_grad(tape); auto y = model.forward(tape, x); }
template <class T>
class NoGrad {
public:
    explicit NoGrad(Tape<T>& t) : t_(t), was_(t.grad_enabled()) { t.set_grad_enabled(false); }
    ~NoGrad() { t_.set_grad_enabled(was_); }
    NoGrad(const NoGrad&) = delete;
    NoGrad& operator=(const NoGrad&) = delete;

private:
    Tape<T>& t_;
    bool was_;
};

template <class T>
Tape<T>& Var<T>::tape() const {
    if (!valid()) throw ShapeError("Var: use of an empty handle");
    if (gen_ != tape_->generation())
        throw ShapeError("Var: use of a handle recorded before tape.clear() (a stale handle; its node is gone)");
    return *tape_;
}

template <class T>
const Mat<T>& Var<T>::value() const {
    return tape().value(id_);
}

template <class T>
bool Var<T>::requires_grad() const {
    return tape().needs_grad(id_);
}

template <class T>
template <class Expr>
void Tape<T>::accumulate(int id, const Expr& expr) {
    const Mat<T>& v = node(id).val();
    if (expr.rows() != v.rows() || expr.cols() != v.cols())
        throw ShapeError("backward: a gradient of " + std::to_string(expr.rows()) + "x" + std::to_string(expr.cols()) +
                         " for the " + std::to_string(v.rows()) + "x" + std::to_string(v.cols()) + " value of a '" +
                         node(id).op + "' node (a bug in the backward of an op that uses it)");
    bool fresh;
    Mat<T>& g = grad_slot(id, fresh);
    if constexpr (std::is_base_of_v<Eigen::ArrayBase<Expr>, Expr>) {
        if (fresh) g.array() = expr;
        else g.array() += expr;
    } else {
        if (fresh) g.noalias() = expr;
        else g.noalias() += expr;
    }
}

extern template class Tape<float>;
extern template class Tape<double>;
extern template class Var<float>;
extern template class Var<double>;

}  // namespace hn
