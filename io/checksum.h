// io/checksum.h — checksums of bytes, and their hex spelling.
//
//   crc32    CRC-32 (zlib / PNG polynomial): a checkpoint's tensor data (io/safetensors)
//   fnv1a64  FNV-1a, 64 bits: a graph file's last line (graph/graph_file), the
//            parameters that every process of a training job must agree on (rl/mahac)
// Both continue from a previous value, so data in pieces sums as if it were one.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace hn::io {

// CRC-32 of n bytes, continued from `crc` (the CRC of what came before; 0 to start).
uint32_t crc32(const void* data, size_t n, uint32_t crc = 0);

inline constexpr uint64_t kFnv1a64Start = 0xcbf29ce484222325ULL;

// FNV-1a (64 bits) of n bytes, continued from `h` (kFnv1a64Start to start).
inline uint64_t fnv1a64(const void* data, size_t n, uint64_t h = kFnv1a64Start) {
    const auto* b = static_cast<const unsigned char*>(data);
    for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 0x100000001b3ULL;
    return h;
}

// v as `digits` lower-case hex digits, zero-padded (the low digits when v has more).
std::string hex(uint64_t v, int digits);

}  // namespace hn::io
