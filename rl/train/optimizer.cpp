#include "rl/train/optimizer.h"

#include "io/metadata.h"

#include <limits>
#include <stdexcept>

namespace hn::rl {
namespace {

// The buffers `names` of every parameter from f (each optim.<name>.<parameter>), into
// bufs[k]; false when the file has none at all (saved before the first step). Some but not
// all of them, or a non-finite one, is a damaged file: refused, never a silent restart.
bool load_buffers(const io::SafetensorsFile& f, const std::string& path, const ParamStore<float>& ps,
                  const std::vector<std::string>& names, std::vector<std::vector<Matf>*> bufs) {
    std::vector<std::vector<Matf>> got(names.size());
    bool any = false;
    for (const io::NamedTensor& t : f.tensors) any = any || t.name.rfind("optim.", 0) == 0;
    if (!any) return false;
    for (const Parameter<float>& p : ps)
        for (size_t k = 0; k < names.size(); ++k) {
            const io::NamedTensor* t = f.find("optim." + names[k] + "." + p.name);
            if (!t)
                throw std::runtime_error("checkpoint '" + path + "': the optimizer state 'optim." + names[k] + "." + p.name +
                                         "' is missing while others are there: the file is damaged");
            if (!t->value.allFinite())
                throw std::runtime_error("checkpoint '" + path + "': the optimizer state '" + t->name +
                                         "' holds a value that is not finite");
            if (t->value.rows() != p.value.rows() || t->value.cols() != p.value.cols())  // refused now, not an epoch later
                throw std::runtime_error("checkpoint '" + path + "': optimizer state '" + t->name + "' is " +
                                         shape_str(t->value) + " but its parameter is " + shape_str(p.value));
            got[k].push_back(t->value);
        }
    for (size_t k = 0; k < names.size(); ++k) *bufs[k] = std::move(got[k]);
    return true;
}

void save_buffers(const ParamStore<float>& ps, const std::vector<std::pair<std::string, const std::vector<Matf>*>>& bufs,
                  std::vector<io::NamedTensor>& ts) {
    for (size_t i = 0; i < ps.size(); ++i)
        for (const auto& [name, buf] : bufs)
            if (i < buf->size()) ts.push_back({"optim." + name + "." + ps[i].name, (*buf)[i]});
}

class AdamRun : public RunOptimizer {
public:
    void step(ParamStore<float>& ps, double lr) override {
        adam_.lr = lr;
        adam_.step(ps);
    }
    void save(const ParamStore<float>& ps, std::vector<io::NamedTensor>& ts,
              std::map<std::string, std::string>& meta) const override {
        save_buffers(ps, {{"m", &adam_.m}, {"v", &adam_.v}}, ts);
        meta["adam_t"] = std::to_string(adam_.t);
    }
    void load(const io::SafetensorsFile& f, const std::string& path, const ParamStore<float>& ps) override {
        if (load_buffers(f, path, ps, {"v", "m"}, {&adam_.v, &adam_.m}))
            adam_.t = io::meta_int(f.metadata, "adam_t", 0, std::numeric_limits<long long>::max());
    }

private:
    Adam<float> adam_;
};

class RMSpropRun : public RunOptimizer {
public:
    void step(ParamStore<float>& ps, double lr) override {
        rmsprop_.lr = lr;
        rmsprop_.step(ps);
    }
    void save(const ParamStore<float>& ps, std::vector<io::NamedTensor>& ts,
              std::map<std::string, std::string>& meta) const override {
        save_buffers(ps, {{"v", &rmsprop_.v}}, ts);
        meta["adam_t"] = "0";  // every checkpoint of format 2 carries the key
    }
    void load(const io::SafetensorsFile& f, const std::string& path, const ParamStore<float>& ps) override {
        load_buffers(f, path, ps, {"v"}, {&rmsprop_.v});
    }

private:
    RMSprop<float> rmsprop_;
};

}  // namespace

std::unique_ptr<RunOptimizer> make_optimizer(OptimizerKind kind) {
    switch (kind) {
        case OptimizerKind::adam: return std::make_unique<AdamRun>();
        case OptimizerKind::rmsprop: return std::make_unique<RMSpropRun>();
    }
    throw std::invalid_argument("optimizer: unknown kind");
}

}  // namespace hn::rl
