// parallel/mpi_comm.cpp — parallel::Comm over MPI, with a deadline on every collective.
#include "parallel/mpi_comm.h"

#include <mpi.h>

#include <unistd.h>

#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <mutex>
#include <set>
#include <thread>

namespace hn::parallel {
namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

constexpr int kAliveTag = 0x7e57;  // "I am waiting in exchange k": the timeout protocol
constexpr int kTimeoutExit = 3;

class MpiComm final : public Comm {
public:
    explicit MpiComm(double timeout_s) : timeout_(timeout_s) {
        // MPI's start-up waits for every rank with no deadline of its own: a rank stopped or lost
        // while the job starts would keep the others in MPI_Init for ever. A watchdog gives it the
        // job's timeout, then ends this process (the launcher then stops the job).
        std::mutex m;
        std::condition_variable cv;
        bool started = false;
        std::thread watchdog([&] {
            std::unique_lock<std::mutex> lock(m);
            if (cv.wait_for(lock, std::chrono::duration<double>(timeout_), [&] { return started; })) return;
            std::fprintf(stderr, "hetnet: rank %d: the job's start-up did not complete within %.0f s: a rank is dead, "
                                 "hung or stopped; stopping\n", launcher_rank(), timeout_);
            std::fflush(stderr);
            _exit(kTimeoutExit);
        });
        int provided = 0;
        MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
        MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
        MPI_Comm_size(MPI_COMM_WORLD, &size_);
        MPI_Comm node;  // the ranks that share this machine's memory
        MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, rank_, MPI_INFO_NULL, &node);
        MPI_Comm_size(node, &local_size_);
        MPI_Comm_free(&node);
        {
            std::lock_guard<std::mutex> lock(m);
            started = true;
        }
        cv.notify_one();
        watchdog.join();
    }
    ~MpiComm() override { MPI_Finalize(); }
    MpiComm(const MpiComm&) = delete;
    MpiComm& operator=(const MpiComm&) = delete;

    int rank() const override { return rank_; }
    int size() const override { return size_; }
    int local_size() const override { return local_size_; }

    void sum(double* x, size_t n, const char* what) override { reduce(x, n, MPI_DOUBLE, what); }
    void sum(float* x, size_t n, const char* what) override { reduce(x, n, MPI_FLOAT, what); }

    std::vector<std::string> gather(const std::string& mine, const char* what) override {
        ++exchanges_;
        int len = int(mine.size());
        std::vector<int> lens(rank_ == 0 ? size_t(size_) : 0), offsets(lens.size());
        MPI_Request r;
        MPI_Igather(&len, 1, MPI_INT, lens.data(), 1, MPI_INT, 0, MPI_COMM_WORLD, &r);
        wait(r, what);
        std::string all;
        if (rank_ == 0) {
            size_t total = 0;
            for (int k = 0; k < size_; ++k) offsets[size_t(k)] = int(total), total += size_t(lens[size_t(k)]);
            all.resize(total);
        }
        MPI_Igatherv(mine.data(), len, MPI_CHAR, all.data(), lens.data(), offsets.data(), MPI_CHAR, 0, MPI_COMM_WORLD, &r);
        wait(r, what);
        std::vector<std::string> out;
        for (int k = 0; rank_ == 0 && k < size_; ++k)
            out.push_back(all.substr(size_t(offsets[size_t(k)]), size_t(lens[size_t(k)])));
        return out;
    }

    std::string broadcast(const std::string& text, const char* what) override {
        ++exchanges_;
        long long len = rank_ == 0 ? (long long)text.size() : 0;
        MPI_Request r;
        MPI_Ibcast(&len, 1, MPI_LONG_LONG, 0, MPI_COMM_WORLD, &r);
        wait(r, what);
        std::string out = rank_ == 0 ? text : std::string(size_t(len), '\0');
        MPI_Ibcast(out.data(), int(len), MPI_CHAR, 0, MPI_COMM_WORLD, &r);
        wait(r, what);
        return out;
    }

    void send(int to, int tag, const std::string& msg) override {
        MPI_Send(msg.data(), int(msg.size()), MPI_CHAR, to, tag, MPI_COMM_WORLD);
    }

    std::string receive(int from, int tag) override {
        MPI_Status st;
        MPI_Probe(from, tag, MPI_COMM_WORLD, &st);
        return take(st);
    }

    std::pair<int, std::string> receive_any(int tag) override {
        for (;;) {
            int flag = 0;
            MPI_Status st;
            MPI_Iprobe(MPI_ANY_SOURCE, tag, MPI_COMM_WORLD, &flag, &st);
            if (flag) {
                const int from = st.MPI_SOURCE;
                return {from, take(st)};
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(2));
        }
    }

private:
    std::string take(const MPI_Status& st) {
        int count = 0;
        MPI_Get_count(&st, MPI_CHAR, &count);
        std::string msg(size_t(count), '\0');
        MPI_Recv(msg.data(), count, MPI_CHAR, st.MPI_SOURCE, st.MPI_TAG, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        return msg;
    }

    void reduce(void* x, size_t n, MPI_Datatype type, const char* what) {
        ++exchanges_;
        MPI_Request r;
        MPI_Iallreduce(MPI_IN_PLACE, x, int(n), type, MPI_SUM, MPI_COMM_WORLD, &r);
        wait(r, what);
    }

    // Polls the request: spins for the first few tests (a healthy exchange takes
    // microseconds), then sleeps between tests so a waiting rank leaves its core alone.
    void wait(MPI_Request& r, const char* what) {
        const auto t0 = Clock::now();
        for (long i = 0;; ++i) {
            int done = 0;
            MPI_Test(&r, &done, MPI_STATUS_IGNORE);
            if (done) return;
            if (i > 2000) std::this_thread::sleep_for(std::chrono::microseconds(20));
            if ((i & 63) == 0 && since(t0) > timeout_) on_timeout(what);
        }
    }

    // The deadline passed: every waiting rank says so to the root (and the root to
    // everyone); whoever was not heard from is named, and the job stopped.
    [[noreturn]] void on_timeout(const char* what) {
        static long alive;  // the message buffer outlives the unwaited sends
        alive = exchanges_;
        std::vector<MPI_Request> sent;
        for (int k = 0; k < size_; ++k)
            if (k != rank_ && (rank_ == 0 || k == 0)) {
                sent.emplace_back();
                MPI_Isend(&alive, 1, MPI_LONG, k, kAliveTag, MPI_COMM_WORLD, &sent.back());
            }
        // listen for the others' notes for a while (their deadlines pass at about the same time)
        const double grace = std::min(10.0, std::max(1.0, timeout_));
        std::set<int> heard;
        const auto t0 = Clock::now();
        while (since(t0) < grace && int(heard.size()) < (rank_ == 0 ? size_ - 1 : 1)) {
            int flag = 0;
            MPI_Status st;
            MPI_Iprobe(MPI_ANY_SOURCE, kAliveTag, MPI_COMM_WORLD, &flag, &st);
            if (flag) {
                long k = 0;
                MPI_Recv(&k, 1, MPI_LONG, st.MPI_SOURCE, kAliveTag, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
                heard.insert(st.MPI_SOURCE);
            } else {
                std::this_thread::sleep_for(std::chrono::milliseconds(5));
            }
        }
        std::string missing;
        if (rank_ == 0) {
            for (int k = 1; k < size_; ++k)
                if (!heard.count(k)) missing += (missing.empty() ? "" : ", ") + std::to_string(k);
        } else if (!heard.count(0)) {
            missing = "0";
        } else {  // the root is waiting too and names the missing rank; give it time to stop the job
            std::this_thread::sleep_for(std::chrono::duration<double>(grace + 5));
        }
        if (missing.empty() && rank_ == 0)
            std::fprintf(stderr, "hetnet: rank 0: every rank is alive but '%s' (exchange %ld) did not complete within "
                                 "%.0f s (ranks at different exchanges: a bug); stopping the job\n",
                         what, exchanges_, timeout_);
        else if (!missing.empty())
            std::fprintf(stderr, "hetnet: rank %d: rank %s did not reach '%s' (exchange %ld) within %.0f s: dead, hung "
                                 "or stopped; stopping the job (the last checkpoint is kept; --resume continues)\n",
                         rank_, missing.c_str(), what, exchanges_, timeout_);
        std::fflush(stderr);
        MPI_Abort(MPI_COMM_WORLD, kTimeoutExit);
        std::abort();  // not reached: MPI_Abort does not return
    }

    int rank_ = 0, size_ = 1, local_size_ = 1;
    double timeout_;
    long exchanges_ = 0;  // collectives so far: the same count on every rank
};

}  // namespace

bool mpi_built() { return true; }

std::unique_ptr<Comm> launch(double timeout_s) {
    if (launcher_rank() < 0) return nullptr;
    return std::make_unique<MpiComm>(timeout_s);
}

}  // namespace hn::parallel
