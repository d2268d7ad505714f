// What a large inline initial state costs the service, against a generated one, on a running
// granqd (not in CTest; speed is measured, never asserted):
//   inline_spec_load HOST:PORT [particles=1000000] [samples=40]
// Submits the same gas twice, once with inline positions and velocities (a cubic lattice, the
// spec a few tens of MB) and once generated, each a neutral run of `samples` telemetry samples
// (one per step), and prints the request's size, the submit's latency, the latency and size of
// GetRun in the BASIC and FULL views, and the wall time per streamed sample of both runs
// (mean and median; the runs go one after the other on one worker, so each has the node to
// itself).
#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "granq/v1/simulation_service.grpc.pb.h"
#include "granq/v1/wire_limits.h"

namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

double Median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  return values[values.size() / 2];
}

granq::v1::RunSpec Gas(int64_t n, int samples, int side) {
  granq::v1::RunSpec spec;
  spec.set_particles(n);
  spec.set_box_length(2.0 * side);  // lattice spacing 2 diameters: packing fraction <= 0.065
  spec.set_restitution(0.9);
  spec.set_seed(1);
  spec.mutable_stop()->set_steps(samples - 1);
  spec.mutable_output()->set_telemetry_every(1);
  spec.mutable_output()->set_rdf_every(0);
  spec.mutable_output()->set_checkpoint_every(0);
  return spec;
}

// Submits `spec`, then streams its run to the end: the wall time between consecutive samples
// (the first interval, which holds the setup, left out).
std::vector<double> RunAndStream(granq::v1::Simulation::Stub& stub, const granq::v1::RunSpec& spec,
                                 const char* label, std::string* run_id) {
  granq::v1::SubmitRunRequest request;
  *request.mutable_spec() = spec;
  granq::v1::Run run;
  grpc::ClientContext ctx;
  const auto start = Clock::now();
  const grpc::Status status = stub.SubmitRun(&ctx, request, &run);
  const double submit = Since(start);
  if (!status.ok()) {
    std::fprintf(stderr, "%s: SubmitRun failed: %s\n", label, status.error_message().c_str());
    std::exit(1);
  }
  std::printf("%-9s request %7.2f MB, SubmitRun %7.3f s, reply %6zu bytes\n", label,
              static_cast<double>(request.ByteSizeLong()) / 1e6, submit, run.ByteSizeLong());
  *run_id = run.id();
  grpc::ClientContext stream_ctx;
  granq::v1::StreamTelemetryRequest follow;
  follow.set_run_id(run.id());
  auto reader = stub.StreamTelemetry(&stream_ctx, follow);
  granq::v1::TelemetrySample sample;
  std::vector<double> intervals;
  Clock::time_point last{};
  while (reader->Read(&sample)) {
    const auto now = Clock::now();
    if (sample.seq() >= 2) intervals.push_back(std::chrono::duration<double>(now - last).count());
    last = now;
  }
  if (auto s = reader->Finish(); !s.ok()) {
    std::fprintf(stderr, "%s: stream failed: %s\n", label, s.error_message().c_str());
    std::exit(1);
  }
  return intervals;
}

void TimeGetRun(granq::v1::Simulation::Stub& stub, const std::string& id, granq::v1::RunView view,
                const char* label) {
  std::vector<double> times;
  size_t bytes = 0;
  for (int k = 0; k < 5; ++k) {
    grpc::ClientContext ctx;
    granq::v1::GetRunRequest request;
    request.set_run_id(id);
    request.set_view(view);
    granq::v1::Run run;
    const auto start = Clock::now();
    if (!stub.GetRun(&ctx, request, &run).ok()) std::exit(1);
    times.push_back(Since(start));
    bytes = run.ByteSizeLong();
  }
  std::printf("  GetRun %-5s median %8.3f ms, %10zu bytes\n", label, 1e3 * Median(times), bytes);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: inline_spec_load HOST:PORT [particles] [samples]\n");
    return 2;
  }
  const int64_t n = argc > 2 ? std::atoll(argv[2]) : 1000000;
  const int samples = argc > 3 ? std::atoi(argv[3]) : 40;
  int side = 1;
  while (static_cast<int64_t>(side) * side * side < n) ++side;
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(granq::v1::kMaxReplyBytes);
  args.SetMaxSendMessageSize(granq::v1::kMaxRequestBytes);
  auto stub = granq::v1::Simulation::NewStub(
      grpc::CreateCustomChannel(argv[1], grpc::InsecureChannelCredentials(), args));

  granq::v1::RunSpec generated = Gas(n, samples, side);
  generated.set_name("generated");
  granq::v1::RunSpec inline_spec = Gas(n, samples, side);
  inline_spec.set_name("inline");
  std::mt19937_64 rng(3);
  std::normal_distribution<double> maxwell(0.0, 1.0);
  auto* initial = inline_spec.mutable_initial();
  for (int64_t i = 0; i < n; ++i) {
    const int64_t x = i % side, y = (i / side) % side, z = i / (int64_t{side} * side);
    for (const int64_t c : {x, y, z}) initial->add_positions(2.0 * c + 0.5);
    for (int k = 0; k < 3; ++k) initial->add_velocities(maxwell(rng));
  }

  std::printf("N = %lld particles, %d samples each\n", static_cast<long long>(n), samples);
  std::string generated_id, inline_id;
  const auto generated_intervals = RunAndStream(*stub, generated, "generated", &generated_id);
  const auto inline_intervals = RunAndStream(*stub, inline_spec, "inline", &inline_id);
  TimeGetRun(*stub, generated_id, granq::v1::RUN_VIEW_BASIC, "BASIC");
  TimeGetRun(*stub, inline_id, granq::v1::RUN_VIEW_BASIC, "BASIC");
  TimeGetRun(*stub, inline_id, granq::v1::RUN_VIEW_FULL, "FULL");
  // The mean is the stream's whole span per sample, which batching cannot hide; the median
  // shows how evenly the samples came.
  const auto mean = [](const std::vector<double>& v) {
    double sum = 0.0;
    for (double x : v) sum += x;
    return v.empty() ? 0.0 : sum / static_cast<double>(v.size());
  };
  const double g = mean(generated_intervals), i = mean(inline_intervals);
  std::printf(
      "wall time per sample, mean (median): generated %.3f ms (%.3f), inline %.3f ms "
      "(%.3f); inline / generated %.3f\n",
      1e3 * g, 1e3 * Median(generated_intervals), 1e3 * i, 1e3 * Median(inline_intervals),
      g > 0 ? i / g : 0.0);
  return 0;
}
