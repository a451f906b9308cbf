// graph/relation_ops.h — what every op on a relation shares (internal to graph/: the
// message-passing and generic-op files): the relation id's check, and a per-edge tensor's
// row permutation between the order its edges were given and the internal
// (destination-sorted) one.
#pragma once

#include "autograd/ops.h"
#include "autograd/op_kit.h"
#include "graph/hetero_graph.h"

#include <string>

namespace hn::graph::internal {

// Throws naming `op` unless g is built and r one of its edge types.
inline void check_rel(const char* op, const HeteroGraph& g, int r) {
    g.require_built(op);
    if (r < 0 || r >= g.schema().num_edge_types())
        hn::kit::fail(op, "edge type id " + std::to_string(r) + " is outside [0, " +
                                 std::to_string(g.schema().num_edge_types()) + ")");
}

// A per-edge tensor from the given order to the internal one, and back: gathers, so the
// gradient flows; skipped when the two orders are equal.
template <class T>
Var<T> to_internal(const Relation& rel, const Var<T>& v) {
    return rel.given_sorted ? v : gather_rows(v, rel.input_order);
}
template <class T>
Var<T> to_given(const Relation& rel, const Var<T>& v) {
    return rel.given_sorted ? v : gather_rows(v, rel.position);
}

}  // namespace hn::graph::internal
