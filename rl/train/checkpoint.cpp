// rl/train/checkpoint.cpp — a Trainer's whole state in one safetensors file and back:
// parameters, optimizer moments, counters, every world's generators.
#include "rl/train/trainer.h"

#include "io/metadata.h"
#include "io/safetensors.h"
#include "rl/train/shard.h"

#include <cstdio>
#include <limits>
#include <memory>
#include <set>
#include <stdexcept>
#include <string>

namespace hn::rl {

void Trainer::save_checkpoint(const std::string& path) const {
    std::vector<io::NamedTensor> ts;
    const ParamStore<float>& ps = model_.params();
    for (const Parameter<float>& p : ps) ts.push_back({p.name, p.value});
    std::map<std::string, std::string> meta = cfg_.to_metadata();
    meta["format_version"] = std::to_string(kCheckpointFormat);
    meta["epochs_done"] = std::to_string(epochs_done_);
    meta["env_steps_done"] = std::to_string(env_steps_);
    optimizer_->save(ps, ts, meta);
    meta["updates_done"] = std::to_string(updates_done_);
    // this process's worlds' generators; the root gathers every process's
    io::Metadata mine;
    for (const auto& sh : shards_)
        for (int b = 0; b < sh->venv.batch(); ++b) {
            const std::string w = std::to_string(sh->first + b);
            mine["rng.env." + w] = state_text(sh->venv.rng(b));
            mine["rng.act." + w] = state_text(sh->act_rng[size_t(b)]);
        }
    const std::vector<std::string> all = comm_->gather(io::metadata_lines(mine), "the checkpoint's generators");
    std::string error;
    if (comm_->root()) {
        for (const std::string& part : all) io::read_metadata_lines(part, meta);
        try {
            io::save_safetensors(path, ts, meta);
        } catch (const std::exception& e) {
            if (comm_->size() == 1) throw;
            error = e.what();
        }
    }
    parallel::agree(*comm_, error, "the checkpoint's write");
}

void check_checkpoint_format(const std::map<std::string, std::string>& m) {
    const long long format = io::meta_int(m, "format_version", 1, 1000000, 1);
    if (format > kCheckpointFormat)
        throw std::runtime_error("checkpoint: format version " + std::to_string(format) +
                                 " is newer than this build reads (1 .. " + std::to_string(kCheckpointFormat) +
                                 "): it was written by a later hetnet");
}

// The fields checked against each other (each is range-checked where it is read).
void check_checkpoint_fields(const io::SafetensorsFile& f, const std::string& path) {
    const io::Metadata& m = f.metadata;
    auto bad = [&](const std::string& why) { throw std::runtime_error("checkpoint '" + path + "': " + why); };
    const long long format = io::meta_int(m, "format_version", 1, 1000000, 1);
    if (format >= 2 && !f.checksum_verified)  // every file of format 2 was written with one
        bad("its data checksum (" + std::string(io::kDataChecksumKey) + ") is missing; every file of format " +
            std::to_string(format) + " has one, so it was edited or damaged");
    if (m.count("epochs") && m.count("epochs_done")) {
        const long long epochs = io::meta_int(m, "epochs", 1, 1000000), done = io::meta_int(m, "epochs_done", 0, 1000000000);
        if (done > epochs)
            bad("it has " + std::to_string(done) + " epochs done of " + std::to_string(epochs) + ": the counters disagree");
        if (m.count("updates_done") && m.count("updates_per_epoch")) {
            const long long per = io::meta_int(m, "updates_per_epoch", 1, 100000);
            const long long updates = io::meta_int(m, "updates_done", 0, std::numeric_limits<long long>::max());
            if (updates != done * per)
                bad("it has " + std::to_string(updates) + " updates done, but " + std::to_string(done) + " epochs of " +
                    std::to_string(per) + " make " + std::to_string(done * per) + ": the counters disagree");
        }
    }
    if (m.count("env") && m.at("env").empty()) bad("its environment label is empty");
}

io::SafetensorsFile read_checkpoint(const std::string& path) {
    io::SafetensorsFile f = io::load_safetensors(path);
    check_checkpoint_format(f.metadata);
    check_checkpoint_fields(f, path);
    if (!f.checksum_verified)
        std::fprintf(stderr, "note: '%s' has no data checksum (written by an older version): its tensors load unverified\n",
                     path.c_str());
    return f;
}

LoadedModel load_model(const std::string& path) {
    io::SafetensorsFile f = read_checkpoint(path);
    LoadedModel m;
    m.cfg = TrainConfig::from_metadata(f.metadata);
    m.model = std::make_unique<Model>(m.cfg.game->team(), m.cfg.model, m.cfg.seed);
    io::load_params(f, path, m.model->params(), "optim.");
    return m;
}

void Trainer::load_checkpoint(const std::string& path) { load_checkpoint(read_checkpoint(path), path); }

std::map<std::string, std::vector<int>> observation_row_maps(const io::SafetensorsFile& f, const env::Game& game,
                                                             const Model& model) {
    env::GamePtr from;
    try {
        from = TrainConfig::from_metadata(f.metadata).game;
    } catch (const std::exception&) {
        return {};  // not a training checkpoint: nothing to map from
    }
    std::map<std::string, std::vector<int>> maps;
    // a parameter read by classes whose maps differ (or do not cover its rows: a shared encoder over
    // rows of several widths) keeps its seed's rows
    std::set<std::string> disagree;
    for (const auto& [name, cls] : model.policy().observation_inputs()) {
        std::vector<int> map = game.observation_map(*from, cls);
        const Parameter<float>* p = model.params().find(name);
        if (map.empty() || !p || Eigen::Index(map.size()) != p->value.rows() || disagree.count(name)) {
            disagree.insert(name);
            maps.erase(name);
            continue;
        }
        const auto [at, fresh] = maps.emplace(name, map);
        if (!fresh && at->second != map) {
            disagree.insert(name);
            maps.erase(at);
        }
    }
    return maps;
}

io::MatchedParams Trainer::init_parameters(const io::SafetensorsFile& f, const std::string& path) {
    if (updates_done_ > 0) throw std::logic_error("Trainer::init_parameters: the run has started");
    io::MatchedParams m = io::load_matching_params(f, path, model_.params(), observation_row_maps(f, *cfg_.game, model_));
    copy_parameters_to_shards();
    return m;
}

void Trainer::load_checkpoint(const io::SafetensorsFile& f, const std::string& path) {
    check_checkpoint_format(f.metadata);
    ParamStore<float>& ps = model_.params();
    io::load_params(f, path, ps, "optim.");
    optimizer_->load(f, path, ps);
    epochs_done_ = int(io::meta_int(f.metadata, "epochs_done", 0, 1000000000));
    env_steps_ = io::meta_int(f.metadata, "env_steps_done", 0, std::numeric_limits<long long>::max());
    if (!f.metadata.count("rng.act.0"))
        throw std::runtime_error("checkpoint: '" + path +
                                 "' was written by an older version (one shared action generator); it can be "
                                 "evaluated and rendered, but not resumed");
    updates_done_ = io::meta_int(f.metadata, "updates_done", 0, std::numeric_limits<long long>::max());
    for (const auto& sh : shards_) {
        for (int b = 0; b < sh->venv.batch(); ++b) {
            const std::string w = std::to_string(sh->first + b);
            try {
                set_state_text(sh->venv.rng(b), io::meta_string(f.metadata, "rng.env." + w));
                set_state_text(sh->act_rng[size_t(b)], io::meta_string(f.metadata, "rng.act." + w));
            } catch (const std::invalid_argument& e) {
                throw std::runtime_error(std::string("checkpoint: ") + e.what());
            }
        }
    }
    copy_parameters_to_shards();
}

}  // namespace hn::rl
