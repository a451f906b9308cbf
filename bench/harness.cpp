#include "bench/harness.h"
#include "autograd/gemm.h"
#include "io/file.h"
#include "io/json.h"

#include <Eigen/Dense>
#include <omp.h>
#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <exception>
#include <stdexcept>
#include <vector>

namespace hn::bench {

Timing time_runs(const std::function<void()>& run, const TimingOptions& opt) {
    using clock = std::chrono::steady_clock;
    auto seconds = [](clock::duration d) { return std::chrono::duration<double>(d).count(); };
    Timing t;
    auto t0 = clock::now();
    run();
    t.cold_s = seconds(clock::now() - t0);
    std::vector<double> warm;
    double total = 0;
    while ((static_cast<int>(warm.size()) < opt.min_runs || total < opt.min_seconds) &&
           static_cast<int>(warm.size()) < opt.max_runs) {
        auto s = clock::now();
        run();
        double d = seconds(clock::now() - s);
        warm.push_back(d);
        total += d;
    }
    std::sort(warm.begin(), warm.end());
    t.runs = static_cast<int>(warm.size());
    t.min_s = warm.front();
    const size_t n = warm.size();
    t.median_s = n % 2 ? warm[n / 2] : 0.5 * (warm[n / 2 - 1] + warm[n / 2]);
    return t;
}

void Report::print_table(const std::string& suite) const {
    std::vector<const Row*> rows;
    for (const Row& r : rows_)
        if (r.suite == suite) rows.push_back(&r);
    if (rows.empty()) return;
    // columns: name, then the union of parameter and value keys in first-seen order
    std::vector<std::string> pkeys, vkeys;
    auto note = [](std::vector<std::string>& keys, const std::string& k) {
        if (std::find(keys.begin(), keys.end(), k) == keys.end()) keys.push_back(k);
    };
    for (const Row* r : rows) {
        for (auto& [k, v] : r->params) note(pkeys, k);
        for (auto& [k, v] : r->values) note(vkeys, k);
    }
    std::vector<std::string> header = {"case"};
    header.insert(header.end(), pkeys.begin(), pkeys.end());
    header.insert(header.end(), vkeys.begin(), vkeys.end());
    std::vector<std::vector<std::string>> cells;
    for (const Row* r : rows) {
        std::vector<std::string> line = {r->name};
        for (auto& k : pkeys) {
            std::string s = "";
            for (auto& [kk, v] : r->params)
                if (kk == k) s = v;
            line.push_back(s);
        }
        for (auto& k : vkeys) {
            std::string s = "";
            for (auto& [kk, v] : r->values)
                if (kk == k) {
                    char buf[32];
                    std::snprintf(buf, sizeof buf, "%.4g", v);
                    s = buf;
                }
            line.push_back(s);
        }
        cells.push_back(line);
    }
    std::vector<size_t> width(header.size());
    for (size_t c = 0; c < header.size(); ++c) {
        width[c] = header[c].size();
        for (auto& line : cells) width[c] = std::max(width[c], line[c].size());
    }
    std::printf("\n== %s ==\n", suite.c_str());
    auto print_line = [&](const std::vector<std::string>& line) {
        for (size_t c = 0; c < line.size(); ++c)
            std::printf(c == 0 ? "%-*s" : "  %*s", static_cast<int>(width[c]), line[c].c_str());
        std::printf("\n");
    };
    print_line(header);
    for (auto& line : cells) print_line(line);
    std::fflush(stdout);
}

void Report::write_json(const std::string& path, const std::map<std::string, std::string>& config) const {
    io::JsonObject cfg;
    for (auto& [k, v] : config) cfg.add(k, v);
    std::vector<std::string> results;
    for (const Row& r : rows_) {
        io::JsonObject o;
        o.add("suite", r.suite).add("case", r.name);
        for (auto& [k, v] : r.params) o.add(k, v);
        for (auto& [k, v] : r.values) o.add(k, v);
        results.push_back(o.str(0));
    }
    io::JsonObject top;
    top.add_raw("config", cfg.str()).add_raw("results", io::json_array(results));
    io::write_file_atomic(path, top.str() + "\n");
}

BusyLoad::BusyLoad(int threads) {
    for (int i = 0; i < threads; ++i)
        threads_.emplace_back([this, i] {
            volatile double x = 1.0 + i;
            while (!stop_.load(std::memory_order_relaxed))
                for (int k = 0; k < 100000; ++k) x = x * 1.0000001 + 1e-9;
        });
}

BusyLoad::~BusyLoad() {
    stop_ = true;
    for (std::thread& t : threads_) t.join();
}

// Eigen's products follow each thread's OpenMP count (Eigen::setNbThreads would pin one
// count for every thread, the training shards' serial threads included).
void set_threads(int n) { omp_set_num_threads(n); }

double stream_triad_gbs(int threads) {
    set_threads(threads);
    const long n = 1L << 25;  // 3 x 128 MiB: far beyond any cache
    std::vector<float> a(static_cast<size_t>(n)), b(static_cast<size_t>(n), 1.0f), c(static_cast<size_t>(n), 2.0f);
#pragma omp parallel for schedule(static)
    for (long i = 0; i < n; ++i) a[size_t(i)] = 0.0f;  // first touch by the thread that will use it
    const float s = 3.0f;
    TimingOptions opt;
    opt.min_runs = 5;
    opt.min_seconds = 0.2;
    Timing t = time_runs([&] {
#pragma omp parallel for schedule(static)
        for (long i = 0; i < n; ++i) a[size_t(i)] = b[size_t(i)] + s * c[size_t(i)];
    }, opt);
    if (a[size_t(n / 2)] != 7.0f) throw std::runtime_error("stream triad: wrong result");
    return 3.0 * 4.0 * double(n) / t.median_s / 1e9;
}

double gemm_peak_gflops(int threads, int n) {
    set_threads(threads);
    Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> a(n, n), b(n, n), c(n, n);
    a.setRandom();
    b.setRandom();
    TimingOptions t;
    t.min_runs = 5;
    t.min_seconds = 0.2;
    const Timing tm = time_runs([&] { c.noalias() = a * b; }, t);
    return 2.0 * double(n) * n * n / tm.median_s * 1e-9;
}

std::vector<std::pair<int, double>> per_cpu_times(const std::function<void()>& run, const TimingOptions& opt) {
    std::vector<std::pair<int, double>> out;
    cpu_set_t allowed;
    CPU_ZERO(&allowed);
    if (sched_getaffinity(0, sizeof(allowed), &allowed) != 0) return out;
    for (int cpu = 0; cpu < CPU_SETSIZE; ++cpu) {
        if (!CPU_ISSET(cpu, &allowed)) continue;
        double median_s = 0;
        std::exception_ptr error;
        std::thread probe([&] {
            cpu_set_t one;
            CPU_ZERO(&one);
            CPU_SET(cpu, &one);
            if (pthread_setaffinity_np(pthread_self(), sizeof(one), &one) != 0) return;
            omp_set_num_threads(1);
            try {
                median_s = time_runs(run, opt).median_s;
            } catch (...) {
                error = std::current_exception();
            }
        });
        probe.join();
        if (error) std::rethrow_exception(error);
        if (median_s > 0) out.push_back({cpu, median_s});
    }
    return out;
}

std::vector<Gemm> tape_gemms(const Tape<float>& tape) {
    std::vector<Gemm> out;
    auto product = [&](int xid, int wid) {  // y = x W, forward and backward
        const Node<float>& x = tape.node(xid);
        const Node<float>& w = tape.node(wid);
        const long N = long(x.val().rows()), K = long(x.val().cols()), M = long(w.val().cols());
        out.push_back({N, K, M});
        if (w.requires_grad) out.push_back({K, N, M});  // dW = X^T dY
        if (x.requires_grad) out.push_back({N, M, K});  // dX = dY W^T
    };
    for (int id = 0; id < int(tape.size()); ++id) {
        const Node<float>& n = tape.node(id);
        if (std::strcmp(n.op, "matmul") == 0 || std::strcmp(n.op, "affine") == 0) {
            product(n.in[0], n.in[1]);
        } else if (std::strcmp(n.op, "affine_sum") == 0) {  // sum_i x_i W_i (+ b)
            const size_t terms = n.in_list.size() / 2;
            for (size_t i = 0; i < terms; ++i) product(n.in_list[i], n.in_list[terms + i]);
        }
    }
    return out;
}

double gemm_gflop(const std::vector<Gemm>& gemms) {
    double f = 0;
    for (const Gemm& g : gemms) f += 2.0 * double(g.rows) * double(g.inner) * double(g.cols);
    return f * 1e-9;
}

Timing time_gemms(const std::vector<Gemm>& gemms, const TimingOptions& opt) {
    std::vector<Matf> a, b, c;
    for (const Gemm& g : gemms) {
        a.push_back(Matf::Random(g.rows, g.inner));
        b.push_back(Matf::Random(g.inner, g.cols));
        c.push_back(Matf::Zero(g.rows, g.cols));
    }
    return time_runs([&] {
        for (size_t i = 0; i < gemms.size(); ++i) gemm::nn(c[i], a[i], b[i], false);
    }, opt);
}

double op_profile(Report& report, const std::string& suite, const std::string& name, int threads, Tape<float>& tape,
                  const std::function<void()>& step) {
    tape.clear();
    tape.reset_profile();
    tape.set_profiling(true);
    const int steps = 3;
    for (int k = 0; k < steps; ++k) step();
    tape.clear();
    double graph_s = 0, dense_s = 0;
    for (const auto& [op, tm] : tape.profile()) {
        const bool is_graph = op == "u_add_v" || op == "edge_softmax" || op.rfind("gat_attention", 0) == 0 ||
                              op == "gatv2_attention" || op == "u_mul_e_sum" || op == "u_mean_sum" ||
                              op.rfind("copy_u", 0) == 0 || op == "gspmm" || op == "gsddmm" || op == "add_n";
        (is_graph ? graph_s : dense_s) += tm.forward_s + tm.backward_s;
        report.add({suite, name + ":" + op, {{"threads", std::to_string(threads)}},
                    {{"calls_per_step", double(tm.calls) / steps},
                     {"fwd_ms", tm.forward_s / steps * 1e3},
                     {"bwd_ms", tm.backward_s / steps * 1e3}}});
    }
    tape.set_profiling(false);
    tape.reset_profile();
    return graph_s / (graph_s + dense_s);
}

}  // namespace hn::bench
