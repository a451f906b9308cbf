// cli/reproduce.cpp — `hetnet reproduce`: the paper's Table 1 with our runs (or the
// same table on the larger presets).
//
// Every (env, method, seed) is one `train` run in OUT/ENV/METHOD/seedK, then
// evaluated on both start sets (ours and the published ones); its numbers go
// to that folder's result.csv, written last, so a folder with result.csv is a
// finished run. Runs are handed to `jobs` worker threads from one queue; a
// re-run of the same command skips finished runs and resumes unfinished ones
// from their checkpoints. The recipe is in OUT/reproduce.json; a re-run with
// another recipe is refused.
#include "cli/train.h"

#include "parallel/comm.h"
#include "env/eval_set.h"
#include "env/presets.h"
#include "io/file.h"
#include "io/parse.h"
#include "io/json.h"
#include "io/metadata.h"
#include "rl/policy/learned_policy.h"

#include <nlohmann/json.hpp>

#include <omp.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <stop_token>
#include <thread>

namespace fs = std::filesystem;

namespace hn::cli {
namespace {

const std::vector<Method> kMethods = {
    {"commnet", "CommNet", rl::ModelKind::commnet, rl::CriticKind::per_class, true},
    {"ic3net", "IC3Net", rl::ModelKind::ic3net, rl::CriticKind::per_class, true},
    {"hetnet-centralized", "HetNet, centralized critic", rl::ModelKind::hetnet, rl::CriticKind::centralized, true},
    {"hetnet-per-class", "HetNet, per-class critic", rl::ModelKind::hetnet, rl::CriticKind::per_class, true},
    {"hetnet-per-agent", "HetNet, per-agent critic", rl::ModelKind::hetnet, rl::CriticKind::per_agent, true},
    {"hetnet-no-comm", "HetNet without communication (ablation, per-class critic)", rl::ModelKind::hetnet,
     rl::CriticKind::per_class, false},
};

const std::vector<std::string> kSets = {"ours", "published"};

struct Run {
    std::string env;
    const Method* method = nullptr;
    int seed = 1;
    std::string dir;
    std::map<std::string, rl::EvalResult> eval;  // by start set
    double seconds = 0;
    bool ok = false;
    std::string error;
};

env::GamePtr preset(const std::string& name) { return env::preset(name).game(); }

// What reproduce asks of each preset's game, asked once (reading a published set parses its CSV).
struct PresetFacts {
    bool published = false;  // it has a published start set
    int max_steps = 0;       // its episode limit
};
const PresetFacts* preset_facts(const std::string& e) {
    static const std::map<std::string, PresetFacts> facts = [] {
        std::map<std::string, PresetFacts> m;
        for (const env::Preset& p : env::presets()) {
            const env::GamePtr game = p.game();
            PresetFacts& f = m[p.name];
            f.max_steps = game->max_steps();
            try {
                f.published = !game->published_starts().empty();
            } catch (const std::invalid_argument&) {
                f.published = false;
            }
        }
        return m;
    }();
    const auto it = facts.find(e);
    return it == facts.end() ? nullptr : &it->second;
}

// Whether env `e` has start set `set`: ours always, published where the game has one.
bool has_set(const std::string& e, const std::string& set) {
    if (set == "ours") return true;
    const PresetFacts* f = preset_facts(e);
    return f && f->published;
}

// The paper's Table 1 (5x5, vision 0): reward and steps, mean +- std, on PP and PCP.
struct PaperRow {
    const char* method;
    const char* cells[2][2];  // [pp, pcp][reward, steps]; "" where the paper has no number
};
const PaperRow kPaper[] = {
    {"CommNet (paper)", {{"-0.33 +- 0.01", "9.53 +- 0.05"}, {"-0.40 +- 0.01", "11.03 +- 0.08"}}},
    {"IC3Net (paper)", {{"-0.33 +- 0.00", "9.43 +- 0.12"}, {"-0.40 +- 0.02", "11.23 +- 0.63"}}},
    {"HetNet, centralized critic (paper)", {{"-0.30 +- 0.03", "8.10 +- 0.35"}, {"-0.38 +- 0.01", "10.01 +- 0.39"}}},
    {"HetNet, per-class / per-agent critic (paper)", {{"", ""}, {"", "9.81"}}},
};
// The paper's best HetNet on an env (the curves' reference line), or < 0 where it has none.
double paper_hetnet_steps(const std::string& env) { return env == "pp" ? 8.10 : env == "pcp" ? 10.01 : -1.0; }

// The columns of result.csv and runs.csv; a file of 11 columns (before the bandwidth was
// counted) is read with the bits unknown (-1).
const char* kResultHeader =
    "env,method,seed,starts,episodes,avg_steps,se_steps,success_rate,avg_reward,se_reward,seconds,"
    "bits_per_agent_step,real_bits_per_agent_step";

std::string result_csv(const Run& r) {
    std::ostringstream os;
    os.precision(9);
    os << kResultHeader << "\n";
    for (const std::string& set : kSets) {
        if (!r.eval.count(set)) continue;  // a game without that set
        const rl::EvalResult& e = r.eval.at(set);
        os << r.env << "," << r.method->key << "," << r.seed << "," << set << "," << e.episodes << "," << e.avg_steps
           << "," << e.se_steps << "," << e.success_rate << "," << e.avg_reward << "," << e.se_reward << ","
           << r.seconds << "," << e.bits_per_agent_step << "," << e.real_bits_per_agent_step << "\n";
    }
    return os.str();
}

// The most steps an episode of env `e` lasts (0 for an env that is no preset).
int episode_limit(const std::string& e) {
    const PresetFacts* f = preset_facts(e);
    return f ? f->max_steps : 0;
}

// The comma-separated cells of one CSV row (a row of ours: no quoting).
std::vector<std::string> csv_cells(const std::string& row) {
    std::vector<std::string> c;
    std::stringstream ss(row);
    for (std::string cell; std::getline(ss, cell, ',');) c.push_back(cell);
    return c;
}

// Parses a result.csv's text (from result_csv()); false if it is not whole or not this run's:
// every row of r's env, method and seed, a known start set once, every figure in its range.
bool parse_result(Run& r, const std::string& text) {
    std::istringstream f(text);
    std::string line;
    std::getline(f, line);
    while (std::getline(f, line)) {
        const std::vector<std::string> c = csv_cells(line);
        if (c.size() != 11 && c.size() != 13) return false;
        rl::EvalResult e;
        e.env = c[0];
        e.policy = c[1];
        e.starts = c[3];
        long long episodes = 0;
        double* numbers[] = {&e.avg_steps, &e.se_steps, &e.success_rate, &e.avg_reward, &e.se_reward, &r.seconds,
                             &e.bits_per_agent_step, &e.real_bits_per_agent_step};
        if (!io::parse_long(c[4], episodes) || episodes < 1 || episodes > env::kEvalSetSize) return false;
        e.episodes = int(episodes);
        for (size_t k = 5; k < c.size(); ++k)
            if (!io::parse_finite(c[k], *numbers[k - 5])) return false;  // a result not whole: not finished
        if (e.env != r.env || e.policy != r.method->key || c[2] != std::to_string(r.seed) ||
            std::find(kSets.begin(), kSets.end(), e.starts) == kSets.end() || r.eval.count(e.starts))
            return false;  // another run's row, or a set twice
        const double limit = episode_limit(r.env);
        if (e.avg_steps < 0 || e.avg_steps > limit || e.se_steps < 0 || e.se_steps > limit || e.success_rate < 0 ||
            e.success_rate > 1 || e.se_reward < 0 || r.seconds < 0 || (c.size() == 13 && (e.bits_per_agent_step < 0 ||
                                                                                         e.real_bits_per_agent_step < 0)))
            return false;  // a figure no evaluation gives
        r.eval[e.starts] = e;
    }
    for (const std::string& set : kSets)
        if (has_set(r.env, set) && !r.eval.count(set)) return false;
    return true;
}

// Reads the result.csv of a finished run; false if it is missing or not whole.
bool read_result(Run& r) {
    const std::string path = r.dir + "/result.csv";
    std::error_code ec;
    if (!fs::exists(fs::symlink_status(path, ec))) return false;
    // anything but the regular file a run wrote (a link, a FIFO) is refused, never waited on
    return parse_result(r, io::read_file(path, 1 << 20, io::Links::refuse));
}

// The work queue's messages under mpirun: a process asks the root for a run (telling
// it how its last one went), the root answers with the run's index, or -1: no more.
constexpr int kAskTag = 11, kGiveTag = 12;

// A duration as 7m05s, or 2h03m05s from an hour on (reproduce's runs take minutes to hours).
std::string slow(double s) {
    char b[40];
    const long t = long(s);
    if (t >= 3600) std::snprintf(b, sizeof b, "%ldh%02ldm%02lds", t / 3600, t / 60 % 60, t % 60);
    else std::snprintf(b, sizeof b, "%ldm%02lds", t / 60, t % 60);
    return b;
}

struct Summary {
    double mean = 0, sd = 0, se = 0;
    int n = 0;
};

Summary summarise(const std::vector<double>& v) {
    Summary s;
    s.n = int(v.size());
    if (v.empty()) return s;
    for (double x : v) s.mean += x / double(v.size());
    for (double x : v) s.sd += (x - s.mean) * (x - s.mean);
    s.sd = v.size() > 1 ? std::sqrt(s.sd / double(v.size() - 1)) : 0.0;
    s.se = s.sd / std::sqrt(double(v.size()));
    return s;
}

// The recipe a folder was made with against this one, key by key: a key its file lacks was
// added to the recipe later, and the build that wrote the file ran at that key's default
// (`defaults`), so the file means that value. Returns "" when they agree, else what differs.
std::string recipe_difference(const std::string& old_text, const std::vector<std::pair<std::string, std::string>>& recipe,
                              const std::map<std::string, std::string>& defaults) {
    nlohmann::json old;
    try {
        old = nlohmann::json::parse(old_text);
    } catch (const nlohmann::json::exception&) {
        return "its reproduce.json is not JSON";
    }
    if (!old.is_object()) return "its reproduce.json is not a JSON object";
    auto text = [](const nlohmann::json& v) { return v.is_string() ? v.get<std::string>() : v.dump(); };
    for (const auto& [k, v] : recipe) {
        std::string there;
        if (old.contains(k)) there = text(old[k]);
        else if (defaults.count(k)) there = defaults.at(k);
        else return "its reproduce.json lacks '" + k + "'";
        if (there != v) return "'" + k + "' is " + there + " there, " + v + " here";
    }
    for (const auto& item : old.items())
        if (std::none_of(recipe.begin(), recipe.end(), [&](const auto& kv) { return kv.first == item.key(); }))
            return "its reproduce.json has '" + item.key() + "', which this build does not know";
    return "";
}

// The output directory made ready (created, locked, its recipe checked and written);
// the lock is held for the whole reproduction.
std::unique_ptr<io::DirLock> prepare_output(const std::string& out, const std::vector<std::pair<std::string, std::string>>& recipe,
                                            const std::string& recipe_text) {
    const std::string recipe_path = out + "/reproduce.json";
    std::error_code ec;
    const fs::file_status st = io::output_dir_status(out, "reproduce: --out");
    if (fs::exists(st) && !fs::is_directory(out, ec))
        throw std::invalid_argument("reproduce: '" + io::printable(out) + "' exists and is not a directory; choose another --out");
    io::make_output_dir(out, "reproduce");
    auto lock = std::make_unique<io::DirLock>(out);
    io::remove_stale_temps(out);
    if (!io::holds_nothing_but_lock(out)) {
        std::string old, why;
        try {
            old = io::read_file(recipe_path, 1 << 20);
        } catch (const std::exception&) {
            why = "it has no reproduce.json";
        }
        if (why.empty()) why = recipe_difference(old, recipe, rl::TrainConfig{}.to_metadata());
        if (!why.empty())
            throw std::invalid_argument("reproduce: '" + out + "' holds another reproduction (" + why +
                                        "); choose another --out, or repeat its settings");
    }
    io::write_file_atomic(recipe_path, recipe_text);
    return lock;
}

// A count in a method key or a curriculum stage: 1 to max_digits decimal digits, else -1.
int count_of(const std::string& t, size_t max_digits) {
    const bool digits = !t.empty() && t.size() <= max_digits &&
                        std::all_of(t.begin(), t.end(), [](char ch) { return ch >= '0' && ch <= '9'; });
    return digits ? std::atoi(t.c_str()) : -1;
}

// The run's grid at a curriculum stage's size and episode limit (validated: throws when the
// team does not fit).
env::GamePtr stage_game(const env::Game& run_game, const CurriculumStage& stage) {
    env::EnvConfig grid = dynamic_cast<const env::GridGame&>(run_game).config();
    grid.dim = stage.dim;
    grid.max_steps = stage.max_steps;
    return env::GridGame::make(grid);
}

// A run into `dir`: resumed from its checkpoint, or started there afresh (a run that died
// before its first checkpoint starts again).
void train_into(TrainOptions& t, const std::string& dir) {
    if (fs::exists(dir + "/checkpoint.safetensors")) {
        t.resume = dir;
        t.epochs_given = true;
    } else {
        fs::remove_all(dir);
        t.out = dir;
    }
}

}  // namespace

std::vector<CurriculumStage> parse_curriculum(const std::string& text) {
    const std::string allowed = "give DIM:STEPS:EPOCHS per stage, comma-separated, e.g. 5:80:100,10:80:100 (grid side "
                                "2..1000, episode limit 1..100000, epochs 1..1000000)";
    std::vector<CurriculumStage> stages;
    std::stringstream in(text);
    std::string item;
    auto number = [&](const std::string& t, int lo, int hi) {
        const int v = count_of(t, 7);
        if (v < lo || v > hi) throw std::invalid_argument("--curriculum: '" + text + "': " + allowed);
        return v;
    };
    while (std::getline(in, item, ',')) {
        const size_t a = item.find(':'), b = a == std::string::npos ? a : item.find(':', a + 1);
        if (b == std::string::npos || item.find(':', b + 1) != std::string::npos)
            throw std::invalid_argument("--curriculum: stage '" + item + "': " + allowed);
        stages.push_back({number(item.substr(0, a), 2, 1000), number(item.substr(a + 1, b - a - 1), 1, 100000),
                          number(item.substr(b + 1), 1, 1000000)});
    }
    if (stages.empty() || text.back() == ',') throw std::invalid_argument("--curriculum: '" + text + "': " + allowed);
    return stages;
}

std::string curriculum_text(const std::vector<CurriculumStage>& stages) {
    std::string t;
    for (const CurriculumStage& s : stages)
        t += (t.empty() ? "" : ",") + std::to_string(s.dim) + ":" + std::to_string(s.max_steps) + ":" + std::to_string(s.epochs);
    return t;
}

std::string log_progress(const std::string& log_csv, int epochs) {
    std::string text;
    try {  // as the run's own file: regular (a FIFO would block), not through a link
        text = io::read_file(log_csv, kMaxCsvBytes, io::Links::refuse);
    } catch (const std::exception&) {
        return "starting";  // not written yet
    }
    // the last complete row: a writer may be half-way through the next one
    const size_t end = text.rfind('\n');
    if (end == std::string::npos) return "starting";
    const size_t before = end == 0 ? std::string::npos : text.rfind('\n', end - 1);
    const size_t begin = before == std::string::npos ? 0 : before + 1;
    const std::vector<std::string> c = csv_cells(text.substr(begin, end - begin));
    long long epoch = 0;
    double steps = 0, success = 0;
    if (c.size() < 5 || !io::parse_long(c[0], epoch) || !io::parse_finite(c[3], steps) ||
        !io::parse_finite(c[4], success))
        return "starting";  // the header alone, or not a row of ours
    char b[96];
    std::snprintf(b, sizeof b, "epoch %lld/%d, %.2f steps, %.0f%% finished", epoch, epochs, steps, 100 * success);
    return b;
}

std::string method_keys() {
    std::string keys;
    for (const Method& m : kMethods) keys += (keys.empty() ? "" : ", ") + m.key;
    return keys;
}

Method parse_method(const std::string& key) {
    // a trailing -warmW: the bits for the last W epochs only
    int warm = 0;
    std::string base_key = key;
    if (const size_t at = key.rfind("-warm"); at != std::string::npos && key.find("-b") < at) {
        warm = count_of(key.substr(at + 5), 6);
        if (warm < 1)
            throw std::invalid_argument("method '" + key + "': the epochs after '-warm' must be a whole number from 1 to 999999");
        base_key = key.substr(0, at);
    }
    // then a trailing -decH: HetNet's receivers decode the bits through an MLP of H hidden units
    int decoder = 0;
    if (const size_t at = base_key.rfind("-dec"); at != std::string::npos) {
        decoder = count_of(base_key.substr(at + 4), 4);
        if (decoder < 1 || decoder > 4096)
            throw std::invalid_argument("method '" + key + "': the hidden units after '-dec' must be a whole number "
                                        "from 1 to 4096");
        base_key = base_key.substr(0, at);
    }
    auto decoder_check = [&](const Method& m, bool binary) {
        if (m.kind != rl::ModelKind::hetnet)
            throw std::invalid_argument("method '" + key + "': '-dec' shapes HetNet's decoders of the bits; " + m.key +
                                        " broadcasts its hidden state, decoded by no one");
        if (!binary)
            throw std::invalid_argument("method '" + key + "': '-dec' shapes the decoder of the bits, and this "
                                        "method sends none (give bits on some layer before it: -bM or -b0-lastL)");
    };
    for (const Method& m : kMethods) {
        if (base_key == m.key) {
            if (decoder > 0) decoder_check(m, false);
            if (warm > 0) break;  // -warm needs bits
            return m;
        }
        const std::string head = m.key + "-b";
        if (base_key.rfind(head, 0) != 0) continue;
        std::string rest = base_key.substr(head.size());
        Method b = m;
        for (layers::Binarize kind : {layers::Binarize::ste, layers::Binarize::relaxed}) {
            const std::string tail = std::string("-") + rl::to_string(kind);
            if (rest.size() > tail.size() && rest.compare(rest.size() - tail.size(), tail.size(), tail) == 0) {
                b.binarize = kind;
                rest.resize(rest.size() - tail.size());
                break;
            }
        }
        if (const size_t at = rest.find("-last"); at != std::string::npos) {
            const std::string last = rest.substr(at + 5);
            b.last_bits = count_of(last, 2);
            if (m.kind != rl::ModelKind::hetnet)
                throw std::invalid_argument("method '" + key + "': '-last' is HetNet's (its last HetGAT layer); " +
                                            m.key + " broadcasts one message per step");
            if (b.last_bits < 0 || b.last_bits > 64 || (b.last_bits == 0 && last != "0"))
                throw std::invalid_argument("method '" + key + "': the bits after '-last' must be a whole number from 0 "
                                            "(real-valued) to 64");
            rest.resize(at);
        }
        b.bits = count_of(rest, 2);
        if (b.bits < 0 || b.bits > 64 || (b.bits == 0 && !(rest == "0" && b.last_bits > 0)))
            throw std::invalid_argument("method '" + key + "': the bits after '-b' must be a whole number from 1 to 64 "
                                        "(0 only before -lastL with L >= 1: bits on the last layer only)");
        if (b.last_bits == b.bits) b.last_bits = -1;
        b.key = key;
        rl::ModelConfig mc;
        mc.kind = m.kind;
        mc.set_messages(b.bits, b.binarize, 1.0);
        mc.hetnet.last_layer_bits = b.last_bits;
        if (decoder > 0) decoder_check(m, mc.hetnet.binary(0));
        b.decoder_hidden = mc.hetnet.bit_decoder_hidden = decoder;
        b.name = m.name + ", " + mc.message_kind();
        b.warm_epochs = warm;
        if (warm > 0) b.name += ", the last " + std::to_string(warm) + " epochs after real-valued ones";
        return b;
    }
    throw std::invalid_argument("unknown method '" + key + "' (allowed: " + method_keys() +
                                ", each optionally with -bM, -bM-ste or -bM-relaxed for M-bit messages (HetNet: "
                                "-bM-lastL for L bits on its last layer, 0 = real-valued there, and -decH for MLP "
                                "decoders of H hidden units), then -warmW for bits in the last W epochs only)");
}

int run_reproduce(const ReproduceOptions& opt) {
    parallel::Comm& comm = opt.comm ? *opt.comm : parallel::single_process();
    const bool root = comm.root(), job = comm.size() > 1;
    if (opt.seeds < 1) throw parallel::JobError("reproduce: seeds must be at least 1");
    if (opt.jobs < 1) throw parallel::JobError("reproduce: jobs must be at least 1");
    if (job && opt.jobs != 1)
        throw parallel::JobError("reproduce: under mpirun every process trains one run at a time; give more processes "
                             "(-np) instead of --jobs " + std::to_string(opt.jobs));
    std::vector<Method> method_list;  // in the order asked (default: the real-valued six)
    try {
        if (opt.methods.empty()) method_list = kMethods;
        for (const std::string& k : opt.methods)
            if (std::none_of(method_list.begin(), method_list.end(), [&](const Method& m) { return m.key == k; }))
                method_list.push_back(parse_method(k));
    } catch (const std::invalid_argument& e) {
        throw parallel::JobError(std::string("reproduce: ") + e.what());
    }
    std::vector<const Method*> methods;
    for (const Method& m : method_list) {
        if (m.warm_epochs >= opt.base.epochs)
            throw parallel::JobError("reproduce: method '" + m.key + "' takes bits for its last " +
                                     std::to_string(m.warm_epochs) + " epochs, but the runs have " +
                                     std::to_string(opt.base.epochs) + " (--epochs): give fewer after -warm");
        methods.push_back(&m);
    }
    for (const std::string& e : opt.envs)
        if (!env::find_preset(e))
            throw parallel::JobError("reproduce: unknown env '" + e + "' (allowed: " + env::preset_list() + ")");
    if (!opt.curriculum.empty()) {
        std::string grids;
        for (const std::string& p : env::preset_names())
            if (dynamic_cast<const env::GridGame*>(preset(p).get())) grids += (grids.empty() ? "" : ", ") + p;
        for (const std::string& e : opt.envs) {
            const env::GamePtr game = preset(e);
            if (!dynamic_cast<const env::GridGame*>(game.get()))
                throw parallel::JobError("reproduce: --curriculum changes a grid's size; '" + e +
                                         "' is not a grid game (allowed with it: " + grids + ")");
            for (const CurriculumStage& st : opt.curriculum) try {  // the team must fit every stage's grid
                stage_game(*game, st);
            } catch (const std::exception& x) {
                throw parallel::JobError("reproduce: --curriculum stage " + curriculum_text({st}) + " on " + e + ": " + x.what());
            }
        }
        for (const Method* m : methods)
            if (m->warm_epochs > 0)
                throw parallel::JobError("reproduce: --curriculum and the warm method '" + m->key +
                                         "' both choose where a run starts: use one of them");
    }
    const bool gumbel = std::any_of(methods.begin(), methods.end(), [](const Method* m) { return m->gumbel_bits(); });
    if (opt.base.bit_entropy_coef != 0 && !gumbel)
        throw parallel::JobError("reproduce: --bit-entropy-coef penalises Gumbel-Softmax bits, and none of the methods "
                                 "sends them (give a -bM method, e.g. hetnet-per-class-b16)");
    if (opt.base.model.hetnet.bit_noise != 1.0 && !gumbel)
        throw parallel::JobError("reproduce: --bit-noise scales the noise of Gumbel-Softmax bits, and none of the "
                                 "methods sends them (give a -bM method, e.g. hetnet-per-class-b16)");
    // HetNet with bits on some layer from `from` on: what --bit-decoder-hidden (0) and
    // --bit-stop-gradient (1) act on
    auto hetnet_bits = [&](const Method* m, int from) {
        rl::HetNetConfig h = opt.base.model.hetnet;
        h.message_bits = m->bits;
        h.last_layer_bits = m->last_bits;
        return m->kind == rl::ModelKind::hetnet && h.binary(from);
    };
    auto any_bits = [&](int from) {
        return std::any_of(methods.begin(), methods.end(), [&](const Method* m) { return hetnet_bits(m, from); });
    };
    if (opt.base.model.hetnet.bit_decoder_hidden != 0)
        for (const Method* m : methods)
            if (m->decoder_hidden > 0)
                throw parallel::JobError("reproduce: method '" + m->key + "' names its decoder (-dec) and "
                                         "--bit-decoder-hidden gives every method's: use one of them");
    if (opt.base.model.hetnet.bit_decoder_hidden != 0 && !any_bits(0))
        throw parallel::JobError("reproduce: --bit-decoder-hidden shapes the decoder of HetNet's bits, and none of the "
                                 "methods is HetNet with bits (give a -bM method, e.g. hetnet-per-class-b16)");
    if (opt.base.model.hetnet.bit_stop_gradient && !any_bits(1))
        throw parallel::JobError("reproduce: --bit-stop-gradient acts on the bits of HetNet's layers after the first, "
                                 "and none of the methods sends them (give a -bM method, e.g. hetnet-per-class-b16)");

    // the recipe, recorded; a re-run must use the same one
    const rl::TrainConfig& base = opt.base;
    std::vector<std::pair<std::string, std::string>> recipe;
    for (auto& [k, v] : base.to_metadata())
        if (k.rfind("env", 0) != 0 && k != "model" && k != "critic" && k != "comm" && k != "seed" &&
            k != "message_bits" && k != "last_layer_bits" && k != "binarize")  // these are the method's
            recipe.emplace_back(k, v);
    recipe.emplace_back("eval_episodes", std::to_string(opt.eval_episodes));
    if (!opt.curriculum.empty()) recipe.emplace_back("curriculum", curriculum_text(opt.curriculum));
    recipe.emplace_back("baselines", "CommNet and IC3Net: their published loss, gae_lambda 1 (Monte-Carlo returns) and "
                                     "value_coef 0.01");
    io::JsonObject recipe_json;
    for (const auto& [k, v] : recipe) {
        if (k == "eval_episodes") recipe_json.add(k, opt.eval_episodes);
        else recipe_json.add(k, v);
    }
    const std::string recipe_text = recipe_json.str() + "\n";
    std::unique_ptr<io::DirLock> lock;  // one reproduction per directory at a time
    std::string setup_error;
    if (root) try {
        lock = prepare_output(opt.out, recipe, recipe_text);
    } catch (const std::exception& e) {
        if (!job) throw;
        setup_error = e.what();
    }
    parallel::agree(comm, setup_error, "the reproduction's set-up");

    std::vector<Run> runs;
    // seed-major order: an interrupted reproduction has whole seeds of every cell
    for (int seed = 1; seed <= opt.seeds; ++seed)
        for (const std::string& e : opt.envs)
            for (const Method* m : methods) {
                Run r;
                r.env = e;
                r.method = m;
                r.seed = seed;
                r.dir = opt.out + "/" + e + "/" + m->key + "/seed" + std::to_string(seed);
                runs.push_back(r);
            }
    std::mutex print;
    // one lock per shared first stage (warm methods): two runs of one seed never train it at once
    std::mutex locks_guard;
    std::map<std::string, std::mutex> stage_locks;
    auto lock_of = [&](const std::string& dir) {
        std::mutex* m;
        {
            std::lock_guard<std::mutex> g(locks_guard);
            m = &stage_locks[dir];
        }
        return std::unique_lock<std::mutex>(*m);
    };
    int done_before = 0;
    if (root)
        for (Run& r : runs) {
            if (read_result(r)) {
                r.ok = true, ++done_before;
            } else if (std::error_code ec; fs::exists(fs::symlink_status(r.dir + "/result.csv", ec))) {
                r.eval.clear();
                std::fprintf(stderr, "reproduce: %s/result.csv is cut, edited or another run's: that run is finished again\n",
                             io::printable(r.dir).c_str());
            }
        }
    if (root)
        std::fprintf(stderr, "reproduce: %zu run%s (%d finished before), %d at a time, %d thread(s) each -> %s\n",
                     runs.size(), runs.size() == 1 ? "" : "s", done_before, job ? comm.size() : opt.jobs, opt.threads, io::printable(opt.out).c_str());
    std::atomic<size_t> next{0};
    std::atomic<int> finished{done_before};
    const auto t_start = std::chrono::steady_clock::now();
    // what each run under way trains now (the run, or one of its stages), for the progress lines
    struct Doing {
        std::string what, dir;  // "pcp10 HetNet, per-class critic seed 1, stage 1 of 2 (5x5)"; its folder
        int epochs = 0;
        std::chrono::steady_clock::time_point since;  // the run's start
    };
    std::mutex doing_mu;
    std::map<size_t, Doing> doing;  // by the run's index
    auto now_doing = [&](const Run& r, const std::string& part, const std::string& dir, int epochs) {
        std::lock_guard<std::mutex> g(doing_mu);
        auto [it, fresh] = doing.try_emplace(size_t(&r - runs.data()));
        if (fresh) it->second.since = std::chrono::steady_clock::now();
        it->second.what = r.env + " " + r.method->name + " seed " + std::to_string(r.seed) + part;
        it->second.dir = dir;
        it->second.epochs = epochs;
    };
    // one run, start to finish: train, evaluate on both sets, write result.csv last
    auto run_one = [&](Run& r) {
        const auto t0 = std::chrono::steady_clock::now();
        try {
            TrainOptions t;
            t.cfg = base;
            t.cfg.env_name = r.env;
            t.cfg.game = preset(r.env);
            t.cfg.model.kind = r.method->kind;
            t.cfg.model.hetnet.critic = r.method->critic;
            t.cfg.model.hetnet.comm = r.method->comm;
            // --bit-noise, like --bit-entropy-coef, is for the methods that sample Gumbel-Softmax bits
            t.cfg.model.set_messages(r.method->bits, r.method->binarize, base.model.hetnet.gumbel_tau,
                                     r.method->gumbel_bits() ? base.model.hetnet.bit_noise : 1.0);
            t.cfg.model.hetnet.last_layer_bits = r.method->last_bits;
            if (r.method->decoder_hidden > 0) t.cfg.model.hetnet.bit_decoder_hidden = r.method->decoder_hidden;
            if (!hetnet_bits(r.method, 0)) t.cfg.model.hetnet.bit_decoder_hidden = 0;  // HetNet's bits only
            if (!hetnet_bits(r.method, 1)) t.cfg.model.hetnet.bit_stop_gradient = false;  // its later layers' only
            // --bit-entropy-coef penalises Gumbel-Softmax bits; the folder's other methods have none
            if (!r.method->gumbel_bits()) t.cfg.bit_entropy_coef = 0;
            t.cfg.seed = uint64_t(r.seed);
            if (r.method->kind != rl::ModelKind::hetnet) {  // the baselines' published loss
                t.cfg.gae_lambda = 1.0;
                t.cfg.value_coef = 0.01;
            }
            t.threads = opt.threads;
            t.eval_episodes = opt.eval_episodes;
            t.eval_given = true;
            t.quiet = t.silent = true;
            // the curriculum's stages first, each from the last one's checkpoint (shared by nothing:
            // every run has its own), then the run from the last stage's
            for (size_t k = 0; k < opt.curriculum.size(); ++k) {
                const CurriculumStage& stage = opt.curriculum[k];
                const std::string sdir = opt.out + "/" + r.env + "/" + r.method->key + "-curriculum/seed" +
                                         std::to_string(r.seed) + "/stage" + std::to_string(k);
                if (!fs::exists(sdir + "/eval.json")) {
                    TrainOptions b = t;
                    b.cfg.game = stage_game(*t.cfg.game, stage);
                    b.cfg.env_name = r.env + "-" + std::to_string(stage.dim) + "x" + std::to_string(stage.dim);
                    b.cfg.epochs = stage.epochs;
                    now_doing(r, ", stage " + std::to_string(k + 1) + " of " + std::to_string(opt.curriculum.size()) + " (" +
                                     std::to_string(stage.dim) + "x" + std::to_string(stage.dim) + ")",
                              sdir, stage.epochs);
                    train_into(b, sdir);
                    if (run_train(b, nullptr) != 0) throw std::runtime_error("training failed (see " + sdir + ")");
                }
                t.cfg.init_from = sdir + "/checkpoint.safetensors";  // the next stage's start, or the run's
            }
            if (r.method->warm_epochs > 0) {
                // first the real-valued model for the epochs before (shared by every warm method of
                // this seed with the same split), then the bits from its parameters
                const int first = base.epochs - r.method->warm_epochs;
                const std::string real_key = r.method->key.substr(0, r.method->key.find("-b"));  // "hetnet-per-class"
                const std::string bdir = opt.out + "/" + r.env + "/" + real_key + "-first" +
                                         std::to_string(first) + "/seed" + std::to_string(r.seed);
                std::unique_lock<std::mutex> hold = lock_of(bdir);
                if (!fs::exists(bdir + "/eval.json")) {
                    TrainOptions b = t;
                    b.cfg.model.drop_bits();
                    b.cfg.bit_entropy_coef = 0;
                    b.cfg.epochs = first;
                    now_doing(r, ", its real-valued first " + std::to_string(first) + " epochs", bdir, first);
                    train_into(b, bdir);
                    if (run_train(b, nullptr) != 0) throw std::runtime_error("training failed (see " + bdir + ")");
                }
                t.cfg.epochs = r.method->warm_epochs;
                t.cfg.init_from = bdir + "/checkpoint.safetensors";  // train records it as an absolute path
            }
            now_doing(r, "", r.dir, t.cfg.epochs);
            train_into(t, r.dir);
            rl::EvalResult ours;
            if (run_train(t, &ours) != 0) throw std::runtime_error("training failed (see " + r.dir + ")");
            r.eval["ours"] = ours;
            rl::LoadedModel lm = rl::load_model(r.dir + "/checkpoint.safetensors");
            rl::LearnedPolicy policy(*lm.model, lm.cfg.seed);
            if (has_set(r.env, "published"))
                r.eval["published"] = rl::evaluate(*lm.cfg.game, policy, env::load_starts(*lm.cfg.game, "published"),
                                                   lm.cfg.seed, r.env, "published");
            r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            io::write_file_atomic(r.dir + "/result.csv", result_csv(r));
            r.ok = true;
        } catch (const std::exception& e) {
            r.error = e.what();
        }
        std::lock_guard<std::mutex> g(doing_mu);
        doing.erase(size_t(&r - runs.data()));
    };
    // every --progress-every seconds a line per run under way: its epoch, steps and finished
    // episodes; its destructor stops and joins it also when an MPI fault throws out of the loops below
    std::jthread monitor;
    if (!opt.table_only && opt.progress_every > 0)
        monitor = std::jthread([&](std::stop_token stop) {
            std::mutex m;
            std::condition_variable_any wake;  // woken only by the stop request
            std::unique_lock<std::mutex> lk(m);
            while (!wake.wait_for(lk, stop, std::chrono::duration<double>(opt.progress_every), [] { return false; }) &&
                   !stop.stop_requested()) {
                std::vector<std::string> lines;
                {
                    std::lock_guard<std::mutex> g(doing_mu);
                    const auto now = std::chrono::steady_clock::now();
                    for (const auto& [i, d] : doing)
                        lines.push_back("  ...    " + d.what + ": " + log_progress(d.dir + "/log.csv", d.epochs) + "; run " +
                                        slow(std::chrono::duration<double>(now - d.since).count()));
                }
                std::lock_guard<std::mutex> g(print);
                for (const std::string& l : lines) std::fprintf(stderr, "%s\n", l.c_str());
            }
        });
    auto announce = [&](const Run& r, int rank) {
        std::lock_guard<std::mutex> lock(print);
        std::fprintf(stderr, "  start  %s %s seed %d%s%s\n", r.env.c_str(), r.method->name.c_str(), r.seed,
                     fs::exists(r.dir + "/checkpoint.safetensors") ? " (resuming)" : "",
                     job ? (" on rank " + std::to_string(rank)).c_str() : "");
    };
    auto report = [&](Run& r) {
        const int k = ++finished;
        const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
        std::lock_guard<std::mutex> lock(print);
        if (r.ok) {
            char published[64] = "";
            if (r.eval.count("published"))
                std::snprintf(published, sizeof published, ", %.2f (published)", r.eval.at("published").avg_steps);
            std::fprintf(stderr, "  [%d/%zu] %s %s seed %d: %.2f steps (ours)%s in %s; %s elapsed\n", k, runs.size(),
                         r.env.c_str(), r.method->name.c_str(), r.seed, r.eval.at("ours").avg_steps, published,
                         slow(r.seconds).c_str(), slow(el).c_str());
        }
        else
            std::fprintf(stderr, "  [%d/%zu] %s %s seed %d FAILED: %s\n", k, runs.size(), r.env.c_str(),
                         r.method->name.c_str(), r.seed, r.error.c_str());
    };
    // the next unfinished run's index from the shared counter, or runs.size()
    auto take = [&]() {
        size_t i = next++;
        while (i < runs.size() && runs[i].ok) i = next++;
        return std::min(i, runs.size());
    };
    auto worker = [&]() {
        omp_set_num_threads(std::max(1, opt.threads));
        for (size_t i = take(); i < runs.size(); i = take()) {
            announce(runs[i], 0);
            run_one(runs[i]);
            report(runs[i]);
        }
    };
    if (opt.table_only) {
        // train nothing: the table from the runs finished before
    } else if (!job) {
        std::vector<std::thread> pool;
        for (int j = 0; j < std::min<int>(opt.jobs, int(runs.size())); ++j) pool.emplace_back(worker);
        for (std::thread& t : pool) t.join();
    } else if (root) {
        // the queue: the root trains runs on a thread of its own and answers the others' asks
        std::thread own(worker);
        for (int left = comm.size() - 1; left > 0;) {
            auto [from, msg] = comm.receive_any(kAskTag);
            if (!msg.empty()) {  // "index\n" + the result.csv of its last run, or "index\n!" + the error
                const size_t nl = msg.find('\n');
                Run& r = runs.at(std::stoul(msg.substr(0, nl)));
                const std::string body = msg.substr(nl + 1);
                if (!body.empty() && body[0] == '!') r.error = body.substr(1);
                else if (!(r.ok = parse_result(r, body))) r.error = "its result could not be read";
                report(r);
            }
            const size_t i = take();
            if (i < runs.size()) announce(runs[i], from);
            else --left;
            comm.send(from, kGiveTag, i < runs.size() ? std::to_string(i) : "-1");
        }
        own.join();
    } else {
        omp_set_num_threads(std::max(1, opt.threads));
        for (std::string msg;;) {
            comm.send(0, kAskTag, msg);
            const long i = std::stol(comm.receive(0, kGiveTag));
            if (i < 0) break;
            Run& r = runs.at(size_t(i));
            run_one(r);
            msg = std::to_string(i) + "\n" + (r.ok ? result_csv(r) : "!" + r.error);
        }
    }
    monitor = std::jthread();  // stops and joins it: training is over
    if (!root) return 0;  // the root writes the table

    // ---- the table, per start set, in the paper's layout
    std::map<std::string, std::map<std::string, rl::EvalResult>> refs;  // set -> "env/policy"
    for (const std::string& set : kSets)
        for (const std::string& e : opt.envs) {
            if (!has_set(e, set)) continue;
            const env::GamePtr game = preset(e);
            const auto starts = env::load_starts(*game, set, set == "ours" ? opt.eval_episodes : 0);
            for (const std::string& p : env::reference_policies(*game))
                refs[set][e + "/" + p] = rl::evaluate(*game, *env::reference_policy(p, *game), starts, 1, e, set);
        }
    auto cell = [&](const std::string& set, const Method* m, const std::string& e, bool steps) {
        std::vector<double> v;
        if (!has_set(e, set)) return std::string("-");
        for (const Run& r : runs)
            if (r.ok && r.method == m && r.env == e) v.push_back(steps ? r.eval.at(set).avg_steps : r.eval.at(set).avg_reward);
        if (v.empty()) return std::string("(not run)");
        const Summary s = summarise(v);
        char b[128];
        // one seed has no spread: its value alone (a "+- 0.00" would claim one)
        if (s.n == 1) std::snprintf(b, sizeof b, "%.2f", s.mean);
        else if (steps) std::snprintf(b, sizeof b, "%.2f +- %.2f (se %.2f)", s.mean, s.sd, s.se);
        else std::snprintf(b, sizeof b, "%.2f +- %.2f", s.mean, s.sd);
        std::string text(b);
        if (s.n < opt.seeds) text += " [" + std::to_string(s.n) + " of " + std::to_string(opt.seeds) + " seeds]";
        return text;
    };
    // bits per agent per step, mean over seeds, and how many times fewer than real-valued messages
    auto bits_cell = [&](const std::string& set, const Method* m, const std::string& e) {
        double sent = 0, real = 0;
        int n = 0;
        for (const Run& r : runs)
            if (r.ok && r.method == m && r.env == e && r.eval.count(set) && r.eval.at(set).bits_per_agent_step >= 0) {
                sent += r.eval.at(set).bits_per_agent_step;
                real += r.eval.at(set).real_bits_per_agent_step;
                ++n;
            }
        if (n == 0) return std::string("");
        sent /= n, real /= n;
        char b[96];
        if (sent == 0) std::snprintf(b, sizeof b, "0");
        else if (m->bits == 0 && m->last_bits <= 0) std::snprintf(b, sizeof b, "%.0f", sent);
        else std::snprintf(b, sizeof b, real / sent < 10 ? "%.1f (%.1fx fewer)" : "%.1f (%.0fx fewer)", sent, real / sent);
        return std::string(b);
    };
    bool paper_setting = true;  // every env one of the paper's two
    std::string limits, files, published_files;
    std::vector<int> limit_list;
    for (const std::string& e : opt.envs) {
        const env::GamePtr game = preset(e);
        paper_setting = paper_setting && (e == "pp" || e == "pcp") && opt.curriculum.empty();
        const int limit = base.segment > 0 ? base.segment : game->max_steps();
        if (std::find(limit_list.begin(), limit_list.end(), limit) == limit_list.end()) {
            limit_list.push_back(limit);
            limits += (limits.empty() ? "" : " / ") + std::to_string(limit);
        }
        const env::GridGame* grid = dynamic_cast<const env::GridGame*>(game.get());
        if (!grid) {
            const auto st = game->settings();
            const std::string d = st.count("dim") ? st.at("dim") : "";
            files += std::string(files.empty() ? "" : ", ") + e + (d.empty() ? "" : "_" + d + "x" + d) + ".csv";
            continue;
        }
        const env::EnvConfig& cfg = grid->config();
        const std::string dims = std::to_string(cfg.dim) + "x" + std::to_string(cfg.dim);
        files += std::string(files.empty() ? "" : ", ") + (cfg.n_capture ? "pcp_" : "pp_") + dims + ".csv";
        if (const env::PublishedSet* pub = env::published_set(cfg))
            published_files += std::string(published_files.empty() ? "" : ", ") + "published_" + pub->name + ".csv";
    }
    auto upper = [](std::string e) {
        for (char& ch : e) ch = char(std::toupper(static_cast<unsigned char>(ch)));
        return e;
    };
    std::ostringstream md;
    if (paper_setting) md << "# Reproduction of the paper's Table 1 (5x5 grid, vision 0, max 80 steps)\n\n";
    else {
        md << "# HetNet and its baselines beyond the paper's setting\n\n";
        for (const std::string& e : opt.envs) md << "- " << upper(e) << ": " << env::preset(e).summary << "\n";
        md << "\n";
    }
    md << "Each method: " << opt.seeds << (opt.seeds == 1 ? " seed x " : " seeds x ") << base.epochs << " epochs x " << base.updates_per_epoch
       << " updates x " << base.batch << " worlds x " << limits
       << " steps (segments), the same recipe and budget for every method (`reproduce.json`), except that CommNet "
       << "and IC3Net keep their published loss (Monte-Carlo returns, value weight 0.01; with HetNet's GAE and "
       << "value weight 0.5 their shared trunk did not learn). Cells: mean +- std over seeds "
       << "of each run's average over the evaluation episodes, sampled actions; (se: the standard error of that mean "
       << "over seeds). Reference policies are deterministic except random. Bits per agent-step: what each agent "
       << "sent its teammates per step, counted from the messages the model transmitted (a float is 32 bits; "
       << "binary messages sampled, as trained), and how many times fewer than the same model with real-valued "
       << "messages.";
    if (base.model.hetnet.gumbel_tau != 1.0)
        md << " The Gumbel-Softmax bits are trained at temperature " << io::format_double(base.model.hetnet.gumbel_tau)
           << " (`--gumbel-tau`; 1 by default).";
    if (base.bit_entropy_coef != 0)
        md << " The sampled bits' mean entropy is added to the loss, its weight rising from 0 to "
           << io::format_double(base.bit_entropy_coef) << " over the run (`--bit-entropy-coef`).";
    if (base.model.hetnet.bit_noise != 1.0)
        md << " The Gumbel-Softmax bits' noise is scaled by " << io::format_double(base.model.hetnet.bit_noise)
           << " (`--bit-noise`) in training and evaluation" << (base.model.hetnet.bit_noise == 0 ? ": deterministic bits" : "")
           << ".";
    if (base.model.hetnet.bit_decoder_hidden != 0)
        md << " HetNet's receivers decode the bits through an MLP of " << base.model.hetnet.bit_decoder_hidden
           << " hidden units (`--bit-decoder-hidden`) instead of one Linear.";
    if (base.model.hetnet.bit_stop_gradient)
        md << " The bits of HetNet's layers after the first send no gradient into the layer before "
              "(`--bit-stop-gradient`).";
    md << "\n\n";
    if (!opt.curriculum.empty()) {
        md << "Before each run, a curriculum (`--curriculum " << curriculum_text(opt.curriculum)
           << "`), the same for every method: the same team";
        for (size_t k = 0; k < opt.curriculum.size(); ++k) {
            const CurriculumStage& st = opt.curriculum[k];
            md << (k == 0 ? " on a " : ", then a ") << st.dim << "x" << st.dim << " grid (" << st.max_steps
               << " steps) for " << st.epochs << (st.epochs == 1 ? " epoch" : " epochs");
        }
        md << ", each stage from the last one's checkpoint (`ENV/METHOD-curriculum/seedK/stageN`), the run from "
           << "the last stage's; the epochs above are the run's own, after the stages.\n\n";
    }
    for (const std::string& set : kSets) {
        if (std::none_of(opt.envs.begin(), opt.envs.end(), [&](const std::string& e) { return has_set(e, set); }))
            continue;  // no game here has this start set (FireCommander: no published one)
        md << "## "
           << (set == "ours" ? "Our fixed evaluation episodes (first " + std::to_string(opt.eval_episodes) + " of env/eval_sets/" + files + ")"
                             : "The published starts (env/eval_sets/" + published_files + ", 100 episodes)")
           << "\n\n| method |";
        for (const std::string& e : opt.envs) md << " " << upper(e) << " reward | " << upper(e) << " steps | " << upper(e) << " bits per agent-step |";
        md << "\n|---|";
        for (size_t k = 0; k < opt.envs.size(); ++k) md << "---|---|---|";
        md << "\n";
        for (const Method* m : methods) {
            md << "| " << m->name << " |";
            for (const std::string& e : opt.envs)
                md << " " << cell(set, m, e, false) << " | " << cell(set, m, e, true) << " | " << bits_cell(set, m, e) << " |";
            md << "\n";
        }
        for (const char* p : {"search", "oracle", "random"}) {
            if (std::none_of(opt.envs.begin(), opt.envs.end(), [&](const std::string& e) { return refs[set].count(e + "/" + p) > 0; }))
                continue;  // a reference team no game here has
            md << "| "
               << (std::string(p) == "search"   ? "search team: perfect communication, simple plan"
                   : std::string(p) == "oracle" ? "oracle: knows the prey's cell"
                                                : "random")
               << " (reference) |";
            for (const std::string& e : opt.envs) {
                if (!refs[set].count(e + "/" + p)) {  // a set or policy this game does not have
                    md << " - | - | |";
                    continue;
                }
                const rl::EvalResult& r = refs[set][e + "/" + p];
                char b[96];
                std::snprintf(b, sizeof b, " %.2f | %.2f | |", r.avg_reward, r.avg_steps);
                md << b;
            }
            md << "\n";
        }
        const bool any_paper_env = std::any_of(opt.envs.begin(), opt.envs.end(), [&](const std::string& e) { return e == "pp" || e == "pcp"; });
        if (any_paper_env)
            for (const PaperRow& row : kPaper) {
                md << "| " << row.method << " |";
                for (const std::string& e : opt.envs) {
                    const int k = e == "pp" ? 0 : e == "pcp" ? 1 : -1;
                    if (k < 0) md << " | | |";
                    else md << " " << row.cells[k][0] << " | " << row.cells[k][1] << " | |";
                }
                md << "\n";
            }
        md << "\n";
    }
    int failed = 0;
    for (const Run& r : runs) failed += !r.ok;
    if (failed) md << failed << " of " << runs.size() << " run(s) " << (opt.table_only ? "not finished" : "failed")
                   << "; their cells leave them out.\n";
    // every run, machine-readable
    std::vector<std::string> rows;
    std::string csv = std::string(kResultHeader) + "\n";
    for (const Run& r : runs) {
        if (!r.ok) continue;
        std::string one = result_csv(r);
        csv += one.substr(one.find('\n') + 1);
        for (const std::string& set : kSets) {
            if (!r.eval.count(set)) continue;
            io::JsonObject o;
            o.add("env", r.env).add("method", r.method->key).add("seed", r.seed).add("seconds", r.seconds);
            o.add_raw("eval", r.eval.at(set).to_json());
            rows.push_back(o.str());
        }
    }
    io::JsonObject results;
    results.add_raw("recipe", recipe_json.str());
    results.add_raw("runs", io::json_array(rows));
    std::vector<std::string> ref_rows;
    for (auto& [set, m] : refs)
        for (auto& [k, e] : m) ref_rows.push_back(e.to_json());
    results.add_raw("references", io::json_array(ref_rows));
    io::write_file_atomic(opt.out + "/table.md", md.str());
    io::write_file_atomic(opt.out + "/runs.csv", csv);
    io::write_file_atomic(opt.out + "/results.json", results.str() + "\n");
    // learning curves: per env, one line per method (mean over its seeds, epoch by epoch)
    for (const std::string& e : opt.envs) {
        io::LineChart chart{e + " (" + env::preset(e).summary + "): average steps on the evaluation starts (ours; mean over seeds)",
                            "env-steps", "avg steps per episode", {}, {}};
        for (const Method* m : methods) {
            io::Series mean{m->name, {}, {}};
            int n = 0;
            for (const Run& r : runs) {
                if (!r.ok || r.method != m || r.env != e) continue;
                const io::Series s = read_curve(r.dir + "/eval_curve.csv", m->name, 1, 2);
                if (n == 0) mean = s;
                else
                    for (size_t k = 0; k < std::min(mean.y.size(), s.y.size()); ++k) mean.y[k] += s.y[k];
                mean.x.resize(std::min(mean.x.size(), s.x.size()));
                mean.y.resize(mean.x.size());
                ++n;
            }
            if (n == 0) continue;
            for (double& y : mean.y) y /= n;
            mean.name = m->name;
            chart.series.push_back(mean);
        }
        if (paper_hetnet_steps(e) > 0) chart.hlines.push_back({"paper HetNet", paper_hetnet_steps(e)});
        for (const char* p : {"search", "oracle"})
            if (refs["ours"].count(e + "/" + p))
                chart.hlines.push_back({std::string(p) == "search" ? "search team" : "oracle", refs["ours"][e + "/" + p].avg_steps});
        io::write_file_atomic(opt.out + "/curves_" + e + ".svg", chart.svg(900, 480));
    }
    std::printf("%s\nwrote %s/table.md, results.json, runs.csv and curves_*.svg\n", md.str().c_str(),
                io::printable(opt.out).c_str());
    if (failed && !opt.table_only) {
        std::fprintf(stderr, "reproduce: %d run(s) failed; run the same command again to retry them\n", failed);
        return 1;
    }
    return 0;
}

}  // namespace hn::cli
