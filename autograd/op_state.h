// autograd/op_state.h — what an op saves for its backward, as the op's own struct.
//
// Each op that needs more than its inputs' values in backward declares a
// struct next to its forward and backward, and stores it in its tape node:
//
//   template <class T> struct ScaleState { T factor; };
//   ...forward:   n.template save<ScaleState<T>>().factor = s;
//   ...backward:  const auto& st = n.template saved<ScaleState<T>>();
//
// The struct lives inline in the node (at most OpState::kBytes, checked at
// compile time), so recording an op allocates nothing for its state. Like the
// node's value buffer, a state survives tape.clear(): when the same op records
// at the same position next step, save() hands back last step's object, so a
// vector inside it keeps its capacity. save() therefore returns an object
// whose fields hold old values: the forward must set every field. A state of
// another type replaces it (the old one is destroyed). saved() checks the type
// and throws std::logic_error on a mismatch (a bug in an op, never user input).
#pragma once

#include <cstddef>
#include <new>
#include <stdexcept>
#include <string>

namespace hn {

class OpState {
public:
    static constexpr size_t kBytes = 64;

    OpState() = default;
    OpState(const OpState&) = delete;  // lives in a tape node, which never moves
    OpState& operator=(const OpState&) = delete;
    ~OpState() { reset(); }

    // The state of type S, made (value-initialised) if the slot holds another type.
    template <class S>
    S& save() {
        static_assert(sizeof(S) <= kBytes, "op state too large for the node's inline slot: raise OpState::kBytes");
        static_assert(alignof(S) <= alignof(std::max_align_t), "over-aligned op state");
        if (type_ != &tag<S>) {
            reset();
            new (buf_) S();
            destroy_ = [](void* p) { static_cast<S*>(p)->~S(); };
            type_ = &tag<S>;
        }
        return *std::launder(reinterpret_cast<S*>(buf_));
    }

    // The state saved by the forward; `op` names the op in the error.
    template <class S>
    const S& saved(const char* op) const {
        if (type_ != &tag<S>) throw std::logic_error(std::string(op) + ": backward reads a state its forward did not save");
        return *std::launder(reinterpret_cast<const S*>(buf_));
    }

    bool empty() const { return type_ == nullptr; }
    void reset() {
        if (destroy_) destroy_(buf_);
        destroy_ = nullptr;
        type_ = nullptr;
    }

private:
    template <class S>
    static inline const char tag = 0;  // one address per state type: the type's identity
    alignas(std::max_align_t) unsigned char buf_[kBytes];
    void (*destroy_)(void*) = nullptr;
    const void* type_ = nullptr;
};

}  // namespace hn
