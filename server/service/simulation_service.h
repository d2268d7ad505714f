// granq.v1.Simulation over gRPC (synchronous API): parses requests, calls the transport-free
// JobManager, maps its Status once (ToGrpcStatus) and fills replies. No exception leaves a
// handler. The caller's identity comes from the server, never from a request field.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <functional>
#include <string>

#include "granq/v1/simulation_service.grpc.pb.h"
#include "service/auth.h"
#include "service/job_manager.h"
#include "service/metrics.h"

namespace granq::server {

grpc::Status ToGrpcStatus(const Status& status);

class SimulationService final : public granq::v1::Simulation::Service {
 public:
  // metrics may be null (no /metrics).
  SimulationService(JobManager& manager, const Authenticator& authenticator,
                    Metrics* metrics = nullptr);

  grpc::Status SubmitRun(grpc::ServerContext* context, const granq::v1::SubmitRunRequest* request,
                         granq::v1::Run* reply) override;
  grpc::Status GetRun(grpc::ServerContext* context, const granq::v1::GetRunRequest* request,
                      granq::v1::Run* reply) override;
  grpc::Status ListRuns(grpc::ServerContext* context, const granq::v1::ListRunsRequest* request,
                        granq::v1::ListRunsResponse* reply) override;
  grpc::Status CancelRun(grpc::ServerContext* context, const granq::v1::CancelRunRequest* request,
                         granq::v1::Run* reply) override;
  grpc::Status StreamTelemetry(grpc::ServerContext* context,
                               const granq::v1::StreamTelemetryRequest* request,
                               grpc::ServerWriter<granq::v1::TelemetrySample>* writer) override;
  grpc::Status GetRdf(grpc::ServerContext* context, const granq::v1::GetRdfRequest* request,
                      granq::v1::RadialDistribution* reply) override;
  grpc::Status ListSnapshots(grpc::ServerContext* context,
                             const granq::v1::ListSnapshotsRequest* request,
                             granq::v1::ListSnapshotsResponse* reply) override;
  grpc::Status GetSnapshot(grpc::ServerContext* context,
                           const granq::v1::GetSnapshotRequest* request,
                           grpc::ServerWriter<granq::v1::SnapshotChunk>* writer) override;

  // Particles per snapshot chunk: 9 doubles each, well under 1 MiB per message.
  static constexpr int kParticlesPerChunk = 12000;
  // Snapshot fetches served at once (each holds a whole snapshot in memory: 125 MB at 10^6).
  static constexpr int kMaxConcurrentSnapshots = 2;

 private:
  std::atomic<int> snapshots_in_flight_{0};
  // The authenticated caller, and if `run_id` is given, the run, when the caller may access it.
  Result<Caller> Authenticate(grpc::ServerContext* context) const;
  Status Authorize(const Caller& caller, const std::string& run_id) const;

  JobManager& manager_;
  const Authenticator& authenticator_;
  Metrics* metrics_;
};

}  // namespace granq::server
