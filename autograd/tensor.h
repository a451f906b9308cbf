// autograd/tensor.h — the one tensor type of the framework, and its error type.
//
// Legend: N = rows (nodes, edges or batch), F = columns (features). Heads are
// column blocks: a (N, K*F) matrix holds K heads of width F side by side.
//
// A tensor is a 2-D row-major Eigen matrix, so one node's features are one
// contiguous row (gathers and scatters touch whole cache lines). Everything is
// templated on the scalar: float for training, double for gradient checks.
// This header does not allocate, compute or own anything; it only names types.
#pragma once

#include <Eigen/Core>

#include <stdexcept>
#include <string>

namespace hn {

template <class T>
using Mat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Matf = Mat<float>;
using Matd = Mat<double>;

// Thrown for any shape mismatch or out-of-range index. The message names the
// op and the shapes involved, e.g. "matmul: (3x4) * (5x2): inner sizes differ".
struct ShapeError : std::invalid_argument {
    using std::invalid_argument::invalid_argument;
};

// Asks the kernel to back m with huge pages (Linux, transparent huge pages in
// "madvise" mode). Call it on a large matrix before its first write: random
// row gathers over hundreds of MiB then miss the TLB far less often.
// Returns false where it is not supported; m is unchanged either way.
bool advise_huge_pages(void* data, size_t bytes);
template <class M>
bool advise_huge_pages(M& m) {
    return advise_huge_pages(m.data(), static_cast<size_t>(m.size()) * sizeof(typename M::Scalar));
}

inline std::string shape_str(Eigen::Index rows, Eigen::Index cols) {
    return "(" + std::to_string(rows) + "x" + std::to_string(cols) + ")";
}

template <class M>
std::string shape_str(const M& m) {
    return shape_str(m.rows(), m.cols());
}

}  // namespace hn
