// granqd's data dir (docs/service.md): the job database granq.sqlite3, the run files under
// runs/<id>/, and granqd.lock, which one daemon at a time holds.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace granq::server {

class JobStore;

// An exclusive advisory lock (flock) on DIR/granqd.lock, held for the life of the object (and
// released by the kernel when the process dies, however it dies). The file holds the holder's
// PID, so that a second daemon can name it. Not copyable.
class DataDirLock {
 public:
  // Creates the data dir if need be. Throws std::runtime_error naming the holder's PID when
  // another process holds the lock.
  explicit DataDirLock(const std::filesystem::path& data_dir);
  ~DataDirLock();
  DataDirLock(const DataDirLock&) = delete;
  DataDirLock& operator=(const DataDirLock&) = delete;

 private:
  int fd_ = -1;
};

// Bytes available to granqd on the file system of `dir` (or of its nearest existing ancestor;
// statvfs f_bavail; -1 if unknown).
int64_t FreeBytes(const std::filesystem::path& dir);
// "the data dir DIR has 3.2 MB free", for messages to clients and the log.
std::string DescribeFreeSpace(const std::filesystem::path& dir);

// Removes every file under data_dir/runs that the store does not name (a checkpoint written
// just before a crash and never recorded, a run directory of a submit that never committed, a
// temporary file of an interrupted atomic write). Symbolic links are removed, never followed.
// Returns the removed paths, relative to data_dir. Call before any run starts.
std::vector<std::string> RemoveUnrecordedFiles(const std::filesystem::path& data_dir,
                                               const JobStore& store);

}  // namespace granq::server
