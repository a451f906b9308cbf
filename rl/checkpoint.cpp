// rl/checkpoint.cpp — a Trainer's whole state in one safetensors file and back:
// parameters, optimizer moments, counters, every world's generators.
#include "rl/mahac.h"

#include "io/metadata.h"
#include "io/safetensors.h"
#include "rl/shard.h"

#include <cstdio>
#include <limits>
#include <memory>
#include <stdexcept>
#include <string>

namespace hn::rl {

void Trainer::save_checkpoint(const std::string& path) const {
    std::vector<io::NamedTensor> ts;
    const ParamStore<float>& ps = model_.params();
    for (const Parameter<float>& p : ps) ts.push_back({p.name, p.value});
    const bool adam = cfg_.optimizer == OptimizerKind::adam;
    for (size_t i = 0; i < ps.size(); ++i) {
        if (adam && i < adam_.m.size()) {
            ts.push_back({"optim.m." + ps[i].name, adam_.m[i]});
            ts.push_back({"optim.v." + ps[i].name, adam_.v[i]});
        }
        if (!adam && i < rmsprop_.v.size()) ts.push_back({"optim.v." + ps[i].name, rmsprop_.v[i]});
    }
    std::map<std::string, std::string> meta = cfg_.to_metadata();
    meta["format_version"] = std::to_string(kCheckpointFormat);
    meta["epochs_done"] = std::to_string(epochs_done_);
    meta["env_steps_done"] = std::to_string(env_steps_);
    meta["adam_t"] = std::to_string(adam_.t);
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
    dist::agree(*comm_, error, "the checkpoint's write");
}

io::SafetensorsFile read_checkpoint(const std::string& path) {
    io::SafetensorsFile f = io::load_safetensors(path);
    if (!f.checksum_verified)
        std::fprintf(stderr, "note: '%s' has no data checksum (written by an older version): its tensors load unverified\n",
                     path.c_str());
    check_checkpoint_format(f.metadata);
    return f;
}

LoadedModel load_model(const std::string& path) {
    io::SafetensorsFile f = read_checkpoint(path);
    LoadedModel m;
    m.cfg = TrainConfig::from_metadata(f.metadata);
    m.model = std::make_unique<Model>(m.cfg.env, m.cfg.model, m.cfg.seed);
    io::load_params(f, path, m.model->params(), "optim.");
    return m;
}

void Trainer::load_checkpoint(const std::string& path) { load_checkpoint(read_checkpoint(path), path); }

void Trainer::load_checkpoint(const io::SafetensorsFile& f, const std::string& path) {
    check_checkpoint_format(f.metadata);
    ParamStore<float>& ps = model_.params();
    io::load_params(f, path, ps, "optim.");
    const bool adam = cfg_.optimizer == OptimizerKind::adam;
    std::vector<Matf> m, v;
    for (const Parameter<float>& p : ps) {
        const io::NamedTensor* tv = f.find("optim.v." + p.name);
        const io::NamedTensor* tm = f.find("optim.m." + p.name);
        if (!tv || (adam && !tm)) {  // no optimizer state yet (saved before the first step)
            m.clear();
            v.clear();
            break;
        }
        for (const io::NamedTensor* t : {tv, adam ? tm : tv})  // refused now, not an epoch later
            if (t->value.rows() != p.value.rows() || t->value.cols() != p.value.cols())
                throw std::runtime_error("checkpoint '" + path + "': optimizer state '" + t->name + "' is " +
                                         shape_str(t->value) + " but its parameter is " + shape_str(p.value));
        v.push_back(tv->value);
        if (adam) m.push_back(tm->value);
    }
    if (adam) {
        adam_.m = m;
        adam_.v = v;
        adam_.t = io::meta_int(f.metadata, "adam_t", 0, std::numeric_limits<long long>::max());
    } else {
        rmsprop_.v = v;
    }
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
        for (size_t i = 0; i < ps.size(); ++i) sh->model.params()[i].value = ps[i].value;
    }
}

}  // namespace hn::rl
