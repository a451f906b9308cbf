// parallel/threads.h — when a loop should open an OpenMP parallel region.
//
// Opening a region costs futex round trips even when it ends up with one
// thread (an `if` clause that is false still creates a team of one), and the
// training shards (rl/train/trainer.h) call every kernel from inside their own region,
// where a nested region would get one thread anyway. So a parallel loop is
// written as
//     if (hn::parallel_pays(work)) { #pragma omp parallel for ... } else { serial loop }
// and opens a region only when there is enough work and more than one thread
// to share it.
#pragma once

#include <omp.h>

#include <atomic>
#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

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

namespace hn {

// A fixed team of threads for a few coarse tasks at a time (the training shards:
// rl/train/trainer.h). Unlike an OpenMP region's threads, whose default wait spins on the
// core for a while, an idle thread polls for at most kSpinMicroseconds (yielding its
// core to anything else runnable between polls) and then sleeps on a condition
// variable: the next batch of a training update, which usually follows within
// microseconds, starts without a wake-up through the kernel (on a virtual machine
// tens of microseconds each, twice per hand-over), and on a machine busy with other
// processes an idle thread gives its core away within that bound. Tasks are handed out
// one at a time to whichever thread is free, so a thread the system slows down
// takes fewer of them. Inside a task every kernel runs serially (each thread's
// OpenMP thread count is 1 while it runs tasks; Eigen's products follow it unless
// a program pins their count with Eigen::setNbThreads, which it should not).
//
//   WorkerPool pool(2);                        // the caller and one worker
//   pool.run(4, [&](int k) { work(k); });      // returns when all four are done
class WorkerPool {
public:
    static constexpr int kSpinMicroseconds = 100;  // the bounded poll before an idle thread sleeps
    // How an idle thread waits, in words, for a run's recorded settings.
    static std::string wait_policy() {
        return "poll " + std::to_string(kSpinMicroseconds) + " us (yielding the core), then sleep on a condition variable";
    }
    explicit WorkerPool(int threads);  // threads - 1 workers: the caller is the first thread
    ~WorkerPool();
    WorkerPool(const WorkerPool&) = delete;
    WorkerPool& operator=(const WorkerPool&) = delete;
    int threads() const { return int(workers_.size()) + 1; }
    // fn(k) once for every k in [0, n); returns when all have returned, rethrowing the
    // first exception any of them threw (the others still run to the end).
    void run(int n, const std::function<void(int)>& fn);

private:
    void drain();  // runs tasks until none is left
    void work();   // a worker's loop
    std::vector<std::thread> workers_;
    std::mutex m_;
    std::condition_variable wake_, done_;
    const std::function<void(int)>* fn_ = nullptr;
    int n_ = 0;
    std::atomic<int> next_{0};
    // changed under m_ (so that a sleeper's predicate sees them), read without it by pollers
    std::atomic<int> busy_{0};             // workers still on the current batch of tasks
    std::atomic<unsigned long> batch_{0};  // bumped by every run, after fn_, n_ and next_ are set
    std::atomic<bool> stop_{false};
    std::exception_ptr error_;
};

}  // namespace hn
