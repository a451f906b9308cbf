#include "autograd/parallel.h"

#include <utility>

namespace hn {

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
    std::unique_lock<std::mutex> lk(m_);
    for (;;) {
        wake_.wait(lk, [&] { return stop_ || batch_ != seen; });
        if (stop_) return;
        seen = batch_;
        lk.unlock();
        drain();
        lk.lock();
        if (--busy_ == 0) done_.notify_one();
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
        ++batch_;
    }
    wake_.notify_all();
    drain();
    std::unique_lock<std::mutex> lk(m_);
    done_.wait(lk, [&] { return busy_ == 0; });
    omp_set_num_threads(saved);
    fn_ = nullptr;
    if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
}

}  // namespace hn
