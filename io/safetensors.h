// io/safetensors.h — save and load named tensors as safetensors.
//
// The format (readable by PyTorch users with the `safetensors` package):
//   8 bytes   little-endian u64 N, the header's length
//   N bytes   JSON: {"NAME": {"dtype": "F32", "shape": [rows, cols],
//                     "data_offsets": [begin, end]}, ..., "__metadata__": {...}}
//   the data  raw little-endian values, offsets relative to the data's start
// Tensors are written in the order given (a ParamStore's registration order)
// and saved atomically (temp file, then rename). Loading checks everything:
// header length and JSON, dtypes, that offsets lie inside the file, do not
// overlap and match the shapes; any fault is an std::runtime_error naming
// the file and what is wrong, never a crash. A CRC-32 of the data block in
// the metadata (data_crc32) catches flipped bytes inside the tensors.
#pragma once

#include "autograd/nn.h"

#include <map>
#include <string>
#include <vector>

namespace hn::io {

struct NamedTensor {
    std::string name;
    Matf value;  // (rows, cols), saved as F32 with shape [rows, cols]
};

void save_safetensors(const std::string& path, const std::vector<NamedTensor>& tensors,
                      const std::map<std::string, std::string>& metadata = {});

// The metadata key of the CRC-32 of the whole data block (8 hex digits), written by
// save_safetensors and verified by load_safetensors when present.
inline constexpr const char* kDataChecksumKey = "data_crc32";

struct SafetensorsFile {
    std::vector<NamedTensor> tensors;  // in file order
    std::map<std::string, std::string> metadata;  // without the checksum key
    bool checksum_verified = false;               // false: an older file without a checksum
    const NamedTensor* find(const std::string& name) const;
};

SafetensorsFile load_safetensors(const std::string& path);

// A model's parameters, by their registry names.
void save_params(const std::string& path, const ParamStore<float>& params,
                 const std::map<std::string, std::string>& metadata = {});
// Copies every parameter's value from the file. Refuses (std::runtime_error,
// nothing changed) a file whose names or shapes differ from the model's,
// naming the first mismatch; tensors whose names start with ignore_prefix
// (a training checkpoint's optimizer state, say) are allowed and skipped.
// Returns the file's metadata.
std::map<std::string, std::string> load_params(const std::string& path, ParamStore<float>& params,
                                               const std::string& ignore_prefix = "");
// The same, from a file already read.
std::map<std::string, std::string> load_params(const SafetensorsFile& file, const std::string& path,
                                               ParamStore<float>& params, const std::string& ignore_prefix = "");

// What load_matching_params copied: the model's tensors found in the file with the same shape,
// and by name those it left at their values (not in the file, or another shape there).
struct MatchedParams {
    int copied = 0, total = 0;
    long long values_copied = 0, values_total = 0;
    std::vector<std::string> missing, reshaped, mapped;
    std::string summary() const;  // "26 of 30 tensors (101234 of 104130 values); not in it: a, b; ..."
};
// Copies every parameter of `params` that the file holds under the same name and shape (a
// fine-tuning start: a checkpoint of a related model); the others keep their values, and the
// file's other tensors are ignored. A parameter named in `row_maps` whose file tensor has its
// columns but other rows takes row i from the file's row row_maps[i] (-1: row i keeps its
// value): an observation encoder from another size of the game. Refuses (std::runtime_error,
// nothing changed) a file that shares no tensor with the model, a row map that does not fit,
// or a tensor to be copied that is not finite.
MatchedParams load_matching_params(const SafetensorsFile& file, const std::string& path, ParamStore<float>& params,
                                   const std::map<std::string, std::vector<int>>& row_maps = {});

}  // namespace hn::io
