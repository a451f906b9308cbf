// rl/train/checkpoint.h — the checkpoint file: its format version, the one reader, and a
// model restored from it for evaluation (Trainer::save_checkpoint / load_checkpoint write and
// restore a whole run: rl/train/trainer.h).
//
// A checkpoint is a safetensors file: the parameters under their registry names, the
// optimizer state under optim.*, and in the metadata the whole configuration
// (TrainConfig::to_metadata), the counters, every world's generators, format_version and a
// checksum of the tensor data.
#pragma once

#include "io/safetensors.h"
#include "rl/train/config.h"

#include <map>
#include <memory>
#include <string>

namespace hn::rl {

// The checkpoint format this build writes, in every checkpoint's metadata as
// "format_version". 1: the files before the key existed (they load as before);
// 2: the key itself. A newer format is refused with a message, not misread.
inline constexpr int kCheckpointFormat = 2;
// Throws when the metadata's format_version is newer than kCheckpointFormat (or malformed).
void check_checkpoint_format(const std::map<std::string, std::string>& metadata);

// The one reader of checkpoint files (rl/checkpoint.cpp): the file whole, its data
// checksum verified (a note on stderr when an older file has none) and its format
// version checked. Everything that restores a model goes through it.
io::SafetensorsFile read_checkpoint(const std::string& path);

// A model restored from a checkpoint for evaluation (its configuration is in the file).
struct LoadedModel {
    TrainConfig cfg;
    std::unique_ptr<Model> model;
};
LoadedModel load_model(const std::string& path);

}  // namespace hn::rl
