// granqd on the edges a shared node lives on, each through real processes: a full disk (a small
// tmpfs), floods of event streams, a second daemon on the same store or port, malformed and
// oversized requests, large inline initial states, retried submits, revoked tokens, files a
// crash left behind, SSE feeds followed across many restarts, and the operator log.
#include <arpa/inet.h>
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/mount.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <mutex>
#include <random>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "daemon_harness.h"
#include "engine_rows.h"
#include "granq/formats/csv.h"
#include "granq/io/output_directory.h"
#include "granq/run_driver.h"
#include "granq/simulation.h"
#include "granq/v1/simulation_service.grpc.pb.h"
#include "granq/v1/wire_limits.h"
#include "service/data_dir.h"
#include "spec/convert.h"
#include "wire/spec_json.h"

// Last: it includes <resolv.h>, whose `_res` macro breaks Eigen headers included after it.
#include <httplib.h>

namespace {

using namespace granq_test;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

// Every sample of a run to its end (or the first `max`), with the call's status.
std::vector<granq::v1::TelemetrySample> Stream(granq::v1::Simulation::Stub& stub,
                                               const std::string& id, grpc::Status* status,
                                               const std::string& token = "", int max = -1) {
  grpc::ClientContext ctx;
  if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + token);
  ctx.set_deadline(std::chrono::system_clock::now() + 300s);
  granq::v1::StreamTelemetryRequest request;
  request.set_run_id(id);
  auto reader = stub.StreamTelemetry(&ctx, request);
  std::vector<granq::v1::TelemetrySample> samples;
  granq::v1::TelemetrySample s;
  while ((max < 0 || static_cast<int>(samples.size()) < max) && reader->Read(&s)) {
    samples.push_back(s);
  }
  if (max >= 0 && static_cast<int>(samples.size()) == max) ctx.TryCancel();
  *status = reader->Finish();
  return samples;
}

RunProto WaitForState(Daemon& d, const std::string& id, granq::v1::RunState state,
                      std::chrono::seconds timeout = 120s) {
  RunProto run;
  const auto until = Clock::now() + timeout;
  while (Clock::now() < until) {
    run = Get(d, id);
    if (run.state() == state) break;
    std::this_thread::sleep_for(50ms);
  }
  return run;
}

// A tmpfs of `megabytes` at `dir`, unmounted when the object goes (CI runs as root).
class Tmpfs {
 public:
  Tmpfs(const fs::path& dir, int megabytes) : dir_(dir) {
    fs::create_directories(dir_);
    const std::string options = "size=" + std::to_string(megabytes) + "m";
    mounted_ = ::mount("tmpfs", dir_.c_str(), "tmpfs", 0, options.c_str()) == 0;
  }
  ~Tmpfs() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
  }
  bool mounted() const { return mounted_; }
  // Fills the file system with a ballast file until only about `leave` bytes are free.
  void FillLeaving(int64_t leave) {
    std::ofstream out(dir_ / "ballast", std::ios::binary);
    const std::string block(1 << 16, 'x');
    while (granq::server::FreeBytes(dir_) > leave + static_cast<int64_t>(block.size())) {
      if (!out.write(block.data(), static_cast<std::streamsize>(block.size()))) break;
      out.flush();
    }
  }
  void RemoveBallast() { fs::remove(dir_ / "ballast"); }

 private:
  fs::path dir_;
  bool mounted_ = false;
};

int ThreadCount(pid_t pid) {
  int n = 0;
  std::error_code error;
  for (auto it = fs::directory_iterator("/proc/" + std::to_string(pid) + "/task", error);
       !error && it != fs::directory_iterator(); it.increment(error)) {
    ++n;
  }
  return n;
}

// An EventSource-like follower of /api/runs/ID/telemetry: on a dropped connection (the daemon
// restarting) it reconnects with Last-Event-ID, until it receives "event: end" or "error".
class SseFollower {
 public:
  SseFollower(int port, std::string run_id, std::string token = "")
      : port_(port), run_id_(std::move(run_id)), token_(std::move(token)) {
    thread_ = std::thread([this] { Loop(); });
  }
  ~SseFollower() {
    stop_ = true;
    thread_.join();
  }
  bool WaitForEnd(std::chrono::seconds timeout) {
    const auto until = Clock::now() + timeout;
    while (Clock::now() < until && !done_) std::this_thread::sleep_for(20ms);
    return done_;
  }
  std::vector<int64_t> ids() {
    std::lock_guard lock(mutex_);
    return ids_;
  }
  std::string end_data() {
    std::lock_guard lock(mutex_);
    return end_;
  }
  std::string error_data() {
    std::lock_guard lock(mutex_);
    return error_;
  }
  int connections() const { return connections_; }

 private:
  void Loop() {
    while (!stop_ && !done_) {
      httplib::Client client("127.0.0.1", port_);
      client.set_read_timeout(30, 0);
      client.set_connection_timeout(1, 0);
      httplib::Headers headers;
      if (!token_.empty()) headers.emplace("Authorization", "Bearer " + token_);
      {
        std::lock_guard lock(mutex_);
        if (!ids_.empty()) headers.emplace("Last-Event-ID", std::to_string(ids_.back()));
      }
      std::string buffer;
      ++connections_;
      client.Get(
          "/api/runs/" + run_id_ + "/telemetry", headers,
          [](const httplib::Response& response) { return response.status == 200; },
          [&](const char* data, size_t size) {
            buffer.append(data, size);
            for (size_t end; (end = buffer.find("\n\n")) != std::string::npos;) {
              Event(buffer.substr(0, end));
              buffer.erase(0, end + 2);
            }
            return !stop_ && !done_;
          });
      if (!done_) std::this_thread::sleep_for(100ms);
    }
  }
  void Event(const std::string& block) {
    std::string id, event, data;
    size_t start = 0;
    while (start < block.size()) {
      size_t end = block.find('\n', start);
      if (end == std::string::npos) end = block.size();
      const std::string line = block.substr(start, end - start);
      if (line.rfind("id: ", 0) == 0) id = line.substr(4);
      if (line.rfind("event: ", 0) == 0) event = line.substr(7);
      if (line.rfind("data: ", 0) == 0) data = line.substr(6);
      start = end + 1;
    }
    std::lock_guard lock(mutex_);
    if (event == "sample") ids_.push_back(std::stoll(id));
    if (event == "end") end_ = data, done_ = true;
    if (event == "error") error_ = data, done_ = true;
  }

  const int port_;
  const std::string run_id_, token_;
  std::mutex mutex_;
  std::vector<int64_t> ids_;
  std::string end_, error_;
  std::atomic<bool> stop_{false}, done_{false};
  std::atomic<int> connections_{0};
  std::thread thread_;
};

// A raw gRPC call: `bytes` sent as the request of `method`, the status returned.
grpc::Status RawCall(Daemon& d, const std::string& method, const std::string& bytes,
                     std::chrono::milliseconds deadline = 5000ms) {
  grpc::GenericStub stub(d.channel());
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + deadline);
  grpc::Slice slice(bytes);
  grpc::ByteBuffer request(&slice, 1), reply;
  std::promise<grpc::Status> done;
  stub.UnaryCall(&ctx, "/granq.v1.Simulation/" + method, grpc::StubOptions(), &request, &reply,
                 [&done](grpc::Status s) { done.set_value(s); });
  return done.get_future().get();
}

// Wire bytes: a length-delimited field (wire type 2) and a varint field (wire type 0).
std::string Field(int number, const std::string& payload) {
  std::string out;
  google::protobuf::io::StringOutputStream stream(&out);
  google::protobuf::io::CodedOutputStream coded(&stream);
  coded.WriteTag(static_cast<uint32_t>(number << 3 | 2));
  coded.WriteVarint32(static_cast<uint32_t>(payload.size()));
  coded.WriteString(payload);
  coded.Trim();
  return out;
}
std::string VarintField(int number, uint64_t value) {
  std::string out;
  google::protobuf::io::StringOutputStream stream(&out);
  google::protobuf::io::CodedOutputStream coded(&stream);
  coded.WriteTag(static_cast<uint32_t>(number << 3));
  coded.WriteVarint64(value);
  coded.Trim();
  return out;
}

constexpr char kQuick[] = R"({"name": "quick", "particles": 200, "packingFraction": 0.1,
  "restitution": 0.9, "seed": 5, "stop": {"steps": 400}, "output": {"telemetryEvery": 20,
  "rdfEvery": 0, "snapshotEvery": 200, "checkpointEvery": 100}})";

std::string LongSpec(int seed) {
  return R"({"name": "long", "particles": 200, "packingFraction": 0.1, "charge": 0.3,
    "restitution": 0.95, "seed": )" +
         std::to_string(seed) +
         R"(, "stop": {"steps": 100000000}, "output": {"telemetryEvery": 50, "rdfEvery": 0}})";
}

class Hardening : public Service {};

// A full disk: running runs pause with a reason naming what could not be written and where,
// queued runs stay queued, SubmitRun answers RESOURCE_EXHAUSTED without SQL, streams stay open,
// telemetry_samples counts only stored samples; once space is freed everything goes on by
// itself, and every run ends with the telemetry of an uninterrupted run, bit for bit.
TEST_F(Hardening, AFullDiskPausesRunsThatResumeByThemselvesOnceSpaceIsFreed) {
  if (::geteuid() != 0) GTEST_SKIP() << "mounting a tmpfs needs root (CI runs as root)";
  Tmpfs disk(dir_ / "disk", 16);
  ASSERT_TRUE(disk.mounted()) << "mount -t tmpfs failed";
  const fs::path data = dir_ / "disk" / "data";
  auto d = std::make_unique<Daemon>(data, 2, "", std::vector<std::string>{"--min-free-mb", "0"},
                                    dir_ / "granqd.log");
  std::vector<granq::v1::RunSpec> specs;
  std::vector<std::string> ids;
  // Room for the three submits and about 3 MB of output: the two running runs, 2 MB each, fill
  // it halfway through.
  disk.FillLeaving(3'000'000);
  for (int k = 0; k < 3; ++k) {
    specs.push_back(Spec(R"({"particles": 1000, "packingFraction": 0.1, "restitution": 0.95,
      "seed": )" + std::to_string(k + 1) +
                         R"(, "stop": {"steps": 30}, "output": {"telemetryEvery": 1,
      "snapshotEvery": 2, "checkpointEvery": 10, "rdfEvery": 0}})"));
    grpc::Status status;
    ids.push_back(Submit(*d, specs.back(), &status).id());
    ASSERT_TRUE(status.ok()) << status.error_message();
  }
  // A follower of the first run, opened before the disk fills.
  std::vector<granq::v1::TelemetrySample> followed;
  grpc::Status followed_status;
  std::atomic<bool> follower_done{false};
  std::thread follower([&] {
    followed = Stream(d->stub(), ids[0], &followed_status);
    follower_done = true;
  });

  // Both workers' runs pause; the third stays queued.
  std::vector<RunProto> runs(3);
  const auto until = Clock::now() + 60s;
  while (Clock::now() < until) {
    for (int k = 0; k < 3; ++k) runs[k] = Get(*d, ids[k]);
    int paused = 0;
    for (const auto& run : runs) paused += !run.pause_reason().empty();
    if (paused == 2) break;
    std::this_thread::sleep_for(50ms);
  }
  int paused = 0, queued = 0;
  for (const auto& run : runs) {
    if (!run.pause_reason().empty()) {
      ++paused;
      EXPECT_EQ(run.state(), granq::v1::RUNNING);
      EXPECT_TRUE(Contains(run.pause_reason(), data.string())) << run.pause_reason();
      EXPECT_TRUE(Contains(run.pause_reason(), "MB free")) << run.pause_reason();
      EXPECT_TRUE(Contains(run.pause_reason(), "resumes")) << run.pause_reason();
    }
    queued += run.state() == granq::v1::QUEUED;
  }
  ASSERT_EQ(paused, 2) << runs[0].DebugString() << runs[1].DebugString() << runs[2].DebugString();
  EXPECT_EQ(queued, 1);
  // The count a run reports is what the store holds, read on a connection of our own.
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open_v2((data / "granq.sqlite3").c_str(), &db, SQLITE_OPEN_READONLY, nullptr),
              SQLITE_OK);
    for (int k = 0; k < 3; ++k) {
      sqlite3_stmt* count = nullptr;
      sqlite3_prepare_v2(db, "SELECT COUNT(*) FROM telemetry WHERE run_id = ?1", -1, &count,
                         nullptr);
      sqlite3_bind_text(count, 1, ids[k].c_str(), -1, SQLITE_TRANSIENT);
      ASSERT_EQ(sqlite3_step(count), SQLITE_ROW);
      EXPECT_EQ(Get(*d, ids[k]).telemetry_samples(), sqlite3_column_int64(count, 0)) << k;
      sqlite3_finalize(count);
    }
    sqlite3_close(db);
  }
  // New runs are refused, naming the data dir and its free space, never SQL.
  grpc::Status refused;
  Submit(*d, Spec(kQuick), &refused);
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_TRUE(Contains(refused.error_message(), data.string())) << refused.error_message();
  EXPECT_TRUE(Contains(refused.error_message(), "MB free")) << refused.error_message();
  for (const char* sql : {"INSERT", "UPDATE", "SELECT", "sqlite:"}) {
    EXPECT_FALSE(Contains(refused.error_message(), sql)) << refused.error_message();
  }
  std::this_thread::sleep_for(1s);
  EXPECT_FALSE(follower_done.load()) << "the stream of a paused run ended";

  disk.RemoveBallast();
  for (int k = 0; k < 3; ++k) {
    const RunProto done = WaitForState(*d, ids[k], granq::v1::SUCCEEDED);
    ASSERT_EQ(done.state(), granq::v1::SUCCEEDED) << done.DebugString();
    EXPECT_TRUE(done.pause_reason().empty());
    EXPECT_EQ(done.telemetry_samples(), 31);
    grpc::Status status;
    const auto samples = Stream(d->stub(), ids[k], &status);
    EXPECT_TRUE(status.ok()) << status.error_message();
    EXPECT_EQ(Rows(samples), EngineRows(specs[k])) << "run " << k;
    grpc::ClientContext ctx;
    granq::v1::ListSnapshotsRequest list;
    list.set_run_id(ids[k]);
    granq::v1::ListSnapshotsResponse snapshots;
    ASSERT_TRUE(d->stub().ListSnapshots(&ctx, list, &snapshots).ok());
    EXPECT_EQ(snapshots.snapshots_size(), 16);  // steps 0, 2, ..., 30
  }
  follower.join();
  EXPECT_TRUE(followed_status.ok()) << followed_status.error_message();
  EXPECT_EQ(Rows(followed), EngineRows(specs[0]));
  grpc::Status accepted;
  Submit(*d, Spec(kQuick), &accepted);
  EXPECT_TRUE(accepted.ok()) << accepted.error_message();
  const std::string log = ReadText(dir_ / "granqd.log");
  EXPECT_TRUE(Contains(log, "paused: ")) << log;
  EXPECT_TRUE(Contains(log, "resumed: its writes succeed again")) << log;
  d.reset();
}

// The free-space floor: below it new runs are refused before the disk is full, and granqd
// refuses to start; on a disk with no space at all it refuses to start with the same message.
TEST_F(Hardening, AFreeSpaceFloorRefusesNewRunsAndAStartOnAFullDisk) {
  if (::geteuid() != 0) GTEST_SKIP() << "mounting a tmpfs needs root (CI runs as root)";
  Tmpfs disk(dir_ / "disk", 8);
  ASSERT_TRUE(disk.mounted());
  const fs::path data = dir_ / "disk" / "data";
  {
    Daemon d(data, 1, "", {"--min-free-mb", "4"}, dir_ / "granqd.log");
    grpc::Status status;
    Submit(d, Spec(kQuick), &status);
    EXPECT_TRUE(status.ok()) << status.error_message();
    disk.FillLeaving(2'000'000);
    Submit(d, Spec(kQuick), &status);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_TRUE(Contains(status.error_message(), "floor of 4 MB")) << status.error_message();
    EXPECT_TRUE(Contains(status.error_message(), data.string())) << status.error_message();
    EXPECT_TRUE(Contains(status.error_message(), "--min-free-mb")) << status.error_message();
  }
  std::string output;
  EXPECT_EQ(RunGranqdToExit({"--data-dir", data.string(), "--min-free-mb", "4", "--listen",
                             "127.0.0.1:" + std::to_string(FreePort())},
                            &output),
            1);
  EXPECT_TRUE(Contains(output, "cannot start")) << output;
  EXPECT_TRUE(Contains(output, "MB free")) << output;
  EXPECT_TRUE(Contains(output, data.string())) << output;
  // No space at all, no floor: a new store cannot be created.
  disk.RemoveBallast();
  fs::remove_all(data);
  disk.FillLeaving(0);
  {
    std::ofstream fill(dir_ / "disk" / "last", std::ios::binary);
    const std::string bytes(4096, 'x');
    while (fill.write(bytes.data(), bytes.size())) fill.flush();
  }
  EXPECT_EQ(RunGranqdToExit({"--data-dir", (dir_ / "disk" / "data2").string(), "--min-free-mb", "0",
                             "--listen", "127.0.0.1:" + std::to_string(FreePort())},
                            &output),
            1);
  EXPECT_TRUE(Contains(output, "cannot start")) << output;
  EXPECT_TRUE(Contains(output, "MB free")) << output;
}

// Opens an event stream on a raw socket and leaves it open: returns the socket (or -1), after
// reading the response's status line into *status_line.
int OpenFeed(int port, const std::string& run_id, std::string* status_line) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = htons(static_cast<uint16_t>(port));
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    ::close(fd);
    return -1;
  }
  const std::string request = "GET /api/runs/" + run_id +
                              "/telemetry HTTP/1.1\r\nHost: 127.0.0.1\r\nAccept: "
                              "text/event-stream\r\n\r\n";
  if (::write(fd, request.data(), request.size()) != static_cast<ssize_t>(request.size())) {
    ::close(fd);
    return -1;
  }
  timeval timeout{5, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  char buffer[256];
  const ssize_t n = ::read(fd, buffer, sizeof buffer - 1);
  *status_line = n > 0 ? std::string(buffer, static_cast<size_t>(n)) : "";
  status_line->erase(std::min(status_line->find("\r\n"), status_line->size()));
  return fd;
}

// 200 open feeds hold 200 of granqd's HTTP threads; /metrics and the dashboard still answer
// within a second, because the pool grows with the feeds.
TEST_F(Hardening, TwoHundredOpenFeedsLeaveMetricsAndTheDashboardFast) {
  const int http = FreePort();
  Daemon d(dir_ / "data", 1, "", {"--http", std::to_string(http), "--max-streams-per-user", "300"});
  const RunProto run = Submit(d, Spec(LongSpec(1)));
  std::vector<int> feeds;
  for (int k = 0; k < 200; ++k) {
    std::string status;
    const int fd = OpenFeed(http, run.id(), &status);
    ASSERT_GE(fd, 0) << "feed " << k;
    ASSERT_EQ(status, "HTTP/1.1 200 OK") << "feed " << k;
    feeds.push_back(fd);
  }
  httplib::Client client("127.0.0.1", http);
  client.set_read_timeout(5, 0);
  std::vector<double> metrics, page;
  for (int k = 0; k < 5; ++k) {
    auto start = Clock::now();
    auto res = client.Get("/metrics");
    metrics.push_back(Seconds(start));
    ASSERT_TRUE(res) << "/metrics did not answer with 200 feeds open";
    EXPECT_EQ(res->status, 200);
    EXPECT_TRUE(Contains(res->body, "granq_telemetry_subscribers 200")) << res->body;
    start = Clock::now();
    res = client.Get("/");
    page.push_back(Seconds(start));
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200);
  }
  std::sort(metrics.begin(), metrics.end());
  std::sort(page.begin(), page.end());
  std::printf(
      "with 200 feeds open: /metrics median %.1f ms (max %.1f), / median %.1f ms (max %.1f)\n",
      1e3 * metrics[2], 1e3 * metrics[4], 1e3 * page[2], 1e3 * page[4]);
  EXPECT_LT(metrics[4], 1.0);
  EXPECT_LT(page[4], 1.0);
  for (int fd : feeds) ::close(fd);
}

// Telemetry streams per user are capped, gRPC and SSE together, with RESOURCE_EXHAUSTED / 429
// naming the limit; gRPC streams hold no thread each.
TEST_F(Hardening, StreamsPerUserAreCappedAndGrpcStreamsHoldNoThreads) {
  const int http = FreePort();
  auto d = std::make_unique<Daemon>(dir_ / "data", 1, "",
                                    std::vector<std::string>{"--http", std::to_string(http)});
  const RunProto run = Submit(*d, Spec(LongSpec(2)));
  std::vector<int> feeds;
  for (int k = 0; k < 60; ++k) {
    std::string status;
    feeds.push_back(OpenFeed(http, run.id(), &status));
    ASSERT_EQ(status, "HTTP/1.1 200 OK") << k;
  }
  // Four gRPC streams reach the default limit of 64.
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<grpc::ClientReader<granq::v1::TelemetrySample>>> readers;
  for (int k = 0; k < 4; ++k) {
    contexts.push_back(std::make_unique<grpc::ClientContext>());
    granq::v1::StreamTelemetryRequest request;
    request.set_run_id(run.id());
    readers.push_back(d->stub().StreamTelemetry(contexts.back().get(), request));
    granq::v1::TelemetrySample sample;
    ASSERT_TRUE(readers.back()->Read(&sample));
  }
  std::string status;
  const int refused = OpenFeed(http, run.id(), &status);
  EXPECT_EQ(status, "HTTP/1.1 429 Too Many Requests");
  ::close(refused);
  httplib::Client client("127.0.0.1", http);
  auto res = client.Get("/api/runs/" + run.id() + "/telemetry");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 429);
  EXPECT_TRUE(Contains(res->body, "--max-streams-per-user 64")) << res->body;
  grpc::Status grpc_refused;
  Stream(d->stub(), run.id(), &grpc_refused, "", 1);
  EXPECT_EQ(grpc_refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_TRUE(Contains(grpc_refused.error_message(), "--max-streams-per-user 64"))
      << grpc_refused.error_message();
  // A closed feed frees its place.
  ::close(feeds.back());
  feeds.pop_back();
  bool reopened = false;
  for (int k = 0; k < 50 && !reopened; ++k) {
    std::this_thread::sleep_for(100ms);
    const int fd = OpenFeed(http, run.id(), &status);
    reopened = status == "HTTP/1.1 200 OK";
    if (reopened) {
      feeds.push_back(fd);
    } else {
      ::close(fd);
    }
  }
  EXPECT_TRUE(reopened);
  for (auto& c : contexts) c->TryCancel();
  for (auto& r : readers) r->Finish();
  for (int fd : feeds) ::close(fd);

  // 100 gRPC streams on a daemon that allows them: its thread count barely moves.
  d = std::make_unique<Daemon>(dir_ / "data2", 1, "",
                               std::vector<std::string>{"--max-streams-per-user", "200"});
  const RunProto other = Submit(*d, Spec(LongSpec(3)));
  contexts.clear();
  readers.clear();
  {
    granq::v1::StreamTelemetryRequest request;
    request.set_run_id(other.id());
    grpc::ClientContext warm;
    auto reader = d->stub().StreamTelemetry(&warm, request);
    granq::v1::TelemetrySample sample;
    ASSERT_TRUE(reader->Read(&sample));
    warm.TryCancel();
    reader->Finish();
  }
  std::this_thread::sleep_for(300ms);
  const int before = ThreadCount(d->pid());
  for (int k = 0; k < 100; ++k) {
    contexts.push_back(std::make_unique<grpc::ClientContext>());
    granq::v1::StreamTelemetryRequest request;
    request.set_run_id(other.id());
    readers.push_back(d->stub().StreamTelemetry(contexts.back().get(), request));
    granq::v1::TelemetrySample sample;
    ASSERT_TRUE(readers.back()->Read(&sample)) << k;
  }
  const int during = ThreadCount(d->pid());
  std::printf("granqd threads: %d before, %d with 100 gRPC streams open\n", before, during);
  EXPECT_LE(during - before, 8);
  for (auto& c : contexts) c->TryCancel();
  for (auto& r : readers) r->Finish();
}

// One daemon per data dir (the second names the first's PID and exits) and per port.
TEST_F(Hardening, ASecondDaemonOnTheSameDataDirOrPortExits) {
  const int http = FreePort();
  Daemon first(dir_ / "data", 1, "", {"--http", std::to_string(http)});
  const RunProto run = Submit(first, Spec(LongSpec(4)));
  std::string output;
  const auto start = Clock::now();
  EXPECT_EQ(RunGranqdToExit({"--data-dir", (dir_ / "data").string(), "--listen",
                             "127.0.0.1:" + std::to_string(FreePort())},
                            &output),
            1);
  EXPECT_LT(Seconds(start), 10.0);
  EXPECT_TRUE(Contains(output, "in use by another granqd")) << output;
  EXPECT_TRUE(Contains(output, "PID " + std::to_string(first.pid()))) << output;
  // The same gRPC port, or the same HTTP port, with a data dir of its own.
  EXPECT_EQ(RunGranqdToExit({"--data-dir", (dir_ / "other").string(), "--listen", first.address()},
                            &output),
            1);
  EXPECT_TRUE(Contains(output, "cannot listen on " + first.address())) << output;
  EXPECT_EQ(
      RunGranqdToExit({"--data-dir", (dir_ / "other2").string(), "--listen",
                       "127.0.0.1:" + std::to_string(FreePort()), "--http", std::to_string(http)},
                      &output),
      1);
  EXPECT_TRUE(Contains(output, "cannot bind HTTP")) << output;
  // The first is undisturbed: its run still runs.
  EXPECT_EQ(Get(first, run.id()).state(), granq::v1::RUNNING);
}

// Malformed requests: INVALID_ARGUMENT with a reason, whatever the daemon could tell; nothing
// of an unknown field is stored; oversized tokens and ids answer at once.
TEST_F(Hardening, MalformedAndOversizedRequestsGetInvalidArgumentWithAReason) {
  const int http = FreePort();
  Daemon d(dir_ / "data", 1, "", {"--http", std::to_string(http)});
  granq::v1::SubmitRunRequest valid;
  *valid.mutable_spec() = Spec(kQuick);
  const std::string spec_bytes = valid.spec().SerializeAsString();
  struct Case {
    std::string name, method, bytes, expect;
  };
  std::string deep = VarintField(1, 1);
  for (int k = 0; k < 200; ++k) deep = Field(99, deep);
  std::string groups;
  for (int k = 0; k < 200; ++k) groups += std::string(1, static_cast<char>(99 << 3 | 3));
  const std::vector<Case> cases = {
      {"a 20 MB unknown field", "SubmitRun",
       valid.SerializeAsString() + Field(99, std::string(20 << 20, 'z')),
       "unknown field number 99"},
      {"an unknown field inside the spec", "SubmitRun", Field(1, spec_bytes + VarintField(60, 7)),
       "spec: unknown field number 60"},
      {"an unknown field inside spec.stop", "SubmitRun",
       Field(1, spec_bytes + Field(16, VarintField(40, 1))), "spec.stop: unknown field number 40"},
      {"an unknown field of GetRun", "GetRun", Field(1, "r000000000000") + VarintField(9, 1),
       "unknown field number 9"},
      {"garbage", "SubmitRun", std::string("\xff\xff\xff\xff\x0f\x01\x02", 7), "not a valid"},
      {"a truncated message", "SubmitRun", valid.SerializeAsString().substr(0, 20), "not a valid"},
      {"invalid UTF-8 in the name", "SubmitRun",
       Field(1, spec_bytes + Field(1, std::string("\xc3\x28 bad", 6))),
       "granq.v1.RunSpec.name: not valid UTF-8"},
      // Unknown length-delimited fields are kept as bytes, not parsed: refused as unknown.
      {"200 nested messages", "SubmitRun", deep, "unknown field number 99"},
      {"200 nested groups", "ListRuns", groups, "not a valid"},
  };
  for (const auto& c : cases) {
    const grpc::Status status = RawCall(d, c.method, c.bytes, 20000ms);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.name;
    EXPECT_TRUE(Contains(status.error_message(), c.expect))
        << c.name << ": " << status.error_message();
  }
  // Nothing was stored.
  grpc::ClientContext list_ctx;
  granq::v1::ListRunsRequest list;
  granq::v1::ListRunsResponse listed;
  ASSERT_TRUE(d.stub().ListRuns(&list_ctx, list, &listed).ok());
  EXPECT_EQ(listed.runs_size(), 0);
  // A 100 KB page token is refused at once, and the same connection answers the next call.
  {
    const auto start = Clock::now();
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + 5s);
    granq::v1::ListRunsRequest request;
    request.set_page_token(std::string(100 << 10, '7'));
    granq::v1::ListRunsResponse reply;
    const auto status = d.stub().ListRuns(&ctx, request, &reply);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_TRUE(Contains(status.error_message(), "page_token: at most 32"))
        << status.error_message();
    EXPECT_LT(Seconds(start), 2.0);
    grpc::ClientContext next;
    next.set_deadline(std::chrono::system_clock::now() + 5s);
    EXPECT_TRUE(d.stub().ListRuns(&next, granq::v1::ListRunsRequest(), &reply).ok());
  }
  // A huge run id gets an answer of bounded size.
  grpc::Status status;
  Get(d, std::string(200000, 'r'), &status);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_LT(status.error_message().size(), 2000u);
  // The event stream's sequence numbers.
  const RunProto run = Submit(d, Spec(kQuick));
  httplib::Client client("127.0.0.1", http);
  client.set_read_timeout(5, 0);
  auto res = client.Get("/api/runs/" + run.id() + "/telemetry",
                        {{"Last-Event-ID", "9223372036854775807"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_TRUE(Contains(res->body, "Last-Event-ID")) << res->body;
  for (const std::string from : {"%00", "-1", "1x", "%2B5", "99999999999999999999"}) {
    res = client.Get("/api/runs/" + run.id() + "/telemetry?from=" + from);
    ASSERT_TRUE(res) << from;
    EXPECT_EQ(res->status, 400) << from;
    EXPECT_TRUE(Contains(res->body, "from = ")) << from << ": " << res->body;
  }
  res = client.Get("/api/runs/" + run.id() + "/telemetry", {{"Last-Event-ID", "3"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_TRUE(Contains(res->body, "id: 4\n")) << res->body;
  EXPECT_FALSE(Contains(res->body, "id: 3\n")) << res->body;
}

// A channel with the message limits granqd and its clients share.
std::unique_ptr<granq::v1::Simulation::Stub> WideStub(const std::string& address) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(granq::v1::kMaxReplyBytes);
  args.SetMaxSendMessageSize(granq::v1::kMaxRequestBytes);
  return granq::v1::Simulation::NewStub(
      grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
}

// A valid spec of n particles with inline positions (a cubic lattice of spacing 2) and
// velocities, as JSON.
std::string InlineSpecJson(int n, int steps) {
  int side = 1;
  while (side * side * side < n) ++side;
  std::string positions, velocities;
  char number[40];
  for (int i = 0; i < n; ++i) {
    const int x = i % side, y = (i / side) % side, z = i / (side * side);
    std::snprintf(number, sizeof number, "%s%d.5,%d.5,%d.5", i ? "," : "", 2 * x, 2 * y, 2 * z);
    positions += number;
    std::snprintf(number, sizeof number, "%s%.6f,%.6f,%.6f", i ? "," : "", std::sin(0.7 * i),
                  std::cos(1.3 * i), std::sin(2.9 * i + 1));
    velocities += number;
  }
  return R"({"name": "inline", "particles": )" + std::to_string(n) + R"(, "boxLength": )" +
         std::to_string(2 * side) + R"(, "restitution": 0.9, "stop": {"steps": )" +
         std::to_string(steps) +
         R"(}, "output": {"telemetryEvery": 1, "rdfEvery": 0, "checkpointEvery": 0},
    "initial": {"positions": [)" +
         positions + "], \"velocities\": [" + velocities + "]}}";
}

// A large inline initial state is stored once; replies and lists leave it out unless a FULL
// view asks for it; `granq submit` of it succeeds; the run is the engine's, bit for bit.
TEST_F(Hardening, LargeInlineSpecsAreStoredOnceAndComeBackOnlyWhenAskedFor) {
  Daemon d(dir_ / "data", 1);
  const int n = 200000;
  const std::string json = InlineSpecJson(n, 2);
  const fs::path file = dir_ / "inline.json";
  std::ofstream(file) << json;
  int exit_code = 0;
  const auto start = Clock::now();
  const std::string out = Capture(
      std::string(GRANQ_BINARY) + " --server " + d.address() + " submit " + file.string() + " 2>&1",
      &exit_code);
  std::printf("granq submit of %d inline particles (%.1f MB of JSON): %.2f s\n", n,
              json.size() / 1e6, Seconds(start));
  ASSERT_EQ(exit_code, 0) << out;
  const std::smatch match = [&] {
    std::smatch m;
    std::regex_search(out, m, std::regex("submitted run (r[0-9a-f]+)"));
    return m;
  }();
  ASSERT_EQ(match.size(), 2u) << out;
  const std::string id = match[1];
  auto stub = WideStub(d.address());
  grpc::ClientContext basic_ctx;
  granq::v1::GetRunRequest request;
  request.set_run_id(id);
  RunProto basic;
  ASSERT_TRUE(stub->GetRun(&basic_ctx, request, &basic).ok());
  EXPECT_TRUE(basic.inline_initial_omitted());
  EXPECT_EQ(basic.spec().initial().positions_size(), 0);
  EXPECT_EQ(basic.spec().particles(), n);
  EXPECT_LT(basic.ByteSizeLong(), 4096u);
  request.set_view(granq::v1::RUN_VIEW_FULL);
  grpc::ClientContext full_ctx;
  RunProto full;
  ASSERT_TRUE(stub->GetRun(&full_ctx, request, &full).ok());
  EXPECT_FALSE(full.inline_initial_omitted());
  const granq::v1::RunSpec sent = Spec(json);
  ASSERT_EQ(full.spec().initial().positions_size(), 3 * n);
  for (int k = 0; k < 3 * n; ++k) {
    ASSERT_EQ(full.spec().initial().positions(k), sent.initial().positions(k)) << k;
    ASSERT_EQ(full.spec().initial().velocities(k), sent.initial().velocities(k)) << k;
  }
  grpc::ClientContext list_ctx;
  granq::v1::ListRunsResponse listed;
  ASSERT_TRUE(stub->ListRuns(&list_ctx, granq::v1::ListRunsRequest(), &listed).ok());
  ASSERT_EQ(listed.runs_size(), 1);
  EXPECT_TRUE(listed.runs(0).inline_initial_omitted());
  EXPECT_LT(listed.ByteSizeLong(), 4096u);
  const RunProto done = WaitForState(d, id, granq::v1::SUCCEEDED, 300s);
  ASSERT_EQ(done.state(), granq::v1::SUCCEEDED) << done.error();
  grpc::Status status;
  const auto samples = Stream(*stub, id, &status);
  EXPECT_TRUE(status.ok());
  EXPECT_EQ(Rows(samples), EngineRows(full.spec()));
  // The view field is checked.
  request.set_view(static_cast<granq::v1::RunView>(9));
  grpc::ClientContext bad_ctx;
  status = stub->GetRun(&bad_ctx, request, &basic);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(Contains(status.error_message(), "view = 9")) << status.error_message();
}

RunProto SubmitWithId(Daemon& d, const granq::v1::RunSpec& spec, const std::string& request_id,
                      grpc::Status* status) {
  grpc::ClientContext ctx;
  granq::v1::SubmitRunRequest request;
  *request.mutable_spec() = spec;
  request.set_request_id(request_id);
  RunProto run;
  *status = d.stub().SubmitRun(&ctx, request, &run);
  return run;
}

int CountRuns(Daemon& d) {
  grpc::ClientContext ctx;
  granq::v1::ListRunsResponse listed;
  EXPECT_TRUE(d.stub().ListRuns(&ctx, granq::v1::ListRunsRequest(), &listed).ok());
  return listed.runs_size();
}

// A submit retried with its request_id, even across a daemon crash, makes one run; the CLI
// sets one and retries once when granqd does not answer.
TEST_F(Hardening, ASubmitRetriedWithItsRequestIdMakesOneRun) {
  auto d = std::make_unique<Daemon>(dir_ / "data", 1);
  const std::string key = "0f7c2a9e-5b1d-4c3e-9a8f-2d6b4e1c7a90";
  grpc::Status status;
  const RunProto first = SubmitWithId(*d, Spec(kQuick), key, &status);
  ASSERT_TRUE(status.ok()) << status.error_message();
  const RunProto again = SubmitWithId(*d, Spec(kQuick), key, &status);
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(again.id(), first.id());
  EXPECT_EQ(CountRuns(*d), 1);
  auto other = Spec(kQuick);
  other.set_seed(99);
  SubmitWithId(*d, other, key, &status);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(Contains(status.error_message(), "request_id")) << status.error_message();
  EXPECT_TRUE(Contains(status.error_message(), first.id())) << status.error_message();
  SubmitWithId(*d, Spec(kQuick), "not a key!", &status);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_TRUE(Contains(status.error_message(), "request_id:")) << status.error_message();
  // After a crash, the retry still finds the run.
  d->Stop(SIGKILL);
  d = std::make_unique<Daemon>(dir_ / "data", 1);
  EXPECT_EQ(SubmitWithId(*d, Spec(kQuick), key, &status).id(), first.id());
  EXPECT_TRUE(status.ok());
  EXPECT_EQ(CountRuns(*d), 1);

  // The CLI: granqd is down when it submits and comes up a moment later.
  const std::string address = d->address();
  d->Stop(SIGKILL);
  d.reset();
  const fs::path spec_file = dir_ / "quick.json";
  std::ofstream(spec_file) << kQuick;
  int cli_exit = -1;
  std::string cli_out;
  std::thread cli([&] {
    cli_out = Capture(std::string(GRANQ_BINARY) + " --server " + address + " submit " +
                          spec_file.string() + " 2>&1",
                      &cli_exit);
  });
  std::this_thread::sleep_for(1500ms);
  d = std::make_unique<Daemon>(dir_ / "data", 1, "", std::vector<std::string>{}, fs::path(),
                               address);
  cli.join();
  EXPECT_EQ(cli_exit, 0) << cli_out;
  EXPECT_TRUE(Contains(cli_out, "retrying once with the same request id")) << cli_out;
  EXPECT_TRUE(Contains(cli_out, "submitted run")) << cli_out;
  EXPECT_EQ(CountRuns(*d), 2);
}

// granqd add-token: the token it prints (stdout), or with `messages` its stderr too.
std::string AddToken(const fs::path& file, const std::string& user, int* exit_code,
                     bool messages = false) {
  return Capture(std::string(GranqdBinary()) + " add-token " + user + " --tokens " + file.string() +
                     (messages ? " 2>&1" : " 2>/dev/null"),
                 exit_code);
}

std::string FirstLine(const std::string& text) { return text.substr(0, text.find('\n')); }

// A revoked token ends its streams (gRPC with UNAUTHENTICATED, SSE with an error event); bad
// tokens files (duplicate hashes, no tokens) are refused at start and ignored, with a warning,
// on SIGHUP; add-token refuses links and keeps the file owner-only.
TEST_F(Hardening, RevokedTokensEndTheirStreamsAndBadTokensFilesAreRefused) {
  const fs::path tokens = dir_ / "tokens";
  int code = 0;
  const std::string alice = FirstLine(AddToken(tokens, "alice", &code));
  ASSERT_EQ(code, 0);
  const std::string bob = FirstLine(AddToken(tokens, "bob", &code));
  ASSERT_EQ(code, 0);
  const std::string lines = ReadText(tokens);
  const std::string alice_line = FirstLine(lines);
  const std::string bob_line = FirstLine(lines.substr(lines.find('\n') + 1));
  const int http = FreePort();
  Daemon d(dir_ / "data", 2, tokens.string(), {"--http", std::to_string(http)});
  auto submit_as = [&](const std::string& token, int seed) {
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", "Bearer " + token);
    granq::v1::SubmitRunRequest request;
    *request.mutable_spec() = Spec(LongSpec(seed));
    RunProto run;
    EXPECT_TRUE(d.stub().SubmitRun(&ctx, request, &run).ok());
    return run.id();
  };
  const std::string alice_run = submit_as(alice, 11), bob_run = submit_as(bob, 12);
  grpc::Status alice_status, bob_status;
  std::atomic<bool> alice_done{false}, bob_done{false};
  grpc::ClientContext bob_ctx;
  std::thread alice_stream([&] {
    Stream(d.stub(), alice_run, &alice_status, alice);
    alice_done = true;
  });
  std::thread bob_stream([&] {
    bob_ctx.AddMetadata("authorization", "Bearer " + bob);
    granq::v1::StreamTelemetryRequest request;
    request.set_run_id(bob_run);
    auto reader = d.stub().StreamTelemetry(&bob_ctx, request);
    granq::v1::TelemetrySample sample;
    while (reader->Read(&sample)) {
    }
    bob_status = reader->Finish();
    bob_done = true;
  });
  SseFollower feed(http, alice_run, alice);
  std::this_thread::sleep_for(1s);
  EXPECT_FALSE(alice_done.load()) << alice_status.error_message();
  EXPECT_GT(feed.ids().size(), 0u);

  std::ofstream(tokens, std::ios::trunc) << bob_line << "\n";
  const auto revoked = Clock::now();
  d.Signal(SIGHUP);
  while (!alice_done && Seconds(revoked) < 5) std::this_thread::sleep_for(10ms);
  std::printf("alice's stream ended %.0f ms after SIGHUP\n", 1e3 * Seconds(revoked));
  EXPECT_TRUE(alice_done.load());
  alice_stream.join();
  EXPECT_EQ(alice_status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_TRUE(Contains(alice_status.error_message(), "revoked")) << alice_status.error_message();
  EXPECT_TRUE(feed.WaitForEnd(5s));
  EXPECT_TRUE(Contains(feed.error_data(), "UNAUTHENTICATED")) << feed.error_data();
  EXPECT_FALSE(bob_done.load()) << "bob's stream ended with " << bob_status.error_message();

  auto get_as = [&](const std::string& token, const std::string& id) {
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", "Bearer " + token);
    granq::v1::GetRunRequest request;
    request.set_run_id(id);
    RunProto run;
    return d.stub().GetRun(&ctx, request, &run).error_code();
  };
  EXPECT_EQ(get_as(alice, alice_run), grpc::StatusCode::UNAUTHENTICATED);
  // An emptied file, and a hash listed twice: refused, the loaded tokens kept, a warning.
  for (const std::string& content :
       {std::string(),
        bob_line + "\n" + "carol user " + bob_line.substr(bob_line.rfind(' ') + 1) + "\n"}) {
    std::ofstream(tokens, std::ios::trunc) << content;
    d.Signal(SIGHUP);
    std::this_thread::sleep_for(300ms);
    EXPECT_EQ(get_as(bob, bob_run), grpc::StatusCode::OK);
  }
  const std::string log = ReadText(dir_ / "granqd.log");
  EXPECT_TRUE(Contains(log, "tokens NOT reloaded, keeping the 1 loaded before")) << log;
  EXPECT_TRUE(Contains(log, "lists no tokens")) << log;
  EXPECT_TRUE(Contains(log, ":2: the same token hash as line 1 (bob user there, carol user here)"))
      << log;
  EXPECT_FALSE(bob_done.load());
  // no-tokens on purpose: everyone is out.
  std::ofstream(tokens, std::ios::trunc) << "# maintenance\nno-tokens\n";
  d.Signal(SIGHUP);
  for (const auto until = Clock::now() + 5s; !bob_done && Clock::now() < until;) {
    std::this_thread::sleep_for(10ms);
  }
  if (!bob_done) bob_ctx.TryCancel();
  bob_stream.join();
  EXPECT_EQ(bob_status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(get_as(bob, bob_run), grpc::StatusCode::UNAUTHENTICATED);

  // At start the same files are refused, naming the lines.
  std::string output;
  std::ofstream(tokens, std::ios::trunc)
      << alice_line << "\nalice2 admin " << alice_line.substr(alice_line.rfind(' ') + 1) << "\n";
  EXPECT_EQ(RunGranqdToExit({"--data-dir", (dir_ / "data2").string(), "--tokens", tokens.string(),
                             "--listen", "127.0.0.1:" + std::to_string(FreePort())},
                            &output),
            1);
  EXPECT_TRUE(Contains(output, tokens.string() + ":2: the same token hash as line 1")) << output;
  std::ofstream(tokens, std::ios::trunc) << "";
  EXPECT_EQ(RunGranqdToExit({"--data-dir", (dir_ / "data2").string(), "--tokens", tokens.string(),
                             "--listen", "127.0.0.1:" + std::to_string(FreePort())},
                            &output),
            1);
  EXPECT_TRUE(Contains(output, "lists no tokens")) << output;

  // add-token: never through a link; an existing file ends up owner-only.
  const fs::path target = dir_ / "elsewhere";
  std::ofstream(target) << "untouched\n";
  fs::create_symlink(target, dir_ / "link");
  const std::string refused = AddToken(dir_ / "link", "eve", &code, true);
  EXPECT_NE(code, 0);
  EXPECT_TRUE(Contains(refused, "symbolic link")) << refused;
  EXPECT_EQ(ReadText(target), "untouched\n");
  const fs::path open_file = dir_ / "open-tokens";
  std::ofstream(open_file) << "";
  fs::permissions(open_file, fs::perms(0644));
  AddToken(open_file, "dave", &code);
  EXPECT_EQ(code, 0);
  struct stat info {};
  ASSERT_EQ(::stat(open_file.c_str(), &info), 0);
  EXPECT_EQ(info.st_mode & 0777, 0600u);
  // add-token keeps the file readable: a no-tokens line goes, a last line without its newline
  // gets one, and no user may be called no-tokens.
  std::ofstream(open_file, std::ios::trunc) << "# nobody for now\nno-tokens\n";
  const std::string frank = FirstLine(AddToken(open_file, "frank", &code));
  EXPECT_EQ(code, 0);
  std::ofstream(open_file, std::ios::app) << "# no newline at the end";
  AddToken(open_file, "grace", &code);
  EXPECT_EQ(code, 0);
  EXPECT_FALSE(Contains(ReadText(open_file), "no-tokens")) << ReadText(open_file);
  EXPECT_NE(AddToken(open_file, "no-tokens", &code, true).find("no-tokens"), std::string::npos);
  EXPECT_NE(code, 0);
  Daemon check(dir_ / "data3", 1, open_file.string());
  grpc::ClientContext ctx;
  ctx.AddMetadata("authorization", "Bearer " + frank);
  granq::v1::ListRunsResponse listed;
  EXPECT_TRUE(check.stub().ListRuns(&ctx, granq::v1::ListRunsRequest(), &listed).ok());
}

// Files under runs/ that the store does not name (a checkpoint written just before a crash,
// a temporary of an interrupted write, the directory of a submit that never committed, a
// planted link) are removed at start and logged; recorded files stay and verify.
TEST_F(Hardening, AStartRemovesAndLogsFilesTheStoreDoesNotName) {
  auto d = std::make_unique<Daemon>(dir_ / "data", 1);
  const RunProto run = Submit(*d, Spec(kQuick));
  ASSERT_EQ(WaitForState(*d, run.id(), granq::v1::SUCCEEDED).state(), granq::v1::SUCCEEDED);
  EXPECT_EQ(d->Stop(SIGTERM), 0);
  const fs::path runs = dir_ / "data" / "runs";
  std::ofstream(runs / run.id() / "checkpoint-000000099999.bin") << "orphan";
  std::ofstream(runs / run.id() / "snapshots" / "000001.xyz.tmp") << "partial";
  fs::create_directories(runs / "r0123456789ab");
  std::ofstream(runs / "r0123456789ab" / "initial.xyz") << "never committed";
  const fs::path outside = dir_ / "precious";
  std::ofstream(outside) << "keep me";
  fs::create_symlink(outside, runs / run.id() / "planted");
  std::vector<fs::path> recorded;
  for (const auto& entry : fs::recursive_directory_iterator(runs)) {
    const auto name = entry.path().filename().string();
    if (fs::is_regular_file(entry.symlink_status()) && name.find("orphan") == std::string::npos &&
        entry.path().extension() != ".tmp" && name != "checkpoint-000000099999.bin" &&
        entry.path().parent_path().filename() != "r0123456789ab") {
      recorded.push_back(entry.path());
    }
  }
  ASSERT_GE(recorded.size(), 4u);  // 3 snapshots and a checkpoint
  d = std::make_unique<Daemon>(dir_ / "data", 1);
  EXPECT_FALSE(fs::exists(runs / run.id() / "checkpoint-000000099999.bin"));
  EXPECT_FALSE(fs::exists(runs / run.id() / "snapshots" / "000001.xyz.tmp"));
  EXPECT_FALSE(fs::exists(runs / "r0123456789ab"));
  EXPECT_FALSE(fs::exists(fs::symlink_status(runs / run.id() / "planted")));
  EXPECT_EQ(ReadText(outside), "keep me");
  for (const auto& path : recorded) EXPECT_TRUE(fs::exists(path)) << path;
  const std::string log = ReadText(dir_ / "granqd.log");
  EXPECT_TRUE(Contains(log, "removed 4 file(s) under runs/")) << log;
  EXPECT_TRUE(Contains(log, "checkpoint-000000099999.bin")) << log;
  EXPECT_TRUE(Contains(log, "r0123456789ab/initial.xyz")) << log;
  grpc::ClientContext ctx;
  granq::v1::GetSnapshotRequest request;
  request.set_run_id(run.id());
  request.set_index(-1);
  auto reader = d->stub().GetSnapshot(&ctx, request);
  granq::v1::SnapshotChunk chunk;
  while (reader->Read(&chunk)) {
  }
  EXPECT_TRUE(reader->Finish().ok());
}

// SSE followers across many kill -9 restarts (two workers, so that recovery runs two runs at
// once): each feed ends once, with its run's final state and every sample exactly once.
TEST_F(Hardening, EventStreamsFollowedAcrossManyRestartsEndWithTheFinalState) {
  const int http = FreePort();
  auto d = std::make_unique<Daemon>(dir_ / "data", 2, "",
                                    std::vector<std::string>{"--http", std::to_string(http)});
  std::vector<granq::v1::RunSpec> specs;
  std::vector<std::string> ids;
  std::vector<std::unique_ptr<SseFollower>> feeds;
  for (int k = 0; k < 3; ++k) {
    specs.push_back(Spec(R"({"particles": 400, "packingFraction": 0.1, "charge": 0.3,
      "restitution": 0.95, "seed": )" +
                         std::to_string(20 + k) +
                         R"(, "stop": {"steps": 30000}, "output": {"telemetryEvery": 100,
      "checkpointEvery": 500, "rdfEvery": 0}})"));
    ids.push_back(Submit(*d, specs.back()).id());
    feeds.push_back(std::make_unique<SseFollower>(http, ids.back()));
  }
  std::mt19937 rng(7);
  int restarts = 0;
  for (; restarts < 15; ++restarts) {
    std::this_thread::sleep_for(std::chrono::milliseconds(300 + rng() % 700));
    bool all_done = true;
    for (const auto& id : ids) all_done &= Get(*d, id).state() == granq::v1::SUCCEEDED;
    if (all_done) break;
    d->Stop(SIGKILL);
    d->Start(2);
  }
  for (size_t k = 0; k < ids.size(); ++k) {
    const RunProto done = WaitForState(*d, ids[k], granq::v1::SUCCEEDED, 240s);
    ASSERT_EQ(done.state(), granq::v1::SUCCEEDED) << done.DebugString();
    ASSERT_TRUE(feeds[k]->WaitForEnd(60s)) << "feed " << k << " never ended";
    EXPECT_EQ(feeds[k]->end_data(), "{\"state\": \"SUCCEEDED\", \"samples\": 301}") << k;
    const auto seen = feeds[k]->ids();
    ASSERT_EQ(seen.size(), 301u) << k;
    for (size_t s = 0; s < seen.size(); ++s) ASSERT_EQ(seen[s], static_cast<int64_t>(s)) << k;
    grpc::Status status;
    EXPECT_EQ(Rows(Stream(d->stub(), ids[k], &status)), EngineRows(specs[k])) << k;
  }
  std::printf("%d kill -9 restarts; feeds reconnected %d, %d, %d times\n", restarts,
              feeds[0]->connections(), feeds[1]->connections(), feeds[2]->connections());
  EXPECT_GE(restarts, 5);
}

// The operator log: one line per lifecycle event, with time and level; --log-level filters.
TEST_F(Hardening, TheOperatorLogHasALinePerLifecycleEvent) {
  auto d = std::make_unique<Daemon>(dir_ / "data", 1);
  const RunProto quick = Submit(*d, Spec(kQuick));
  ASSERT_EQ(WaitForState(*d, quick.id(), granq::v1::SUCCEEDED).state(), granq::v1::SUCCEEDED);
  const RunProto cancelled = Submit(*d, Spec(LongSpec(31)));
  ASSERT_EQ(WaitForState(*d, cancelled.id(), granq::v1::RUNNING).state(), granq::v1::RUNNING);
  {
    grpc::ClientContext ctx;
    granq::v1::CancelRunRequest request;
    request.set_run_id(cancelled.id());
    RunProto reply;
    ASSERT_TRUE(d->stub().CancelRun(&ctx, request, &reply).ok());
  }
  ASSERT_EQ(WaitForState(*d, cancelled.id(), granq::v1::CANCELLED).state(), granq::v1::CANCELLED);
  auto resumed_spec = Spec(LongSpec(32));
  resumed_spec.mutable_output()->set_checkpoint_every(200);
  const RunProto resumed = Submit(*d, resumed_spec);
  ASSERT_EQ(WaitForState(*d, resumed.id(), granq::v1::RUNNING).state(), granq::v1::RUNNING);
  std::this_thread::sleep_for(800ms);
  d->Stop(SIGKILL);
  d->Start(1);
  ASSERT_EQ(WaitForState(*d, resumed.id(), granq::v1::RUNNING).state(), granq::v1::RUNNING);
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(d->Stop(SIGTERM), 0);
  const std::string log = ReadText(dir_ / "granqd.log");
  const std::regex line_form(
      R"(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z (DEBUG|INFO |WARN |ERROR) .+)");
  size_t start = 0;
  int lines = 0;
  while (start < log.size()) {
    const size_t end = log.find('\n', start);
    const std::string line = log.substr(start, end - start);
    start = end == std::string::npos ? log.size() : end + 1;
    if (line.empty()) continue;
    ++lines;
    EXPECT_TRUE(std::regex_match(line, line_form)) << line;
  }
  EXPECT_GT(lines, 10);
  for (const std::string& event : std::vector<std::string>{
           "run " + quick.id() + " submitted by local: \"quick\", N = 200, MINIMUM_IMAGE",
           "run " + quick.id() + " (owner local) started: N = 200",
           "run " + quick.id() + " checkpointed at step 100",
           "run " + quick.id() + " finished SUCCEEDED at step 400",
           "run " + cancelled.id() + ": cancel requested by local (with the local executor)",
           "(cancelled by local)",
           "run " + resumed.id() +
               " (owner local) was running when granqd stopped: queued to resume",
           "run " + resumed.id() + " (owner local) resumed from its checkpoint at step",
           "run " + resumed.id() + " stopped at step", "for the shutdown",
           "SIGTERM: shutting down"}) {
    EXPECT_TRUE(Contains(log, event)) << "missing: " << event << "\n" << log;
  }
  // At --log-level warning, a run's lifecycle logs nothing (a second worker: the resumed run
  // takes the first).
  const size_t before = ReadText(dir_ / "granqd.log").size();
  d = std::make_unique<Daemon>(dir_ / "data", 2, "",
                               std::vector<std::string>{"--log-level", "warning"});
  const RunProto quiet = Submit(*d, Spec(kQuick));
  ASSERT_EQ(WaitForState(*d, quiet.id(), granq::v1::SUCCEEDED).state(), granq::v1::SUCCEEDED);
  const std::string after = ReadText(dir_ / "granqd.log").substr(before);
  EXPECT_FALSE(Contains(after, " INFO ")) << after;
  std::string output;
  EXPECT_EQ(RunGranqdToExit({"--log-level", "chatty"}, &output), 2);
  EXPECT_TRUE(Contains(output, "--log-level = chatty: must be debug, info, warning or error"))
      << output;
}

}  // namespace
