#include "parallel/threads.h"

#include <chrono>
#include <utility>

namespace hn {

namespace {
// Polls ready() for at most WorkerPool::kSpinMicroseconds, yielding the core between polls;
// true if it became true in that time.
template <class Ready>
bool poll_briefly(Ready ready) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::microseconds(WorkerPool::kSpinMicroseconds);
    for (;;) {
        if (ready()) return true;
        if (std::chrono::steady_clock::now() >= until) return false;
        std::this_thread::yield();
    }
}
}  // namespace

WorkerPool::WorkerPool(int threads) {
    for (int i = 1; i < threads; ++i) workers_.emplace_back([this] { work(); });
}

WorkerPool::~WorkerPool() {
    {
        std::lock_guard<std::mutex> lk(m_);
        stop_ = true;
    }
    wake_.notify_all();
    for (std::thread& t : workers_) t.join();
}

void WorkerPool::drain() {
    for (int k = next_.fetch_add(1); k < n_; k = next_.fetch_add(1)) {
        try {
            (*fn_)(k);
        } catch (...) {
            std::lock_guard<std::mutex> lk(m_);
            if (!error_) error_ = std::current_exception();
        }
    }
}

void WorkerPool::work() {
    omp_set_num_threads(1);  // kernels called from a task stay serial
    unsigned long seen = 0;
    for (;;) {
        auto ready = [&] { return stop_.load() || batch_.load(std::memory_order_acquire) != seen; };
        if (!poll_briefly(ready)) {
            std::unique_lock<std::mutex> lk(m_);
            wake_.wait(lk, ready);
        }
        if (stop_) return;
        seen = batch_.load(std::memory_order_acquire);
        drain();
        if (busy_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
            std::lock_guard<std::mutex> lk(m_);  // a caller past its poll sleeps on done_
            done_.notify_one();
        }
    }
}

void WorkerPool::run(int n, const std::function<void(int)>& fn) {
    const int saved = omp_get_max_threads();
    omp_set_num_threads(1);
    {
        std::lock_guard<std::mutex> lk(m_);
        fn_ = &fn;
        n_ = n;
        next_ = 0;
        error_ = nullptr;
        busy_ = int(workers_.size());
        batch_.fetch_add(1, std::memory_order_release);  // publishes the fields above to pollers
    }
    wake_.notify_all();
    drain();
    auto finished = [&] { return busy_.load(std::memory_order_acquire) == 0; };
    if (!poll_briefly(finished)) {
        std::unique_lock<std::mutex> lk(m_);
        done_.wait(lk, finished);
    }
    std::lock_guard<std::mutex> lk(m_);  // error_ was set under it
    omp_set_num_threads(saved);
    fn_ = nullptr;
    if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
}

}  // namespace hn
