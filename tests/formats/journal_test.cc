// The run journal's framing (proto/wire/journal.h): records read back as written, torn tails at
// every cut point, damaged frames named by offset, a reader that starts over, and the files that
// records name.
#include "wire/journal.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "granq/formats/extended_xyz.h"
#include "granq/formats/files.h"
#include "wire/records.h"

namespace {

namespace fs = std::filesystem;
using granq::v1::JournalEnd;
using granq::v1::JournalRecord;
using granq::wire::JournalCorruption;
using granq::wire::JournalReader;
using granq::wire::JournalWriter;

class Journal : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("granq_journal_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }
  fs::path dir_;
};

granq::TelemetrySample Sample(int64_t seq) {
  granq::TelemetrySample s;
  s.seq = seq;
  s.step = 10 * seq;
  s.time = 0.1 * seq + 1.0 / 3.0;  // not a short decimal
  s.dt = std::nextafter(0.01, 1.0);
  s.temperature = std::exp(-0.01 * static_cast<double>(seq));
  s.potential_energy = -std::sqrt(2.0) * static_cast<double>(seq);
  s.collisions = 7 * seq;
  s.sonine_a2 = -1e-300;
  return s;
}

granq::Snapshot SmallSnapshot(int64_t step) {
  granq::Snapshot snapshot;
  snapshot.step = step;
  snapshot.time = 0.5 * static_cast<double>(step) + 1.0 / 7.0;
  snapshot.box_length = 10.0;
  snapshot.position = Eigen::ArrayX3d::Random(4, 3) * 5.0 + 5.0;
  snapshot.velocity = Eigen::ArrayX3d::Random(4, 3);
  snapshot.angular_velocity = Eigen::ArrayX3d::Zero(4, 3);
  snapshot.charge = Eigen::ArrayXd::Constant(4, 0.25);
  return snapshot;
}

// Writes a start record, `n` telemetry records, a g(r), a warning and an end record; returns
// the records as written.
std::vector<JournalRecord> WriteJournal(const fs::path& dir, int n) {
  JournalWriter writer(dir, 3);
  std::vector<JournalRecord> written;
  granq::v1::JournalStart start;
  start.set_first_step(0);
  start.set_host("node-1");
  start.set_threads(2);
  start.mutable_coulomb()->set_method("ewald");
  start.mutable_coulomb()->set_alpha(1.0 / 3.0);
  writer.WriteStart(start);
  start.set_attempt(3);
  written.emplace_back();
  *written.back().mutable_start() = start;
  for (int i = 0; i < n; ++i) {
    writer.OnTelemetry(Sample(i));
    written.emplace_back();
    *written.back().mutable_telemetry() = granq::wire::ToProto(Sample(i));
  }
  granq::RadialDistributionFrame rdf;
  rdf.step = 40;
  rdf.samples = 3;
  rdf.r = {0.25, 0.75};
  rdf.g = {0.0, 1.0 + 1e-16};
  writer.OnRadialDistribution(rdf);
  written.emplace_back();
  *written.back().mutable_rdf() = granq::wire::ToProto(rdf);
  writer.OnWarning("Gamma >= 10 under minimum image");
  written.emplace_back();
  written.back().set_warning("Gamma >= 10 under minimum image");
  writer.WriteEnd(JournalEnd::COMPLETED, 40);
  written.emplace_back();
  written.back().mutable_end()->set_outcome(JournalEnd::COMPLETED);
  written.back().mutable_end()->set_step(40);
  return written;
}

void ExpectSame(const std::vector<JournalRecord>& a, const std::vector<JournalRecord>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].SerializeAsString(), b[i].SerializeAsString()) << i;  // doubles bit for bit
  }
}

// The file offsets at which the frames of `bytes` begin, and its end.
std::vector<size_t> FrameStarts(const std::string& bytes) {
  std::vector<size_t> starts;
  size_t at = 0;
  while (at < bytes.size()) {
    starts.push_back(at);
    uint32_t length = 0;
    for (int i = 0; i < 4; ++i)
      length |= uint32_t{static_cast<unsigned char>(bytes[at + i])} << 8 * i;
    at += 8 + length;
  }
  starts.push_back(at);
  return starts;
}

void WriteBytes(const fs::path& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

void AppendBytes(const fs::path& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::app) << bytes;
}

TEST(JournalChecksums, AreTheStandardOnes) {
  EXPECT_EQ(granq::wire::Crc32("123456789"), 0xCBF43926u);  // the CRC-32/ISO-HDLC check value
  EXPECT_EQ(granq::wire::Crc32(""), 0u);
  EXPECT_EQ(granq::wire::Sha256Hex("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST_F(Journal, RecordsReadBackAsWritten) {
  const auto written = WriteJournal(dir_, 50);
  JournalReader reader(dir_ / "journal.bin");
  const auto read = reader.Poll();
  ExpectSame(read, written);
  EXPECT_EQ(reader.offset(), static_cast<int64_t>(fs::file_size(dir_ / "journal.bin")));
  EXPECT_TRUE(reader.Poll().empty());  // nothing new
  // A frame is length, CRC and payload, little-endian.
  const std::string bytes = granq::ReadFile(dir_ / "journal.bin");
  const std::string first = granq::wire::JournalFrame(written[0]);
  EXPECT_EQ(bytes.substr(0, first.size()), first);
  const std::string payload = written[0].SerializeAsString();
  EXPECT_EQ(static_cast<unsigned char>(first[0]), payload.size() & 0xff);
  EXPECT_EQ(first.substr(8), payload);
  // max_records: in batches, none lost or repeated.
  JournalReader batches(dir_ / "journal.bin");
  std::vector<JournalRecord> all;
  for (auto batch = batches.Poll(7); !batch.empty(); batch = batches.Poll(7)) {
    EXPECT_LE(batch.size(), 7u);
    all.insert(all.end(), batch.begin(), batch.end());
  }
  ExpectSame(all, written);
}

TEST_F(Journal, AMissingFileHasNoRecordsYet) {
  JournalReader reader(dir_ / "journal.bin");
  EXPECT_TRUE(reader.Poll().empty());
  EXPECT_EQ(reader.offset(), 0);
  WriteJournal(dir_, 2);
  EXPECT_EQ(reader.Poll().size(), 2u + 4u);
}

TEST_F(Journal, ATornTailYieldsTheCompleteRecordsAndCompletesLater) {
  const auto written = WriteJournal(dir_ / "whole", 5);
  const std::string bytes = granq::ReadFile(dir_ / "whole" / "journal.bin");
  const auto starts = FrameStarts(bytes);
  ASSERT_EQ(starts.size(), written.size() + 1);
  const size_t last = starts[starts.size() - 2];
  const fs::path path = dir_ / "journal.bin";
  // Every cut point of the last frame, a reader each: the complete records only, then the rest.
  for (size_t cut = last; cut < bytes.size(); ++cut) {
    WriteBytes(path, bytes.substr(0, cut));
    JournalReader reader(path);
    const auto before = reader.Poll();
    ASSERT_EQ(before.size(), written.size() - 1) << "cut at " << cut;
    EXPECT_EQ(reader.offset(), static_cast<int64_t>(last)) << "cut at " << cut;
    EXPECT_TRUE(reader.Poll().empty()) << "cut at " << cut;
    AppendBytes(path, bytes.substr(cut));
    const auto after = reader.Poll();
    ASSERT_EQ(after.size(), 1u) << "cut at " << cut;
    EXPECT_EQ(after[0].SerializeAsString(), written.back().SerializeAsString());
    EXPECT_EQ(reader.offset(), static_cast<int64_t>(bytes.size()));
  }
  // One reader following the file as it grows a byte at a time: each record once, as soon as
  // its last byte is there.
  WriteBytes(path, "");
  JournalReader follower(path);
  std::vector<JournalRecord> followed;
  size_t frame = 1;
  for (size_t size = 1; size <= bytes.size(); ++size) {
    AppendBytes(path, bytes.substr(size - 1, 1));
    const auto got = follower.Poll();
    if (size == starts[frame]) {
      ASSERT_EQ(got.size(), 1u) << "at " << size;
      ++frame;
    } else {
      ASSERT_TRUE(got.empty()) << "at " << size;
    }
    followed.insert(followed.end(), got.begin(), got.end());
  }
  ExpectSame(followed, written);
}

TEST_F(Journal, AFlippedByteIsAnErrorNamingTheFileAndTheOffset) {
  const auto written = WriteJournal(dir_ / "whole", 5);
  const std::string bytes = granq::ReadFile(dir_ / "whole" / "journal.bin");
  const auto starts = FrameStarts(bytes);
  const fs::path path = dir_ / "journal.bin";
  for (const size_t frame : {size_t{0}, size_t{3}, written.size() - 1}) {
    // Every byte of the frame but its length (a changed length is a shorter or longer frame).
    for (size_t at = starts[frame] + 4; at < starts[frame + 1]; ++at) {
      std::string damaged = bytes;
      damaged[at] = static_cast<char>(damaged[at] ^ 0x20);
      WriteBytes(path, damaged);
      JournalReader reader(path);
      // The records before the damaged frame first, then the error at that frame.
      EXPECT_EQ(frame == 0 ? 0u : reader.Poll().size(), frame);
      try {
        reader.Poll();
        ADD_FAILURE() << "no error for byte " << at << " of frame " << frame;
      } catch (const JournalCorruption& e) {
        EXPECT_EQ(e.offset(), static_cast<int64_t>(starts[frame]));
        EXPECT_EQ(e.path(), path);
        const std::string what = e.what();
        EXPECT_NE(what.find(path.string()), std::string::npos) << what;
        EXPECT_NE(what.find("offset " + std::to_string(starts[frame])), std::string::npos) << what;
      }
      EXPECT_EQ(reader.offset(), static_cast<int64_t>(starts[frame]));
    }
  }
  // An impossible length: above 64 MiB, or 0 (a tail of zeros, as a crash can leave).
  for (const uint32_t length : {granq::wire::kMaxJournalRecordBytes + 1, 0u}) {
    std::string damaged = bytes.substr(0, starts[2]);
    for (int i = 0; i < 4; ++i) damaged.push_back(static_cast<char>((length >> 8 * i) & 0xff));
    damaged += std::string(4, '\0');
    WriteBytes(path, damaged);
    JournalReader reader(path, static_cast<int64_t>(starts[2]));
    try {
      reader.Poll();
      ADD_FAILURE() << "no error for length " << length;
    } catch (const JournalCorruption& e) {
      EXPECT_EQ(e.offset(), static_cast<int64_t>(starts[2]));
      EXPECT_NE(std::string(e.what()).find("impossible length"), std::string::npos) << e.what();
    }
  }
  // A file shorter than what was read: replaced.
  WriteBytes(path, bytes);
  JournalReader reader(path);
  reader.Poll();
  WriteBytes(path, bytes.substr(0, starts[1]));
  EXPECT_THROW(reader.Poll(), JournalCorruption);
}

TEST_F(Journal, ANewReaderReadsEverythingAgainOrGoesOnFromAKeptOffset) {
  const auto written = WriteJournal(dir_, 20);
  const fs::path path = dir_ / "journal.bin";
  JournalReader first(path);
  const auto part = first.Poll(10);
  ASSERT_EQ(part.size(), 10u);
  // granqd restarted: from the beginning, or from where the previous reader stopped.
  JournalReader again(path);
  ExpectSame(again.Poll(), written);
  JournalReader resumed(path, first.offset());
  auto rest = resumed.Poll();
  ASSERT_EQ(rest.size(), written.size() - 10);
  std::vector<JournalRecord> joined = part;
  joined.insert(joined.end(), rest.begin(), rest.end());
  ExpectSame(joined, written);
}

TEST_F(Journal, SnapshotsAndCheckpointsAreFilesVerifiedBySizeAndSha256) {
  std::vector<std::string> checkpoints;
  granq::Snapshot snapshot = SmallSnapshot(100);
  {
    JournalWriter::Options options;
    options.particles = 4;
    double now = 0.0;
    options.time = [&now] { return now; };
    JournalWriter writer(dir_, 0, options);
    writer.OnSnapshot(snapshot);
    for (int k = 1; k <= 4; ++k) {
      now = 1.5 * k;
      checkpoints.push_back("checkpoint bytes " + std::to_string(k) + std::string(100 * k, '\x01'));
      writer.OnCheckpoint(100 * k, checkpoints.back());
    }
    writer.WriteEnd(JournalEnd::SUSPENDED, 400);
    // The journal refuses a second writer for the same attempt.
    EXPECT_THROW(JournalWriter(dir_, 0), granq::IoError);
  }
  JournalReader reader(dir_ / "journal.bin");
  const auto records = reader.Poll();
  ASSERT_EQ(records.size(), 6u);
  ASSERT_TRUE(records[0].has_snapshot());
  const auto& s = records[0].snapshot();
  EXPECT_EQ(s.path(), "snapshots/step_000000000100.xyz");
  EXPECT_EQ(s.step(), 100);
  EXPECT_EQ(s.time(), snapshot.time);
  EXPECT_EQ(s.particles(), 4);
  const std::string xyz = granq::ToExtendedXyz(snapshot);
  EXPECT_EQ(granq::wire::ReadJournalFile(dir_, s), xyz);
  const granq::Snapshot back = granq::wire::ReadJournalSnapshot(dir_, s);
  EXPECT_TRUE((back.position == snapshot.position).all());
  EXPECT_EQ(granq::ToExtendedXyz(back), xyz);  // what StoreSink writes is the file again
  for (int k = 1; k <= 4; ++k) {
    const auto& c = records[k].checkpoint();
    EXPECT_EQ(c.step(), 100 * k);
    EXPECT_EQ(c.time(), 1.5 * k);
    EXPECT_EQ(c.particles(), 4);
    EXPECT_EQ(c.size(), static_cast<int64_t>(checkpoints[k - 1].size()));
    // The newest two are kept.
    if (k >= 3) {
      EXPECT_EQ(granq::wire::ReadJournalFile(dir_, c), checkpoints[k - 1]);
    } else {
      EXPECT_FALSE(fs::exists(dir_ / c.path())) << c.path();
    }
  }
  EXPECT_EQ(records[5].end().outcome(), JournalEnd::SUSPENDED);

  // A damaged or replaced file, a wrong size, a path out of the directory: errors.
  auto damaged = records[4].checkpoint();
  std::string bytes = checkpoints[3];
  bytes[3] = 'X';
  granq::WriteFileAtomically(dir_ / damaged.path(), bytes);
  EXPECT_THROW(granq::wire::ReadJournalFile(dir_, damaged), JournalCorruption);
  damaged.set_size(damaged.size() + 1);
  EXPECT_THROW(granq::wire::ReadJournalFile(dir_, damaged), JournalCorruption);
  auto outside = records[3].checkpoint();
  for (const char* path : {"../journal.bin", "/etc/hostname", ""}) {
    outside.set_path(path);
    EXPECT_THROW(granq::wire::ReadJournalFile(dir_, outside), JournalCorruption) << path;
  }
  fs::create_symlink(dir_ / records[3].checkpoint().path(), dir_ / "checkpoints" / "link.bin");
  outside = records[3].checkpoint();
  outside.set_path("checkpoints/link.bin");
  EXPECT_THROW(granq::wire::ReadJournalFile(dir_, outside), granq::IoError);
}

}  // namespace
