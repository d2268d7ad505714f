#include "wire/journal.h"

#include <fcntl.h>
#include <openssl/evp.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <system_error>

#include "granq/formats/extended_xyz.h"
#include "granq/formats/files.h"
#include "wire/records.h"

namespace granq::wire {

namespace fs = std::filesystem;
using granq::v1::JournalEnd;
using granq::v1::JournalFile;
using granq::v1::JournalRecord;

namespace {

constexpr std::array<uint32_t, 256> MakeCrcTable() {
  std::array<uint32_t, 256> table{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    table[i] = c;
  }
  return table;
}
constexpr std::array<uint32_t, 256> kCrcTable = MakeCrcTable();

void PutLittleEndian(uint32_t value, char* out) {
  for (int i = 0; i < 4; ++i) out[i] = static_cast<char>((value >> (8 * i)) & 0xff);
}

uint32_t GetLittleEndian(const char* in) {
  uint32_t value = 0;
  for (int i = 0; i < 4; ++i) value |= uint32_t{static_cast<unsigned char>(in[i])} << (8 * i);
  return value;
}

[[noreturn]] void ThrowErrno(const std::string& what, const fs::path& path, int error) {
  throw granq::IoError(what + " " + path.string() + ": " + std::strerror(error), error);
}

void SyncDirectory(const fs::path& dir) {
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

// Reads [offset, offset + size) of fd, or less at the end of the file.
std::string ReadAt(int fd, int64_t offset, size_t size, const fs::path& path) {
  std::string data(size, '\0');
  size_t done = 0;
  while (done < size) {
    const ssize_t n = ::pread(fd, data.data() + done, size - done, offset + done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) ThrowErrno("cannot read", path, errno);
    if (n == 0) break;
    done += static_cast<size_t>(n);
  }
  data.resize(done);
  return data;
}

std::string CheckpointName(int64_t step) {
  char name[64];
  std::snprintf(name, sizeof name, "checkpoints/step_%012" PRId64 ".bin", step);
  return name;
}

std::string SnapshotName(int64_t step) {
  char name[64];
  std::snprintf(name, sizeof name, "snapshots/step_%012" PRId64 ".xyz", step);
  return name;
}

}  // namespace

uint32_t Crc32(std::string_view data) {
  uint32_t c = 0xFFFFFFFFu;
  for (const char byte : data)
    c = kCrcTable[(c ^ static_cast<unsigned char>(byte)) & 0xff] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

std::string Sha256Hex(std::string_view data) {
  std::array<unsigned char, EVP_MAX_MD_SIZE> digest{};
  unsigned int size = 0;
  if (EVP_Digest(data.data(), data.size(), digest.data(), &size, EVP_sha256(), nullptr) != 1) {
    throw granq::Error("SHA-256 failed (OpenSSL EVP_Digest)");
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string hex;
  hex.reserve(2 * size);
  for (unsigned int i = 0; i < size; ++i) {
    hex.push_back(kHex[digest[i] >> 4]);
    hex.push_back(kHex[digest[i] & 0xf]);
  }
  return hex;
}

std::string JournalFrame(const JournalRecord& record) {
  const size_t size = record.ByteSizeLong();
  if (size == 0 || size > kMaxJournalRecordBytes) {
    throw granq::IoError("a journal record of " + std::to_string(size) +
                         " bytes (1 .. 64 MiB allowed)");
  }
  std::string frame(kJournalFrameHeaderBytes + size, '\0');
  if (!record.SerializeToArray(frame.data() + kJournalFrameHeaderBytes, static_cast<int>(size))) {
    throw granq::IoError("cannot serialize a journal record");
  }
  PutLittleEndian(static_cast<uint32_t>(size), frame.data());
  PutLittleEndian(Crc32(std::string_view(frame).substr(kJournalFrameHeaderBytes)),
                  frame.data() + 4);
  return frame;
}

// ---- JournalWriter ---------------------------------------------------------------------------

JournalWriter::JournalWriter(fs::path dir, int attempt, Options options)
    : dir_(std::move(dir)), attempt_(attempt), options_(std::move(options)) {
  fs::create_directories(dir_ / "snapshots");
  fs::create_directories(dir_ / "checkpoints");
  const fs::path path = journal_path();
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) ThrowErrno("cannot open", path, errno);
  struct stat st {};
  if (::fstat(fd_, &st) != 0) {
    const int error = errno;
    ::close(fd_);
    ThrowErrno("cannot stat", path, error);
  }
  if (st.st_size != 0) {
    ::close(fd_);
    fd_ = -1;
    throw granq::IoError(path.string() + " already holds a journal (" + std::to_string(st.st_size) +
                         " bytes): an attempt is written once");
  }
  SyncDirectory(dir_);  // the journal's name survives a crash
}

JournalWriter::~JournalWriter() {
  if (fd_ >= 0) ::close(fd_);
}

void JournalWriter::Append(const JournalRecord& record, bool sync) {
  const std::string frame = JournalFrame(record);
  const fs::path path = journal_path();
  if (torn_) {
    throw granq::IoError(path.string() + " ends in a frame that could not be completed or cut off");
  }
  size_t done = 0;
  while (done < frame.size()) {
    const ssize_t n = ::write(fd_, frame.data() + done, frame.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int error = n < 0 ? errno : ENOSPC;
      // Cut a partial frame off again: the next frame must follow a whole one.
      // If that fails, the torn frame stays and no frame follows it: a reader waits there.
      if (done > 0 && ::ftruncate(fd_, size_) != 0) torn_ = true;
      ThrowErrno("cannot write", path, error);
    }
    done += static_cast<size_t>(n);
  }
  size_ += static_cast<int64_t>(frame.size());
  if (sync && ::fsync(fd_) != 0) ThrowErrno("cannot sync", path, errno);
}

JournalFile JournalWriter::WriteFile(const std::string& relative, const std::string& bytes,
                                     int64_t step, double time, int64_t particles) {
  granq::WriteFileAtomically(dir_ / relative, bytes);  // fsyncs the file and the rename
  JournalFile file;
  file.set_step(step);
  file.set_time(time);
  file.set_particles(particles);
  file.set_path(relative);
  file.set_sha256(Sha256Hex(bytes));
  file.set_size(static_cast<int64_t>(bytes.size()));
  return file;
}

void JournalWriter::WriteStart(granq::v1::JournalStart start) {
  start.set_attempt(attempt_);
  JournalRecord record;
  *record.mutable_start() = std::move(start);
  Append(record, false);
}

void JournalWriter::WriteEnd(JournalEnd::Outcome outcome, int64_t step, const std::string& error) {
  JournalRecord record;
  auto* end = record.mutable_end();
  end->set_outcome(outcome);
  end->set_error(error);
  end->set_step(step);
  Append(record, true);
}

void JournalWriter::OnTelemetry(const granq::TelemetrySample& sample) {
  latest_time_ = sample.time;
  JournalRecord record;
  *record.mutable_telemetry() = ToProto(sample);
  Append(record, false);
}

void JournalWriter::OnRadialDistribution(const granq::RadialDistributionFrame& frame) {
  JournalRecord record;
  *record.mutable_rdf() = ToProto(frame);
  Append(record, false);
}

void JournalWriter::OnSnapshot(const granq::Snapshot& snapshot) {
  latest_time_ = snapshot.time;
  JournalRecord record;
  *record.mutable_snapshot() =
      WriteFile(SnapshotName(snapshot.step), granq::ToExtendedXyz(snapshot), snapshot.step,
                snapshot.time, snapshot.position.rows());
  Append(record, false);
}

void JournalWriter::OnCheckpoint(int64_t step, const std::string& bytes) {
  const std::string name = CheckpointName(step);
  const double time = options_.time ? options_.time() : latest_time_;
  JournalRecord record;
  *record.mutable_checkpoint() = WriteFile(name, bytes, step, time, options_.particles);
  Append(record, true);  // with every record before it
  if (checkpoints_.empty() || checkpoints_.back() != name) checkpoints_.push_back(name);
  while (static_cast<int>(checkpoints_.size()) > std::max(1, options_.keep_checkpoints)) {
    std::error_code ignored;
    fs::remove(dir_ / checkpoints_.front(), ignored);
    checkpoints_.pop_front();
  }
}

void JournalWriter::OnWarning(const std::string& warning) {
  JournalRecord record;
  record.set_warning(warning);
  Append(record, false);
}

// ---- JournalReader ---------------------------------------------------------------------------

JournalReader::JournalReader(fs::path path, int64_t offset)
    : path_(std::move(path)), offset_(offset) {}

std::vector<JournalRecord> JournalReader::Poll(size_t max_records) {
  std::vector<JournalRecord> records;
  if (max_records == 0) return records;
  const int fd = ::open(path_.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    if (errno == ENOENT) return records;  // not written yet
    ThrowErrno("cannot open", path_, errno);
  }
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0) ThrowErrno("cannot stat", path_, errno);
  const int64_t size = st.st_size;
  if (size < offset_) {
    throw JournalCorruption(path_.string() + " is " + std::to_string(size) +
                                " bytes, shorter than the " + std::to_string(offset_) +
                                " already read: replaced or truncated",
                            path_, offset_);
  }
  // Read in blocks; a frame larger than a block is read on its own.
  constexpr size_t kBlock = 1 << 20;
  std::string buffer;
  int64_t buffer_offset = offset_;  // file offset of buffer[0]
  size_t at = 0;                    // the next frame's start in buffer
  while (records.size() < max_records && offset_ < size) {
    auto need = [&](size_t bytes) {
      if (buffer.size() - at >= bytes) return true;
      const int64_t available = size - (buffer_offset + static_cast<int64_t>(at));
      if (available < static_cast<int64_t>(bytes)) return false;
      buffer.erase(0, at);
      buffer_offset += static_cast<int64_t>(at);
      at = 0;
      const size_t want = std::max(bytes, kBlock);
      const int64_t from = buffer_offset + static_cast<int64_t>(buffer.size());
      const size_t read = static_cast<size_t>(
          std::min<int64_t>(static_cast<int64_t>(want - buffer.size()), size - from));
      buffer += ReadAt(fd, from, read, path_);
      return buffer.size() >= bytes;  // less if the file shrank meanwhile: wait
    };
    if (!need(kJournalFrameHeaderBytes)) break;
    const uint32_t length = GetLittleEndian(buffer.data() + at);
    const uint32_t crc = GetLittleEndian(buffer.data() + at + 4);
    if (length == 0 || length > kMaxJournalRecordBytes) {
      if (!records.empty()) break;  // this call returns the good records; the next one throws
      throw JournalCorruption(path_.string() + ": a frame of impossible length " +
                                  std::to_string(length) + " at offset " + std::to_string(offset_),
                              path_, offset_);
    }
    if (!need(kJournalFrameHeaderBytes + length)) break;  // a torn tail: the rest comes later
    const std::string_view payload(buffer.data() + at + kJournalFrameHeaderBytes, length);
    if (Crc32(payload) != crc) {
      if (!records.empty()) break;
      throw JournalCorruption(
          path_.string() + ": CRC mismatch in the frame at offset " + std::to_string(offset_),
          path_, offset_);
    }
    JournalRecord record;
    if (!record.ParseFromArray(payload.data(), static_cast<int>(payload.size())) ||
        record.record_case() == JournalRecord::RECORD_NOT_SET) {
      if (!records.empty()) break;
      throw JournalCorruption(path_.string() + ": the frame at offset " + std::to_string(offset_) +
                                  " is not a journal record",
                              path_, offset_);
    }
    records.push_back(std::move(record));
    at += kJournalFrameHeaderBytes + length;
    offset_ += kJournalFrameHeaderBytes + length;
  }
  return records;
}

// ---- files named by records ------------------------------------------------------------------

std::string ReadJournalFile(const fs::path& journal_dir, const JournalFile& file) {
  const fs::path relative(file.path());
  const auto corrupt = [&](const std::string& why) {
    return JournalCorruption((journal_dir / relative).string() + ": " + why, journal_dir / relative,
                             -1);
  };
  if (relative.empty() || relative.is_absolute()) throw corrupt("not a path under the journal");
  for (const auto& part : relative) {
    if (part == "..") throw corrupt("not a path under the journal");
  }
  const fs::path path = journal_dir / relative;
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
  if (fd < 0) ThrowErrno("cannot open", path, errno);
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0) ThrowErrno("cannot stat", path, errno);
  if (!S_ISREG(st.st_mode)) throw corrupt("not a regular file");
  if (st.st_size != file.size()) {
    throw corrupt(std::to_string(st.st_size) + " bytes, the record says " +
                  std::to_string(file.size()));
  }
  std::string bytes = ReadAt(fd, 0, static_cast<size_t>(st.st_size), path);
  if (static_cast<int64_t>(bytes.size()) != file.size()) {
    throw corrupt("shorter than its record says");
  }
  if (Sha256Hex(bytes) != file.sha256()) throw corrupt("SHA-256 differs from its record");
  return bytes;
}

granq::Snapshot ReadJournalSnapshot(const fs::path& journal_dir, const JournalFile& file) {
  return granq::FromExtendedXyz(ReadJournalFile(journal_dir, file));
}

}  // namespace granq::wire
