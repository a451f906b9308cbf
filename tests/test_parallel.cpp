// WorkerPool (parallel/threads.h): every task once, on several threads, errors
// carried back to the caller, kernels serial inside a task.
#include "parallel/threads.h"

#include <catch2/catch.hpp>

#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <stdexcept>
#include <thread>
#include <vector>

using hn::WorkerPool;

TEST_CASE("WorkerPool runs every task exactly once, batch after batch", "[parallel]") {
    for (int threads : {1, 2, 4}) {
        WorkerPool pool(threads);
        REQUIRE(pool.threads() == threads);
        for (int n : {0, 1, 3, 100}) {
            std::vector<std::atomic<int>> calls(static_cast<size_t>(n));
            for (int rep = 0; rep < 50; ++rep) pool.run(n, [&](int k) { calls[size_t(k)]++; });
            for (int k = 0; k < n; ++k) CHECK(calls[size_t(k)] == 50);
        }
    }
}

namespace {
// Two tasks that each wait until both have started: true if two threads ran them (the
// caller one of them) within 20 s.
bool rendezvous(WorkerPool& pool) {
    std::atomic<int> started{0};
    std::mutex m;
    std::set<std::thread::id> ids;
    bool met = true;
    pool.run(2, [&](int) {
        {
            std::lock_guard<std::mutex> lk(m);
            ids.insert(std::this_thread::get_id());
        }
        started++;
        const auto t0 = std::chrono::steady_clock::now();
        while (started < 2)
            if (std::chrono::steady_clock::now() - t0 > std::chrono::seconds(20)) {
                std::lock_guard<std::mutex> lk(m);
                met = false;
                return;
            }
    });
    return met && ids.size() == 2 && ids.count(std::this_thread::get_id()) == 1;
}
}  // namespace

TEST_CASE("WorkerPool's threads run tasks at the same time", "[parallel]") {
    WorkerPool pool(2);
    CHECK(rendezvous(pool));
}

TEST_CASE("WorkerPool's idle worker takes the next batch whether it still polls or already sleeps", "[parallel]") {
    WorkerPool pool(2);
    const auto pause = std::chrono::microseconds(20 * WorkerPool::kSpinMicroseconds);
    for (int rep = 0; rep < 20; ++rep) {
        CHECK(rendezvous(pool));                // right after a batch: the worker is polling
        std::this_thread::sleep_for(pause);     // past its poll: the worker sleeps
        CHECK(rendezvous(pool));
        // the caller's side: a worker that ends its task after the caller's poll has given up
        std::atomic<int> done{0};
        pool.run(2, [&](int k) {
            if (k == 1) std::this_thread::sleep_for(pause);
            done++;
        });
        CHECK(done == 2);
    }
}

TEST_CASE("WorkerPool rethrows a task's exception after the others ran, and stays usable", "[parallel]") {
    WorkerPool pool(2);
    std::vector<std::atomic<int>> calls(10);
    REQUIRE_THROWS_WITH(pool.run(10,
                                 [&](int k) {
                                     calls[size_t(k)]++;
                                     if (k == 3) throw std::runtime_error("task 3 failed");
                                 }),
                        "task 3 failed");
    for (auto& c : calls) CHECK(c == 1);
    std::atomic<int> after{0};
    pool.run(5, [&](int) { after++; });
    CHECK(after == 5);
}

TEST_CASE("WorkerPool keeps kernels serial inside a task and restores the caller's thread count", "[parallel]") {
    omp_set_num_threads(2);
    WorkerPool pool(2);
    std::atomic<int> wide{0};
    pool.run(8, [&](int) {
        if (omp_get_max_threads() != 1 || hn::parallel_pays(1L << 30)) wide++;
    });
    CHECK(wide == 0);
    CHECK(omp_get_max_threads() == 2);
}
