// parallel/comm.h — the processes one job runs on, and the few things they exchange.
//
// A job is `size()` ranks; rank 0 is the root (it alone writes files and prints).
// Training and sweeps are written against this interface; two implementations:
//   SingleProcess  one rank, every exchange a no-op (what a plain `hetnet train` uses)
//   MpiComm        the ranks `mpirun -np N` started (parallel/mpi_comm.h, built with -DHETNET_MPI)
//
// Every exchange names itself (`what`): a rank that does not arrive within the
// job's timeout stops the whole job with a message naming that rank and exchange.
// Collectives (sum, gather, broadcast) must be called by every rank in the same order.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace hn::parallel {

class Comm {
public:
    virtual ~Comm() = default;
    virtual int rank() const = 0;
    virtual int size() const = 0;
    // Ranks of this job on this machine (they share its cores).
    virtual int local_size() const { return 1; }
    bool root() const { return rank() == 0; }

    // Element-wise sums over the ranks, in place; every rank gets the same numbers.
    virtual void sum(double* x, size_t n, const char* what) = 0;
    virtual void sum(float* x, size_t n, const char* what) = 0;
    // Every rank's `mine`, by rank, on the root; an empty list on the other ranks.
    virtual std::vector<std::string> gather(const std::string& mine, const char* what) = 0;
    // The root's `text` on every rank (the other ranks' argument is ignored).
    virtual std::string broadcast(const std::string& text, const char* what) = 0;

    // Point to point, for work queues: no timeout (a run may take hours); a rank that
    // dies is noticed by the launcher, which stops the job.
    virtual void send(int to, int tag, const std::string& msg) = 0;
    virtual std::string receive(int from, int tag) = 0;
    // The next message with this tag from any rank: (sender, text). Waits without
    // spinning a core (the root's own worker thread is training beside it).
    virtual std::pair<int, std::string> receive_any(int tag) = 0;
};

// One process: the job is this process alone.
class SingleProcess final : public Comm {
public:
    int rank() const override { return 0; }
    int size() const override { return 1; }
    void sum(double*, size_t, const char*) override {}
    void sum(float*, size_t, const char*) override {}
    std::vector<std::string> gather(const std::string& mine, const char*) override { return {mine}; }
    std::string broadcast(const std::string& text, const char*) override { return text; }
    void send(int, int, const std::string&) override { throw std::logic_error("parallel: send in a one-process job"); }
    std::string receive(int, int) override { throw std::logic_error("parallel: receive in a one-process job"); }
    std::pair<int, std::string> receive_any(int) override {
        throw std::logic_error("parallel: receive_any in a one-process job");
    }
};

// The shared one-process communicator (the default everywhere a Comm is optional).
inline Comm& single_process() {
    static SingleProcess p;
    return p;
}

// An error every rank raises at the same point of the job (a bad argument, a failed
// root-side write announced to all): the root prints it, the other ranks stay quiet.
struct JobError : std::runtime_error {
    using std::runtime_error::runtime_error;
};

// The root's verdict on every rank: the root passes its error text ("" = fine), every rank
// gets it back (shared_error), or throws JobError with it when it is not empty (agree).
inline std::string shared_error(Comm& comm, const std::string& root_error, const char* what) {
    return comm.size() > 1 ? comm.broadcast(root_error, what) : root_error;
}
inline void agree(Comm& comm, const std::string& root_error, const char* what) {
    const std::string e = shared_error(comm, root_error, what);
    if (!e.empty()) throw JobError(e);
}

}  // namespace hn::parallel
