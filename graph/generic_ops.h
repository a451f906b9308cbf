// graph/generic_ops.h — the generic message ops on one relation (DGL's gsddmm and
// gspmm families), as autograd ops, plus edge_softmax grouped by source and across
// relations.
//
// Vocabulary as in message_passing.h: relation r sends from its source nodes u to its
// destination nodes v; per-edge tensors have one row per edge in the order the
// relation's edges were given. Every op checks its shapes and names itself, the
// relation and the shapes when they are wrong.
//
// Edge data from node data (gsddmm):
//   u_op_v(g, r, op, X, Y)   out[e] = X[src e] op Y[dst e]   X (N_src,F), Y (N_dst,F) -> (E_r,F)
//   u_op_e(g, r, op, X, E)   out[e] = X[src e] op E[e]       X (N_src,F), E (E_r,F)   -> (E_r,F)
//   op: add, sub, mul, div (elementwise), dot (over the F columns: -> (E_r,1))
// Node data from edge data (gspmm): for every destination v,
//   gspmm(g, r, msg, reduce, X, E)   out[v] = reduce over the edges e into v of msg(e)  -> (N_dst,F)
//   msg: copy_u X[src e] | copy_e E[e] | u_mul_e X[src e] * E[e] | u_add_e X[src e] + E[e]
//        (E may be (E_r,F) or (E_r,1), a scalar per edge broadcast over the F columns;
//        the operand the message does not use may be an empty Var)
//   reduce: sum, mean, max, min (a destination without edges gets 0; max and min send the
//        gradient to the edge that won each entry, ties to the first in the internal order)
//   copy_u_sum / copy_u_mean / copy_u_max(g, r, X)   gspmm's copy_u with sum / mean / max
// Softmax over groups of edges, per column (e.g. per attention head):
//   edge_softmax(g, r, scores, by)   by destination (the default: the edges into each node) or
//                                    by source (the edges out of each node)
//   edge_softmax(g, rels, scores)    over all edges into each node of one type from every
//                                    relation in rels (all into that type): one result per relation
//
// How the kernels are built: one reduction kernel walks a relation from one side (each
// destination's incoming edges, or each source's outgoing ones, both stored by the graph).
// gspmm's forward is that kernel from the destination side; the gradient of a sum or mean
// to the sources is the same kernel from the source side (the reversed relation: each
// source sums its edges' destination gradients, times the edge weight for u_mul_e); the
// gradient to the edges is an edge op (gsddmm) of the destination gradient with the
// sources. gsddmm's gradient to a node side is the reduction kernel over the per-edge
// gradient (copy_e, sum) from that side. tests/test_generic_ops.cpp composes each op from
// gather_rows and scatter_add_rows (max and min from a plain loop) and holds the two to
// each other and to finite differences. Softmax by destination runs the fused kernel of
// message_passing.h (graph::sorted::edge_softmax); nothing in that family uses this one.
#pragma once

#include "autograd/tape.h"
#include "graph/hetero_graph.h"

#include <vector>

namespace hn::graph {

enum class EdgeOp { add, sub, mul, div, dot };
enum class Message { copy_u, copy_e, u_mul_e, u_add_e };
enum class Reduce { sum, mean, max, min };
enum class GroupBy { destination, source };

template <class T>
Var<T> u_op_v(const HeteroGraph& g, int r, EdgeOp op, const Var<T>& X, const Var<T>& Y);
template <class T>
Var<T> u_op_e(const HeteroGraph& g, int r, EdgeOp op, const Var<T>& X, const Var<T>& E);
template <class T>
Var<T> gspmm(const HeteroGraph& g, int r, Message msg, Reduce reduce, const Var<T>& X, const Var<T>& E);
template <class T>
Var<T> edge_softmax(const HeteroGraph& g, int r, const Var<T>& scores, GroupBy by = GroupBy::destination);
template <class T>
std::vector<Var<T>> edge_softmax(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& scores);
template <class T>
Var<T> copy_u_sum(const HeteroGraph& g, int r, const Var<T>& X);
template <class T>
Var<T> copy_u_mean(const HeteroGraph& g, int r, const Var<T>& X);
template <class T>
Var<T> copy_u_max(const HeteroGraph& g, int r, const Var<T>& X);

namespace internal {
// gspmm under another op's name in its error messages (copy_u_sum and its kin are gspmm).
template <class T>
Var<T> gspmm(const char* op, const HeteroGraph& g, int r, Message msg, Reduce reduce, const Var<T>& X, const Var<T>& E);
}  // namespace internal

const char* to_string(EdgeOp op);
const char* to_string(Message m);
const char* to_string(Reduce r);

}  // namespace hn::graph
