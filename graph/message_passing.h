// graph/message_passing.h — message passing on a HeteroGraph, as autograd ops.
//
// Vocabulary (as DGL and PyG name it): a relation r carries messages from its
// source nodes u to its destination nodes j. Legend: E_r edges, K heads,
// F features per head; X_r (N_src, K*F) source features (head k = columns
// [kF, (k+1)F)), a_r (E_r, K) per-edge weights. Per-edge tensors (inputs and
// outputs) have one row per edge in the order the relation's edges were given
// to the graph: row i is the i-th edge of the EdgeList. Inside, the kernels
// work in the graph's destination-sorted order (hetero_graph.h); a relation
// whose edges were not given in that order costs one row permutation per
// per-edge tensor in and out (graph::sort_by_destination avoids it). Layers
// that chain edge ops and never show their edge tensors to a user (HetGAT's
// attention) call the same ops in graph::sorted, which take and return
// per-edge tensors in the internal order and never permute.
//
//   u_add_v(g, r, el, er)      s[e] = el[src e] + er[dst e]          (N_src,K),(N_dst,K) -> (E_r,K)
//   gat_attention(g, r, el, er, slope)
//                              edge_softmax(leaky_relu(u_add_v(el, er), slope)), GAT's attention,
//                              in one pass that never stores the scores          -> (E_r,K)
//   u_mul_e_sum(g, rels, X, a) out[j] = sum_r sum_{e in r into j} a_r[e,k] * X_r[src e] (head k)
//                              over several relations into one node type     -> (N_dst, K*F)
//                              (graph::sorted also takes a base the sum starts from: a self term)
//   sorted::gat_attention_from_features(g, r, x_src, a_src, x_dst, a_dst, K, slope)
//                              gat_attention of head_dot(x_src, a_src) and head_dot(x_dst, a_dst),
//                              one op (HetGAT's and GATConv's attention)      -> (E_r,K)
//   sorted::gatv2_attention(g, r, ws, wd, a, K, slope)
//                              GATv2's: softmax over j's edges of <a^k, leaky(ws[u]^k + wd[j]^k)>,
//                              head by head, one op (GATv2Conv's attention)     -> (E_r,K)
//   sorted::edge_softmax(g, r, s)  softmax of s over the edges into each destination, per head,
//                              in the internal order (in the given order: generic_ops.h's
//                              edge_softmax, which runs this kernel)                  -> (E_r,K)
// This header also brings the generic family (generic_ops.h: gspmm and its copy_u_sum /
// copy_u_mean / copy_u_max, gsddmm, edge_softmax in the given order), so one include holds
// every message-passing op.
//
// Source-side tensors of gat_attention (el) and u_mul_e_sum (X) may instead have one
// row per source the relation uses (g.used_sources(r).ids, in that order): a layer
// on a block transforms per relation only the rows that relation reads.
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

#include "autograd/ops.h"
#include "autograd/tape.h"
#include "graph/generic_ops.h"
#include "graph/hetero_graph.h"

#include <vector>

namespace hn::graph {

template <class T>
Var<T> u_add_v(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er);

template <class T>
Var<T> gat_attention(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er, T slope);

// rels all end at the same node type; X[i] and a[i] belong to rels[i].
template <class T>
Var<T> u_mul_e_sum(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& X,
                   const std::vector<Var<T>>& a);

// The same ops, and edge_softmax, on per-edge tensors in the internal order (row e = the
// relation's e-th edge by destination: Relation::src[e], dst[e]).
namespace sorted {
template <class T>
Var<T> u_add_v(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er);
template <class T>
Var<T> edge_softmax(const HeteroGraph& g, int r, const Var<T>& scores);
template <class T>
Var<T> gat_attention(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er, T slope);
template <class T>
Var<T> u_mul_e_sum(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& X,
                   const std::vector<Var<T>>& a);
// base + u_mul_e_sum(g, rels, X, a) as one op, base (N_dst, K*F): a layer's self term, which
// the sum then starts from instead of from zero.
template <class T>
Var<T> u_mul_e_sum(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& X,
                   const std::vector<Var<T>>& a, const Var<T>& base);
// base + sum over the relations r of each one's mean over j's edges of X_r[src e]: u_mul_e_sum
// with the weights 1 / deg_r(j), made in the kernel (no weight tensor per relation on the tape,
// the same values and bits). R-GCN sums its relations multiplied before the mean with it.
template <class T>
Var<T> u_mean_sum(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& X,
                  const Var<T>& base = Var<T>());
// The table size (bytes) above which u_mul_e_sum / u_mean_sum over several relations sum relation
// by relation rather than destination by destination (the same sums, in the same order): the
// sources' tables together above it, each at or below it. Settable for the tests.
long& relation_major_above();
// GAT's attention from the features: gat_attention(g, r, head_dot(x_src, a_src, heads),
// head_dot(x_dst, a_dst, heads), slope) as one op (the score terms never reach the tape).
// x_src (N_src or U_r, K*F), x_dst (D_r, K*F), a_src and a_dst (1, K*F). HetGAT calls it once
// per relation.
template <class T>
Var<T> gat_attention_from_features(const HeteroGraph& g, int r, const Var<T>& x_src, const Var<T>& a_src,
                                   const Var<T>& x_dst, const Var<T>& a_dst, Eigen::Index heads, T slope);
// GATv2's attention (Brody et al.): per edge e = (u -> j) and head k, s_ek = <a^k,
// leaky_relu(ws[u]^k + wd[j]^k)>, softmax over j's edges. ws (N_src, K*F), wd (D_r, K*F),
// a (1, K*F). Nothing per edge and width reaches the tape: the backward recomputes ws[u] + wd[j].
template <class T>
Var<T> gatv2_attention(const HeteroGraph& g, int r, const Var<T>& ws, const Var<T>& wd, const Var<T>& a,
                       Eigen::Index heads, T slope);
}  // namespace sorted

// The rows of the source tensor h (N_src rows) that relation r reads, to transform before
// gat_attention / u_mul_e_sum: on a block, gather_rows(h, g.used_sources(r).ids) when they are
// under 3/4 of the type's rows (below that the saved product outweighs the gather and its
// backward's scatter); otherwise h itself. HetGAT and GATConv call it.
template <class T>
Var<T> used_rows(const HeteroGraph& g, int r, const Var<T>& h);

// add_n (the sum of the relations' results into one node type, plus a self
// term) is a plain autograd op: hn::add_n in autograd/ops.h, also reachable by this name.
using hn::add_n;

}  // namespace hn::graph
