// Seeded mutation fuzzing of the two files a user hands us: checkpoints and
// config files. Thousands of damaged variants; each must load or be refused
// with one clear line (a std::exception), never crash, hang or leak. Run in
// the sanitizer build (./test.sh --sanitize), this is the proof that holds.
#include "cli/config_file.h"
#include "env/presets.h"
#include "graph/graph_file.h"
#include "io/file.h"
#include "io/safetensors.h"
#include "rl/train/trainer.h"
#include "rl/policy/model.h"

#include <catch2/catch.hpp>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

using namespace hn;
using namespace hn::rl;

namespace {

std::string tmp_path(const std::string& name) {
    return (std::filesystem::temp_directory_path() / ("hetnet-fuzz-" + name)).string();
}

TrainConfig small() {
    TrainConfig c;
    env::EnvConfig grid = env::EnvConfig::pcp();
    grid.dim = 3;
    grid.max_steps = 6;
    c.game = env::GridGame::make(grid);
    c.env_name = "fuzz";
    c.model.hetnet.encoder_hidden = 4;
    c.model.hetnet.heads = 2;
    c.model.hetnet.head_dim = 2;
    c.model.commnet.hidden = 4;
    c.batch = 2;
    c.updates_per_epoch = 1;
    return c;
}

// One damaged copy of `good`: a few flipped bytes, a cut, an insertion, or an
// edit of one character inside the JSON header (where the numbers are).
std::string mutate(const std::string& good, size_t header_end, Rng& rng) {
    std::string s = good;
    const auto pick = [&](size_t n) { return size_t(rng.uniform() * double(n)) % std::max<size_t>(n, 1); };
    switch (pick(5)) {
        case 0:
            for (size_t k = 0, n = 1 + pick(4); k < n; ++k) s[pick(s.size())] ^= char(1 << pick(8));
            break;
        case 1: s.resize(pick(s.size())); break;
        case 2: s.insert(pick(s.size()), std::string(1 + pick(16), char(pick(256)))); break;
        default: {  // the header: a digit, quote, brace, colon or comma replaced
            static const char kChars[] = "0123456789-.e\"{}[]:, xnaf";
            const size_t at = 8 + pick(header_end - 8);
            s[at] = kChars[pick(sizeof kChars - 1)];
        }
    }
    return s;
}

// a plain write: the atomic one fsyncs, thousands of times
void put(const std::string& path, const std::string& content) {
    std::ofstream(path, std::ios::binary | std::ios::trunc) << content;
}

// A refusal is one clear line.
void check_message(const std::exception& e, int& refused) {
    const std::string m = e.what();
    INFO(m);
    REQUIRE_FALSE(m.empty());
    REQUIRE(m.find('\n') == std::string::npos);
    REQUIRE(m.size() < 600);
    ++refused;
}

}  // namespace

TEST_CASE("fuzz: thousands of damaged checkpoints load or are refused in one line, never crash", "[fuzz][checkpoint]") {
    const TrainConfig cfg = small();
    const std::string path = tmp_path("ckpt.safetensors");
    {
        Trainer t(cfg);
        t.epoch();
        t.save_checkpoint(path);
    }
    const std::string good = io::read_file(path);
    uint64_t n = 0;
    for (int i = 0; i < 8; ++i) n |= uint64_t(static_cast<unsigned char>(good[size_t(i)])) << (8 * i);
    Rng rng(2024);
    int loaded = 0, refused = 0;
    const auto start = std::chrono::steady_clock::now();
    for (int k = 0; k < 3000; ++k) {
        if (std::chrono::steady_clock::now() - start > std::chrono::seconds(60)) break;  // bounded on slow builds
        put(path, mutate(good, size_t(8 + n), rng));
        try {
            // what `eval --checkpoint` does, then what `train --resume` does
            const io::SafetensorsFile f = io::load_safetensors(path);
            const TrainConfig c = TrainConfig::from_metadata(f.metadata);
            Model m(c.game->team(), c.model, c.seed);
            io::load_params(f, path, m.params(), "optim.");
            Trainer t(c);
            t.load_checkpoint(path);
            ++loaded;
        } catch (const std::exception& e) {
            check_message(e, refused);
        }
    }
    INFO("loaded " << loaded << ", refused " << refused);
    REQUIRE(refused > 500);  // the mutations really damage the file (the checksum sees every data flip)
    std::remove(path.c_str());
}

TEST_CASE("fuzz: damaged config files expand or are refused in one line, never crash", "[fuzz][config]") {
    const std::string path = tmp_path("train.conf");
    const std::string good =
        "[train]\n# a recipe\nenv = pcp\nepochs = 3\nlr = 0.001\nbatch = \"8\"\nlr-decay = true\nno-comm = false\n";
    Rng rng(7);
    int expanded = 0, refused = 0;
    for (int k = 0; k < 3000; ++k) {
        put(path, mutate(good, good.size(), rng));
        std::vector<std::string> args = {"hetnet", "train", "--config", path, "--epochs", "5"};
        std::vector<char*> argv;
        for (std::string& a : args) argv.push_back(a.data());
        try {
            const std::vector<std::string> out = cli::expand_config(int(argv.size()), argv.data(), "train");
            REQUIRE(out.size() >= 4);
            REQUIRE(out[0] == "hetnet");
            ++expanded;
        } catch (const std::exception& e) {
            check_message(e, refused);
        }
    }
    INFO("expanded " << expanded << ", refused " << refused);
    REQUIRE(expanded > 100);
    REQUIRE(refused > 100);
    std::remove(path.c_str());
}

TEST_CASE("fuzz: damaged graph files load or are refused in one line, never crash", "[fuzz][graph]") {
    auto schema = std::make_shared<graph::Schema>();
    schema->add_node_type("paper");
    schema->add_node_type("author");
    const int writes = schema->add_edge_type("author", "writes", "paper");
    const int cites = schema->add_edge_type("paper", "cites", "paper");
    const graph::HeteroGraph g(schema, {4, 3}, {{writes, {0, 1, 2, 2}, {0, 1, 2, 3}}, {cites, {1, 2, 3}, {0, 0, 1}}});
    const std::string path = tmp_path("graph.txt");
    graph::save_graph(path, g);
    std::string good = io::read_file(path);
    good.resize(good.rfind("checksum"));  // a hand-written file: the parser itself reads every damage
    Rng rng(11);
    int loaded = 0, refused = 0;
    for (int k = 0; k < 3000; ++k) {
        put(path, mutate(good, good.size(), rng));
        try {
            const graph::HeteroGraph h = graph::load_graph(path);  // a graph, maybe not this one (no checksum)
            graph::save_graph(path + ".again", h);  // and a whole one: it saves and loads back alike
            const graph::HeteroGraph back = graph::load_graph(path + ".again");
            REQUIRE(back.schema().num_node_types() == h.schema().num_node_types());
            REQUIRE(back.schema().num_edge_types() == h.schema().num_edge_types());
            for (int r = 0; r < h.schema().num_edge_types(); ++r) REQUIRE(back.num_edges(r) == h.num_edges(r));
            ++loaded;
        } catch (const std::exception& e) {
            check_message(e, refused);
        }
    }
    INFO("loaded " << loaded << ", refused " << refused);
    REQUIRE(loaded > 50);
    REQUIRE(refused > 500);
    std::remove(path.c_str());
    std::remove((path + ".again").c_str());
}

TEST_CASE("fuzz: damaged start files of both games are read or refused in one line, never crash", "[fuzz][starts]") {
    for (const char* name : {"pcp", "fc"}) {
        INFO(name);
        const env::GamePtr game = env::preset(name).game();
        const std::string good = game->starts_csv(game->eval_starts(3));
        Rng rng(13);
        int read = 0, refused = 0;
        for (int k = 0; k < 2000; ++k) {
            try {
                const std::vector<env::Start> starts = game->parse_starts(mutate(good, good.size(), rng), "f.csv");
                env::VecEnv venv(*game, int(starts.size()), 1, false);
                venv.reset(starts);  // what was read is a start the game can play
                ++read;
            } catch (const std::exception& e) {
                check_message(e, refused);
            }
        }
        INFO("read " << read << ", refused " << refused);
        REQUIRE(read > 50);
        REQUIRE(refused > 200);
    }
}
