// The data dir: DataDirLock excludes a second holder (in this process too, as flock locks belong
// to open file descriptions) and names the holder's PID; FreeBytes and DescribeFreeSpace; and
// RemoveUnrecordedFiles against a real JobStore, each test in its own temporary directory.
#include "service/data_dir.h"

#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "store/job_store.h"

namespace granq::server {
namespace {

namespace fs = std::filesystem;

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

class DataDirTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string pattern = (fs::temp_directory_path() / "granq_data_dir_test_XXXXXX").string();
    ASSERT_NE(mkdtemp(pattern.data()), nullptr);
    dir_ = pattern;
    data_dir_ = dir_ / "data";
    fs::create_directories(data_dir_ / "runs");
  }
  void TearDown() override {
    std::error_code ignored;
    fs::remove_all(dir_, ignored);
  }

  // A file with `text`, its directories made.
  static void Write(const fs::path& file, const std::string& text = "x") {
    fs::create_directories(file.parent_path());
    std::ofstream(file) << text;
  }

  // The store in the data dir, as granqd keeps it, holding run `id` with artifacts at `paths`
  // (relative to the data dir).
  std::unique_ptr<JobStore> StoreWith(const std::string& id,
                                      const std::vector<std::string>& paths) {
    auto store = JobStore::Open(data_dir_ / "granq.sqlite3");
    AddRun(*store, id, paths);
    return store;
  }
  static void AddRun(JobStore& store, const std::string& id,
                     const std::vector<std::string>& paths) {
    v1::Run run;
    run.set_id(id);
    run.set_owner("alice");
    run.set_state(v1::QUEUED);
    run.mutable_spec()->set_particles(100);
    store.InsertRun(run);
    int index = 0;
    for (const auto& path : paths) {
      Artifact artifact;
      artifact.run_id = id;
      artifact.kind = Contains(path, "checkpoint") ? "checkpoint" : "snapshot";
      artifact.index = index++;
      artifact.path = path;
      artifact.bytes = 1;
      artifact.sha256 = Sha256Hex("x");
      store.PutArtifact(artifact);
    }
  }

  static std::vector<std::string> Sorted(std::vector<std::string> paths) {
    std::sort(paths.begin(), paths.end());
    return paths;
  }

  fs::path dir_;
  fs::path data_dir_;
};

TEST_F(DataDirTest, ASecondLockFailsInTheSameProcessAndNamesTheHolder) {
  auto first = std::make_unique<DataDirLock>(data_dir_);
  EXPECT_TRUE(fs::exists(data_dir_ / "granqd.lock"));
  try {
    DataDirLock second(data_dir_);
    ADD_FAILURE() << "a second lock on " << data_dir_ << " succeeded";
  } catch (const std::runtime_error& e) {
    const std::string message = e.what();
    EXPECT_TRUE(Contains(message, "in use")) << message;
    EXPECT_TRUE(Contains(message, "PID " + std::to_string(::getpid()))) << message;
    EXPECT_TRUE(Contains(message, data_dir_.string())) << message;
  }
  // The failed attempt leaves the holder's lock and PID in place.
  EXPECT_THROW(DataDirLock third(data_dir_), std::runtime_error);
  first.reset();
  EXPECT_NO_THROW(DataDirLock after_release(data_dir_));
}

TEST_F(DataDirTest, TheLockFileHoldsTheHoldersPid) {
  DataDirLock lock(data_dir_);
  std::ifstream file(data_dir_ / "granqd.lock");
  std::string pid;
  std::getline(file, pid);
  EXPECT_EQ(pid, std::to_string(::getpid()));
}

TEST_F(DataDirTest, LocksOnDifferentDirsAreIndependent) {
  const fs::path other = dir_ / "other";
  fs::create_directories(other);
  DataDirLock a(data_dir_);
  EXPECT_NO_THROW(DataDirLock b(other));
}

TEST_F(DataDirTest, ALockCreatesAMissingDataDir) {
  const fs::path fresh = dir_ / "new" / "data";
  {
    DataDirLock lock(fresh);
    EXPECT_TRUE(fs::is_directory(fresh));
    EXPECT_TRUE(fs::exists(fresh / "granqd.lock"));
    EXPECT_THROW(DataDirLock again(fresh), std::runtime_error);
  }
  EXPECT_NO_THROW(DataDirLock after_release(fresh));
}

TEST_F(DataDirTest, ADataDirThatCannotBeMadeFailsWithTheReasonAndTheFreeSpace) {
  const fs::path file = dir_ / "a-file";
  Write(file);
  try {
    DataDirLock lock(file / "data");
    ADD_FAILURE() << "locked a data dir under a regular file";
  } catch (const std::runtime_error& e) {
    const std::string message = e.what();
    EXPECT_TRUE(Contains(message, (file / "data").string())) << message;
    EXPECT_TRUE(Contains(message, "MB free")) << message;
    EXPECT_FALSE(Contains(message, "in use")) << message;
  }
}

TEST_F(DataDirTest, FreeBytesAndItsDescription) {
  EXPECT_GT(FreeBytes("/tmp"), 0);
  const int64_t free = FreeBytes(data_dir_);
  EXPECT_GT(free, 0);
  const std::string text = DescribeFreeSpace(data_dir_);
  EXPECT_TRUE(Contains(text, "the data dir " + data_dir_.string() + " has ")) << text;
  EXPECT_TRUE(Contains(text, " MB free")) << text;
  // "12345.6 MB free": the figure is FreeBytes in MB (other writers may move it a little).
  const size_t has = text.find(" has ");
  ASSERT_NE(has, std::string::npos);
  const double mb = std::stod(text.substr(has + 5));
  EXPECT_NEAR(mb, static_cast<double>(free) / 1e6, 1000.0) << text;
}

TEST_F(DataDirTest, FreeBytesOfADirNotMadeYetIsThatOfItsNearestAncestor) {
  const fs::path missing = dir_ / "no" / "such" / "dir";
  const int64_t free = FreeBytes(missing);
  EXPECT_GT(free, 0);
  EXPECT_NEAR(static_cast<double>(free), static_cast<double>(FreeBytes(dir_)), 1e9);
  EXPECT_FALSE(fs::exists(dir_ / "no"));  // looked at, not made
  const std::string text = DescribeFreeSpace(missing);
  EXPECT_TRUE(Contains(text, missing.string())) << text;
  EXPECT_TRUE(Contains(text, "MB free")) << text;
}

TEST_F(DataDirTest, RemovesWhatTheStoreDoesNotNameAndKeepsWhatItDoes) {
  const std::vector<std::string> recorded = {"runs/r1/snapshots/000000.xyz",
                                             "runs/r1/snapshots/000001.xyz",
                                             "runs/r1/checkpoint-000500.bin"};
  auto store = StoreWith("r1", recorded);
  for (const auto& path : recorded) Write(data_dir_ / path);
  // Written before a crash and never recorded.
  Write(data_dir_ / "runs/r1/snapshots/000002.xyz");
  Write(data_dir_ / "runs/r1/checkpoint-000600.bin");
  Write(data_dir_ / "runs/r1/.checkpoint-000700.bin.tmp");
  // Outside runs/: not judged.
  Write(data_dir_ / "notes.txt");

  const auto removed = RemoveUnrecordedFiles(data_dir_, *store);
  EXPECT_EQ(Sorted(removed), (std::vector<std::string>{"runs/r1/.checkpoint-000700.bin.tmp",
                                                       "runs/r1/checkpoint-000600.bin",
                                                       "runs/r1/snapshots/000002.xyz"}));
  for (const auto& path : recorded) EXPECT_TRUE(fs::exists(data_dir_ / path)) << path;
  for (const auto& path : removed) EXPECT_FALSE(fs::exists(data_dir_ / path)) << path;
  EXPECT_TRUE(fs::exists(data_dir_ / "notes.txt"));
  EXPECT_TRUE(fs::exists(data_dir_ / "granq.sqlite3"));
  // A second pass finds nothing more.
  EXPECT_TRUE(RemoveUnrecordedFiles(data_dir_, *store).empty());
  for (const auto& path : recorded) EXPECT_TRUE(fs::exists(data_dir_ / path)) << path;
}

TEST_F(DataDirTest, ADirectoryOfAnUnknownRunIsEmptiedAndRemoved) {
  auto store = StoreWith("r1", {"runs/r1/initial.xyz"});
  Write(data_dir_ / "runs/r1/initial.xyz");
  // A submit that never committed: its initial file was written, the run never inserted.
  Write(data_dir_ / "runs/ghost/initial.xyz");
  Write(data_dir_ / "runs/ghost/.initial.xyz.tmp");
  fs::create_directories(data_dir_ / "runs/empty");

  const auto removed = RemoveUnrecordedFiles(data_dir_, *store);
  EXPECT_EQ(Sorted(removed),
            (std::vector<std::string>{"runs/ghost/.initial.xyz.tmp", "runs/ghost/initial.xyz"}));
  EXPECT_FALSE(fs::exists(data_dir_ / "runs/ghost"));
  EXPECT_FALSE(fs::exists(data_dir_ / "runs/empty"));
  EXPECT_TRUE(fs::exists(data_dir_ / "runs/r1/initial.xyz"));
  EXPECT_TRUE(fs::is_directory(data_dir_ / "runs"));
}

TEST_F(DataDirTest, FilesOfAStoredRunWithoutArtifactsAreUnrecorded) {
  // r2 is in the store (queued) but has no artifact yet: its files are unrecorded.
  auto store = StoreWith("r1", {"runs/r1/snapshots/000000.xyz"});
  AddRun(*store, "r2", {});
  Write(data_dir_ / "runs/r1/snapshots/000000.xyz");
  Write(data_dir_ / "runs/r2/snapshots/000000.xyz");
  const auto removed = RemoveUnrecordedFiles(data_dir_, *store);
  EXPECT_EQ(removed, (std::vector<std::string>{"runs/r2/snapshots/000000.xyz"}));
  EXPECT_TRUE(fs::exists(data_dir_ / "runs/r1/snapshots/000000.xyz"));
  EXPECT_FALSE(fs::exists(data_dir_ / "runs/r2/snapshots/000000.xyz"));
}

TEST_F(DataDirTest, ASymlinkUnderRunsIsRemovedNotFollowed) {
  auto store = StoreWith("r1", {"runs/r1/snapshots/000000.xyz"});
  Write(data_dir_ / "runs/r1/snapshots/000000.xyz");
  // Targets outside the data dir, which must survive.
  const fs::path outside_file = dir_ / "outside" / "precious.txt";
  const fs::path outside_dir = dir_ / "outside" / "tree";
  Write(outside_file, "keep me");
  Write(outside_dir / "inner.txt", "keep me too");
  fs::create_symlink(outside_file, data_dir_ / "runs/r1/link-to-file");
  fs::create_directories(data_dir_ / "runs/r3");
  fs::create_directory_symlink(outside_dir, data_dir_ / "runs/r3/link-to-dir");
  fs::create_directory_symlink(outside_dir, data_dir_ / "runs/r4");
  fs::create_symlink(dir_ / "outside" / "dangling", data_dir_ / "runs/r1/dangling");

  const auto removed = RemoveUnrecordedFiles(data_dir_, *store);
  EXPECT_EQ(Sorted(removed), (std::vector<std::string>{"runs/r1/dangling", "runs/r1/link-to-file",
                                                       "runs/r3/link-to-dir", "runs/r4"}));
  for (const char* link :
       {"runs/r1/link-to-file", "runs/r3/link-to-dir", "runs/r4", "runs/r1/dangling"}) {
    EXPECT_FALSE(fs::exists(fs::symlink_status(data_dir_ / link))) << link;
  }
  EXPECT_TRUE(fs::exists(outside_file));
  EXPECT_TRUE(fs::exists(outside_dir / "inner.txt"));
  std::ifstream kept(outside_file);
  std::string text;
  std::getline(kept, text);
  EXPECT_EQ(text, "keep me");
  EXPECT_TRUE(fs::exists(data_dir_ / "runs/r1/snapshots/000000.xyz"));
  EXPECT_FALSE(fs::exists(data_dir_ / "runs/r3"));  // left empty
}

TEST_F(DataDirTest, ALinkToARecordedFileIsJudgedAsItselfAndRemoved) {
  auto store = StoreWith("r1", {"runs/r1/snapshots/000000.xyz"});
  Write(data_dir_ / "runs/r1/snapshots/000000.xyz", "recorded");
  fs::create_symlink("snapshots/000000.xyz", data_dir_ / "runs/r1/alias.xyz");
  fs::create_symlink(fs::absolute(data_dir_ / "runs/r1/snapshots/000000.xyz"),
                     data_dir_ / "runs/r1/absolute-alias.xyz");
  const auto removed = RemoveUnrecordedFiles(data_dir_, *store);
  EXPECT_EQ(Sorted(removed),
            (std::vector<std::string>{"runs/r1/absolute-alias.xyz", "runs/r1/alias.xyz"}));
  EXPECT_TRUE(fs::exists(data_dir_ / "runs/r1/snapshots/000000.xyz"));
}

TEST_F(DataDirTest, NestedDirectoriesOfAnUnknownRunGoToo) {
  auto store = StoreWith("r1", {"runs/r1/snapshots/000000.xyz"});
  Write(data_dir_ / "runs/r1/snapshots/000000.xyz");
  Write(data_dir_ / "runs/ghost/snapshots/000000.xyz");
  RemoveUnrecordedFiles(data_dir_, *store);
  EXPECT_FALSE(fs::exists(data_dir_ / "runs/ghost"));
  EXPECT_TRUE(fs::exists(data_dir_ / "runs/r1/snapshots/000000.xyz"));
}

TEST_F(DataDirTest, NothingToDoWithoutARunsDirectory) {
  auto store = StoreWith("r1", {"runs/r1/snapshots/000000.xyz"});
  fs::remove_all(data_dir_ / "runs");
  EXPECT_TRUE(RemoveUnrecordedFiles(data_dir_, *store).empty());
  EXPECT_TRUE(fs::exists(data_dir_ / "granq.sqlite3"));
}

}  // namespace
}  // namespace granq::server
