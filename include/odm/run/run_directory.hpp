// RunDirectory: the folder a run writes (checkpoints, progress log, plots), held by one run at a
// time.
//
//   run::RunDirectory dir("runs/hopper");   // creates it, takes its lock, clears stale temporaries
//   dir.file("progress.csv")                // "runs/hopper/progress.csv"
//
// The lock is an flock() on <dir>/.lock, which also holds the owner's pid for the message: a
// second run on the same folder is refused ("runs/hopper is in use by another odm run (pid 4242)")
// instead of interleaving rows and overwriting the other's checkpoint. The kernel drops the lock
// when its process ends, however it ends (kill -9 too), so a dead run never blocks the next.
// Once the lock is held no other run writes here, so every "<name>.tmp.<pid>" left in the folder is
// a dead run's unfinished replacement (io::write_file_atomically) and is removed.
#pragma once

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "odm/core/error.hpp"
#include "odm/io/durable_file.hpp"

namespace odm::run {

class RunDirectory {
 public:
  explicit RunDirectory(const std::string& path) : path_(path) {
    io::ignore_file_size_signal();  // before the first write (the lock's pid)
    std::error_code ec;
    if (std::filesystem::exists(path, ec) && !std::filesystem::is_directory(path, ec))
      throw ValueError(path + ": exists and is not a directory");
    std::filesystem::create_directories(path, ec);
    if (ec) throw IoError(path + ": cannot create the run directory: " + ec.message());
    const std::string lock = file(".lock");
    fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd_ < 0) throw IoError(lock + ": cannot open the run directory's lock: " + std::strerror(errno));
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      const int err = errno;
      const std::string owner = read_owner();
      ::close(fd_);
      fd_ = -1;
      if (err == EWOULDBLOCK)
        throw ValueError(path + " is in use by another odm run" +
                      (owner.empty() ? std::string() : " (pid " + owner + ")") +
                      "; wait for it to end or give another --out");
      throw IoError(lock + ": cannot lock: " + std::strerror(err));
    }
    const std::string pid = std::to_string(::getpid()) + "\n";
    if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, pid.data(), pid.size(), 0) != ssize_t(pid.size())) {
      // The pid is only for the message another run prints; the lock itself is held.
    }
    removed_ = remove_stale_temporaries();
  }
  ~RunDirectory() {
    if (fd_ >= 0) ::close(fd_);  // closing releases the lock
  }
  RunDirectory(const RunDirectory&) = delete;
  RunDirectory& operator=(const RunDirectory&) = delete;

  const std::string& path() const { return path_; }
  std::string file(const std::string& name) const { return (std::filesystem::path(path_) / name).string(); }
  // The stale temporary files the constructor removed (for the run's first lines).
  const std::vector<std::string>& removed_temporaries() const { return removed_; }

 private:
  std::string read_owner() const {
    char buf[32] = {};
    const ssize_t n = ::pread(fd_, buf, sizeof buf - 1, 0);
    std::string s = n > 0 ? std::string(buf, std::size_t(n)) : std::string();
    while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
    for (char c : s)
      if (c < '0' || c > '9') return {};
    return s;
  }

  // "<anything>.tmp.<digits>", and the ".tmp" suffix older trainers used.
  static bool is_temporary(const std::string& name) {
    if (name.ends_with(".tmp")) return true;
    const auto at = name.rfind(".tmp.");
    if (at == std::string::npos || at + 5 == name.size()) return false;
    for (std::size_t i = at + 5; i < name.size(); ++i)
      if (name[i] < '0' || name[i] > '9') return false;
    return true;
  }

  std::vector<std::string> remove_stale_temporaries() const {
    std::vector<std::string> removed;
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator(path_, ec)) {
      const std::string name = entry.path().filename().string();
      if (!entry.is_regular_file(ec) || !is_temporary(name)) continue;
      if (std::filesystem::remove(entry.path(), ec)) removed.push_back(name);
    }
    return removed;
  }

  std::string path_;
  int fd_ = -1;
  std::vector<std::string> removed_;
};

}  // namespace odm::run
