// WorkerPool (autograd/parallel.h): every task once, on several threads, errors
// carried back to the caller, kernels serial inside a task.
#include "autograd/parallel.h"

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

TEST_CASE("WorkerPool's threads run tasks at the same time", "[parallel]") {
    // each of two tasks waits until both have started: only two threads can finish them
    WorkerPool pool(2);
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
    CHECK(met);
    CHECK(ids.size() == 2);
    CHECK(ids.count(std::this_thread::get_id()) == 1);  // the caller is one of them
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
