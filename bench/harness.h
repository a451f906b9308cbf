// bench/harness.h — timing, result rows and output for hetnet-bench.
//
// Every case: verify against its reference first (a failed check aborts the
// case, it is never timed), then one cold run (timed separately: first-touch
// allocations, cold caches), then warm runs until both `min_runs` and
// `min_seconds` are reached; the figure reported is the median warm run.
#pragma once

#include "autograd/tape.h"

#include <atomic>
#include <functional>
#include <map>
#include <string>
#include <thread>
#include <vector>

namespace hn::bench {

struct Timing {
    double cold_s = 0;    // the first run
    double median_s = 0;  // median of the warm runs
    double min_s = 0;
    int runs = 0;         // warm runs taken
};

struct TimingOptions {
    int min_runs = 5;
    double min_seconds = 0.3;
    int max_runs = 1000;
};

Timing time_runs(const std::function<void()>& run, const TimingOptions& opt);

// Other load on the machine while it lives: `threads` threads that spin on arithmetic
// (no memory traffic), each a stand-in for one busy process sharing the cores.
class BusyLoad {
public:
    explicit BusyLoad(int threads);
    ~BusyLoad();
    BusyLoad(const BusyLoad&) = delete;
    BusyLoad& operator=(const BusyLoad&) = delete;

private:
    std::atomic<bool> stop_{false};
    std::vector<std::thread> threads_;
};

// One line of a result table: a case name, its parameters, and measured values.
struct Row {
    std::string suite;
    std::string name;
    std::vector<std::pair<std::string, std::string>> params;   // shown as given
    std::vector<std::pair<std::string, double>> values;        // shown with %.4g
};

// Collects rows; prints them as aligned text tables (one per suite) and/or JSON.
class Report {
public:
    void add(Row r) { rows_.push_back(std::move(r)); }
    void print_table(const std::string& suite) const;
    // Writes {"config": {...}, "results": [...]} atomically (temp file, rename).
    void write_json(const std::string& path, const std::map<std::string, std::string>& config) const;
    const std::vector<Row>& rows() const { return rows_; }

private:
    std::vector<Row> rows_;
};

// Sets OpenMP's and Eigen's thread count.
void set_threads(int n);

// The machine's peaks, measured at `threads` threads, for the roofline columns:
// STREAM triad (a = b + s c over 3 x 128 MiB) in GB/s, and an Eigen float GEMM
// (n x n) * (n x n) in GFLOP/s.
double stream_triad_gbs(int threads);
double gemm_peak_gflops(int threads, int n = 512);

// Each core's own speed: for every CPU this process may run on, `run` timed (time_runs)
// on one thread pinned to that CPU, one CPU after the other. On a virtual machine the host
// can slow one virtual core and not the other, and not always the same one (no steal time
// reaches the guest), and a batch split over two threads then waits for the slower one.
// {cpu id, median seconds} pairs; empty where the affinity calls are not available.
std::vector<std::pair<int, double>> per_cpu_times(const std::function<void()>& run, const TimingOptions& opt);

// The dense products one step recorded on `tape` needs, forward and backward: each
// matmul / affine node's (N x K) * (K x M) forward (each of an affine_sum's), dW = X^T dY
// (when W needs a gradient) and dX = dY W^T (when X does). The step's GEMM floor: the
// same shapes on fresh matrices, each timed as y = a b through the library's products
// (autograd/gemm.h: libxsmm's kernels when built with them, else Eigen's), alone (no
// other op, no tape): what the step costs at least with these products, the rest free.
struct Gemm {
    long rows, inner, cols;  // (rows x inner) * (inner x cols)
};
std::vector<Gemm> tape_gemms(const Tape<float>& tape);
double gemm_gflop(const std::vector<Gemm>& gemms);
Timing time_gemms(const std::vector<Gemm>& gemms, const TimingOptions& opt);

// Runs `step` three times with `tape`'s profiler on, adds one row per op name to `suite`
// (name:op, calls per step, forward and backward ms per step), and returns the share of
// the time spent in graph (message-passing) ops.
double op_profile(Report& report, const std::string& suite, const std::string& name, int threads, Tape<float>& tape,
                  const std::function<void()>& step);

}  // namespace hn::bench
