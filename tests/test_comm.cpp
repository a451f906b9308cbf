// Training over several processes, in one process: a parallel::Comm whose ranks are
// threads (the exchanges MPI does between processes, done through shared memory),
// so the Trainer's job logic runs under the sanitizers and without mpirun.
// tests/cli_mpi.sh runs the same over real MPI ranks.
#include "parallel/comm.h"
#include "rl/train/trainer.h"

#include <catch2/catch.hpp>
#include <omp.h>

#include <barrier>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <thread>

using namespace hn;
using namespace hn::rl;

namespace {

// N ranks that are threads of this process. Every collective: each rank posts its
// data, all meet at a barrier, each reads what it needs, all meet again.
class ThreadGroup {
public:
    explicit ThreadGroup(int n) : n_(n), sync_(n), posted_(size_t(n)), text_(size_t(n)) {}

    class Rank final : public parallel::Comm {
    public:
        Rank(ThreadGroup& g, int r) : g_(g), r_(r) {}
        int rank() const override { return r_; }
        int size() const override { return g_.n_; }
        void sum(double* x, size_t n, const char*) override { add(x, n); }
        void sum(float* x, size_t n, const char*) override { add(x, n); }
        std::vector<std::string> gather(const std::string& mine, const char*) override {
            g_.text_[size_t(r_)] = mine;
            g_.sync_.arrive_and_wait();
            std::vector<std::string> all = r_ == 0 ? g_.text_ : std::vector<std::string>{};
            g_.sync_.arrive_and_wait();
            return all;
        }
        std::string broadcast(const std::string& text, const char*) override {
            if (r_ == 0) g_.text_[0] = text;
            g_.sync_.arrive_and_wait();
            std::string out = g_.text_[0];
            g_.sync_.arrive_and_wait();
            return out;
        }
        void send(int, int, const std::string&) override { throw std::logic_error("not in this test"); }
        std::string receive(int, int) override { throw std::logic_error("not in this test"); }
        std::pair<int, std::string> receive_any(int) override { throw std::logic_error("not in this test"); }

    private:
        // every rank adds the ranks' buffers in rank order: the same result on all
        template <class T> void add(T* x, size_t n) {
            g_.posted_[size_t(r_)] = x;
            g_.sync_.arrive_and_wait();
            std::vector<T> total(n, T{0});
            for (int k = 0; k < g_.n_; ++k)
                for (size_t i = 0; i < n; ++i) total[i] += static_cast<const T*>(g_.posted_[size_t(k)])[i];
            g_.sync_.arrive_and_wait();
            std::copy(total.begin(), total.end(), x);
        }
        ThreadGroup& g_;
        int r_;
    };

    // Runs body(comm) on every rank, each on its own thread; rethrows rank 0's exception.
    void run(const std::function<void(parallel::Comm&)>& body) {
        std::vector<std::exception_ptr> errors(static_cast<size_t>(n_));
        std::vector<std::thread> ts;
        for (int r = 0; r < n_; ++r)
            ts.emplace_back([&, r] {
                Rank comm(*this, r);
                omp_set_num_threads(1);  // one thread per rank, as `mpirun ... --threads 1`
                try {
                    body(comm);
                } catch (...) {
                    errors[size_t(r)] = std::current_exception();
                }
            });
        for (auto& t : ts) t.join();
        for (auto& e : errors)
            if (e) std::rethrow_exception(e);
    }

private:
    int n_;
    std::barrier<> sync_;
    std::vector<const void*> posted_;
    std::vector<std::string> text_;
};

TrainConfig small() {
    TrainConfig c;
    env::EnvConfig grid = env::EnvConfig::pcp();
    c.game = env::GridGame::make(grid);
    c.env_name = "pcp";
    c.model.hetnet.encoder_hidden = 16;
    c.model.hetnet.heads = 2;
    c.model.hetnet.head_dim = 4;
    c.batch = 6;
    c.updates_per_epoch = 2;
    c.segment = 20;
    c.seed = 3;
    return c;
}

std::string temp_path(const char* name) { return (std::filesystem::temp_directory_path() / name).string(); }

std::string file_bytes(const std::string& path) {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    REQUIRE(f);
    std::string s;
    char buf[65536];
    for (size_t n; (n = std::fread(buf, 1, sizeof buf, f)) > 0;) s.append(buf, n);
    std::fclose(f);
    return s;
}

}  // namespace

TEST_CASE("two ranks of one thread train exactly as one process of two threads", "[dist][train]") {
    for (int ppo : {1, 3})  // PPO's passes each sum their statistics and gradients over the ranks
    for (ModelKind k : {ModelKind::hetnet, ModelKind::ic3net}) {
        INFO("passes per rollout " << ppo);
        TrainConfig cfg = small();
        cfg.model.kind = k;
        cfg.ppo_epochs = ppo;
        Trainer threads(cfg, 2);
        threads.epoch();
        const EpochStats want = threads.epoch();
        const std::string want_ckpt = temp_path("hetnet-test-dist-threads.safetensors");
        threads.save_checkpoint(want_ckpt);
        const std::string got_ckpt = temp_path("hetnet-test-dist-ranks.safetensors");
        ThreadGroup group(2);
        group.run([&](parallel::Comm& comm) {
            Trainer t(cfg, 1, comm);
            REQUIRE(t.shards() == 1);
            t.epoch();
            const EpochStats got = t.epoch();
            // every rank sees the whole batch's statistics and holds the same parameters
            REQUIRE(got.env_steps == want.env_steps);
            REQUIRE(got.mean.policy_loss == want.mean.policy_loss);
            REQUIRE(t.parameter_hash() == threads.parameter_hash());
            t.save_checkpoint(got_ckpt);  // every rank calls it; rank 0 writes every world's generators
        });
        REQUIRE(file_bytes(got_ckpt) == file_bytes(want_ckpt));
        std::remove(want_ckpt.c_str());
        std::remove(got_ckpt.c_str());
    }
}

TEST_CASE("a job's checkpoint resumes with another number of ranks, and the run goes on as if never split",
          "[dist][train][checkpoint]") {
    const TrainConfig cfg = small();
    Trainer straight(cfg, 1);
    straight.epoch();
    straight.epoch();
    straight.epoch();
    const std::string path = temp_path("hetnet-test-dist-resume.safetensors");
    ThreadGroup three(3);  // 6 worlds over 3 ranks, then resumed by 2 ranks, then by 1 process
    three.run([&](parallel::Comm& comm) {
        Trainer t(cfg, 1, comm);
        t.epoch();
        t.save_checkpoint(path);
    });
    ThreadGroup two(2);
    two.run([&](parallel::Comm& comm) {
        Trainer t(cfg, 1, comm);
        t.load_checkpoint(path);
        t.epoch();
        t.save_checkpoint(path);
    });
    Trainer last(cfg, 1);
    last.load_checkpoint(path);
    last.epoch();
    // the same worlds played the same episodes; only the gradient sums' order differed
    double diff = 0, norm = 0;
    for (size_t i = 0; i < last.model().params().size(); ++i) {
        diff += (last.model().params()[i].value - straight.model().params()[i].value).squaredNorm();
        norm += straight.model().params()[i].value.squaredNorm();
    }
    REQUIRE(std::sqrt(diff) < 1e-4 * std::sqrt(norm));
    REQUIRE(last.env_steps() == straight.env_steps());
    std::remove(path.c_str());
}

TEST_CASE("ranks whose parameters differ stop together, naming the rank", "[dist][train][errors]") {
    const TrainConfig cfg = small();
    ThreadGroup group(2);
    REQUIRE_THROWS_WITH(group.run([&](parallel::Comm& comm) {
        Trainer t(cfg, 1, comm);
        if (comm.rank() == 1) t.model().params()[0].value(0, 0) += 1.0f;  // a silent corruption
        t.epoch();
    }),
                        Catch::Contains("the parameters of rank 1") && Catch::Contains("differ from rank 0's"));
}

TEST_CASE("a batch smaller than the ranks is refused on every rank", "[dist][train][errors]") {
    TrainConfig cfg = small();
    cfg.batch = 2;
    ThreadGroup group(3);
    REQUIRE_THROWS_WITH(group.run([&](parallel::Comm& comm) { Trainer t(cfg, 1, comm); }),
                        Catch::Contains("smaller than the job's 3 processes"));
}
