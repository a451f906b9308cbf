// rl/train/optimizer.h — the run's optimizer behind one interface: made from its name
// (TrainConfig::optimizer), stepped at the update's learning rate, and saved to and restored
// from a checkpoint by itself (its per-parameter buffers as optim.<buffer>.<parameter>
// tensors, its counters in the metadata). A new optimizer is one class and one line in
// make_optimizer; nothing else in the trainer or the checkpoint code names one.
#pragma once

#include "autograd/optim.h"
#include "io/safetensors.h"
#include "rl/train/config.h"

#include <map>
#include <memory>
#include <string>
#include <vector>

namespace hn::rl {

class RunOptimizer {
public:
    virtual ~RunOptimizer() = default;
    // One step of every parameter at learning rate lr.
    virtual void step(ParamStore<float>& params, double lr) = 0;
    // Its state, appended to a checkpoint's tensors and metadata.
    virtual void save(const ParamStore<float>& params, std::vector<io::NamedTensor>& tensors,
                      std::map<std::string, std::string>& meta) const = 0;
    // Restores what save wrote (a file saved before the first step has no buffers: the state
    // stays fresh); a buffer whose shape is not its parameter's is refused naming both.
    virtual void load(const io::SafetensorsFile& f, const std::string& path, const ParamStore<float>& params) = 0;
};

std::unique_ptr<RunOptimizer> make_optimizer(OptimizerKind kind);

}  // namespace hn::rl
