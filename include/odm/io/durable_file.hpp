// Files that survive faults: every write is checked, and a file that replaces another is written
// beside it and renamed over it only when every byte is on disk, so a full disk, a file-size limit
// or a crash leaves the old file or the new one, never a part of either.
//
//   write_file_atomically("run/learning_curve.svg", svg);   // replace: old or new, never half
//   AppendFile log("run/progress.csv");                      // grow: each append() whole or an error
//   log.append("1,2048,...\n");
//   std::string text = read_text_file("run/config.cfg", "--config");   // named errors
//
// Errors are odm::IoError naming the path and the system's reason ("No space left on device",
// "File too large", "Is a directory", "Permission denied").
#pragma once

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstring>
#include <span>
#include <string>
#include <string_view>
#include <utility>

#include "odm/core/error.hpp"

namespace odm::io {

// A write beyond RLIMIT_FSIZE then fails with EFBIG ("File too large"), which odm reports, instead
// of killing the process with SIGXFSZ. Process-wide, once: odm never wants a write to end a run.
inline void ignore_file_size_signal() {
  static const bool ignored = std::signal(SIGXFSZ, SIG_IGN) != SIG_ERR;
  (void)ignored;
}

namespace file_detail {
[[noreturn]] inline void fail(const std::string& path, const std::string& what, int err) {
  throw IoError(path + ": " + what + ": " + std::strerror(err));
}

// Writes all n bytes or throws.
inline void write_all(int fd, const char* p, std::size_t n, const std::string& path) {
  ignore_file_size_signal();
  while (n > 0) {
    const ssize_t w = ::write(fd, p, std::min<std::size_t>(n, std::size_t(1) << 30));
    if (w < 0) {
      if (errno == EINTR) continue;
      fail(path, "write failed", errno);
    }
    p += w;
    n -= std::size_t(w);
  }
}
}  // namespace file_detail

inline std::string parent_directory(const std::string& path) {
  const auto slash = path.rfind('/');
  if (slash == std::string::npos) return ".";
  return slash == 0 ? "/" : path.substr(0, slash);
}

// Makes a rename or a new file in `directory` durable.
inline void sync_directory(const std::string& directory) {
  const int dfd = ::open(directory.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0) return;  // nothing to sync on a filesystem that cannot open directories
  const int synced = ::fsync(dfd);
  const int err = errno;
  ::close(dfd);
  if (synced != 0 && err != EINVAL) file_detail::fail(directory, "fsync of the directory failed", err);
}

// The temporary name a replacement is written under; a run directory's stale ones match
// "*.tmp.<pid>" (RunDirectory removes them).
inline std::string temporary_name(const std::string& path) {
  return path + ".tmp." + std::to_string(::getpid());
}

// Replaces (or creates) `path` with the concatenation of `pieces` (written in place, not joined
// first): temporary file, fsync, rename, fsync of the directory. On any failure the temporary
// file is removed and `path` is as it was.
inline void write_file_atomically(const std::string& path, std::span<const std::string_view> pieces) {
  const std::string tmp = temporary_name(path);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) file_detail::fail(tmp, "cannot create", errno);
  try {
    for (std::string_view bytes : pieces) file_detail::write_all(fd, bytes.data(), bytes.size(), tmp);
    if (::fsync(fd) != 0) file_detail::fail(tmp, "fsync failed", errno);
  } catch (...) {
    ::close(fd);
    ::unlink(tmp.c_str());
    throw;
  }
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    file_detail::fail(tmp, "close failed", err);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(tmp.c_str());
    file_detail::fail(path, "cannot rename " + tmp + " to it", err);
  }
  sync_directory(parent_directory(path));
}
inline void write_file_atomically(const std::string& path, std::string_view bytes) {
  write_file_atomically(path, std::span<const std::string_view>(&bytes, 1));
}

// An append-only file (a log): each append() reaches the file whole or throws, and is flushed to
// the kernel at once, so a process killed afterwards loses nothing it appended.
class AppendFile {
 public:
  AppendFile() = default;
  explicit AppendFile(const std::string& path) : path_(path) {
    fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (fd_ < 0) file_detail::fail(path, "cannot open for appending", errno);
  }
  AppendFile(AppendFile&& o) noexcept : fd_(o.fd_), path_(std::move(o.path_)) { o.fd_ = -1; }
  AppendFile& operator=(AppendFile&& o) noexcept {
    std::swap(fd_, o.fd_);
    std::swap(path_, o.path_);
    return *this;
  }
  ~AppendFile() {
    if (fd_ >= 0) ::close(fd_);
  }

  bool is_open() const { return fd_ >= 0; }
  const std::string& path() const { return path_; }

  // A partial write (the disk filled in the middle) is cut back to where the append began, so the
  // file never ends in half a row.
  void append(std::string_view text) {
    if (fd_ < 0) throw UsageError("odm::io::AppendFile::append: no file open");
    const off_t before = ::lseek(fd_, 0, SEEK_END);
    try {
      file_detail::write_all(fd_, text.data(), text.size(), path_);
    } catch (...) {
      if (before >= 0 && ::ftruncate(fd_, before) != 0) {  // the error already thrown says enough
      }
      throw;
    }
  }
  // Makes everything appended so far durable (at checkpoints).
  void sync() {
    if (fd_ >= 0 && ::fsync(fd_) != 0 && errno != EINVAL) file_detail::fail(path_, "fsync failed", errno);
  }

 private:
  int fd_ = -1;
  std::string path_;
};

// What kind of file `path` is, as a message for `who` ("--config", "--resume"): empty when it is a
// readable regular file, else why not ("no file", "is a directory", "cannot be read: ...").
inline std::string unreadable_reason(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0)
    return errno == ENOENT ? "no file '" + path + "'"
                           : "cannot open '" + path + "': " + std::strerror(errno);
  if (S_ISDIR(st.st_mode)) return "'" + path + "' is a directory, not a file";
  if (!S_ISREG(st.st_mode)) return "'" + path + "' is not a regular file";
  if (::access(path.c_str(), R_OK) != 0)
    return "cannot read '" + path + "': " + std::strerror(errno);
  return {};
}

// The whole of a regular file, at most max_bytes. A path that is no readable file is a ValueError
// (the input is wrong); a failing read is an IoError (the machine is). Both start with `who`.
inline std::string read_text_file(const std::string& path, const std::string& who,
                                  std::size_t max_bytes = std::size_t(64) << 20) {
  if (const std::string why = unreadable_reason(path); !why.empty())  // the caller named a wrong path
    throw ValueError(who + ": " + why);
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) file_detail::fail(path, who + ": cannot open", errno);
  std::string out;
  char buf[65536];
  for (;;) {
    const ssize_t r = ::read(fd, buf, sizeof buf);
    if (r < 0 && errno == EINTR) continue;
    if (r < 0) {
      const int err = errno;
      ::close(fd);
      file_detail::fail(path, who + ": read failed", err);
    }
    if (r == 0) break;
    if (out.size() + std::size_t(r) > max_bytes) {
      ::close(fd);
      throw ValueError(who + ": '" + path + "' is larger than " + std::to_string(max_bytes) + " bytes");
    }
    out.append(buf, std::size_t(r));
  }
  ::close(fd);
  return out;
}

}  // namespace odm::io
