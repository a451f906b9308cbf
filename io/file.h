// io/file.h — whole-file reads, atomic writes, and the run-directory lock.
//
// write_file_atomic writes to "PATH.tmp-PID" beside the target and renames it
// over PATH only once everything is written, so a crash or a full disk never
// leaves a half-written file in place of a good one. It replaces regular files
// only: a symlink, a device (/dev/null), a FIFO or a directory at PATH is
// refused, never turned into a regular file.
//
// read_file reads regular files only (a FIFO or /dev/zero would block or never
// end) and at most max_bytes; with Links::refuse (a run directory's own files) a
// symbolic link in the file's place is refused too.
//
// AppendFile appends to a run directory's CSVs on the same terms: a regular file
// only, not through a link, never blocking on a FIFO; a write that cannot be made
// whole (a full disk) throws, naming the file, so no row is lost in silence.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>

namespace hn::io {

inline constexpr std::uintmax_t kMaxReadBytes = std::uintmax_t(1) << 30;  // 1 GiB

enum class Links { follow, refuse };

void write_file_atomic(const std::string& path, const std::string& content);
// Throws std::runtime_error naming the path when it cannot be read, is not a
// regular file (or, with Links::refuse, is a symbolic link), or is larger than max_bytes.
std::string read_file(const std::string& path, std::uintmax_t max_bytes = kMaxReadBytes, Links links = Links::follow);

class AppendFile {
public:
    AppendFile() = default;
    // The file must exist (write its header with write_file_atomic first).
    explicit AppendFile(const std::string& path);
    ~AppendFile();
    AppendFile(AppendFile&& o) noexcept;
    AppendFile& operator=(AppendFile&& o) noexcept;
    AppendFile(const AppendFile&) = delete;
    AppendFile& operator=(const AppendFile&) = delete;
    void append(const std::string& text);  // all of it, or std::runtime_error
    const std::string& path() const { return path_; }

private:
    int fd_ = -1;
    std::string path_;
};
// Throws std::invalid_argument when `path` exists and is anything but a regular file, or does not
// exist and its folder is not one (missing, a file, a loop of links; its name too long).
void check_replaceable(const std::string& path);
// The status of an output directory's path, not following a final link (not found: the
// status says so); any other failure (a name too long, a loop of links, a file where a folder
// should be) throws std::invalid_argument "<who> '<path>': <reason>".
std::filesystem::file_status output_dir_status(const std::string& dir, const std::string& who);
// Creates the output directory `dir` (and its parents); throws std::invalid_argument
// "<who>: cannot make the output directory '<dir>': <reason>" when it is not one afterwards.
void make_output_dir(const std::string& dir, const std::string& who);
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

// The lock of the run directory `file` is in, when that directory is one (it holds a
// DirLock file): a command writing a file there waits for no one and is refused while a
// training run holds it. nullptr when the directory is not a run directory.
std::unique_ptr<DirLock> lock_if_run_dir(const std::string& file);

// True when `dir` holds nothing but, at most, its DirLock file (a run refused before it
// wrote anything leaves only that).
bool holds_nothing_but_lock(const std::string& dir);

// Removes the "*.tmp-PID" files a killed write left in `dir` (call with the
// directory's lock held: no other writer can be mid-write). Returns how many.
int remove_stale_temps(const std::string& dir);

}  // namespace hn::io
