#include "service/data_dir.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <set>
#include <stdexcept>

#include "store/job_store.h"

namespace granq::server {

namespace fs = std::filesystem;

DataDirLock::DataDirLock(const fs::path& data_dir) {
  std::error_code created;
  fs::create_directories(data_dir, created);
  if (created) {
    throw std::runtime_error("cannot create the data dir " + data_dir.string() + ": " +
                             created.message() + "; " + DescribeFreeSpace(data_dir));
  }
  const fs::path file = data_dir / "granqd.lock";
  fd_ = ::open(file.c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW, 0644);
  if (fd_ < 0) {
    throw std::runtime_error("cannot open " + file.string() + ": " + std::strerror(errno) + "; " +
                             DescribeFreeSpace(data_dir));
  }
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int error = errno;
    char holder[32] = {0};
    const ssize_t n = ::pread(fd_, holder, sizeof holder - 1, 0);
    ::close(fd_);
    fd_ = -1;
    if (error != EWOULDBLOCK) {
      throw std::runtime_error("cannot lock " + file.string() + ": " + std::strerror(error));
    }
    std::string pid = n > 0 ? std::string(holder, static_cast<size_t>(n)) : "";
    while (!pid.empty() && (pid.back() == '\n' || pid.back() == ' ')) pid.pop_back();
    throw std::runtime_error("the data dir " + data_dir.string() + " is in use by another granqd" +
                             (pid.empty() ? "" : " (PID " + pid + ")") + ", which holds " +
                             file.string() + "; stop it first or choose another --data-dir");
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd_, 0) != 0 ||
      ::pwrite(fd_, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size())) {
    // The lock holds all the same; only the PID in the message of a second daemon is missing.
  }
}

DataDirLock::~DataDirLock() {
  if (fd_ >= 0) ::close(fd_);
}

int64_t FreeBytes(const fs::path& dir) {
  // A data dir not made yet lives on the file system of its nearest existing ancestor.
  fs::path existing = dir.empty() ? fs::path(".") : dir;
  std::error_code error;
  while (!fs::exists(existing, error)) {
    if (!existing.has_parent_path() || existing.parent_path() == existing) {
      existing = existing.is_absolute() ? existing.root_path() : fs::path(".");
      break;
    }
    existing = existing.parent_path();
  }
  struct statvfs fs_info {};
  if (::statvfs(existing.c_str(), &fs_info) != 0) return -1;
  return static_cast<int64_t>(fs_info.f_bavail) * static_cast<int64_t>(fs_info.f_frsize);
}

std::string DescribeFreeSpace(const fs::path& dir) {
  const int64_t free = FreeBytes(dir);
  char text[64];
  if (free < 0) {
    std::snprintf(text, sizeof text, "unknown free space");
  } else {
    std::snprintf(text, sizeof text, "%.1f MB free", static_cast<double>(free) / 1e6);
  }
  return "the data dir " + dir.string() + " has " + text;
}

std::vector<std::string> RemoveUnrecordedFiles(const fs::path& data_dir, const JobStore& store) {
  std::set<fs::path> recorded;
  for (const auto& path : store.AllArtifactPaths())
    recorded.insert(fs::path(path).lexically_normal());
  std::vector<std::string> removed;
  const fs::path runs = data_dir / "runs";
  std::error_code error;
  if (!fs::is_directory(fs::symlink_status(runs, error))) return removed;
  // Paths are compared as written (lexically): a link is judged as itself, never by its target.
  std::vector<fs::path> unrecorded, directories;
  for (auto it = fs::recursive_directory_iterator(runs, error);
       !error && it != fs::recursive_directory_iterator(); it.increment(error)) {
    const auto status = it->symlink_status(error);
    if (error) break;
    if (fs::is_directory(status)) {
      directories.push_back(it->path());
      continue;  // directories stay while they hold something; their files are judged
    }
    if (recorded.count(it->path().lexically_relative(data_dir).lexically_normal()) == 0) {
      unrecorded.push_back(it->path());
    }
  }
  for (const auto& path : unrecorded) {
    std::error_code ignored;
    if (fs::remove(path, ignored)) removed.push_back(path.lexically_relative(data_dir).string());
  }
  // Directories left empty (a submit that never committed), deepest first.
  for (auto it = directories.rbegin(); it != directories.rend(); ++it) {
    std::error_code ignored;
    if (fs::is_empty(*it, ignored)) fs::remove(*it, ignored);
  }
  return removed;
}

}  // namespace granq::server
