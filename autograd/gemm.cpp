#include "autograd/gemm.h"

#include "parallel/threads.h"

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <stdexcept>
#include <type_traits>
#include <vector>

#ifdef HETNET_XSMM
#include <libxsmm.h>
#endif

namespace hn::gemm {
namespace {

using Index = Eigen::Index;

// ---------------------------------------------------------------- row splitting
constexpr Index kRowsPerThread = 512;

// How many row chunks a product of (rows x inner) * (inner x cols) is split into: one per
// thread for tall, narrow products with enough work, else 1.
int row_chunks(Index rows, Index inner, Index cols) {
    if (rows < 8 * std::max(inner, cols) || rows < 2 * kRowsPerThread || !parallel_pays(long(rows) * inner * cols, 1L << 20))
        return 1;
    return int(std::min<Index>(omp_get_max_threads(), rows / kRowsPerThread));
}

// ---------------------------------------------------------------- libxsmm kernels
// libxsmm multiplies column-major matrices; a row-major (r x c) matrix is a column-major
// (c x r) one, so each row-major product below is the column-major product of the
// transposes. Rows go 64 at a time (a kernel for 64 and one for the tail); a function
// returns false, having done nothing, when libxsmm has no kernel for the shape (then
// Eigen does it).
#ifdef HETNET_XSMM
constexpr long kBlock = 64;

bool xsmm_enabled() {
    static const bool on = [] {
        const char* e = std::getenv("HETNET_XSMM");
        return !(e && std::strcmp(e, "0") == 0);
    }();
    return on;
}

libxsmm_smmfunction dispatch(long m, long n, long k, long lda, long ldb, long ldc, bool add, bool trans_b) {
    const libxsmm_blasint M = m, N = n, K = k, A = lda, B = ldb, C = ldc;
    const float alpha = 1.0f, beta = add ? 1.0f : 0.0f;
    const int flags = trans_b ? LIBXSMM_GEMM_FLAG_TRANS_B : LIBXSMM_GEMM_FLAG_NONE;
    return libxsmm_smmdispatch(M, N, K, &A, &B, &C, &alpha, &beta, &flags, nullptr);
}

// The JIT kernel for a shape (C = A B, or C += A B when add), through a small per-thread
// cache in front of libxsmm's registry: a training step asks for the same few dozen shapes
// every step, and the registry's lookup (hash, then a key compare) cost about as much as a
// small product.
libxsmm_smmfunction kernel(long m, long n, long k, long lda, long ldb, long ldc, bool add, bool trans_b = false) {
    struct Entry {
        long key[6] = {-1, -1, -1, -1, -1, -1};
        int flags = -1;  // add and trans_b
        libxsmm_smmfunction fn = nullptr;
    };
    constexpr size_t kSlots = 256;
    thread_local Entry cache[kSlots];
    const int flags = (add ? 1 : 0) | (trans_b ? 2 : 0);
    const long key[6] = {m, n, k, lda, ldb, ldc};
    uint64_t h = uint64_t(flags);
    for (long v : key) h = (h ^ uint64_t(v)) * 0x100000001b3ULL;
    Entry& e = cache[(h ^ (h >> 29)) % kSlots];
    if (e.flags == flags && std::equal(key, key + 6, e.key)) return e.fn;
    const libxsmm_smmfunction fn = dispatch(m, n, k, lda, ldb, ldc, add, trans_b);
    if (fn) {  // a shape without a kernel is asked again next time (it goes to Eigen then)
        std::copy(key, key + 6, e.key);
        e.flags = flags;
        e.fn = fn;
    }
    return fn;
}

// The kernels for the full 64-row blocks and for the tail of `rows` rows; ok = both exist.
struct Kernels {
    libxsmm_smmfunction full = nullptr, tail = nullptr;
    long blocks = 0, rest = 0;
    bool ok = false;
};
template <class Make>
Kernels kernels(long rows, Make make) {
    Kernels k;
    k.blocks = rows / kBlock;
    k.rest = rows - k.blocks * kBlock;
    if (k.blocks > 0) k.full = make(kBlock);
    if (k.rest > 0) k.tail = make(k.rest);
    k.ok = (k.blocks == 0 || k.full) && (k.rest == 0 || k.tail);
    return k;
}

// y (N x out) = x (N x in) p, with p (in x out) given in its column-major form pc: y^T = p^T x^T,
// 64 of x's rows at a time. For y = x w, pc is w itself (row-major (in x out) is column-major
// p^T's layout); for dx = g w^T it is w^T, row-major.
bool xsmm_rows(float* y, const float* x, const float* pc, long N, long in, long out, bool add) {
    if (in == 0 || out == 0) return false;
    const Kernels k = kernels(N, [&](long n) { return kernel(out, n, in, out, in, out, add); });
    if (!k.ok) return false;
    for (long b = 0; b < k.blocks; ++b) k.full(pc, x + b * kBlock * in, y + b * kBlock * out);
    if (k.rest) k.tail(pc, x + k.blocks * kBlock * in, y + k.blocks * kBlock * out);
    return true;
}

// y (K x M) = a^T g, a (N x K), g (N x M): column-major y^T (M x K) = g^T a, a's rows read
// as the column-major transpose they are (the kernel's transposed B), summed over blocks of
// rows: the first block's kernel sets y (or adds to it), the later ones add.
bool xsmm_tn(float* y, const float* a, const float* g, long N, long K, long M, bool add) {
    if (N == 0 || K == 0 || M == 0) return false;
    const long first_n = std::min(N, kBlock), rest = (N - first_n) % kBlock;
    const libxsmm_smmfunction first = kernel(M, K, first_n, M, K, M, add, true);
    const libxsmm_smmfunction full = N - first_n >= kBlock ? kernel(M, K, kBlock, M, K, M, true, true) : nullptr;
    const libxsmm_smmfunction tail = rest > 0 ? kernel(M, K, rest, M, K, M, true, true) : nullptr;
    if (!first || (N - first_n >= kBlock && !full) || (rest > 0 && !tail)) return false;
    for (long r0 = 0; r0 < N; r0 += kBlock) {
        const long n = std::min(kBlock, N - r0);
        const libxsmm_smmfunction f = r0 == 0 ? first : (n == kBlock ? full : tail);
        f(g + r0 * M, a + r0 * K, y);
    }
    return true;
}

// w^T, row-major (M x K), of w (K x M): libxsmm's transpose (Eigen's strided copy of a
// 64 x 256 weight took 10 us, as long as the product it serves).
void transpose_into(Mat<float>& wt, const Mat<float>& w) {
    wt.resize(w.cols(), w.rows());
    libxsmm_otrans(wt.data(), w.data(), sizeof(float), libxsmm_blasint(w.cols()), libxsmm_blasint(w.rows()),
                   libxsmm_blasint(w.cols()), libxsmm_blasint(w.rows()));
}
#endif

// ---------------------------------------------------------------- one chunk of rows
// Each computes rows [lo, lo + n) of a product (tn: its share of the sum), with libxsmm
// for float when it can, else Eigen.
template <class T>
void nn_rows(Mat<T>& y, const Mat<T>& a, const Mat<T>& b, bool add, Index lo, Index n) {
#ifdef HETNET_XSMM
    if constexpr (std::is_same_v<T, float>)
        if (xsmm_enabled() && xsmm_rows(y.data() + lo * y.cols(), a.data() + lo * a.cols(), b.data(), n, a.cols(), b.cols(), add))
            return;
#endif
    if (add) y.middleRows(lo, n).noalias() += a.middleRows(lo, n) * b;
    else y.middleRows(lo, n).noalias() = a.middleRows(lo, n) * b;
}

template <class T>
void nt_rows(Mat<T>& y, const Mat<T>& g, const Mat<T>& w, const Mat<T>& wt, bool add, Index lo, Index n) {
#ifdef HETNET_XSMM
    if constexpr (std::is_same_v<T, float>)
        if (wt.size() > 0 && xsmm_rows(y.data() + lo * y.cols(), g.data() + lo * g.cols(), wt.data(), n, g.cols(), w.rows(), add))
            return;
#endif
    if (add) y.middleRows(lo, n).noalias() += g.middleRows(lo, n) * w.transpose();
    else y.middleRows(lo, n).noalias() = g.middleRows(lo, n) * w.transpose();
}

template <class T>
void tn_rows(Mat<T>& y, const Mat<T>& a, const Mat<T>& g, bool add, Index lo, Index n) {
#ifdef HETNET_XSMM
    if constexpr (std::is_same_v<T, float>)
        if (xsmm_enabled() && xsmm_tn(y.data(), a.data() + lo * a.cols(), g.data() + lo * g.cols(), n, a.cols(), g.cols(), add))
            return;
#endif
    if (add) y.noalias() += a.middleRows(lo, n).transpose() * g.middleRows(lo, n);
    else y.noalias() = a.middleRows(lo, n).transpose() * g.middleRows(lo, n);
}

}  // namespace

bool using_xsmm() {
#ifdef HETNET_XSMM
    return xsmm_enabled();
#else
    return false;
#endif
}

template <class T>
void nn(Mat<T>& y, const Mat<T>& a, const Mat<T>& b, bool add) {
    const Index N = a.rows();
    const int P = row_chunks(N, a.cols(), b.cols());
    if (P == 1) return nn_rows(y, a, b, add, 0, N);
#pragma omp parallel for schedule(static) num_threads(P)
    for (int p = 0; p < P; ++p) nn_rows(y, a, b, add, N * p / P, N * (p + 1) / P - N * p / P);
}

template <class T>
void nt_operand(Mat<T>& wt, const Mat<T>& w) {
#ifdef HETNET_XSMM
    if constexpr (std::is_same_v<T, float>)
        if (xsmm_enabled() && w.size() > 0) return transpose_into(wt, w);
#endif
    wt.resize(0, 0);
}

template <class T>
void nt(Mat<T>& y, const Mat<T>& g, const Mat<T>& w, bool add) {
    Mat<T> wt;
    if (g.rows() > 0) nt_operand(wt, w);
    nt_with(y, g, w, wt, add);
}

template <class T>
void nt_with(Mat<T>& y, const Mat<T>& g, const Mat<T>& w, const Mat<T>& wt, bool add) {
    if (wt.size() > 0 && (wt.rows() != w.cols() || wt.cols() != w.rows()))
        throw std::logic_error("gemm::nt_with: an operand of " + shape_str(wt) + " for w " + shape_str(w) +
                               " (not made by nt_operand from this w)");
    const Index N = g.rows();
    const int P = row_chunks(N, g.cols(), w.rows());
    if (P == 1) return nt_rows(y, g, w, wt, add, 0, N);
#pragma omp parallel for schedule(static) num_threads(P)
    for (int p = 0; p < P; ++p) nt_rows(y, g, w, wt, add, N * p / P, N * (p + 1) / P - N * p / P);
}

// A sum over the rows: on several threads each sums its rows into a partial of its own, and
// the partials are added in order (deterministic at a thread count).
template <class T>
void tn(Mat<T>& y, const Mat<T>& a, const Mat<T>& g, bool add) {
    const Index N = a.rows();
    const int P = row_chunks(N, a.cols(), g.cols());
    if (P == 1) return tn_rows(y, a, g, add, 0, N);
    std::vector<Mat<T>> part(static_cast<size_t>(P), Mat<T>(y.rows(), y.cols()));
#pragma omp parallel for schedule(static) num_threads(P)
    for (int p = 0; p < P; ++p) tn_rows(part[size_t(p)], a, g, false, N * p / P, N * (p + 1) / P - N * p / P);
    if (add) y += part[0];
    else y = part[0];
    for (int p = 1; p < P; ++p) y += part[size_t(p)];
}

template void nn<float>(Mat<float>&, const Mat<float>&, const Mat<float>&, bool);
template void nn<double>(Mat<double>&, const Mat<double>&, const Mat<double>&, bool);
template void nt<float>(Mat<float>&, const Mat<float>&, const Mat<float>&, bool);
template void nt<double>(Mat<double>&, const Mat<double>&, const Mat<double>&, bool);
template void nt_with<float>(Mat<float>&, const Mat<float>&, const Mat<float>&, const Mat<float>&, bool);
template void nt_with<double>(Mat<double>&, const Mat<double>&, const Mat<double>&, const Mat<double>&, bool);
template void nt_operand<float>(Mat<float>&, const Mat<float>&);
template void nt_operand<double>(Mat<double>&, const Mat<double>&);
template void tn<float>(Mat<float>&, const Mat<float>&, const Mat<float>&, bool);
template void tn<double>(Mat<double>&, const Mat<double>&, const Mat<double>&, bool);

}  // namespace hn::gemm
