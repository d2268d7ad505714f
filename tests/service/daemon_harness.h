// A real granqd process on a free loopback port for the service tests, with gRPC helpers.
#pragma once

#include <arpa/inet.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "granq/v1/simulation_service.grpc.pb.h"
#include "spec/spec_json.h"

namespace granq_test {

namespace fs = std::filesystem;
using RunProto = granq::v1::Run;

inline int FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  ::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr);
  socklen_t len = sizeof addr;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  ::close(fd);
  return ntohs(addr.sin_port);
}

class Daemon {
 public:
  explicit Daemon(fs::path data_dir, int workers = 2, std::string tokens = "",
                  std::vector<std::string> extra = {})
      : data_dir_(std::move(data_dir)), tokens_(std::move(tokens)), extra_(std::move(extra)) {
    address_ = "127.0.0.1:" + std::to_string(FreePort());
    Start(workers);
  }
  ~Daemon() { Stop(SIGKILL); }

  void Start(int workers) {
    pid_ = ::fork();
    if (pid_ == 0) {
      const std::string log = (data_dir_.parent_path() / "granqd.log").string();
      if (!std::freopen(log.c_str(), "a", stderr)) ::_exit(127);
      const std::string w = std::to_string(workers);
      std::vector<std::string> args = {GRANQD_BINARY,      "--listen",  address_, "--data-dir",
                                       data_dir_.string(), "--workers", w};
      if (!tokens_.empty()) args.insert(args.end(), {"--tokens", tokens_});
      args.insert(args.end(), extra_.begin(), extra_.end());
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execv(GRANQD_BINARY, argv.data());
      ::_exit(127);
    }
    channel_ = grpc::CreateChannel(address_, grpc::InsecureChannelCredentials());
    ASSERT_TRUE(
        channel_->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(20)))
        << "granqd did not come up on " << address_;
    stub_ = granq::v1::Simulation::NewStub(channel_);
  }

  // Sends `signal` and waits; returns the exit status (or 128 + signal).
  int Stop(int signal) {
    if (pid_ <= 0) return -1;
    ::kill(pid_, signal);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }

  granq::v1::Simulation::Stub& stub() { return *stub_; }
  void Signal(int signal) { ::kill(pid_, signal); }
  std::shared_ptr<grpc::Channel> channel() { return channel_; }
  const std::string& address() const { return address_; }

 private:
  fs::path data_dir_;
  std::string tokens_;
  std::vector<std::string> extra_;
  std::string address_;
  pid_t pid_ = -1;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<granq::v1::Simulation::Stub> stub_;
};

inline granq::v1::RunSpec Spec(const std::string& json) {
  granq::v1::RunSpec spec;
  std::string error;
  EXPECT_TRUE(granq::spec::ParseRunSpecJson(json, &spec, &error)) << error;
  return spec;
}

inline RunProto Submit(Daemon& d, const granq::v1::RunSpec& spec, grpc::Status* status = nullptr) {
  grpc::ClientContext ctx;
  granq::v1::SubmitRunRequest request;
  *request.mutable_spec() = spec;
  RunProto run;
  const auto s = d.stub().SubmitRun(&ctx, request, &run);
  if (status != nullptr)
    *status = s;
  else
    EXPECT_TRUE(s.ok()) << s.error_message();
  return run;
}

inline RunProto Get(Daemon& d, const std::string& id, grpc::Status* status = nullptr) {
  grpc::ClientContext ctx;
  granq::v1::GetRunRequest request;
  request.set_run_id(id);
  RunProto run;
  const auto s = d.stub().GetRun(&ctx, request, &run);
  if (status != nullptr) *status = s;
  return run;
}

// Reads the stream from `from_seq`; stops after `max` samples if max >= 0.
class Service : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("granq_service_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }
  fs::path dir_;
};

inline std::string Capture(const std::string& command, int* status) {
  std::string out;
  FILE* pipe = ::popen(command.c_str(), "r");
  char buffer[256];
  while (pipe != nullptr && std::fgets(buffer, sizeof buffer, pipe) != nullptr) out += buffer;
  const int rc = pipe == nullptr ? -1 : ::pclose(pipe);
  *status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  while (!out.empty() && out.back() == '\n') out.pop_back();
  return out;
}

}  // namespace granq_test
