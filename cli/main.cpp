// hetnet: the command-line program. Each subcommand binds its options onto
// one struct and calls a plain run_xxx(const Options&).
#include <CLI/CLI.hpp>
#include <omp.h>

#include <cstdio>
#include <exception>
#include <thread>

namespace {

struct InfoOptions {
    int threads = 0;  // 0 = OpenMP's default
};

int run_info(const InfoOptions& opt) {
    if (opt.threads > 0) omp_set_num_threads(opt.threads);
    std::printf("hetnet %s\n", HETNET_VERSION);
    std::printf("compiler: %s\n", __VERSION__);
    std::printf("build: %s, native=%s\n", HETNET_BUILD_TYPE, HETNET_NATIVE_STR);
    std::printf("threads: %d (hardware: %u)\n", omp_get_max_threads(), std::thread::hardware_concurrency());
    return 0;
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"hetnet: heterogeneous graph attention networks for multi-agent communication"};
    app.require_subcommand(1);
    InfoOptions info;
    auto* info_cmd = app.add_subcommand("info", "print the version, build configuration and thread count");
    info_cmd->add_option("--threads", info.threads, "OpenMP threads (0 = default)")->check(CLI::Range(0, 256));
    CLI11_PARSE(app, argc, argv);
    try {
        if (*info_cmd) return run_info(info);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "hetnet: %s\n", e.what());
        return 1;
    }
    return 0;
}
