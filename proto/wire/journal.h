// The run journal (docs/slurm.md, The run journal): what `granq-sim --worker DIR` writes into
// DIR/attempt-K/ while a Slurm job runs, and what granqd follows from the shared filesystem into
// its store through the same RunSink as a local run.
//
// DIR/attempt-K/journal.bin is a sequence of frames, each
//   4 bytes  payload length n, little-endian (1 .. 64 MiB)
//   4 bytes  CRC-32 (IEEE 802.3, as zlib's crc32) of the payload, little-endian
//   n bytes  a serialized granq.v1.JournalRecord (granq/v1/journal.proto)
// appended with one write(2) each on a file opened O_APPEND, so that a reader sees a prefix of
// the frames, possibly followed by the beginning of one more (a torn tail: the writer is between
// two writes, or was killed in one). Snapshots (snapshots/step_<step>.xyz) and checkpoints
// (checkpoints/step_<step>.bin) are files of their own, written atomically before the record
// that names them, with their size and SHA-256 in it.
#pragma once

#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "granq/error.h"
#include "granq/formats/records.h"
#include "granq/run_driver.h"
#include "granq/v1/journal.pb.h"

namespace granq::wire {

inline constexpr char kJournalFileName[] = "journal.bin";
inline constexpr uint32_t kJournalFrameHeaderBytes = 8;
inline constexpr uint32_t kMaxJournalRecordBytes = 64u << 20;

// CRC-32 (IEEE 802.3, reflected, polynomial 0xEDB88320; crc32 of zlib and of gzip).
uint32_t Crc32(std::string_view data);

// SHA-256 of data as lower-case hex (OpenSSL; the digest the job store keeps for its files).
std::string Sha256Hex(std::string_view data);

// `record` as one frame: length, CRC-32, payload.
std::string JournalFrame(const granq::v1::JournalRecord& record);

// A journal (or a file it names) that is damaged: a complete frame whose CRC does not match, an
// impossible length, a payload that is not a JournalRecord, a file that shrank, a snapshot or
// checkpoint whose size or SHA-256 differ from its record. error_number() is 0.
class JournalCorruption : public granq::IoError {
 public:
  JournalCorruption(const std::string& message, std::filesystem::path path, int64_t offset)
      : granq::IoError(message), path_(std::move(path)), offset_(offset) {}
  const std::filesystem::path& path() const { return path_; }
  int64_t offset() const { return offset_; }  // of the frame in the journal; -1 for a named file

 private:
  std::filesystem::path path_;
  int64_t offset_;
};

// Writes one attempt of a run: DIR/journal.bin (DIR = the attempt's directory, created with its
// snapshots/ and checkpoints/), the snapshot files and the checkpoint files. A RunSink for
// DriveRun, with WriteStart before it and WriteEnd after it. Telemetry, g(r) and warning records
// are only written (the page cache shows them to a reader on this node at once); checkpoint and
// end records are fsynced with everything before them. Of the checkpoint files the newest 2 are
// kept: an older one is deleted once the record of a newer one is on disk. Failures throw
// granq::IoError (carrying the errno); a frame that could not be written whole is cut off again
// (or, if even that fails, nothing more is written), so no frame ever follows a torn one.
class JournalWriter final : public granq::RunSink {
 public:
  struct Options {
    int64_t particles = 0;  // JournalFile.particles of checkpoints
    // The simulated time of a checkpoint (e.g. [&sim] { return sim.time(); }); unset = the time
    // of the latest telemetry sample or snapshot.
    std::function<double()> time;
    int keep_checkpoints = 2;
  };

  // Refuses (IoError) a DIR that already holds a non-empty journal: an attempt writes once.
  JournalWriter(std::filesystem::path dir, int attempt, Options options);
  JournalWriter(std::filesystem::path dir, int attempt)
      : JournalWriter(std::move(dir), attempt, Options{}) {}
  ~JournalWriter() override;
  JournalWriter(const JournalWriter&) = delete;
  JournalWriter& operator=(const JournalWriter&) = delete;

  // The first record; its attempt is this writer's.
  void WriteStart(granq::v1::JournalStart start);
  // The last record, fsynced.
  void WriteEnd(granq::v1::JournalEnd::Outcome outcome, int64_t step,
                const std::string& error = "");

  void OnTelemetry(const granq::TelemetrySample& sample) override;
  void OnRadialDistribution(const granq::RadialDistributionFrame& frame) override;
  void OnSnapshot(const granq::Snapshot& snapshot) override;
  void OnCheckpoint(int64_t step, const std::string& bytes) override;
  void OnWarning(const std::string& warning) override;

  const std::filesystem::path& dir() const { return dir_; }
  std::filesystem::path journal_path() const { return dir_ / kJournalFileName; }
  int64_t bytes_written() const { return size_; }

 private:
  void Append(const granq::v1::JournalRecord& record, bool sync);
  // Writes `bytes` atomically to DIR/relative and describes it.
  granq::v1::JournalFile WriteFile(const std::string& relative, const std::string& bytes,
                                   int64_t step, double time, int64_t particles);

  std::filesystem::path dir_;
  int attempt_;
  Options options_;
  int fd_ = -1;
  int64_t size_ = 0;   // bytes of whole frames in the journal
  bool torn_ = false;  // a partial frame could not be cut off: nothing more is written
  double latest_time_ = 0.0;
  std::deque<std::string> checkpoints_;  // relative paths, oldest first
};

// Follows a journal as it grows. Each Poll() opens the file anew (NFS's close-to-open
// consistency: a reader on another node sees what the writer wrote before its latest write once
// it opens the file after it; and a writer restarted on the same path is seen), reads every
// complete frame after offset() and returns their records; an incomplete frame at the end stays
// for the next call. A missing file has no records yet. Not thread-safe.
class JournalReader {
 public:
  // offset: where to begin, a frame boundary a previous reader's offset() returned (0 = the
  // beginning), e.g. kept by granqd across its own restart.
  explicit JournalReader(std::filesystem::path path, int64_t offset = 0);

  // At most max_records records. A damaged complete frame, an impossible length (0 or above
  // 64 MiB) or a file shorter than offset() is an error: the records before it are returned, and
  // the next call, which starts at it, throws JournalCorruption (path and the frame's offset).
  // granq::IoError for a file that cannot be read.
  std::vector<granq::v1::JournalRecord> Poll(
      size_t max_records = std::numeric_limits<size_t>::max());

  // Bytes consumed: the end of the last frame returned.
  int64_t offset() const { return offset_; }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
  int64_t offset_;
};

// The bytes of the file a snapshot or checkpoint record names, under the journal's directory,
// checked against the record's size and SHA-256 (JournalCorruption if they differ, or if the
// path is absolute or leaves the directory; granq::IoError if it cannot be read). The final
// component is opened without following a symbolic link.
std::string ReadJournalFile(const std::filesystem::path& journal_dir,
                            const granq::v1::JournalFile& file);

// A snapshot record's snapshot, as StoreSink::OnSnapshot takes it (its extended XYZ round-trips
// exactly: ToExtendedXyz of the result is the file's bytes).
granq::Snapshot ReadJournalSnapshot(const std::filesystem::path& journal_dir,
                                    const granq::v1::JournalFile& file);

}  // namespace granq::wire
