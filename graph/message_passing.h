// graph/message_passing.h — message passing on a HeteroGraph, as autograd ops.
//
// Vocabulary (as DGL and PyG name it): a relation r carries messages from its
// source nodes u to its destination nodes j. Legend: E_r edges, K heads,
// F features per head; X_r (N_src, K*F) source features (head k = columns
// [kF, (k+1)F)), a_r (E_r, K) per-edge weights, rows in the relation's edge
// order (sorted by destination, see hetero_graph.h).
//
//   u_add_v(g, r, el, er)      s[e] = el[src e] + er[dst e]          (N_src,K),(N_dst,K) -> (E_r,K)
//   edge_softmax(g, r, s)      softmax of s over the edges into each destination, per head  -> (E_r,K)
//   u_mul_e_sum(g, rels, X, a) out[j] = sum_r sum_{e in r into j} a_r[e,k] * X_r[src e] (head k)
//                              over several relations into one node type     -> (N_dst, K*F)
//   copy_u_sum / copy_u_mean / copy_u_max(g, r, X)
//                              sum / mean / elementwise max of X[src e] over the edges into j -> (N_dst, F)
//
// These are the fused kernels: destination-parallel over each relation's CSR
// (OpenMP, no atomics; backward passes run source-parallel over the CSR by
// source, or edge-parallel), and u_mul_e_sum never materialises the
// E x K x F messages. Destinations without incoming edges get 0, never NaN.
// graph/reference.h holds the naive version of each, composed from
// gather_rows / scatter_add_rows; the tests hold the two to each other.
// Each op keeps a shared handle to the graph it ran on, so the graph may be freed
// before the tape's backward(); an empty (default-constructed or moved-from) graph is refused.
#pragma once

#include "autograd/tape.h"
#include "graph/hetero_graph.h"

#include <vector>

namespace hn::graph {

template <class T>
Var<T> u_add_v(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er);

template <class T>
Var<T> edge_softmax(const HeteroGraph& g, int r, const Var<T>& scores);

// rels all end at the same node type; X[i] and a[i] belong to rels[i].
template <class T>
Var<T> u_mul_e_sum(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& X,
                   const std::vector<Var<T>>& a);

template <class T>
Var<T> copy_u_sum(const HeteroGraph& g, int r, const Var<T>& X);
template <class T>
Var<T> copy_u_mean(const HeteroGraph& g, int r, const Var<T>& X);
template <class T>
Var<T> copy_u_max(const HeteroGraph& g, int r, const Var<T>& X);

// The sum of several same-shape tensors (the results of the relations that
// end at one node type, plus a self term) in one node.
template <class T>
Var<T> add_n(const std::vector<Var<T>>& parts);

}  // namespace hn::graph
