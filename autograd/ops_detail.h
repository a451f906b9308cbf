// autograd/ops_detail.h — helpers shared by the files that define ops
// (ops.cpp, ops_activation.cpp, graph/message_passing.cpp): not part of the API.
#pragma once

#include "autograd/tape.h"

#include <string>

namespace hn::detail {

// The output buffer of the node behind v (the op writes its forward result here).
template <class T>
Mat<T>& value_of(const Var<T>& v) {
    return v.tape().node(v.id()).value;
}

// Throws ShapeError "op: what".
[[noreturn]] inline void fail(const char* op, const std::string& what) {
    throw ShapeError(std::string(op) + ": " + what);
}

}  // namespace hn::detail
