// graph/message_passing.cpp — the fused kernels, forward and backward together.
#include "graph/message_passing.h"

#include "graph/relation_ops.h"

#include "parallel/threads.h"

#include "autograd/op_kit.h"

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <type_traits>

namespace hn::graph {
using kit::fail;

namespace {


// What a one-relation op saves: the graph (a shared handle: it may be freed by
// its owner before backward()) and the relation.
struct OnRelation {
    HeteroGraph graph;
    int rel = -1;
    const Relation& relation() const { return graph.relation(rel); }
};


using internal::check_rel;

template <class T>
int g_rows(const Tape<T>& t, int id) {
    return static_cast<int>(t.value(id).rows());
}

// A tensor's part in an op on relation r, for error messages: "<what> of <relation>" (the
// text is built only when a check fails: the ops run thousands of times per training update).
struct Role {
    const char* what;
    const HeteroGraph& g;
    int r;
    std::string str() const { return std::string(what) + " of " + g.schema().edge_type_str(r); }
};

template <class T>
void check_rows(const char* op, const Var<T>& v, Eigen::Index rows, const Role& role) {
    if (v.rows() != rows)
        fail(op, role.str() + " is " + shape_str(v.value()) + " but needs " + std::to_string(rows) + " rows");
}

// Which source row each edge of relation r reads, for a source-side tensor with one row per
// source node of the type (the relation's own src and CSR by source) or with one row per
// source the relation uses (HeteroGraph::used_sources: its local ids and CSR).
struct SourceRows {
    const int* src = nullptr;      // (E_r) internal order: edge e reads row src[e]
    const int* out_ptr = nullptr;  // (rows + 1): the edges out of row u, in out_eid / out_dst
    int rows = 0;
};

// For a tensor of `rows` rows: the relation's own when that is the source type's node count,
// else the used sources' (backward passes find them again from the checked shape).
inline SourceRows source_rows(const HeteroGraph& g, int r, Eigen::Index rows) {
    const Relation& rel = g.relation(r);
    const int ns = g.num_nodes(rel.src_type);
    if (rows == ns) return {rel.src.data(), rel.out_ptr.data(), ns};
    const UsedSources& us = g.used_sources(r);
    return {us.local.data(), us.out_ptr.data(), us.size()};
}

// The same for an op's input v, refused naming both row counts when it has neither.
template <class T>
SourceRows source_rows(const char* op, const HeteroGraph& g, int r, const Var<T>& v, const char* what) {
    const SourceRows rows = source_rows(g, r, v.rows());
    if (v.rows() == rows.rows) return rows;
    fail(op, Role{what, g, r}.str() + " is " + shape_str(v.value()) + " but needs " + std::to_string(g.num_nodes(g.relation(r).src_type)) +
                 " rows (one per source node) or " + std::to_string(rows.rows) +
                 " (one per source the relation uses, used_sources)");
}

// How many edges ahead the gathers prefetch their source rows.
constexpr int kPrefetch = 12;

template <class T>
inline void prefetch_row(const T* row, Eigen::Index n) {
    const char* p = reinterpret_cast<const char*>(row);
    for (Eigen::Index b = 0; b < n * Eigen::Index(sizeof(T)); b += 64) __builtin_prefetch(p + b);
}

// y[0..n) += a * x[0..n): the inner loop of every weighted aggregation.
template <class T>
inline void axpy(T* __restrict y, T a, const T* __restrict x, Eigen::Index n) {
#pragma omp simd
    for (Eigen::Index f = 0; f < n; ++f) y[f] += a * x[f];
}

template <class T>
inline T dot(const T* __restrict x, const T* __restrict y, Eigen::Index n) {
    T s = 0;
#pragma omp simd reduction(+ : s)
    for (Eigen::Index f = 0; f < n; ++f) s += x[f] * y[f];
    return s;
}

// A size of a per-head kernel (the head width F, the head count K) as a compile-time constant
// where it is a common one (fixed trip counts, fully vectorised), else 0 (read at run time).
// A kernel dispatches once, around its edge loop, not once per edge: the per-edge helpers
// below then inline into the loop.
template <int F>
using HeadWidth = std::integral_constant<int, F>;

template <int... Common, class Body>
inline void with_constant(Eigen::Index n, Body&& body) {
    const bool common = ((n == Common ? (body(HeadWidth<Common>{}), true) : false) || ...);
    if (!common) body(HeadWidth<0>{});
}

// F in 8, 16, 32, 64; K in 1, 2, 4, 8 (the per-destination loops over a row's K scores).
template <class Body>
inline void with_head_width(Eigen::Index F, Body&& body) {
    with_constant<8, 16, 32, 64>(F, body);
}
template <class Body>
inline void with_heads(Eigen::Index K, Body&& body) {
    with_constant<1, 2, 4, 8>(K, body);
}

// y += w[k] * x over head k's F columns, for every head: one edge's weighted message.
// FW is the width as with_head_width gives it (0: F at run time).
template <int FW, class T>
[[gnu::always_inline]] inline void add_head_weighted(T* __restrict y, const T* __restrict w, const T* __restrict x,
                                                     Eigen::Index K, Eigen::Index F) {
    if constexpr (FW > 0) {
        for (Eigen::Index k = 0; k < K; ++k) {
            const T wk = w[k];
#pragma omp simd
            for (int f = 0; f < FW; ++f) y[k * FW + f] += wk * x[k * FW + f];
        }
    } else {
        for (Eigen::Index k = 0; k < K; ++k) axpy(y + k * F, w[k], x + k * F, F);
    }
}

#if defined(__AVX512F__)
// Four heads of 16 floats at once: d[k] (=|+=) <x, g> for k = 0..3, each sum in the order the
// 16-lane loop below gives on AVX-512 (the products rounded, then added lane by lane from lane
// 0, starting at 0): the same bits, but the four heads' lanes transposed so that one 4-wide
// add serves all four, where the scalar reduction takes four times the instructions.
[[gnu::always_inline]] inline void head_dots_4x16(float* d, const float* __restrict x, const float* __restrict g,
                                                  bool fresh) {
    const __m512 p0 = _mm512_mul_ps(_mm512_loadu_ps(x), _mm512_loadu_ps(g));
    const __m512 p1 = _mm512_mul_ps(_mm512_loadu_ps(x + 16), _mm512_loadu_ps(g + 16));
    const __m512 p2 = _mm512_mul_ps(_mm512_loadu_ps(x + 32), _mm512_loadu_ps(g + 32));
    const __m512 p3 = _mm512_mul_ps(_mm512_loadu_ps(x + 48), _mm512_loadu_ps(g + 48));
    // per 128-bit chunk c: q[4c + i] = (p0, p1, p2, p3)[4c + i], in u_i's chunk c
    const __m512 t01l = _mm512_unpacklo_ps(p0, p1), t01h = _mm512_unpackhi_ps(p0, p1);
    const __m512 t23l = _mm512_unpacklo_ps(p2, p3), t23h = _mm512_unpackhi_ps(p2, p3);
    const __m512 u[4] = {_mm512_shuffle_ps(t01l, t23l, 0x44), _mm512_shuffle_ps(t01l, t23l, 0xEE),
                         _mm512_shuffle_ps(t01h, t23h, 0x44), _mm512_shuffle_ps(t01h, t23h, 0xEE)};
    __m128 sum = _mm_setzero_ps();
    for (int i = 0; i < 4; ++i) sum = _mm_add_ps(sum, _mm512_castps512_ps128(u[i]));
    for (int i = 0; i < 4; ++i) sum = _mm_add_ps(sum, _mm512_extractf32x4_ps(u[i], 1));
    for (int i = 0; i < 4; ++i) sum = _mm_add_ps(sum, _mm512_extractf32x4_ps(u[i], 2));
    for (int i = 0; i < 4; ++i) sum = _mm_add_ps(sum, _mm512_extractf32x4_ps(u[i], 3));
    _mm_storeu_ps(d, fresh ? sum : _mm_add_ps(_mm_loadu_ps(d), sum));
}
#endif

// d[k] (=|+=) <x, g> over head k's F columns, for every head.
template <int FW, class T>
[[gnu::always_inline]] inline void head_dots(T* d, const T* __restrict x, const T* __restrict g, Eigen::Index K,
                                             Eigen::Index F, bool fresh) {
    Eigen::Index k0 = 0;  // the heads done four at a time; the loop below does the rest
#if defined(__AVX512F__)
    if constexpr (FW == 16 && std::is_same_v<T, float>)
        for (; k0 + 4 <= K; k0 += 4) head_dots_4x16(d + k0, x + k0 * 16, g + k0 * 16, fresh);
#endif
    for (Eigen::Index k = k0; k < K; ++k) {
        T s = 0;
        if constexpr (FW > 0) {
#pragma omp simd reduction(+ : s)
            for (int f = 0; f < FW; ++f) s += x[k * FW + f] * g[k * FW + f];
        } else {
            s = dot(x + k * F, g + k * F, F);
        }
        d[k] = fresh ? s : d[k] + s;
    }
}

// O (E_r, K) = the softmax over the edges into each destination, per head, of
// the scores that scores(j, lo, hi, O, KW) writes into rows [lo, hi) of O for
// destination j (edges lo..hi-1 of rel, the internal order; KW the head count as
// with_heads gives it). Destinations without edges own no rows.
template <class T, class Scores>
void softmax_by_destination(const Relation& rel, Eigen::Index K, Mat<T>& Out, Scores scores) {
    Out.resize(rel.num_edges(), K);
    T* O = Out.data();
    const int N = static_cast<int>(rel.in_ptr.size()) - 1;
    const long work = long(rel.num_edges()) * K;
    with_heads(K, [&](auto KW) {
        constexpr int KC = decltype(KW)::value;  // K at compile time, or 0
        // pass 1: the scores, less each destination's max (per head), so exp never overflows;
        // heads are the inner loop (a row's K scores are contiguous)
        hn::parallel_for(N, work, [&](int j) {
            const int lo = rel.in_ptr[size_t(j)], hi = rel.in_ptr[size_t(j) + 1];
            scores(j, lo, hi, O, KW);
            if constexpr (KC > 0) {
                T m[KC];
                for (int k = 0; k < KC; ++k) m[k] = -std::numeric_limits<T>::infinity();
                for (int e = lo; e < hi; ++e)
#pragma omp simd
                    for (int k = 0; k < KC; ++k) m[k] = std::max(m[k], O[e * KC + k]);
                for (int e = lo; e < hi; ++e)
#pragma omp simd
                    for (int k = 0; k < KC; ++k) O[e * KC + k] -= m[k];
            } else {
                for (Eigen::Index k = 0; k < K; ++k) {
                    T m = -std::numeric_limits<T>::infinity();
                    for (int e = lo; e < hi; ++e) m = std::max(m, O[e * K + k]);
                    for (int e = lo; e < hi; ++e) O[e * K + k] -= m;
                }
            }
        });
        // pass 2: one vectorised exp over the whole (E, K) block
        Out.array() = Out.array().exp();
        // pass 3: normalise per destination and head
        hn::parallel_for(N, work, [&](int j) {
            const int lo = rel.in_ptr[size_t(j)], hi = rel.in_ptr[size_t(j) + 1];
            if constexpr (KC > 0) {
                T sum[KC];
                for (int k = 0; k < KC; ++k) sum[k] = 0;
                for (int e = lo; e < hi; ++e)
#pragma omp simd
                    for (int k = 0; k < KC; ++k) sum[k] += O[e * KC + k];
                for (int k = 0; k < KC; ++k) sum[k] = T(1) / sum[k];
                for (int e = lo; e < hi; ++e)
#pragma omp simd
                    for (int k = 0; k < KC; ++k) O[e * KC + k] *= sum[k];
            } else {
                for (Eigen::Index k = 0; k < K; ++k) {
                    T sum = 0;
                    for (int e = lo; e < hi; ++e) sum += O[e * K + k];
                    const T inv = T(1) / sum;
                    for (int e = lo; e < hi; ++e) O[e * K + k] *= inv;
                }
            }
        });
    });
}

}  // namespace

// The kernels below work on per-edge tensors in each relation's internal
// (destination-sorted) order: the graph::sorted API. The given-order API
// (the public one) wraps them at the end of the file.
namespace sorted {

// The size of table the last-level cache holds well: on the 2-core EPYC VM, random 256-byte rows
// of a 16 MiB table take 28 ns each, of a 64 MiB one 100 ns.
long& relation_major_above() {
    static long bytes = 16L << 20;
    return bytes;
}

// ---------------------------------------------------------------- u_add_v
template <class T>
Var<T> u_add_v(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er) {
    check_rel("u_add_v", g, r);
    const Relation& rel = g.relation(r);
    check_rows("u_add_v", el, g.num_nodes(rel.src_type), Role{"source term", g, r});
    check_rows("u_add_v", er, g.num_dst_nodes(rel.dst_type), Role{"destination term", g, r});
    if (el.cols() != er.cols()) fail("u_add_v", shape_str(el.value()) + " and " + shape_str(er.value()) + ": head counts differ");
    Tape<T>& t = el.tape();
    Var<T> out = t.push("u_add_v", [](Tape<T>& t, Node<T>& n) {
        const Relation& rel = n.template saved<OnRelation>().relation();
        const Eigen::Index K = n.grad.cols();
        const T* G = n.grad.data();
        if (t.needs_grad(n.in[0])) {  // d el[u] = sum over edges out of u: source-parallel
            T* D = t.grad_of(n.in[0]).data();
            const int N = g_rows(t, n.in[0]);
            const int E = rel.num_edges();
            hn::parallel_for(N, long(E) * K, [&](int u) {
                for (int p = rel.out_ptr[size_t(u)]; p < rel.out_ptr[size_t(u) + 1]; ++p) {
                    if (p + kPrefetch < E) __builtin_prefetch(G + Eigen::Index(rel.out_eid[size_t(p + kPrefetch)]) * K);
                    axpy(D + Eigen::Index(u) * K, T(1), G + Eigen::Index(rel.out_eid[size_t(p)]) * K, K);
                }
            });
        }
        if (t.needs_grad(n.in[1])) {  // d er[j] = sum over edges into j: a contiguous block
            T* D = t.grad_of(n.in[1]).data();
            const int N = g_rows(t, n.in[1]);
            hn::parallel_for(N, long(rel.num_edges()) * K, [&](int j) {
                for (int e = rel.in_ptr[size_t(j)]; e < rel.in_ptr[size_t(j) + 1]; ++e)
                    axpy(D + Eigen::Index(j) * K, T(1), G + Eigen::Index(e) * K, K);
            });
        }
    }, {el, er});
    Node<T>& n = t.node(out.id());
    n.template save<OnRelation>() = {g, r};
    const Eigen::Index K = el.cols();
    const T* L = el.value().data();
    const T* R = er.value().data();
    n.value.resize(rel.num_edges(), K);
    T* S = n.value.data();
    const int E = rel.num_edges();
    hn::parallel_for(E, long(E) * K, [&](int e) {
        const T* l = L + Eigen::Index(rel.src[size_t(e)]) * K;
        const T* rr = R + Eigen::Index(rel.dst[size_t(e)]) * K;
        for (Eigen::Index k = 0; k < K; ++k) S[Eigen::Index(e) * K + k] = l[k] + rr[k];
    });
    return out;
}

// ---------------------------------------------------------------- edge_softmax
template <class T>
Var<T> edge_softmax(const HeteroGraph& g, int r, const Var<T>& scores) {
    check_rel("edge_softmax", g, r);
    const Relation& rel = g.relation(r);
    check_rows("edge_softmax", scores, rel.num_edges(), Role{"scores", g, r});
    Tape<T>& t = scores.tape();
    Var<T> out = t.push("edge_softmax", [](Tape<T>& t, Node<T>& n) {
        // per destination j and head k: ds[e] = a[e] (g[e] - sum_{e' into j} g[e'] a[e'])
        const Relation& rel = n.template saved<OnRelation>().relation();
        bool fresh;
        T* D = t.grad_slot(n.in[0], fresh).data();
        const T* A = n.value.data();
        const T* G = n.grad.data();
        const Eigen::Index K = n.value.cols();
        const int N = static_cast<int>(rel.in_ptr.size()) - 1;
        hn::parallel_for(N, long(rel.num_edges()) * K, [&](int j) {
            const int lo = rel.in_ptr[size_t(j)], hi = rel.in_ptr[size_t(j) + 1];
            for (Eigen::Index k = 0; k < K; ++k) {
                T dotk = 0;
                for (int e = lo; e < hi; ++e) dotk += G[e * K + k] * A[e * K + k];
                for (int e = lo; e < hi; ++e) {
                    const T v = A[e * K + k] * (G[e * K + k] - dotk);
                    if (fresh) D[e * K + k] = v;
                    else D[e * K + k] += v;
                }
            }
        });
    }, {scores});
    Node<T>& n = t.node(out.id());
    n.template save<OnRelation>() = {g, r};
    const Mat<T>& Sm = scores.value();
    const Eigen::Index K = Sm.cols();
    const T* S = Sm.data();
    softmax_by_destination(rel, K, n.value, [&](int, int lo, int hi, T* O, auto) {
        std::copy(S + lo * K, S + hi * K, O + lo * K);
    });
    return out;
}

// ---------------------------------------------------------------- gat_attention
namespace {
template <class T>
struct OnAttention {
    HeteroGraph graph;
    int rel = -1;
    T slope = 0;
    // backward's scratch: sum_e g[e] a[e] per destination and head (N, K), then each extra
    // thread's private d el (N_src, K)
    mutable std::vector<T> scratch;
};
}  // namespace

// One destination j's part of attention_backward (below) with the head count KC a compile-time
// constant: heads are the inner loop, so each edge reads its source's K score terms and adds
// to its K gradient entries once, where the heads-outer loop touched that row K times. Every
// value is computed by the same operations in the same order as the heads-outer loop's, so
// the two give the same bits: hence no contraction here but the one the heads-outer loop's
// compiled form has (ds h + (1 - h) slope ds as one fused multiply-add on FMA machines).
template <int KC, class T>
__attribute__((optimize("fp-contract=off"))) void attention_backward_row(
    int j, int lo, int hi, const int* __restrict src, T slope, const T* __restrict A, const T* __restrict G,
    const T* __restrict L, const T* __restrict R, T* __restrict D, T* __restrict rj, bool fresh_r, T* __restrict dl) {
    T d[KC];
    for (int k = 0; k < KC; ++k) d[k] = 0;
    for (int e = lo; e < hi; ++e)
#pragma omp simd
        for (int k = 0; k < KC; ++k) {
            const T ga = G[e * KC + k] * A[e * KC + k];
            d[k] = d[k] + ga;
        }
    for (int k = 0; k < KC; ++k) D[Eigen::Index(j) * KC + k] = d[k];
    if (!rj && !dl) return;
    const T* r = R + Eigen::Index(j) * KC;
    T sum[KC];
    for (int k = 0; k < KC; ++k) sum[k] = 0;
    for (int e = lo; e < hi; ++e) {
        const int u = src[e];
        const T* l = L + Eigen::Index(u) * KC;
        T dp[KC];
#pragma omp simd
        for (int k = 0; k < KC; ++k) {
            const T ds = A[e * KC + k] * (G[e * KC + k] - d[k]);
            const T p = l[k] + r[k];
            const T h = (std::copysign(T(1), p) + T(1)) * T(0.5);
            const T rest = (T(1) - h) * (ds * slope);
#ifdef __FMA__
            dp[k] = std::fma(ds, h, rest);
#else
            dp[k] = ds * h + rest;
#endif
            sum[k] = sum[k] + dp[k];
        }
        if (dl)
#pragma omp simd
            for (int k = 0; k < KC; ++k) dl[Eigen::Index(u) * KC + k] = dl[Eigen::Index(u) * KC + k] + dp[k];
    }
    if (rj)
        for (int k = 0; k < KC; ++k) rj[k] = fresh_r ? sum[k] : rj[k] + sum[k];
}

// The backward of GAT's attention a (E_r, K) on relation r, given G = dL/da: d el into DL
// (NL, K) and d er into DR (D_r, K), each assigned when fresh, else added to; either may be
// null (not wanted). a = softmax_j(s), s = leaky(p), p[e] = el[src e] + er[dst e]. Per
// destination j and head k: ds[e] = a[e] (g[e] - sum_{e' into j} g[e'] a[e']), dp[e] = ds[e]
// (p[e] > 0 ? 1 : slope); d er[j] = sum over edges into j of dp, d el[u] = sum over edges out of u.
template <class T>
void attention_backward(const Relation& rel, const int* src, T slope, Eigen::Index K, const T* A, const T* G,
                        const T* L, const T* R, int NL, T* DL, bool fresh_l, T* DR, bool fresh_r,
                        std::vector<T>& scratch) {
    const bool need_l = DL != nullptr, need_r = DR != nullptr;
    const int N = static_cast<int>(rel.in_ptr.size()) - 1;
    const long work = long(rel.num_edges()) * K;
    const bool parallel = hn::parallel_pays(work);
    const int team = parallel ? omp_get_max_threads() : 1;
    const int extra = need_l ? team - 1 : 0;
    scratch.resize(size_t(N) * size_t(K) + size_t(extra) * size_t(NL) * size_t(K));
    T* D = scratch.data();  // (N, K)
    // dp of edge e (source u, destination j), head k, once D holds j's dot products
    auto dpre = [=](int e, int u, int j, Eigen::Index k) {
        const T ds = A[e * K + k] * (G[e * K + k] - D[Eigen::Index(j) * K + k]);
        const T p = L[Eigen::Index(u) * K + k] + R[Eigen::Index(j) * K + k];
        // h = 1 for p >= +0, 0 for p <= -0, from the sign bit: no branch (the sign of p is a
        // coin flip per edge and head, and the compiler's branch for p > 0, mispredicted half
        // the time, cost more than the rest of the backward). At p = +0 exactly, where the
        // derivative is undefined, this takes 1 where leaky_relu takes the slope.
        const T h = (std::copysign(T(1), p) + T(1)) * T(0.5);
        return h * ds + (T(1) - h) * (slope * ds);
    };
    // destination j's dot products and d er[j]; with dl, also j's sources' terms of d el,
    // added into dl (a thread's own copy: two destinations may share a source)
    auto by_destination = [&](int j, T* dl, auto KW) {
        constexpr int KC = decltype(KW)::value;
        const int lo = rel.in_ptr[size_t(j)], hi = rel.in_ptr[size_t(j) + 1];
        T* rj = need_r ? DR + Eigen::Index(j) * K : nullptr;
        if constexpr (KC > 0) {
            attention_backward_row<KC>(j, lo, hi, src, slope, A, G, L, R, D, rj, fresh_r, dl);
            return;
        }
        for (Eigen::Index k = 0; k < K; ++k) {  // head by head: sums in registers, not in memory
            T d = 0;
            for (int e = lo; e < hi; ++e) d += G[e * K + k] * A[e * K + k];
            D[Eigen::Index(j) * K + k] = d;
            if (!rj && !dl) continue;
            T sum = 0;
            for (int e = lo; e < hi; ++e) {
                const int u = src[e];
                const T dp = dpre(e, u, j, k);
                sum += dp;
                if (dl) dl[Eigen::Index(u) * K + k] += dp;
            }
            if (rj) rj[k] = fresh_r ? sum : rj[k] + sum;
        }
    };
    // One pass in destination order; d el is scattered into rows that stay in cache, where
    // a second, source-ordered pass would gather every edge's terms at random.
    if (DL && fresh_l) std::fill(DL, DL + Eigen::Index(NL) * K, T(0));
    if (!parallel) {
        with_heads(K, [&](auto KW) {
            for (int j = 0; j < N; ++j) by_destination(j, DL, KW);
        });
        return;
    }
    // Threads: each scatters into its own copy of d el (the first into d el itself), then
    // the copies are summed into it.
    T* copies = D + Eigen::Index(N) * K;
    std::fill(copies, copies + Eigen::Index(extra) * NL * K, T(0));  // all, even if the team is smaller
#pragma omp parallel num_threads(team)
    {
        const int tid = omp_get_thread_num();
        T* mine = !DL ? nullptr : tid == 0 ? DL : copies + Eigen::Index(tid - 1) * NL * K;
        with_heads(K, [&](auto KW) {
#pragma omp for schedule(static)
            for (int j = 0; j < N; ++j) by_destination(j, mine, KW);
        });
        if (DL && extra > 0) {
#pragma omp for schedule(static)
            for (Eigen::Index i = 0; i < Eigen::Index(NL) * K; ++i)
                for (int c = 0; c < extra; ++c) DL[i] += copies[Eigen::Index(c) * NL * K + i];
        }
    }
}

// GAT's attention of relation r from its score terms L = el (rows of src) and R = er: into O (E_r, K).
template <class T>
void attention_forward(const Relation& rel, const int* src, Eigen::Index K, const T* L, const T* R, T slope, Mat<T>& O) {
    softmax_by_destination(rel, K, O, [src, L, R, K, slope](int j, int lo, int hi, T* out, auto KW) {
        constexpr int KC = decltype(KW)::value;
        const Eigen::Index k_n = KC > 0 ? KC : K;  // a constant trip count where K is a common one
        const T* rj = R + Eigen::Index(j) * k_n;
        for (int e = lo; e < hi; ++e) {
            const T* l = L + Eigen::Index(src[e]) * k_n;
#pragma omp simd
            for (Eigen::Index k = 0; k < k_n; ++k) out[e * k_n + k] = kit::leaky_relu_value(l[k] + rj[k], slope);
        }
    });
}

template <class T>
Var<T> gat_attention(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er, T slope) {
    const char* op = "gat_attention";
    check_rel(op, g, r);
    const Relation& rel = g.relation(r);
    const SourceRows rows = source_rows(op, g, r, el, "source term");
    check_rows(op, er, g.num_dst_nodes(rel.dst_type), Role{"destination term", g, r});
    if (el.cols() != er.cols()) fail(op, shape_str(el.value()) + " and " + shape_str(er.value()) + ": head counts differ");
    Tape<T>& t = el.tape();
    Var<T> out = t.push(op, [](Tape<T>& t, Node<T>& n) {
        const OnAttention<T>& st = n.template saved<OnAttention<T>>();
        const int NL = g_rows(t, n.in[0]);
        bool fresh_l = false, fresh_r = false;
        T* DL = t.needs_grad(n.in[0]) ? t.grad_slot(n.in[0], fresh_l).data() : nullptr;
        T* DR = t.needs_grad(n.in[1]) ? t.grad_slot(n.in[1], fresh_r).data() : nullptr;
        attention_backward(st.graph.relation(st.rel), source_rows(st.graph, st.rel, NL).src, st.slope, n.value.cols(),
                           n.value.data(), n.grad.data(), t.value(n.in[0]).data(), t.value(n.in[1]).data(), NL, DL,
                           fresh_l, DR, fresh_r, st.scratch);
    }, {el, er});
    Node<T>& n = t.node(out.id());
    OnAttention<T>& st = n.template save<OnAttention<T>>();
    st.graph = g;
    st.rel = r;
    st.slope = slope;
    attention_forward(rel, rows.src, el.cols(), el.value().data(), er.value().data(), slope, n.value);
    return out;
}

namespace {
// The fused op's score terms and its head_dot buffers, kept from step to step (in the node's
// state: allocated once per tape position).
template <class T>
struct ScoreTerms {
    Mat<T> el, er;          // (rows of x_src, K), (D_r, K)
    Mat<T> del, der;        // their gradients, in the backward
    Mat<T> blocks, product;  // head_dot's scratch
    std::vector<T> scratch;  // attention_backward's
};
template <class T>
struct OnScoredAttention {
    HeteroGraph graph;
    int rel = -1;
    T slope = 0;
    std::unique_ptr<ScoreTerms<T>> terms;  // beside the node's inline state, which is too small for them
};
}  // namespace

template <class T>
Var<T> gat_attention_from_features(const HeteroGraph& g, int r, const Var<T>& x_src, const Var<T>& a_src,
                                   const Var<T>& x_dst, const Var<T>& a_dst, Eigen::Index heads, T slope) {
    const char* op = "gat_attention_from_features";
    check_rel(op, g, r);
    const Relation& rel = g.relation(r);
    const SourceRows rows = source_rows(op, g, r, x_src, "source features");
    check_rows(op, x_dst, g.num_dst_nodes(rel.dst_type), Role{"destination features", g, r});
    auto check_side = [&](const char* side, const Var<T>& x, const Var<T>& a) {
        if (!kit::head_dot_shapes_fit(x.value(), a.value(), heads))
            fail(op, std::string(side) + " features " + shape_str(x.value()) + " and attention vector " +
                         shape_str(a.value()) + " with " + std::to_string(heads) +
                         " heads: need x (N, K*F), a (1, K*F), K >= 1");
    };
    check_side("source", x_src, a_src);
    check_side("destination", x_dst, a_dst);
    Tape<T>& t = x_src.tape();
    Var<T> out = t.push_n(op, [](Tape<T>& t, Node<T>& n) {
        OnScoredAttention<T>& st = n.template save<OnScoredAttention<T>>();  // the forward's
        ScoreTerms<T>& s = *st.terms;
        const int xs = n.in_list[0], as = n.in_list[1], xd = n.in_list[2], ad = n.in_list[3];
        const bool need_src = t.needs_grad(xs) || t.needs_grad(as), need_dst = t.needs_grad(xd) || t.needs_grad(ad);
        const Eigen::Index K = n.value.cols();
        const int NL = int(s.el.rows());
        if (need_src) s.del.resize(NL, K);
        if (need_dst) s.der.resize(s.er.rows(), K);
        attention_backward(st.graph.relation(st.rel), source_rows(st.graph, st.rel, t.value(xs).rows()).src, st.slope, K,
                           n.value.data(), n.grad.data(), s.el.data(), s.er.data(), NL,
                           need_src ? s.del.data() : nullptr, true, need_dst ? s.der.data() : nullptr, true, s.scratch);
        // then head_dot's backward for each side: d x += d e A^T, d a += diag blocks of x^T d e
        auto chain = [&](const Mat<T>& de, int x, int a) {
            bool fresh = false;
            Mat<T>* dx = t.needs_grad(x) ? &t.grad_slot(x, fresh) : nullptr;
            Mat<T>* da = t.needs_grad(a) ? &t.grad_of(a) : nullptr;
            kit::head_dot_backward(de, t.value(x), t.value(a), K, dx, fresh, da, s.blocks, s.product);
        };
        if (need_src) chain(s.del, xs, as);
        if (need_dst) chain(s.der, xd, ad);
    }, {x_src, a_src, x_dst, a_dst});
    Node<T>& n = t.node(out.id());
    OnScoredAttention<T>& st = n.template save<OnScoredAttention<T>>();
    st.graph = g;
    st.rel = r;
    st.slope = slope;
    if (!st.terms) st.terms = std::make_unique<ScoreTerms<T>>();
    ScoreTerms<T>& s = *st.terms;
    kit::head_dot_forward(s.el, x_src.value(), a_src.value(), heads, s.blocks);
    kit::head_dot_forward(s.er, x_dst.value(), a_dst.value(), heads, s.blocks);
    attention_forward(rel, rows.src, heads, s.el.data(), s.er.data(), slope, n.value);
    return out;
}

// ---------------------------------------------------------------- gatv2_attention
namespace {
struct GATv2State {
    HeteroGraph graph;
    int rel = -1;
    Eigen::Index heads = 1;
    double slope = 0.2;
};

// One edge and head of GATv2's attention backward, over the head's F columns: with
// x = ws[u] + wd[j], dz = d a leaky_relu'(x) goes to dx (the edge's part of the sources'
// gradient) and to dwd[j]; d leaky_relu(x) to da. Branch-free, so it vectorises.
template <class T>
inline void gatv2_edge_backward(const T* __restrict wsu, const T* __restrict wdj, const T* __restrict a, T d, T slope,
                                Eigen::Index n, T* __restrict dx, T* __restrict dwd, T* __restrict da) {
#pragma omp simd
    for (Eigen::Index c = 0; c < n; ++c) {
        const T x = wsu[c] + wdj[c];
        const T pos = T(x > T(0));
        const T dz = d * a[c] * (slope + (T(1) - slope) * pos);
        dx[c] = dz;
        dwd[c] += dz;
        da[c] += d * kit::leaky_relu_value(x, slope);
    }
}

}  // namespace

// GATv2's attention in one op, in the internal edge order: per edge e = (u -> j) and head k,
// s_ek = <a^k, leaky_relu(ws[u]^k + wd[j]^k)>, and alpha = the softmax of s over the edges into
// each destination, per head. Nothing per edge and width reaches the tape (the composed form
// keeps ws[u] + wd[j] and its leaky ReLU, each (E, K F)); the backward recomputes them.
// ws (N_src, K F), wd (N_dst, K F), a (1, K F) -> (E_r, K).
template <class T>
Var<T> gatv2_attention(const HeteroGraph& g, int r, const Var<T>& ws, const Var<T>& wd, const Var<T>& a,
                       Eigen::Index K, T slope) {
    const char* op = "gatv2_attention";
    check_rel(op, g, r);
    const Relation& rel = g.relation(r);
    check_rows(op, ws, g.num_nodes(rel.src_type), Role{"source features", g, r});
    check_rows(op, wd, g.num_dst_nodes(rel.dst_type), Role{"destination features", g, r});
    if (K < 1 || ws.cols() % K != 0 || wd.cols() != ws.cols() || a.rows() != 1 || a.cols() != ws.cols())
        fail(op, "source " + shape_str(ws.value()) + ", destination " + shape_str(wd.value()) + " and attention " +
                     shape_str(a.value()) + " with " + std::to_string(K) +
                     " heads: need (N_s, K*F), (N_d, K*F) and (1, K*F), K >= 1");
    Tape<T>& t = ws.tape();
    const Eigen::Index W = ws.cols(), F = W / K;
    Var<T> out = t.push("gatv2_attention", [](Tape<T>& t, Node<T>& n) {
        const GATv2State& st = n.template saved<GATv2State>();
        const Relation& rel = st.graph.relation(st.rel);
        const Mat<T>& WS = t.value(n.in[0]);
        const Mat<T>& WD = t.value(n.in[1]);
        const Mat<T>& A = t.value(n.in[2]);
        const Mat<T>& alpha = n.value;
        const Eigen::Index K = st.heads, Wd = WS.cols(), Fh = Wd / K;
        const T sl = T(st.slope);
        const int E = rel.num_edges(), D = int(rel.in_ptr.size()) - 1;
        const bool gs = t.needs_grad(n.in[0]), gd = t.needs_grad(n.in[1]), ga = t.needs_grad(n.in[2]);
        Mat<T> dx(gs ? E : 0, Wd);          // per edge: dL/d(ws[u] + wd[j]), for the sources' pass
        Mat<T>* dwd = gd ? &t.grad_of(n.in[1]) : nullptr;
        std::vector<Mat<T>> da_part;         // per thread: dL/da
        const int threads = hn::parallel_pays(long(E) * Wd) ? omp_get_max_threads() : 1;
        if (ga) da_part.assign(size_t(threads), Mat<T>::Zero(1, Wd));
        const T* ws_data = WS.data();
        const T* wd_data = WD.data();
        const T* a_data = A.data();
        const T* g_data = n.grad.data();
        const T* al_data = alpha.data();
        hn::parallel_for(threads, long(E) * Wd, [&](int part) {
            std::vector<T> ds(static_cast<size_t>(K));
            // where a gradient nobody needs goes: this thread's scratch rows, so every edge runs one loop
            std::vector<T> scratch_dx(static_cast<size_t>(Wd)), scratch_dwd(static_cast<size_t>(Wd)), scratch_da(static_cast<size_t>(Wd));
            T* dap = ga ? da_part[size_t(part)].data() : scratch_da.data();
            for (int j = int(long(D) * part / threads); j < int(long(D) * (part + 1) / threads); ++j) {
                const int lo = rel.in_ptr[size_t(j)], hi = rel.in_ptr[size_t(j) + 1];
                for (Eigen::Index k = 0; k < K; ++k) {  // the softmax's backward: sum over the group of g alpha
                    T sum = 0;
                    for (int e = lo; e < hi; ++e) sum += g_data[e * K + k] * al_data[e * K + k];
                    ds[size_t(k)] = sum;
                }
                const T* wdj = wd_data + Eigen::Index(j) * Wd;
                T* dwdj = gd ? dwd->data() + Eigen::Index(j) * Wd : scratch_dwd.data();
                for (int e = lo; e < hi; ++e) {
                    const T* wsu = ws_data + Eigen::Index(rel.src[size_t(e)]) * Wd;
                    T* dxe = gs ? dx.data() + Eigen::Index(e) * Wd : scratch_dx.data();
                    for (Eigen::Index k = 0; k < K; ++k) {
                        const T d = al_data[e * K + k] * (g_data[e * K + k] - ds[size_t(k)]);  // dL/ds_ek
                        const Eigen::Index c0 = k * Fh;
                        gatv2_edge_backward(wsu + c0, wdj + c0, a_data + c0, d, sl, Fh, dxe + c0, dwdj + c0, dap + c0);
                    }
                }
            }
        });
        if (ga) {
            Mat<T>& da = t.grad_of(n.in[2]);
            for (const Mat<T>& p : da_part) da += p;
        }
        if (gs) {  // each source sums its out-edges' parts (the CSR by source: no two threads share a row)
            Mat<T>& dws = t.grad_of(n.in[0]);
            const int Ns = int(rel.out_ptr.size()) - 1;
            hn::parallel_for_dynamic(Ns, long(E) * Wd, [&](int u) {
                T* row = dws.data() + Eigen::Index(u) * Wd;
                for (int p = rel.out_ptr[size_t(u)]; p < rel.out_ptr[size_t(u) + 1]; ++p) {
                    const T* part = dx.data() + Eigen::Index(rel.out_eid[size_t(p)]) * Wd;
                    for (Eigen::Index c = 0; c < Wd; ++c) row[c] += part[c];
                }
            });
        }
    }, {ws, wd, a});
    Node<T>& n = t.node(out.id());
    GATv2State& st = n.template save<GATv2State>();
    st.graph = g;
    st.rel = r;
    st.heads = K;
    st.slope = double(slope);
    Mat<T>& alpha = n.value;
    const Mat<T>& WS = ws.value();
    const Mat<T>& WD = wd.value();
    const Mat<T>& A = a.value();
    const T* ws_data = WS.data();
    const T* wd_data = WD.data();
    const T* a_data = A.data();
    const int* src = rel.src.data();
    softmax_by_destination(rel, K, alpha, [=](int j, int lo, int hi, T* O, auto) {
        const T* wdj = wd_data + Eigen::Index(j) * W;
        for (int e = lo; e < hi; ++e) {
            const T* wsu = ws_data + Eigen::Index(src[e]) * W;
            for (Eigen::Index k = 0; k < K; ++k) {
                T sum = 0;
                for (Eigen::Index f = 0; f < F; ++f) {
                    const Eigen::Index c = k * F + f;
                    sum += a_data[c] * kit::leaky_relu_value(wsu[c] + wdj[c], slope);
                }
                O[e * K + k] = sum;
            }
        }
    });
    return out;
}


// ---------------------------------------------------------------- u_mul_e_sum
namespace {
// Inputs (in_list): X[0..R), then a[0..R) (not for the mean), then the base when given.
struct OnRelations {
    HeteroGraph graph;
    std::vector<int> rels;
    Eigen::Index heads = 0;
    bool mean = false;  // weights 1 / deg_r(j), made in the kernel: no a
};

// The weight of edge e (into j) of a relation's view: its row of a, or for the mean 1 / the
// in-degree of j, written into tmp (the same value mean weights as a tensor would hold).
template <class T>
inline const T* edge_weight(const T* A, const int* in_ptr, int j, Eigen::Index e, Eigen::Index K, T& tmp) {
    if (A) return A + e * K;
    tmp = T(1) / T(in_ptr[j + 1] - in_ptr[j]);
    return &tmp;
}


// u_mul_e_sum, or with mean the sum over the relations of each one's mean (no weight tensors).
template <class T>
Var<T> weighted_sum(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& X,
                    const std::vector<Var<T>>& a, const Var<T>& base, bool mean) {
    const char* op = mean ? "u_mean_sum" : "u_mul_e_sum";
    if (rels.empty()) fail(op, "needs at least one relation");
    if (X.size() != rels.size() || (!mean && a.size() != rels.size()))
        fail(op, std::to_string(rels.size()) + " relations but " + std::to_string(X.size()) + " feature" +
                     (mean ? std::string(" tensors") : " and " + std::to_string(a.size()) + " weight tensors"));
    g.require_built(op);
    for (int r : rels) check_rel(op, g, r);
    const int dst_type = g.relation(rels[0]).dst_type;
    const Eigen::Index K = mean ? 1 : a[0].cols(), width = X[0].cols();
    if (K <= 0 || width % K != 0)
        fail(op, "features " + shape_str(X[0].value()) + " do not split into " + std::to_string(K) + " heads");
    std::vector<SourceRows> rows;
    bool any_used = false;  // some X has a row per used source, not per node
    for (size_t i = 0; i < rels.size(); ++i) {
        const Relation& rel = g.relation(rels[i]);
        const auto rs = [&] { return g.schema().edge_type_str(rels[i]); };  // for the errors
        if (rel.dst_type != dst_type)
            fail(op, rs() + " does not end at " + g.schema().node_type_name(dst_type) + " like the first relation");
        rows.push_back(source_rows(op, g, rels[i], X[i], "features"));
        any_used = any_used || rows.back().src != rel.src.data();
        if (mean) {
            if (X[i].cols() != width)
                fail(op, "features " + shape_str(X[i].value()) + " of " + rs() + " differ in width from the first relation's " +
                             shape_str(X[0].value()));
            continue;
        }
        check_rows(op, a[i], rel.num_edges(), Role{"edge weights", g, rels[i]});
        if (X[i].cols() != width || a[i].cols() != K)
            fail(op, "features " + shape_str(X[i].value()) + " and weights " + shape_str(a[i].value()) + " of " + rs() +
                         " differ in width from the first relation's " + shape_str(X[0].value()) + ", " +
                         shape_str(a[0].value()));
    }
    const int N = g.num_dst_nodes(dst_type);
    if (base.valid() && (base.rows() != N || base.cols() != width))
        fail(op, "the base " + shape_str(base.value()) + " is not " + shape_str(N, width) +
                     " (a row per destination, the features' width)");
    std::vector<Var<T>> inputs = X;
    if (!mean) inputs.insert(inputs.end(), a.begin(), a.end());
    if (base.valid()) inputs.push_back(base);
    Tape<T>& t = X[0].tape();
    Var<T> out = t.push_n(op, [](Tape<T>& t, Node<T>& n) {
        const OnRelations& st = n.template saved<OnRelations>();
        const size_t R = st.rels.size();
        const Eigen::Index K = st.heads, F = n.grad.cols() / K;
        const size_t nb = st.mean ? R : 2 * R;  // the base's place
        if (n.in_list.size() > nb && t.needs_grad(n.in_list[nb])) t.accumulate(n.in_list[nb], n.grad);  // d base
        for (size_t i = 0; i < R; ++i) {
            const Relation& rel = st.graph.relation(st.rels[i]);
            const int xid = n.in_list[i], aid = st.mean ? -1 : n.in_list[R + i];
            const SourceRows rows = source_rows(st.graph, st.rels[i], t.value(xid).rows());
            const Eigen::Index W = K * F;
            const T* G = n.grad.data();
            const int E = rel.num_edges();
            const bool need_x = t.needs_grad(xid), need_a = !st.mean && t.needs_grad(aid);
            if (need_x) {
                // dX[u] = sum over edges out of u of a[e,k] * g[dst e]: source-parallel. When a needs
                // its gradient too, da[e,k] = <X[u], g[dst e]> comes in the same pass: each edge's
                // g row is read once for both, and X[u] stays in cache for all of u's edges.
                bool fresh_x, fresh_a = false;
                T* DX = t.grad_slot(xid, fresh_x).data();
                T* DA = need_a ? t.grad_slot(aid, fresh_a).data() : nullptr;
                const T* A = st.mean ? nullptr : t.value(aid).data();
                const T* X = t.value(xid).data();
                const int* in_ptr = rel.in_ptr.data();
                const int* out_eid = rel.out_eid.data();
                const int* out_dst = rel.out_dst.data();
                const int* out_ptr = rows.out_ptr;
                with_head_width(F, [&](auto FW) {
                    hn::parallel_for_dynamic(g_rows(t, xid), (need_a ? 2 : 1) * long(E) * W, [&](int u) {
                        T* row = DX + Eigen::Index(u) * W;
                        const T* x = X + Eigen::Index(u) * W;
                        if (fresh_x) std::fill(row, row + W, T(0));
                        const int hi = out_ptr[u + 1];
                        for (int p = out_ptr[u]; p < hi; ++p) {
                            if (p + kPrefetch < E) {
                                prefetch_row(G + Eigen::Index(out_dst[p + kPrefetch]) * W, W);
                                if (A) __builtin_prefetch(A + Eigen::Index(out_eid[p + kPrefetch]) * K);
                                if (DA) __builtin_prefetch(DA + Eigen::Index(out_eid[p + kPrefetch]) * K, 1);
                            }
                            const Eigen::Index e = out_eid[p];
                            const T* gj = G + Eigen::Index(out_dst[p]) * W;
                            T w;
                            add_head_weighted<decltype(FW)::value>(row, edge_weight(A, in_ptr, out_dst[p], e, K, w), gj, K, F);
                            if (DA) head_dots<decltype(FW)::value>(DA + e * K, x, gj, K, F, fresh_a);
                        }
                    });
                });
            }
            if (need_a && !need_x) {  // da[e,k] = <X[src e], g[dst e]> per head: edge-parallel, g[j] reused
                bool fresh;
                T* D = t.grad_slot(aid, fresh).data();
                const T* X = t.value(xid).data();
                const int* src = rows.src;
                with_head_width(F, [&](auto FW) {
                    hn::parallel_for(E, long(E) * W, [&](int e) {
                        if (e + kPrefetch < E) prefetch_row(X + Eigen::Index(src[e + kPrefetch]) * W, W);
                        head_dots<decltype(FW)::value>(D + Eigen::Index(e) * K, X + Eigen::Index(src[e]) * W,
                                      G + Eigen::Index(rel.dst[size_t(e)]) * W, K, F, fresh);
                    });
                });
            }
        }
    }, inputs);
    Node<T>& n = t.node(out.id());
    OnRelations& st = n.template save<OnRelations>();
    st.graph = g;
    st.rels = rels;
    st.heads = K;
    st.mean = mean;
    const Eigen::Index F = width / K;
    n.value.resize(N, width);  // each row is started (zeroed, or the base's) by the thread that sums into it
    const T* B0 = base.valid() ? base.value().data() : nullptr;
    auto start_row = [B0, width](T* y, int j) {
        if (B0) std::copy(B0 + Eigen::Index(j) * width, B0 + Eigen::Index(j + 1) * width, y);
        else std::fill(y, y + width, T(0));
    };
    std::vector<const Mat<T>*> Xs, As;
    long E_total = 0;
    for (size_t i = 0; i < rels.size(); ++i) {
        Xs.push_back(&X[i].value());
        As.push_back(mean ? nullptr : &a[i].value());
        E_total += g.num_edges(rels[i]);
    }
    // raw views of each relation, hoisted out of the destination loop
    struct View {
        const int* in_ptr;
        const int* src;
        const T* X;
        const T* A;  // null for the mean
    };
    std::vector<View> views;
    for (size_t i = 0; i < rels.size(); ++i) {
        const Relation& rel = g.relation(rels[i]);
        views.push_back({rel.in_ptr.data(), rows[i].src, Xs[i]->data(), As[i] ? As[i]->data() : nullptr});
    }
    T* Y = n.value.data();
    // Relation by relation when the sources' tables together are too big for the cache but each
    // is not (a full graph's per-relation products): each pass then reads one table, where the
    // destination-major loops below read all of them at random at once. The same sums in the
    // same order either way (each row: the base, then relation by relation, its edges in order).
    double table_bytes = 0, largest = 0;
    for (const Mat<T>* x : Xs) {
        table_bytes += double(x->size()) * sizeof(T);
        largest = std::max(largest, double(x->size()) * sizeof(T));
    }
    // y += relation v's edges into j, in their order (the source rows asked for kPrefetch edges ahead)
    auto add_edges = [&](T* y, const View& v, int j, auto FW) __attribute__((always_inline)) {
        const int hi = v.in_ptr[j + 1], last = v.in_ptr[N];
        for (int e = v.in_ptr[j]; e < hi; ++e) {
            if (e + kPrefetch < last) prefetch_row(v.X + Eigen::Index(v.src[e + kPrefetch]) * width, width);
            T w;
            add_head_weighted<decltype(FW)::value>(y, edge_weight(v.A, v.in_ptr, j, e, K, w),
                                                   v.X + Eigen::Index(v.src[e]) * width, K, F);
        }
    };
    const double cache = double(relation_major_above());
    if (rels.size() > 1 && table_bytes > cache && largest <= cache) {
        with_head_width(F, [&](auto FW) {
            for (size_t i = 0; i < views.size(); ++i) {
                const View& v = views[i];
                const long E_i = g.num_edges(rels[i]);
                hn::parallel_for_dynamic(N, std::max(E_i, 1L) * width, [&](int j) {
                    T* y = Y + Eigen::Index(j) * width;
                    if (i == 0) start_row(y, j);
                    add_edges(y, v, j, FW);
                });
            }
        });
    } else if (rels.size() > 1 && rels == g.schema().edge_types_into(dst_type)) {
        // every relation into the type: one merged list per destination, whatever R is
        const DstIndex& ix = g.into(dst_type);
        const int n_entries = ix.ptr.back();
        auto merged = [&](auto source_row, auto FW) {  // source_row(p): the row entry p reads in its relation's X
            hn::parallel_for_dynamic(N, E_total * width, [&](int j) {
                T* y = Y + Eigen::Index(j) * width;
                start_row(y, j);
                for (int p = ix.ptr[size_t(j)]; p < ix.ptr[size_t(j) + 1]; ++p) {
                    // source rows are random reads: ask for the one kPrefetch entries ahead now, so
                    // several DRAM requests are in flight instead of one
                    if (p + kPrefetch < n_entries)
                        prefetch_row(views[size_t(ix.slot[size_t(p + kPrefetch)])].X + Eigen::Index(source_row(p + kPrefetch)) * width, width);
                    const View& v = views[size_t(ix.slot[size_t(p)])];
                    T w;
                    add_head_weighted<decltype(FW)::value>(y, edge_weight(v.A, v.in_ptr, j, ix.eid[size_t(p)], K, w),
                                                           v.X + Eigen::Index(source_row(p)) * width, K, F);
                }
            });
        };
        with_head_width(F, [&](auto FW) {
            if (any_used)  // some relation's X has a row per used source: through that relation's ids
                merged([&](int p) { return views[size_t(ix.slot[size_t(p)])].src[ix.eid[size_t(p)]]; }, FW);
            else
                merged([&](int p) { return ix.src[size_t(p)]; }, FW);
        });
    } else {
        with_head_width(F, [&](auto FW) {
            hn::parallel_for_dynamic(N, E_total * width, [&](int j) {
                T* y = Y + Eigen::Index(j) * width;
                start_row(y, j);
                for (const View& v : views) {
                    add_edges(y, v, j, FW);
                }
            });
        });
    }
    return out;
}
}  // namespace

template <class T>
Var<T> u_mul_e_sum(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& X,
                   const std::vector<Var<T>>& a) {
    return u_mul_e_sum(g, rels, X, a, Var<T>());
}

template <class T>
Var<T> u_mul_e_sum(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& X,
                   const std::vector<Var<T>>& a, const Var<T>& base) {
    return weighted_sum(g, rels, X, a, base, false);
}

template <class T>
Var<T> u_mean_sum(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& X, const Var<T>& base) {
    return weighted_sum(g, rels, X, {}, base, true);
}

}  // namespace sorted

// ---------------------------------------------------------------- used_rows
template <class T>
Var<T> used_rows(const HeteroGraph& g, int r, const Var<T>& h) {
    if (!g.is_block()) return h;
    const UsedSources& us = g.used_sources(r);
    if (4L * us.size() >= 3L * h.rows()) return h;
    return gather_rows(h, us.ids);
}

// ---------------------------------------------------------------- the given edge order
namespace {

// A per-edge tensor of relation r from the order its edges were given to the
// internal one, and back: row permutations (gathers, so the gradient flows),
// skipped when the two orders are equal.
template <class T>
Var<T> given_to_sorted(const char* op, const HeteroGraph& g, int r, const Var<T>& v, const char* what) {
    check_rel(op, g, r);
    const Relation& rel = g.relation(r);
    check_rows(op, v, rel.num_edges(), Role{what, g, r});
    return internal::to_internal(rel, v);
}

template <class T>
Var<T> sorted_to_given(const HeteroGraph& g, int r, const Var<T>& v) {
    return internal::to_given(g.relation(r), v);
}

}  // namespace

template <class T>
Var<T> u_add_v(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er) {
    return sorted_to_given(g, r, sorted::u_add_v(g, r, el, er));
}

template <class T>
Var<T> gat_attention(const HeteroGraph& g, int r, const Var<T>& el, const Var<T>& er, T slope) {
    return sorted_to_given(g, r, sorted::gat_attention(g, r, el, er, slope));
}

template <class T>
Var<T> u_mul_e_sum(const HeteroGraph& g, const std::vector<int>& rels, const std::vector<Var<T>>& X,
                   const std::vector<Var<T>>& a) {
    if (a.size() != rels.size()) return sorted::u_mul_e_sum(g, rels, X, a);  // it names the mismatch
    std::vector<Var<T>> as;
    for (size_t i = 0; i < rels.size(); ++i) as.push_back(given_to_sorted("u_mul_e_sum", g, rels[i], a[i], "edge weights"));
    return sorted::u_mul_e_sum(g, rels, X, as);
}

#define HN_INSTANTIATE_GIVEN_ORDER(T)                                                                            \
    template Var<T> u_add_v(const HeteroGraph&, int, const Var<T>&, const Var<T>&);                              \
    template Var<T> gat_attention(const HeteroGraph&, int, const Var<T>&, const Var<T>&, T);                    \
    template Var<T> u_mul_e_sum(const HeteroGraph&, const std::vector<int>&, const std::vector<Var<T>>&,         \
                                const std::vector<Var<T>>&);

namespace sorted {
HN_INSTANTIATE_GIVEN_ORDER(float)
HN_INSTANTIATE_GIVEN_ORDER(double)
template Var<float> edge_softmax(const HeteroGraph&, int, const Var<float>&);
template Var<double> edge_softmax(const HeteroGraph&, int, const Var<double>&);
template Var<float> u_mul_e_sum(const HeteroGraph&, const std::vector<int>&, const std::vector<Var<float>>&,
                                const std::vector<Var<float>>&, const Var<float>&);
template Var<double> u_mul_e_sum(const HeteroGraph&, const std::vector<int>&, const std::vector<Var<double>>&,
                                 const std::vector<Var<double>>&, const Var<double>&);
template Var<float> u_mean_sum(const HeteroGraph&, const std::vector<int>&, const std::vector<Var<float>>&,
                               const Var<float>&);
template Var<double> u_mean_sum(const HeteroGraph&, const std::vector<int>&, const std::vector<Var<double>>&,
                                const Var<double>&);
template Var<float> gatv2_attention(const HeteroGraph&, int, const Var<float>&, const Var<float>&, const Var<float>&,
                                    Eigen::Index, float);
template Var<double> gatv2_attention(const HeteroGraph&, int, const Var<double>&, const Var<double>&,
                                     const Var<double>&, Eigen::Index, double);
template Var<float> gat_attention_from_features(const HeteroGraph&, int, const Var<float>&, const Var<float>&,
                                                const Var<float>&, const Var<float>&, Eigen::Index, float);
template Var<double> gat_attention_from_features(const HeteroGraph&, int, const Var<double>&, const Var<double>&,
                                                 const Var<double>&, const Var<double>&, Eigen::Index, double);
}  // namespace sorted

#define HN_INSTANTIATE_MP(T)                                                                                     \
    HN_INSTANTIATE_GIVEN_ORDER(T)                                                                                \
    template Var<T> used_rows(const HeteroGraph&, int, const Var<T>&);

HN_INSTANTIATE_MP(float)
HN_INSTANTIATE_MP(double)

}  // namespace hn::graph
