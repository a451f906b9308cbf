// io/file.h — whole-file reads and atomic writes.
//
// write_file_atomic writes to "PATH.tmp-PID" beside the target and renames it
// over PATH only once everything is written, so a crash or a full disk never
// leaves a half-written file in place of a good one.
#pragma once

#include <string>

namespace hn::io {

void write_file_atomic(const std::string& path, const std::string& content);
// Throws std::runtime_error naming the path when it cannot be read.
std::string read_file(const std::string& path);

}  // namespace hn::io
