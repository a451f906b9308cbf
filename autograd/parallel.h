// autograd/parallel.h — when a loop should open an OpenMP parallel region.
//
// Opening a region costs futex round trips even when it ends up with one
// thread (an `if` clause that is false still creates a team of one), and the
// training shards (rl/mahac.h) call every kernel from inside their own region,
// where a nested region would get one thread anyway. So a parallel loop is
// written as
//     if (hn::parallel_pays(work)) { #pragma omp parallel for ... } else { serial loop }
// and opens a region only when there is enough work and more than one thread
// to share it.
#pragma once

#include <omp.h>

namespace hn {

constexpr long kParallelWork = 1L << 14;  // below this many scalar operations a loop stays serial

inline bool parallel_pays(long work, long threshold = kParallelWork) {
    return work >= threshold && omp_get_max_threads() > 1 && !omp_in_parallel();
}

}  // namespace hn

namespace hn {

// body(i) for i in [0, n): over OpenMP's threads (static schedule) when
// parallel_pays(work), else a plain loop on this thread.
template <class F>
void parallel_for(int n, long work, F&& body) {
    if (parallel_pays(work)) {
#pragma omp parallel for schedule(static)
        for (int i = 0; i < n; ++i) body(i);
    } else {
        for (int i = 0; i < n; ++i) body(i);
    }
}

// The same with a dynamic schedule in chunks of 64 (rows of uneven cost).
template <class F>
void parallel_for_dynamic(int n, long work, F&& body) {
    if (parallel_pays(work)) {
#pragma omp parallel for schedule(dynamic, 64)
        for (int i = 0; i < n; ++i) body(i);
    } else {
        for (int i = 0; i < n; ++i) body(i);
    }
}

}  // namespace hn
