// io/file.h — whole-file reads, atomic writes, and the run-directory lock.
//
// write_file_atomic writes to "PATH.tmp-PID" beside the target and renames it
// over PATH only once everything is written, so a crash or a full disk never
// leaves a half-written file in place of a good one. It replaces regular files
// only: a symlink, a device (/dev/null), a FIFO or a directory at PATH is
// refused, never turned into a regular file.
//
// read_file reads regular files only (a FIFO or /dev/zero would block or never
// end) and at most max_bytes.
#pragma once

#include <cstdint>
#include <string>

namespace hn::io {

inline constexpr std::uintmax_t kMaxReadBytes = std::uintmax_t(1) << 30;  // 1 GiB

void write_file_atomic(const std::string& path, const std::string& content);
// Throws std::runtime_error naming the path when it cannot be read, is not a
// regular file, or is larger than max_bytes.
std::string read_file(const std::string& path, std::uintmax_t max_bytes = kMaxReadBytes);
// Throws std::invalid_argument when `path` exists and is anything but a regular file.
void check_replaceable(const std::string& path);
// Throws std::invalid_argument when the output `out` is the same file as the input `in`
// (what = "--json-out", in_what = "--checkpoint").
void check_distinct(const std::string& out, const char* what, const std::string& in, const char* in_what);

// Exclusive use of a run directory while it lives: a second process that asks
// for the same directory is refused with the holder's pid. The lock (flock on
// DIR/.lock) dies with its process, so a killed run never leaves it held.
class DirLock {
public:
    explicit DirLock(const std::string& dir);
    ~DirLock();
    DirLock(const DirLock&) = delete;
    DirLock& operator=(const DirLock&) = delete;
    static constexpr const char* kName = ".lock";

private:
    int fd_ = -1;
};

// True when `dir` holds nothing but, at most, its DirLock file (a run refused before it
// wrote anything leaves only that).
bool holds_nothing_but_lock(const std::string& dir);

// Removes the "*.tmp-PID" files a killed write left in `dir` (call with the
// directory's lock held: no other writer can be mid-write). Returns how many.
int remove_stale_temps(const std::string& dir);

}  // namespace hn::io
