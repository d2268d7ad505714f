// granq-sim as a user runs it: a real child process, its files and exit codes; and as a Slurm
// job runs it for granqd (--worker), through its run journal.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "granq/formats/csv.h"
#include "granq/formats/extended_xyz.h"
#include "granq/io/output_directory.h"
#include "granq/run_driver.h"
#include "granq/simulation.h"
#include "spec/convert.h"
#include "wire/journal.h"
#include "wire/records.h"
#include "wire/spec_json.h"

namespace {

namespace fs = std::filesystem;

class GranqSim : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("granq_sim_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }

  fs::path WriteSpec(const std::string& name, const std::string& json) {
    const fs::path path = dir_ / name;
    std::ofstream(path) << json;
    return path;
  }

  // Starts granq-sim with args; stdout and stderr go to files in the test directory.
  pid_t Start(const std::vector<std::string>& args) {
    const pid_t pid = ::fork();
    if (pid == 0) {
      const std::string out = (dir_ / "stdout.txt").string(), err = (dir_ / "stderr.txt").string();
      if (!std::freopen(out.c_str(), "w", stdout) || !std::freopen(err.c_str(), "w", stderr)) {
        ::_exit(127);
      }
      std::vector<char*> argv{const_cast<char*>(GRANQ_SIM_BINARY)};
      for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      ::execv(GRANQ_SIM_BINARY, argv.data());
      ::_exit(127);
    }
    return pid;
  }

  static int Wait(pid_t pid) {
    int status = 0;
    ::waitpid(pid, &status, 0);
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }

  int Run(const std::vector<std::string>& args) { return Wait(Start(args)); }

  std::string Stderr() const { return granq::ReadFile(dir_ / "stderr.txt"); }
  std::string Stdout() const { return granq::ReadFile(dir_ / "stdout.txt"); }

  fs::path dir_;
};

int CountLines(const fs::path& path) {
  std::ifstream in(path);
  int lines = 0;
  std::string line;
  while (std::getline(in, line)) ++lines;
  return lines;
}

constexpr char kSmallSpec[] = R"({
  "name": "sim-test", "particles": 200, "packingFraction": 0.15, "charge": 0.6,
  "restitution": 0.9, "seed": 5, "stop": {"steps": 3000},
  "output": {"telemetryEvery": 50, "rdfEvery": 100, "rdfBins": 40, "snapshotEvery": 1000,
             "checkpointEvery": 500}
})";

TEST_F(GranqSim, WritesEveryOutputAndMatchesTheEngineRunInProcess) {
  const fs::path spec = WriteSpec("spec.json", kSmallSpec);
  const fs::path out = dir_ / "run";
  ASSERT_EQ(Run({spec.string(), "--out", out.string(), "--threads", "2", "--quiet"}), 0)
      << Stderr();
  EXPECT_EQ(CountLines(out / "telemetry.csv"), 1 + 61);
  EXPECT_EQ(CountLines(out / "rdf.csv"), 1 + 40);
  for (const char* name :
       {"step_000000000000.xyz", "step_000000001000.xyz", "step_000000003000.xyz"}) {
    EXPECT_TRUE(fs::exists(out / "snapshots" / name)) << name;
  }
  EXPECT_TRUE(fs::exists(out / "checkpoints" / "checkpoint.bin"));
  EXPECT_NE(Stdout().find("finished at step 3000"), std::string::npos) << Stdout();

  // The same spec through the engine directly, one thread: identical telemetry rows.
  granq::v1::RunSpec parsed;
  std::string error;
  ASSERT_TRUE(granq::wire::ReadRunSpecFile(out / "spec.json", &parsed, &error)) << error;
  granq::Simulation sim(granq::spec::ToSimulationConfig(parsed));
  struct Rows : granq::RunSink {
    std::string text = granq::TelemetryCsvHeader() + "\n";
    void OnTelemetry(const granq::TelemetrySample& s) override {
      text += granq::TelemetryCsvRow(s) + "\n";
    }
  } rows;
  granq::DriveRun(sim, rows);
  EXPECT_EQ(granq::ReadFile(out / "telemetry.csv"), rows.text);
  const auto snapshot =
      granq::FromExtendedXyz(granq::ReadFile(out / "snapshots" / "step_000000003000.xyz"));
  EXPECT_TRUE((snapshot.position == sim.state().position).all());
}

TEST_F(GranqSim, InterruptedRunResumesBitIdentically) {
  const std::string json = R"({
    "particles": 300, "packingFraction": 0.15, "charge": 0.6, "restitution": 0.9, "seed": 9,
    "stop": {"steps": 40000},
    "output": {"telemetryEvery": 100, "rdfEvery": 1000, "snapshotEvery": 10000,
               "checkpointEvery": 2000}
  })";
  const fs::path spec = WriteSpec("spec.json", json);
  const fs::path whole = dir_ / "whole", parts = dir_ / "parts";
  ASSERT_EQ(Run({spec.string(), "--out", whole.string(), "--quiet"}), 0) << Stderr();

  const pid_t pid = Start({spec.string(), "--out", parts.string(), "--quiet"});
  // Interrupt once a few checkpoints' worth of telemetry is out.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (CountLines(parts / "telemetry.csv") < 50 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ::kill(pid, SIGINT);
  ASSERT_EQ(Wait(pid), 130) << "the run ended before the interrupt; make it longer";
  EXPECT_NE(Stderr().find("--resume"), std::string::npos);
  EXPECT_LT(CountLines(parts / "telemetry.csv"), CountLines(whole / "telemetry.csv"));

  ASSERT_EQ(Run({"--resume", parts.string(), "--quiet"}), 0) << Stderr();
  EXPECT_EQ(granq::ReadFile(parts / "telemetry.csv"), granq::ReadFile(whole / "telemetry.csv"));
  EXPECT_EQ(granq::ReadFile(parts / "rdf.csv"), granq::ReadFile(whole / "rdf.csv"));
  EXPECT_EQ(granq::ReadFile(parts / "snapshots" / "step_000000040000.xyz"),
            granq::ReadFile(whole / "snapshots" / "step_000000040000.xyz"));
}

// libgomp's spin count (src/granq/cli/openmp_waits.h): granq-sim runs with GOMP_SPINCOUNT=300
// unless the user set a wait policy or a spin count. libgomp prints what it uses with
// OMP_DISPLAY_ENV=verbose, once per start of the program (so twice when it executed itself).
TEST_F(GranqSim, RunsWithAShortOpenMpSpinUnlessTheUserSetsOne) {
  auto spin_counts = [](const std::string& text) {
    std::vector<std::string> counts;
    const std::string key = "GOMP_SPINCOUNT = '";
    for (size_t at = text.find(key); at != std::string::npos; at = text.find(key, at + 1)) {
      const size_t begin = at + key.size();
      counts.push_back(text.substr(begin, text.find('\'', begin) - begin));
    }
    return counts;
  };
  ::unsetenv("OMP_WAIT_POLICY");
  ::unsetenv("GOMP_SPINCOUNT");
  ::setenv("OMP_DISPLAY_ENV", "verbose", 1);
  ASSERT_EQ(Run({"--version"}), 0) << Stderr();
  const auto defaulted = spin_counts(Stderr() + Stdout());
  ASSERT_FALSE(defaulted.empty()) << Stderr();
  EXPECT_EQ(defaulted.back(), "300");

  ::setenv("GOMP_SPINCOUNT", "5000", 1);
  ASSERT_EQ(Run({"--version"}), 0) << Stderr();
  EXPECT_EQ(spin_counts(Stderr() + Stdout()), std::vector<std::string>{"5000"});
  ::unsetenv("GOMP_SPINCOUNT");
  ::setenv("OMP_WAIT_POLICY", "active", 1);
  ASSERT_EQ(Run({"--version"}), 0) << Stderr();
  const auto active = spin_counts(Stderr() + Stdout());
  EXPECT_EQ(active.size(), 1u);  // not executed again
  ::unsetenv("OMP_WAIT_POLICY");
  ::unsetenv("OMP_DISPLAY_ENV");
}

TEST_F(GranqSim, BadSpecExitsTwoAndNamesEveryBadField) {
  const fs::path spec = WriteSpec("bad.json", R"({"particles": 0, "packingFraction": 0.1,
      "restitution": 1.5, "maxOverlap": -1, "stop": {"time": 10}})");
  EXPECT_EQ(Run({spec.string(), "--out", (dir_ / "run").string()}), 2);
  const std::string err = Stderr();
  for (const char* field : {"particles", "restitution", "maxOverlap"}) {
    EXPECT_NE(err.find(field), std::string::npos) << field << " missing in: " << err;
  }
  EXPECT_NE(err.find("(0, 1]"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(dir_ / "run" / "checkpoints"));
}

TEST_F(GranqSim, UnknownFieldAndMissingFileAreClearErrors) {
  const fs::path spec = WriteSpec("typo.json", R"({"particles": 10, "packingFraction": 0.1,
      "stop": {"tiem": 10}})");
  EXPECT_EQ(Run({spec.string(), "--out", (dir_ / "run").string()}), 2);
  EXPECT_NE(Stderr().find("tiem"), std::string::npos) << Stderr();
  EXPECT_EQ(Run({(dir_ / "absent.json").string(), "--out", (dir_ / "run").string()}), 2);
  EXPECT_NE(Stderr().find("absent.json"), std::string::npos) << Stderr();
  EXPECT_EQ(Run({"--threads", "0", "x.json", "--out", "y"}), 2);
  EXPECT_NE(Stderr().find("--threads"), std::string::npos) << Stderr();
}

TEST_F(GranqSim, RefusesToOverwriteARunWithoutResume) {
  const fs::path spec = WriteSpec("spec.json", R"({"particles": 20, "packingFraction": 0.1,
      "stop": {"steps": 10}})");
  ASSERT_EQ(Run({spec.string(), "--out", (dir_ / "run").string()}), 0) << Stderr();
  EXPECT_EQ(Run({spec.string(), "--out", (dir_ / "run").string()}), 2);
  EXPECT_NE(Stderr().find("--resume"), std::string::npos) << Stderr();
  // Resuming a finished run does nothing and succeeds.
  EXPECT_EQ(Run({"--resume", (dir_ / "run").string()}), 0) << Stderr();
  EXPECT_EQ(CountLines(dir_ / "run" / "telemetry.csv"), 1 + 2);
}

// --kernels portable runs what a CPU without AVX-512 runs; a checkpoint written under one value
// resumes under the other (here the spec given again with a later stop). Any other value is a
// bad command line.
TEST_F(GranqSim, KernelsOptionTakesAutoOrPortableAndCheckpointsResumeAcrossThem) {
  const char* json = R"({"particles": 200, "packingFraction": 0.15, "charge": 0.6,
      "restitution": 0.9, "seed": 5, "stop": {"steps": %d},
      "output": {"telemetryEvery": 50, "rdfEvery": 0, "snapshotEvery": 0}})";
  char text[512];
  std::snprintf(text, sizeof text, json, 300);
  const fs::path first = WriteSpec("first.json", text);
  std::snprintf(text, sizeof text, json, 600);
  const fs::path longer = WriteSpec("longer.json", text);
  const fs::path out = dir_ / "run";
  ASSERT_EQ(Run({first.string(), "--out", out.string(), "--kernels", "portable", "--quiet"}), 0)
      << Stderr();
  EXPECT_NE(Stdout().find("kernels: portable"), std::string::npos) << Stdout();
  ASSERT_EQ(Run({longer.string(), "--resume", out.string(), "--kernels", "auto", "--quiet"}), 0)
      << Stderr();
  EXPECT_EQ(Stdout().find("kernels: portable"), std::string::npos) << Stdout();
  EXPECT_NE(Stdout().find("finished at step 600"), std::string::npos) << Stdout();
  EXPECT_EQ(CountLines(out / "telemetry.csv"), 1 + 13);

  EXPECT_EQ(Run({first.string(), "--out", (dir_ / "bad").string(), "--kernels", "bogus"}), 2);
  EXPECT_NE(Stderr().find("--kernels"), std::string::npos) << Stderr();
  EXPECT_NE(Stderr().find("bogus"), std::string::npos) << Stderr();
  EXPECT_FALSE(fs::exists(dir_ / "bad"));
}

// Reads a --forces file: "id fx fy fz" per line.
std::vector<std::array<double, 4>> ReadForces(const fs::path& path) {
  std::ifstream in(path);
  std::vector<std::array<double, 4>> rows;
  std::array<double, 4> r{};
  while (in >> r[0] >> r[1] >> r[2] >> r[3]) rows.push_back(r);
  return rows;
}

TEST_F(GranqSim, ForcesOfTwoChargesFollowCoulombsLawThroughTheNearestImage) {
  // x = 0.5 and x = 9 in a box of 10: the nearest image is 1.5 away across the boundary.
  const fs::path spec = WriteSpec("spec.json", R"({"particles": 2, "boxLength": 10,
      "charge": 1.5, "timeStep": 0.001, "stop": {"steps": 5},
      "initial": {"positions": [0.5, 5, 5, 9, 5.8, 4.4], "velocities": [0, 0, 0, 0, 0, 0]}})");
  const fs::path forces = dir_ / "forces.txt";
  ASSERT_EQ(Run({spec.string(), "--out", (dir_ / "run").string(), "--forces", forces.string(),
                 "--quiet"}),
            0)
      << Stderr();
  EXPECT_NE(Stdout().find("finished at step 5"), std::string::npos) << Stdout();
  const auto rows = ReadForces(forces);
  ASSERT_EQ(rows.size(), 2u);
  const double r[3] = {1.5, -0.8, 0.6};  // r_1 - r_2 by minimum image
  const double r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
  const double scale = 1.5 * 1.5 / (r2 * std::sqrt(r2));
  for (int p = 0; p < 2; ++p) {
    EXPECT_EQ(rows[p][0], p + 1);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(rows[p][1 + k], (p == 0 ? 1 : -1) * scale * r[k], 1e-14) << p << " " << k;
    }
  }
}

TEST_F(GranqSim, ForcesOfAGeneratedGasAreTheEnginesInitialForcesAndSumToZero) {
  const fs::path spec = WriteSpec("spec.json", R"({"particles": 150, "packingFraction": 0.1,
      "charge": 1, "seed": 3, "coulomb": {"method": "EWALD", "accuracy": 1e-6},
      "stop": {"steps": 20}, "timeStep": 0.001})");
  const fs::path out = dir_ / "run", forces = dir_ / "forces.txt";
  ASSERT_EQ(Run({spec.string(), "--out", out.string(), "--forces", forces.string(), "--quiet"}), 0)
      << Stderr();
  EXPECT_NE(Stdout().find("finished at step 20"), std::string::npos) << Stdout();
  granq::v1::RunSpec parsed;
  std::string error;
  ASSERT_TRUE(granq::wire::ReadRunSpecFile(out / "spec.json", &parsed, &error)) << error;
  const granq::Simulation sim(granq::spec::ToSimulationConfig(parsed));
  const auto rows = ReadForces(forces);
  ASSERT_EQ(rows.size(), 150u);
  double sum[3] = {0, 0, 0}, squares = 0;
  for (int i = 0; i < 150; ++i) {
    EXPECT_EQ(rows[i][0], i + 1);
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(rows[i][1 + k], sim.state().force(i, k)) << i << " " << k;  // %.17g round trip
      sum[k] += rows[i][1 + k];
      squares += rows[i][1 + k] * rows[i][1 + k];
    }
  }
  const double rms = std::sqrt(squares / 150);
  EXPECT_GT(rms, 0.01);
  for (double s : sum) EXPECT_LT(std::abs(s), 1e-10 * rms * 150);
}

// ---- granq-sim --worker: the run journal -------------------------------------------------------

using granq::v1::JournalEnd;
using granq::v1::JournalRecord;

// Every record of DIR/attempt-K/journal.bin.
std::vector<JournalRecord> ReadJournal(const fs::path& attempt) {
  granq::wire::JournalReader reader(attempt / "journal.bin");
  return reader.Poll();
}

std::vector<granq::v1::TelemetrySample> TelemetryOf(const std::vector<JournalRecord>& records) {
  std::vector<granq::v1::TelemetrySample> samples;
  for (const auto& r : records) {
    if (r.has_telemetry()) samples.push_back(r.telemetry());
  }
  return samples;
}

// Bit for bit: protobuf writes a double's 8 bytes as they are.
void ExpectSameSamples(const std::vector<granq::v1::TelemetrySample>& a,
                       const std::vector<granq::v1::TelemetrySample>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].SerializeAsString(), b[i].SerializeAsString()) << "sample " << i;
  }
}

// The spec as granqd writes it for a job: its defaults spelled out.
void WriteWorkerSpec(const fs::path& dir, const std::string& json) {
  granq::v1::RunSpec spec;
  std::string error;
  ASSERT_TRUE(granq::wire::ParseRunSpecJson(json, &spec, &error)) << error;
  fs::create_directories(dir);
  granq::WriteFileAtomically(dir / "spec.json",
                             granq::wire::RunSpecToJson(granq::spec::ApplyDefaults(spec)));
}

// Follows the journal of a running worker until `done` holds for the records so far, or the
// worker has exited, or a generous deadline passes. Returns whether `done` held.
template <typename Done>
bool FollowUntil(const fs::path& attempt, pid_t pid, Done done) {
  granq::wire::JournalReader reader(attempt / "journal.bin");
  std::vector<JournalRecord> records;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (std::chrono::steady_clock::now() < deadline) {
    const auto more = reader.Poll();
    records.insert(records.end(), more.begin(), more.end());
    if (done(records)) return true;
    int status = 0;
    if (::waitpid(pid, &status, WNOHANG) == pid) {
      ADD_FAILURE() << "the worker exited before the signal; make the run longer";
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ADD_FAILURE() << "no such record within 120 s";
  return false;
}

constexpr char kWorkerSpec[] = R"({
  "name": "worker-test", "particles": 200, "packingFraction": 0.15, "charge": 0.6,
  "restitution": 0.9, "seed": 5, "stop": {"steps": 400},
  "output": {"telemetryEvery": 10, "rdfEvery": 50, "rdfBins": 30, "snapshotEvery": 100,
             "checkpointEvery": 100}
})";

// Long enough that a signal sent after the first checkpoint comes well before the end.
constexpr char kLongWorkerSpec[] = R"({
  "particles": 300, "packingFraction": 0.15, "charge": 0.6, "restitution": 0.9, "seed": 9,
  "stop": {"steps": 200000},
  "output": {"telemetryEvery": 100, "rdfEvery": 1000, "snapshotEvery": 50000,
             "checkpointEvery": 2000}
})";

TEST_F(GranqSim, WorkerJournalsEveryOutputAsTheOutRunWritesIt) {
  const fs::path worker = dir_ / "worker", out = dir_ / "out";
  WriteWorkerSpec(worker, kWorkerSpec);
  ASSERT_EQ(Run({"--worker", worker.string(), "--threads", "1"}), 0) << Stderr();
  const fs::path spec = WriteSpec("spec.json", kWorkerSpec);
  ASSERT_EQ(Run({spec.string(), "--out", out.string(), "--threads", "1", "--quiet"}), 0)
      << Stderr();

  const fs::path attempt = worker / "attempt-0";
  const auto records = ReadJournal(attempt);
  ASSERT_GE(records.size(), 2u);
  ASSERT_TRUE(records.front().has_start());
  const auto& start = records.front().start();
  EXPECT_EQ(start.attempt(), 0);
  EXPECT_EQ(start.first_step(), 0);
  EXPECT_EQ(start.next_seq(), 0);
  EXPECT_EQ(start.threads(), 1);
  EXPECT_FALSE(start.host().empty());
  EXPECT_FALSE(start.cpu().empty());
  EXPECT_EQ(start.coulomb().method(), "minimum_image");
  ASSERT_TRUE(records.back().has_end());
  EXPECT_EQ(records.back().end().outcome(), JournalEnd::COMPLETED);
  EXPECT_EQ(records.back().end().step(), 400);

  // Telemetry: seq 0 .. n-1, bit for bit the rows of telemetry.csv (%.17g, an exact round trip).
  const auto samples = TelemetryOf(records);
  std::vector<granq::v1::TelemetrySample> csv;
  for (const auto& s : granq::ParseTelemetryCsv(granq::ReadFile(out / "telemetry.csv"))) {
    csv.push_back(granq::wire::ToProto(s));
  }
  ASSERT_EQ(samples.size(), 41u);
  for (size_t i = 0; i < samples.size(); ++i) EXPECT_EQ(samples[i].seq(), static_cast<int64_t>(i));
  ExpectSameSamples(samples, csv);

  std::vector<int64_t> rdf_steps, snapshot_steps, checkpoint_steps;
  const granq::v1::RadialDistribution* last_rdf = nullptr;
  std::map<int64_t, double> time_of_step;
  for (const auto& r : records) {
    if (r.has_telemetry()) time_of_step[r.telemetry().step()] = r.telemetry().time();
    if (r.has_rdf()) {
      rdf_steps.push_back(r.rdf().step());
      last_rdf = &r.rdf();
    }
    if (r.has_snapshot()) {
      // Verified by size and SHA-256, and the same bytes as granq-sim --out's file.
      const auto& s = r.snapshot();
      snapshot_steps.push_back(s.step());
      EXPECT_EQ(s.particles(), 200);
      const std::string xyz = granq::wire::ReadJournalFile(attempt, s);
      EXPECT_EQ(xyz, granq::ReadFile(out / s.path())) << s.path();
      EXPECT_EQ(granq::ToExtendedXyz(granq::wire::ReadJournalSnapshot(attempt, s)), xyz);
      EXPECT_EQ(s.time(), time_of_step.at(s.step()));
    }
    if (r.has_checkpoint()) {
      const auto& c = r.checkpoint();
      checkpoint_steps.push_back(c.step());
      EXPECT_EQ(c.particles(), 200);
      EXPECT_EQ(c.time(), time_of_step.at(c.step()));  // its telemetry came before it
    }
  }
  EXPECT_EQ(rdf_steps, (std::vector<int64_t>{50, 100, 150, 200, 250, 300, 350, 400}));
  ASSERT_NE(last_rdf, nullptr);
  EXPECT_EQ(granq::RadialDistributionCsv(granq::wire::FromProto(*last_rdf)),
            granq::ReadFile(out / "rdf.csv"));
  EXPECT_EQ(snapshot_steps, (std::vector<int64_t>{0, 100, 200, 300, 400}));
  EXPECT_EQ(checkpoint_steps, (std::vector<int64_t>{100, 200, 300, 400}));
  // The newest two checkpoints are kept, and verify; the last is --out's checkpoint.
  std::vector<std::string> kept;
  for (const auto& r : records) {
    if (!r.has_checkpoint()) continue;
    if (r.checkpoint().step() >= 300) {
      kept.push_back(granq::wire::ReadJournalFile(attempt, r.checkpoint()));
    } else {
      EXPECT_FALSE(fs::exists(attempt / r.checkpoint().path())) << r.checkpoint().path();
    }
  }
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept.back(), granq::ReadFile(out / "checkpoints" / "checkpoint.bin"));
  // An attempt is written once.
  EXPECT_EQ(Run({"--worker", worker.string()}), 2);
  EXPECT_NE(Stderr().find("--attempt"), std::string::npos) << Stderr();
}

// The start record names the instruction set the kernels really use: never AVX-512 with
// --kernels portable.
TEST_F(GranqSim, WorkerWithPortableKernelsReportsThemAsItsCpu) {
  const fs::path worker = dir_ / "worker";
  WriteWorkerSpec(worker, kWorkerSpec);
  ASSERT_EQ(Run({"--worker", worker.string(), "--threads", "1", "--kernels", "portable"}), 0)
      << Stderr();
  const auto records = ReadJournal(worker / "attempt-0");
  ASSERT_FALSE(records.empty());
  ASSERT_TRUE(records.front().has_start());
  const std::string cpu = records.front().start().cpu();
  EXPECT_EQ(cpu.rfind("avx512", 0), std::string::npos) << cpu;
  __builtin_cpu_init();
  const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
                    __builtin_cpu_supports("bmi2");
  EXPECT_EQ(cpu.rfind(avx2 ? "avx2" : "baseline", 0), 0u) << cpu;
  ASSERT_TRUE(records.back().has_end());
  EXPECT_EQ(records.back().end().outcome(), JournalEnd::COMPLETED);
}

TEST_F(GranqSim, WorkerSuspendedBySigtermResumesBitIdenticallyAsTheNextAttempt) {
  const fs::path reference = dir_ / "reference", worker = dir_ / "worker";
  WriteWorkerSpec(reference, kLongWorkerSpec);
  WriteWorkerSpec(worker, kLongWorkerSpec);
  ASSERT_EQ(Run({"--worker", reference.string(), "--threads", "1"}), 0) << Stderr();
  const auto whole = ReadJournal(reference / "attempt-0");

  const fs::path first = worker / "attempt-0";
  const pid_t pid = Start({"--worker", worker.string(), "--threads", "1"});
  ASSERT_TRUE(FollowUntil(first, pid, [](const std::vector<JournalRecord>& records) {
    return std::any_of(records.begin(), records.end(),
                       [](const JournalRecord& r) { return r.has_checkpoint(); });
  }));
  ::kill(pid, SIGTERM);
  ASSERT_EQ(Wait(pid), 143) << Stderr();
  const auto suspended = ReadJournal(first);
  ASSERT_TRUE(suspended.back().has_end());
  EXPECT_EQ(suspended.back().end().outcome(), JournalEnd::SUSPENDED);
  EXPECT_LT(suspended.back().end().step(), 200000);
  // The newest checkpoint, and the samples emitted before it: what it holds.
  const granq::v1::JournalFile* checkpoint = nullptr;
  int64_t seq_of_checkpoint = 0, samples = 0;
  for (const auto& r : suspended) {
    if (r.has_telemetry()) ++samples;
    if (r.has_checkpoint()) {
      checkpoint = &r.checkpoint();
      seq_of_checkpoint = samples;
    }
  }
  ASSERT_NE(checkpoint, nullptr);
  EXPECT_EQ(checkpoint->step(), suspended.back().end().step());
  granq::WriteFileAtomically(worker / "resume.bin",
                             granq::wire::ReadJournalFile(first, *checkpoint));

  ASSERT_EQ(Run({"--worker", worker.string(), "--attempt", "1", "--threads", "1"}), 0) << Stderr();
  const auto resumed = ReadJournal(worker / "attempt-1");
  ASSERT_TRUE(resumed.front().has_start());
  EXPECT_EQ(resumed.front().start().attempt(), 1);
  EXPECT_EQ(resumed.front().start().first_step(), checkpoint->step());
  EXPECT_EQ(resumed.front().start().next_seq(), seq_of_checkpoint);
  ASSERT_TRUE(resumed.back().has_end());
  EXPECT_EQ(resumed.back().end().outcome(), JournalEnd::COMPLETED);
  EXPECT_EQ(resumed.back().end().step(), 200000);

  std::vector<granq::v1::TelemetrySample> joined;
  for (const auto& s : TelemetryOf(suspended)) {
    if (s.seq() < resumed.front().start().next_seq()) joined.push_back(s);
  }
  const auto rest = TelemetryOf(resumed);
  joined.insert(joined.end(), rest.begin(), rest.end());
  ExpectSameSamples(joined, TelemetryOf(whole));
  // The last snapshot too.
  auto last_snapshot = [](const std::vector<JournalRecord>& records) {
    granq::v1::JournalFile last;
    for (const auto& r : records) {
      if (r.has_snapshot()) last = r.snapshot();
    }
    return last;
  };
  EXPECT_EQ(last_snapshot(resumed).step(), 200000);
  EXPECT_EQ(granq::wire::ReadJournalFile(worker / "attempt-1", last_snapshot(resumed)),
            granq::wire::ReadJournalFile(reference / "attempt-0", last_snapshot(whole)));
}

TEST_F(GranqSim, WorkerCancelledBySigusr1EndsWithALastSampleAndACheckpoint) {
  const fs::path worker = dir_ / "worker", attempt = worker / "attempt-0";
  WriteWorkerSpec(worker, kLongWorkerSpec);
  const pid_t pid = Start({"--worker", worker.string(), "--threads", "1"});
  ASSERT_TRUE(FollowUntil(attempt, pid, [](const std::vector<JournalRecord>& records) {
    return TelemetryOf(records).size() >= 3;
  }));
  ::kill(pid, SIGUSR1);
  ASSERT_EQ(Wait(pid), 0) << Stderr();
  const auto records = ReadJournal(attempt);
  ASSERT_GE(records.size(), 4u);
  const auto& end = records.back();
  ASSERT_TRUE(end.has_end());
  EXPECT_EQ(end.end().outcome(), JournalEnd::CANCELLED);
  EXPECT_LT(end.end().step(), 200000);
  // ..., the last sample (at the step it stopped), its checkpoint, the end.
  const auto& checkpoint = records[records.size() - 2];
  ASSERT_TRUE(checkpoint.has_checkpoint());
  EXPECT_EQ(checkpoint.checkpoint().step(), end.end().step());
  EXPECT_FALSE(granq::wire::ReadJournalFile(attempt, checkpoint.checkpoint()).empty());
  const auto samples = TelemetryOf(records);
  ASSERT_FALSE(samples.empty());
  EXPECT_EQ(samples.back().step(), end.end().step());
  for (size_t i = 0; i < samples.size(); ++i) EXPECT_EQ(samples[i].seq(), static_cast<int64_t>(i));
}

// Seconds from `since` until the child exits; its exit code in *code.
double SecondsToExit(pid_t pid, std::chrono::steady_clock::time_point since, int* code) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  *code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// A stop takes effect within a second inside long computations too (granq/interrupt.h); the
// bound here is 2 s for a loaded machine.
constexpr double kStopSeconds = 2.0;

// Every g(r) sample is all pairs of 60000 spheres (r_max just below L/2 = 34.0), seconds each:
// SIGTERM during the first ends the worker at once, suspended, with no checkpoint after the
// last one (none here): its samples are emitted again by the next attempt.
TEST_F(GranqSim, WorkerSuspendedDuringALongGrSampleExitsAtOnceWithoutACheckpoint) {
  const fs::path worker = dir_ / "worker", attempt = worker / "attempt-0";
  WriteWorkerSpec(worker, R"({
    "particles": 60000, "packingFraction": 0.1, "seed": 2, "stop": {"steps": 5},
    "output": {"telemetryEvery": 1, "rdfEvery": 1, "rdfBins": 20, "rdfMaxDistance": 33.9,
               "checkpointEvery": 0}
  })");
  const pid_t pid = Start({"--worker", worker.string(), "--threads", "1"});
  // The telemetry of step 1 comes just before its g(r) sample.
  ASSERT_TRUE(FollowUntil(attempt, pid, [](const std::vector<JournalRecord>& records) {
    const auto samples = TelemetryOf(records);
    return !samples.empty() && samples.back().step() == 1;
  }));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const auto signalled = std::chrono::steady_clock::now();
  ::kill(pid, SIGTERM);
  int code = 0;
  EXPECT_LT(SecondsToExit(pid, signalled, &code), kStopSeconds);
  ASSERT_EQ(code, 143) << Stderr();
  const auto records = ReadJournal(attempt);
  ASSERT_TRUE(records.back().has_end());
  EXPECT_EQ(records.back().end().outcome(), JournalEnd::SUSPENDED);
  EXPECT_EQ(records.back().end().step(), 1);
  for (const auto& r : records) {
    EXPECT_FALSE(r.has_checkpoint());
    EXPECT_FALSE(r.has_rdf());
  }
}

// Building a run at packing fraction 0.35 (a lattice melted by Monte Carlo) takes seconds at
// N = 50000: SIGTERM then ends the worker at once, its journal one end record SUSPENDED.
TEST_F(GranqSim, WorkerSuspendedWhileBuildingALargeRunExitsAtOnce) {
  const fs::path worker = dir_ / "worker";
  WriteWorkerSpec(worker, R"({
    "particles": 50000, "packingFraction": 0.35, "seed": 2, "stop": {"steps": 5}
  })");
  const pid_t pid = Start({"--worker", worker.string(), "--threads", "1"});
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const auto signalled = std::chrono::steady_clock::now();
  ::kill(pid, SIGTERM);
  int code = 0;
  EXPECT_LT(SecondsToExit(pid, signalled, &code), kStopSeconds);
  ASSERT_EQ(code, 143) << Stderr();
  const auto records = ReadJournal(worker / "attempt-0");
  ASSERT_EQ(records.size(), 1u) << "the run was built before the signal; make it larger";
  ASSERT_TRUE(records[0].has_end());
  EXPECT_EQ(records[0].end().outcome(), JournalEnd::SUSPENDED);
  EXPECT_EQ(records[0].end().step(), 0);
  EXPECT_NE(Stdout().find("suspended before the first step"), std::string::npos) << Stdout();
}

// initial.fromRun: granqd resolves the snapshot into DIR/initial.xyz, the worker starts from it.
TEST_F(GranqSim, WorkerStartsFromInitialXyzForInitialFromRun) {
  const fs::path earlier = dir_ / "earlier", worker = dir_ / "worker";
  WriteWorkerSpec(earlier, kWorkerSpec);
  ASSERT_EQ(Run({"--worker", earlier.string()}), 0) << Stderr();
  granq::v1::JournalFile last;
  for (const auto& r : ReadJournal(earlier / "attempt-0")) {
    if (r.has_snapshot()) last = r.snapshot();
  }
  const std::string xyz = granq::wire::ReadJournalFile(earlier / "attempt-0", last);
  const granq::Snapshot state = granq::FromExtendedXyz(xyz);
  // The spec as granqd passes it on: fromRun kept, the box set to the snapshot's.
  char json[512];
  std::snprintf(json, sizeof json, R"({"particles": 200, "boxLength": %.17g, "charge": 0.6,
      "restitution": 0.9, "seed": 6, "stop": {"steps": 20},
      "initial": {"fromRun": {"runId": "earlier", "snapshot": -1}},
      "output": {"telemetryEvery": 10, "snapshotEvery": 10}})",
                state.box_length);
  WriteWorkerSpec(worker, json);
  // Without the state: a failure that says where it belongs.
  EXPECT_EQ(Run({"--worker", worker.string()}), 2);
  auto records = ReadJournal(worker / "attempt-0");
  ASSERT_EQ(records.size(), 1u);
  EXPECT_NE(records[0].end().error().find("initial.xyz"), std::string::npos)
      << records[0].end().error();
  granq::WriteFileAtomically(worker / "initial.xyz", xyz);
  ASSERT_EQ(Run({"--worker", worker.string(), "--attempt", "1"}), 0) << Stderr();
  records = ReadJournal(worker / "attempt-1");
  ASSERT_TRUE(records.back().has_end());
  EXPECT_EQ(records.back().end().outcome(), JournalEnd::COMPLETED);
  for (const auto& r : records) {
    if (!r.has_snapshot() || r.snapshot().step() != 0) continue;
    const granq::Snapshot first =
        granq::wire::ReadJournalSnapshot(worker / "attempt-1", r.snapshot());
    EXPECT_TRUE((first.position == state.position).all());
    EXPECT_TRUE((first.velocity == state.velocity).all());
    return;
  }
  ADD_FAILURE() << "no snapshot at step 0";
}

TEST_F(GranqSim, WorkerFailuresAreTheJournalsEndRecord) {
  // A spec that does not validate: exit 2, the problems in the end record.
  const fs::path bad = dir_ / "bad";
  fs::create_directories(bad);
  std::ofstream(bad / "spec.json") << R"({"particles": 20, "packingFraction": 0.1,
      "restitution": 1.5, "stop": {"steps": 10}})";
  EXPECT_EQ(Run({"--worker", bad.string()}), 2);
  auto records = ReadJournal(bad / "attempt-0");
  ASSERT_EQ(records.size(), 1u);
  EXPECT_EQ(records[0].end().outcome(), JournalEnd::FAILED);
  EXPECT_NE(records[0].end().error().find("restitution"), std::string::npos)
      << records[0].end().error();
  // A damaged checkpoint to resume from: exit 1.
  const fs::path damaged = dir_ / "damaged";
  WriteWorkerSpec(damaged, kWorkerSpec);
  granq::WriteFileAtomically(damaged / "resume.bin", "not a checkpoint");
  EXPECT_EQ(Run({"--worker", damaged.string(), "--attempt", "2"}), 1);
  records = ReadJournal(damaged / "attempt-2");
  ASSERT_EQ(records.size(), 1u);
  EXPECT_EQ(records[0].end().outcome(), JournalEnd::FAILED);
  EXPECT_NE(records[0].end().error().find("resume.bin"), std::string::npos)
      << records[0].end().error();
  // --worker takes no other run's options; --attempt belongs to it.
  EXPECT_EQ(Run({"--worker", damaged.string(), "--out", "x"}), 2);
  EXPECT_EQ(Run({"--attempt", "1", "spec.json", "--out", "x"}), 2);
}

}  // namespace

namespace granq_sim_study {

namespace fs = std::filesystem;

// granq-sim --study: every run of a 2 x 2 study with 2 replicas, the report, and a second call
// that keeps what is done. The report is recomputed here from the runs' own CSV files.
class GranqSimStudy : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("granq_sim_study_" + std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }
  int Run(const std::string& args) {
    const std::string command =
        std::string(GRANQ_SIM_BINARY) + " " + args + " > " + (dir_ / "out.txt").string() + " 2>&1";
    const int status = std::system(command.c_str());
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  std::string Output() const { return granq::ReadFile(dir_ / "out.txt"); }
  fs::path dir_;
};

std::vector<std::vector<std::string>> Csv(const fs::path& path) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(granq::ReadFile(path));
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> fields;
    std::istringstream row(line);
    std::string field;
    while (std::getline(row, field, ',')) fields.push_back(field);
    rows.push_back(fields);
  }
  return rows;
}

TEST_F(GranqSimStudy, RunsEveryReplicaOfEveryPointAndWritesTheReport) {
  std::ofstream(dir_ / "study.json") << R"({"name": "small", "replicas": 2,
    "base": {"particles": 60, "packingFraction": 0.1, "restitution": 0.8, "seed": 3,
             "stop": {"steps": 300}, "output": {"telemetryEvery": 50, "rdfEvery": 0}},
    "vary": [{"field": "charge", "values": [0, 0.5]},
             {"field": "restitution", "values": [0.7, 0.9]}]})";
  const std::string args =
      "--study " + (dir_ / "study.json").string() + " --out " + (dir_ / "s").string();
  ASSERT_EQ(Run(args), 0) << Output();
  EXPECT_NE(Output().find("4 points x 2 replicas = 8 runs"), std::string::npos) << Output();
  const auto summary = Csv(dir_ / "s" / "summary.csv");
  ASSERT_EQ(summary.size(), 5u);
  EXPECT_EQ(summary[0][0], "point");
  EXPECT_EQ(summary[0][1], "charge");
  EXPECT_EQ(summary[0][2], "restitution");
  EXPECT_EQ(summary[0][3], "replicas");
  EXPECT_EQ(summary[4][1], "0.5");
  EXPECT_EQ(summary[4][2], "0.9");
  for (int p = 0; p < 4; ++p) {
    EXPECT_EQ(summary[p + 1][3], "2") << p;
    // The mean final temperature, recomputed from the replicas' telemetry.csv.
    double sum = 0;
    for (int k = 0; k < 2; ++k) {
      const fs::path run =
          dir_ / "s" / "points" / std::to_string(p) / ("replica-" + std::to_string(k));
      const auto rows = Csv(run / "telemetry.csv");
      ASSERT_EQ(rows.size(), 1u + 7u) << run;  // steps 0, 50, ..., 300
      EXPECT_EQ(rows[0][4], "temperature");
      sum += std::stod(rows.back()[4]);
      EXPECT_TRUE(fs::exists(run / "done"));
    }
    size_t column = 0;
    while (column < summary[0].size() && summary[0][column] != "final_temperature") ++column;
    ASSERT_LT(column, summary[0].size());
    EXPECT_EQ(summary[0][column + 1], "final_temperature_se");
    EXPECT_NEAR(std::stod(summary[p + 1][column]), sum / 2, 1e-12 * sum) << p;
    const auto series = Csv(dir_ / "s" / "points" / (std::to_string(p) + ".csv"));
    EXPECT_EQ(series[0][1], "temperature");
    EXPECT_GE(series.size(), 2u);
  }
  // The replicas differ in their seeds only: base.seed + k.
  const std::string replica1 =
      granq::ReadFile(dir_ / "s" / "points" / "3" / "replica-1" / "spec.json");
  EXPECT_NE(replica1.find("\"seed\": \"4\""), std::string::npos) << replica1;

  // Again: nothing is run twice, and the report is the same.
  const std::string before = granq::ReadFile(dir_ / "s" / "summary.csv");
  ASSERT_EQ(Run(args), 0) << Output();
  EXPECT_EQ(Output().find("N = 60"), std::string::npos) << Output();  // no run started
  EXPECT_EQ(granq::ReadFile(dir_ / "s" / "summary.csv"), before);
}

// The files of a study directory that must not depend on how its runs were scheduled: every
// replica's telemetry and g(r), and the report's CSV files.
std::vector<fs::path> ReproducibleFiles(const fs::path& study) {
  std::vector<fs::path> files = {"summary.csv", "runs.csv"};
  for (const auto& entry : fs::recursive_directory_iterator(study / "points")) {
    const auto name = entry.path().filename().string();
    if (name == "telemetry.csv" || name == "rdf.csv" || entry.path().extension() == ".csv") {
      files.push_back(fs::relative(entry.path(), study));
    }
  }
  std::sort(files.begin(), files.end());
  files.erase(std::unique(files.begin(), files.end()), files.end());
  return files;
}

void ExpectSameFiles(const fs::path& a, const fs::path& b) {
  const auto files = ReproducibleFiles(a);
  EXPECT_EQ(files, ReproducibleFiles(b));
  for (const auto& f : files) {
    ASSERT_TRUE(fs::exists(b / f)) << f;
    EXPECT_EQ(granq::ReadFile(a / f), granq::ReadFile(b / f)) << f;
  }
}

// --jobs 2 runs the replicas in worker processes two at a time; the seeds are the replicas', so
// every run's telemetry is bit for bit that of --jobs 1 (in this process), and so is the report.
TEST_F(GranqSimStudy, TwoJobsGiveTheSameRunsAndReportAsOne) {
  std::ofstream(dir_ / "study.json") << R"({"name": "jobs", "replicas": 2,
    "base": {"particles": 80, "packingFraction": 0.1, "restitution": 0.85, "charge": 0.3,
             "seed": 7, "stop": {"steps": 400},
             "output": {"telemetryEvery": 50, "rdfEvery": 100, "rdfBins": 20}},
    "vary": [{"field": "charge", "values": [0, 0.4]}]})";
  const std::string study = (dir_ / "study.json").string();
  ASSERT_EQ(Run("--study " + study + " --out " + (dir_ / "one").string() + " --threads 1"), 0)
      << Output();
  ASSERT_EQ(Run("--study " + study + " --out " + (dir_ / "two").string() + " --jobs 2"), 0)
      << Output();
  EXPECT_NE(Output().find("4 to run, 2 at a time"), std::string::npos) << Output();
  EXPECT_NE(Output().find("done points/1/replica-1"), std::string::npos) << Output();
  // Each worker wrote its output into its run directory.
  EXPECT_TRUE(fs::exists(dir_ / "two" / "points" / "1" / "replica-0" / "granq-sim.log"));
  ExpectSameFiles(dir_ / "one", dir_ / "two");
  // The g(r) of the runs entered the report.
  EXPECT_TRUE(fs::exists(dir_ / "two" / "points" / "1_rdf.csv"));
  // --jobs belongs to --study.
  EXPECT_EQ(Run("--jobs 2 spec.json --out x"), 2);
}

// SIGINT to granq-sim --study --jobs 2 stops both workers with a checkpoint each (exit 130, no
// report); the same command resumes them, and the runs end bit for bit as uninterrupted ones.
// Three runs on two workers: the third has not started when the stop comes, and must not keep
// granq-sim waiting for it.
// --kernels reaches the worker processes of --jobs, as --threads does.
TEST_F(GranqSimStudy, JobsPassTheKernelsOnToTheirWorkers) {
  std::ofstream(dir_ / "study.json") << R"({"name": "kernels", "replicas": 1,
    "base": {"particles": 80, "packingFraction": 0.1, "restitution": 0.85, "charge": 0.3,
             "seed": 7, "stop": {"steps": 100}, "output": {"telemetryEvery": 50}},
    "vary": [{"field": "charge", "values": [0.2, 0.4]}]})";
  const fs::path out = dir_ / "portable";
  ASSERT_EQ(Run("--study " + (dir_ / "study.json").string() + " --out " + out.string() +
                " --jobs 2 --threads 1 --kernels portable"),
            0)
      << Output();
  for (const char* point : {"0", "1"}) {
    const std::string log = granq::ReadFile(out / "points" / point / "replica-0" / "granq-sim.log");
    EXPECT_NE(log.find("kernels: portable"), std::string::npos) << point << ": " << log;
  }
}

TEST_F(GranqSimStudy, InterruptedWorkersResumeBitIdentically) {
  std::ofstream(dir_ / "study.json") << R"({"name": "stop", "replicas": 3,
    "base": {"particles": 300, "packingFraction": 0.1, "restitution": 0.9, "charge": 0.3,
             "seed": 11, "stop": {"steps": 30000},
             "output": {"telemetryEvery": 200, "rdfEvery": 1000, "checkpointEvery": 100000}}})";
  const std::string study = (dir_ / "study.json").string();
  const fs::path dir = dir_ / "s";
  const pid_t pid = ::fork();
  if (pid == 0) {
    const std::string log = (dir_ / "interrupted.txt").string();
    if (!std::freopen(log.c_str(), "w", stdout) || !std::freopen(log.c_str(), "a", stderr)) {
      ::_exit(127);
    }
    ::execl(GRANQ_SIM_BINARY, GRANQ_SIM_BINARY, "--study", study.c_str(), "--out", dir.c_str(),
            "--jobs", "2", "--threads", "1", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  // Both workers under way: a few samples in each replica's telemetry.
  auto lines = [](const fs::path& path) {
    if (!fs::exists(path)) return 0;
    std::ifstream in(path);
    int n = 0;
    std::string line;
    while (std::getline(in, line)) ++n;
    return n;
  };
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  const fs::path r0 = dir / "points" / "0" / "replica-0", r1 = dir / "points" / "0" / "replica-1";
  while ((lines(r0 / "telemetry.csv") < 5 || lines(r1 / "telemetry.csv") < 5) &&
         std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::kill(pid, SIGINT);
  int status = 0;
  ::waitpid(pid, &status, 0);
  const std::string said = granq::ReadFile(dir_ / "interrupted.txt");
  ASSERT_TRUE(WIFEXITED(status)) << said;
  ASSERT_EQ(WEXITSTATUS(status), 130) << said;
  EXPECT_NE(said.find("the same command continues it"), std::string::npos) << said;
  EXPECT_FALSE(fs::exists(dir / "summary.csv"));
  for (const auto& run : {r0, r1}) {
    // Stopped before the end (30000 steps: 151 samples), with a checkpoint to resume from.
    EXPECT_FALSE(fs::exists(run / "done")) << run;
    EXPECT_TRUE(fs::exists(granq::OutputDirectory::CheckpointPath(run))) << run;
    EXPECT_LT(lines(run / "telemetry.csv"), 152) << run;
  }
  ASSERT_EQ(Run("--study " + study + " --out " + dir.string() + " --jobs 2 --threads 1"), 0)
      << Output();
  EXPECT_NE(Output().find("3 to run"), std::string::npos) << Output();
  EXPECT_TRUE(fs::exists(r0 / "done"));
  EXPECT_NE(granq::ReadFile(r1 / "granq-sim.log").find("resuming"), std::string::npos);
  ASSERT_EQ(Run("--study " + study + " --out " + (dir_ / "ref").string() + " --threads 1"), 0)
      << Output();
  ExpectSameFiles(dir_ / "ref", dir);
}

TEST_F(GranqSimStudy, AnInvalidStudyIsRefusedWithEveryProblem) {
  std::ofstream(dir_ / "bad.json") << R"({"name": "bad",
    "base": {"particles": 60, "packingFraction": 0.1, "stop": {"steps": 10}},
    "vary": [{"field": "restitution", "values": [0.5, 1.5]}, {"field": "charj", "values": [1]}]})";
  EXPECT_EQ(Run("--study " + (dir_ / "bad.json").string() + " --out " + (dir_ / "b").string()), 2);
  EXPECT_NE(Output().find("vary[1].field = \"charj\""), std::string::npos) << Output();
  EXPECT_FALSE(fs::exists(dir_ / "b"));
  EXPECT_EQ(Run("--study " + (dir_ / "bad.json").string() + " spec.json --out x"), 2);
}

}  // namespace granq_sim_study
