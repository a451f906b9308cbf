// graph/reference.h — the naive version of every message-passing op,
// composed from the autograd primitives (gather_rows, scatter_add_rows,
// elementwise ops), so its gradient comes from theirs. Slow and obviously
// right: the tests and the benchmarks check each fused kernel of
// message_passing.h against its twin here. Same signatures, same results.
#pragma once

#include "graph/message_passing.h"

namespace hn::graph::reference {

template <class T>
Var<T> u_add_v(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er);
template <class T>
Var<T> edge_softmax(const HeteroGraph& g, int r, const Var<T>& scores);
template <class T>
Var<T> gat_attention(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er, T slope);
template <class T>
Var<T> u_mul_e_sum(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& X,
                   const std::vector<Var<T>>& a);
template <class T>
Var<T> copy_u_sum(const HeteroGraph& g, int r, const Var<T>& X);
template <class T>
Var<T> copy_u_mean(const HeteroGraph& g, int r, const Var<T>& X);
// Max has no composition from sums; this is a plain serial loop over the
// edges (no CSR, no threads) with its own backward.
template <class T>
Var<T> copy_u_max(const HeteroGraph& g, int r, const Var<T>& X);

}  // namespace hn::graph::reference
