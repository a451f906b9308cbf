#include "io/file.h"
#include "io/parse.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>

namespace hn::io {

namespace {

const char* kind_of(mode_t m) {
    if (S_ISLNK(m)) return "a symbolic link";
    if (S_ISDIR(m)) return "a directory";
    if (S_ISFIFO(m)) return "a FIFO";
    if (S_ISCHR(m)) return "a character device";
    if (S_ISBLK(m)) return "a block device";
    if (S_ISSOCK(m)) return "a socket";
    return "not a regular file";
}

}  // namespace

void check_replaceable(const std::string& path) {
    struct stat st {};
    if (::lstat(path.c_str(), &st) == 0) {
        if (!S_ISREG(st.st_mode))
            throw std::invalid_argument("refusing to replace '" + printable(path) + "': it is " + kind_of(st.st_mode) +
                                        "; only regular files are written");
        return;
    }
    const int e = errno;
    if (e != ENOENT)  // a name too long, a loop of links, a file where a folder should be
        throw std::invalid_argument("cannot write '" + printable(path) + "': " + std::strerror(e));
    // nothing there yet: its folder must be one, or the write fails after the work is done
    const std::filesystem::path parent = std::filesystem::path(path).parent_path();
    const std::string folder = parent.empty() ? std::string(".") : parent.string();
    if (::stat(folder.c_str(), &st) != 0)
        throw std::invalid_argument("cannot write '" + printable(path) + "': its folder '" + printable(folder) +
                                    "': " + std::strerror(errno));
    if (!S_ISDIR(st.st_mode))
        throw std::invalid_argument("cannot write '" + printable(path) + "': its folder '" + printable(folder) +
                                    "' is " + kind_of(st.st_mode));
}

std::filesystem::file_status output_dir_status(const std::string& dir, const std::string& who) {
    std::error_code ec;
    const std::filesystem::file_status st = std::filesystem::symlink_status(dir, ec);
    if (ec && ec != std::errc::no_such_file_or_directory)
        throw std::invalid_argument(who + " '" + printable(dir) + "': " + ec.message());
    return st;
}

void make_output_dir(const std::string& dir, const std::string& who) {
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec || !std::filesystem::is_directory(dir, ec))
        throw std::invalid_argument(who + ": cannot make the output directory '" + printable(dir) + "': " +
                                    (ec ? ec.message() : std::string("something else is in its place")));
}

void check_distinct(const std::string& out, const char* what, const std::string& in, const char* in_what) {
    std::error_code ec;
    if (std::filesystem::equivalent(out, in, ec))
        throw std::invalid_argument(std::string(what) + " '" + out + "' is the same file as " + in_what + " '" + in +
                                    "'; writing it would destroy the input");
}

void write_file_atomic(const std::string& path, const std::string& content) {
    check_replaceable(path);
    const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (!f) throw std::runtime_error("cannot write '" + path + "': " + std::strerror(errno));
    const bool ok = std::fwrite(content.data(), 1, content.size(), f) == content.size() && std::fflush(f) == 0 &&
                    ::fsync(::fileno(f)) == 0;
    const int err = errno;
    if (std::fclose(f) != 0 || !ok) {
        std::remove(tmp.c_str());
        throw std::runtime_error("failed writing '" + path + "': " + std::strerror(ok ? errno : err));
    }
    if (std::rename(tmp.c_str(), path.c_str()) != 0) {
        const int e = errno;
        std::remove(tmp.c_str());
        throw std::runtime_error("cannot replace '" + path + "': " + std::strerror(e));
    }
}

std::string read_file(const std::string& path, std::uintmax_t max_bytes, Links links) {
    // O_NONBLOCK: opening a FIFO must not wait for a writer; fstat then refuses it
    const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC | (links == Links::refuse ? O_NOFOLLOW : 0));
    if (fd < 0) {
        const int e = errno;
        struct stat lst {};
        if (links == Links::refuse && ::lstat(path.c_str(), &lst) == 0 && S_ISLNK(lst.st_mode))
            throw std::runtime_error("cannot read '" + path + "': it is a symbolic link; a run directory's files are "
                                     "read only as the regular files it wrote");
        throw std::runtime_error("cannot read '" + path + "': " + std::strerror(e));
    }
    struct Closer {
        int fd;
        ~Closer() { ::close(fd); }
    } closer{fd};
    struct stat st {};
    if (::fstat(fd, &st) != 0) throw std::runtime_error("cannot read '" + path + "': " + std::strerror(errno));
    if (!S_ISREG(st.st_mode))
        throw std::runtime_error("cannot read '" + path + "': it is " + std::string(kind_of(st.st_mode)) +
                                 ", not a regular file");
    if (std::uintmax_t(st.st_size) > max_bytes)
        throw std::runtime_error("cannot read '" + path + "': " + std::to_string(st.st_size) + " bytes, more than the " +
                                 std::to_string(max_bytes) + " allowed for this file");
    ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) & ~O_NONBLOCK);
    std::string out;
    out.reserve(size_t(st.st_size));
    char buf[1 << 16];
    for (;;) {
        const ssize_t n = ::read(fd, buf, sizeof buf);
        if (n < 0) {
            if (errno == EINTR) continue;
            throw std::runtime_error("cannot read '" + path + "': " + std::strerror(errno));
        }
        if (n == 0) break;
        out.append(buf, size_t(n));
        if (out.size() > max_bytes)  // a file that grows while it is read
            throw std::runtime_error("cannot read '" + path + "': it grew past the " + std::to_string(max_bytes) +
                                     " bytes allowed while being read");
    }
    return out;
}

AppendFile::AppendFile(const std::string& path) : path_(path) {
    fd_ = ::open(path.c_str(), O_WRONLY | O_APPEND | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
    if (fd_ < 0) {
        const int e = errno;
        struct stat lst {};
        if (::lstat(path.c_str(), &lst) == 0 && S_ISLNK(lst.st_mode))
            throw std::runtime_error("cannot append to '" + path + "': it is a symbolic link; only the regular file "
                                     "the run wrote is appended to");
        throw std::runtime_error("cannot append to '" + path + "': " + std::strerror(e));
    }
    struct stat st {};
    if (::fstat(fd_, &st) != 0 || !S_ISREG(st.st_mode)) {
        const std::string what = ::fstat(fd_, &st) != 0 ? std::strerror(errno) : "it is " + std::string(kind_of(st.st_mode));
        ::close(fd_);
        fd_ = -1;
        throw std::runtime_error("cannot append to '" + path + "': " + what + ", not a regular file");
    }
    ::fcntl(fd_, F_SETFL, ::fcntl(fd_, F_GETFL) & ~O_NONBLOCK);
}

AppendFile::~AppendFile() {
    if (fd_ >= 0) ::close(fd_);
}

AppendFile::AppendFile(AppendFile&& o) noexcept : fd_(o.fd_), path_(std::move(o.path_)) { o.fd_ = -1; }

AppendFile& AppendFile::operator=(AppendFile&& o) noexcept {
    if (this != &o) {
        if (fd_ >= 0) ::close(fd_);
        fd_ = o.fd_;
        path_ = std::move(o.path_);
        o.fd_ = -1;
    }
    return *this;
}

void AppendFile::append(const std::string& text) {
    if (fd_ < 0) throw std::logic_error("AppendFile: '" + path_ + "' is not open");
    size_t done = 0;
    while (done < text.size()) {
        const ssize_t n = ::write(fd_, text.data() + done, text.size() - done);
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) {
            const int e = n < 0 ? errno : ENOSPC;
            if (done > 0) {  // a partial row: cut the file back to the last whole one
                struct stat st {};
                if (::fstat(fd_, &st) == 0 && st.st_size >= off_t(done)) {
                    if (::ftruncate(fd_, st.st_size - off_t(done)) != 0) {
                        // nothing more to do: the resume trims rows past the checkpoint
                    }
                }
            }
            throw std::runtime_error("cannot append to '" + path_ + "': " + std::strerror(e));
        }
        done += size_t(n);
    }
}

std::unique_ptr<DirLock> lock_if_run_dir(const std::string& file) {
    std::filesystem::path dir = std::filesystem::path(file).parent_path();
    if (dir.empty()) dir = ".";
    std::error_code ec;
    if (!std::filesystem::exists(dir / DirLock::kName, ec)) return nullptr;
    return std::make_unique<DirLock>(dir.string());
}

DirLock::DirLock(const std::string& dir) {
    const std::string path = dir + "/" + kName;
    check_replaceable(path);
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
    if (fd_ < 0) throw std::runtime_error("cannot lock '" + dir + "': " + path + ": " + std::strerror(errno));
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
        const int e = errno;
        char pid[32] = {0};
        const ssize_t n = ::pread(fd_, pid, sizeof pid - 1, 0);
        ::close(fd_);
        fd_ = -1;
        if (e == EWOULDBLOCK) {
            std::string holder = n > 0 ? std::string(pid, size_t(n)) : "unknown";
            while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' ')) holder.pop_back();
            throw std::runtime_error("'" + dir + "' is in use by another hetnet process (pid " + holder +
                                     "); wait for it to finish, or choose another directory");
        }
        throw std::runtime_error("cannot lock '" + dir + "': " + std::strerror(e));
    }
    const std::string me = std::to_string(::getpid()) + "\n";
    if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, me.data(), me.size(), 0) != ssize_t(me.size())) {
        // the lock holds without the pid; only the message of a refused second writer is poorer
    }
}

DirLock::~DirLock() {
    if (fd_ >= 0) ::close(fd_);  // closing releases the flock
}

bool holds_nothing_but_lock(const std::string& dir) {
    for (const auto& e : std::filesystem::directory_iterator(dir))
        if (e.path().filename() != DirLock::kName) return false;
    return true;
}

int remove_stale_temps(const std::string& dir) {
    namespace fs = std::filesystem;
    int removed = 0;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
        const std::string name = e.path().filename().string();
        const size_t at = name.rfind(".tmp-");
        if (at == std::string::npos || at + 5 == name.size()) continue;
        if (name.find_first_not_of("0123456789", at + 5) != std::string::npos) continue;
        if (!e.is_regular_file(ec) || e.is_symlink(ec)) continue;
        if (fs::remove(e.path(), ec)) ++removed;
    }
    return removed;
}

}  // namespace hn::io
