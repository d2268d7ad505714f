#include "service/simulation_service.h"

#include <chrono>
#include <exception>

#include "granq/error.h"
#include "granq/observe/snapshot.h"

namespace granq::server {
namespace {

Status CheckRunId(const std::string& run_id) {
  if (run_id.empty()) return {StatusCode::kInvalidArgument, "run_id: must not be empty"};
  if (run_id.size() > 64) {
    return {StatusCode::kInvalidArgument, "run_id: at most 64 characters"};
  }
  return Status::Ok();
}

const char* CodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return "OK";
    case grpc::StatusCode::CANCELLED:
      return "CANCELLED";
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::StatusCode::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::StatusCode::INTERNAL:
      return "INTERNAL";
    default:
      return "UNKNOWN";
  }
}

// Runs a handler body, turning any escaping exception into INTERNAL, and records the call's
// method, status code and latency.
template <typename F>
grpc::Status Guard(Metrics* metrics, const char* method, F&& body) {
  const auto start = std::chrono::steady_clock::now();
  grpc::Status status;
  try {
    status = body();
  } catch (const std::exception& e) {
    status = grpc::Status(grpc::StatusCode::INTERNAL, e.what());
  } catch (...) {
    status = grpc::Status(grpc::StatusCode::INTERNAL, "unknown error");
  }
  if (metrics != nullptr) {
    metrics->ObserveRpc(
        method, CodeName(status.error_code()),
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  }
  return status;
}

}  // namespace

grpc::Status ToGrpcStatus(const Status& status) {
  switch (status.code) {
    case StatusCode::kOk:
      return grpc::Status::OK;
    case StatusCode::kInvalidArgument:
      return {grpc::StatusCode::INVALID_ARGUMENT, status.message};
    case StatusCode::kNotFound:
      return {grpc::StatusCode::NOT_FOUND, status.message};
    case StatusCode::kFailedPrecondition:
      return {grpc::StatusCode::FAILED_PRECONDITION, status.message};
    case StatusCode::kUnauthenticated:
      return {grpc::StatusCode::UNAUTHENTICATED, status.message};
    case StatusCode::kPermissionDenied:
      return {grpc::StatusCode::PERMISSION_DENIED, status.message};
    case StatusCode::kResourceExhausted:
      return {grpc::StatusCode::RESOURCE_EXHAUSTED, status.message};
    case StatusCode::kUnavailable:
      return {grpc::StatusCode::UNAVAILABLE, status.message};
    case StatusCode::kInternal:
      break;
  }
  return {grpc::StatusCode::INTERNAL, status.message};
}

SimulationService::SimulationService(JobManager& manager, const Authenticator& authenticator,
                                     Metrics* metrics)
    : manager_(manager), authenticator_(authenticator), metrics_(metrics) {}

Result<Caller> SimulationService::Authenticate(grpc::ServerContext* context) const {
  const auto& metadata = context->client_metadata();
  const auto it = metadata.find("authorization");
  const std::string value =
      it == metadata.end() ? "" : std::string(it->second.data(), it->second.size());
  return authenticator_.Authenticate(value);
}

Status SimulationService::Authorize(const Caller& caller, const std::string& run_id) const {
  if (Status s = CheckRunId(run_id); !s.ok()) return s;
  auto run = manager_.Get(run_id);
  if (!run.ok()) return run.status;
  if (!MayAccess(caller, run.value.owner())) {
    return {StatusCode::kPermissionDenied, "run " + run_id + " belongs to another user"};
  }
  return Status::Ok();
}

grpc::Status SimulationService::SubmitRun(grpc::ServerContext* context,
                                          const granq::v1::SubmitRunRequest* request,
                                          granq::v1::Run* reply) {
  return Guard(metrics_, "SubmitRun", [&] {
    auto caller = Authenticate(context);
    if (!caller.ok()) return ToGrpcStatus(caller.status);
    if (!request->has_spec()) return ToGrpcStatus({StatusCode::kInvalidArgument, "spec: missing"});
    const Caller who = caller.value;
    auto result = manager_.Submit(request->spec(), who.user, [&who](const std::string& owner) {
      return MayAccess(who, owner);
    });
    if (result.ok()) *reply = std::move(result.value);
    return ToGrpcStatus(result.status);
  });
}

grpc::Status SimulationService::GetRun(grpc::ServerContext* context,
                                       const granq::v1::GetRunRequest* request,
                                       granq::v1::Run* reply) {
  return Guard(metrics_, "GetRun", [&] {
    auto caller = Authenticate(context);
    if (!caller.ok()) return ToGrpcStatus(caller.status);
    if (Status s = Authorize(caller.value, request->run_id()); !s.ok()) return ToGrpcStatus(s);
    auto result = manager_.Get(request->run_id());
    if (result.ok()) *reply = std::move(result.value);
    return ToGrpcStatus(result.status);
  });
}

grpc::Status SimulationService::ListRuns(grpc::ServerContext* context,
                                         const granq::v1::ListRunsRequest* request,
                                         granq::v1::ListRunsResponse* reply) {
  return Guard(metrics_, "ListRuns", [&] {
    auto caller = Authenticate(context);
    if (!caller.ok()) return ToGrpcStatus(caller.status);
    // Users see their own runs; admins everyone's, or one owner's with the filter.
    std::optional<std::string> owner = caller.value.user;
    if (caller.value.admin) {
      owner =
          request->owner().empty() ? std::nullopt : std::optional<std::string>(request->owner());
    } else if (!request->owner().empty() && request->owner() != caller.value.user) {
      return ToGrpcStatus(
          {StatusCode::kPermissionDenied, "owner: only admins list other users' runs"});
    }
    auto result = manager_.List(*request, owner);
    if (result.ok()) *reply = std::move(result.value);
    return ToGrpcStatus(result.status);
  });
}

grpc::Status SimulationService::CancelRun(grpc::ServerContext* context,
                                          const granq::v1::CancelRunRequest* request,
                                          granq::v1::Run* reply) {
  return Guard(metrics_, "CancelRun", [&] {
    auto caller = Authenticate(context);
    if (!caller.ok()) return ToGrpcStatus(caller.status);
    if (Status s = Authorize(caller.value, request->run_id()); !s.ok()) return ToGrpcStatus(s);
    auto result = manager_.Cancel(request->run_id());
    if (result.ok()) *reply = std::move(result.value);
    return ToGrpcStatus(result.status);
  });
}

grpc::Status SimulationService::StreamTelemetry(
    grpc::ServerContext* context, const granq::v1::StreamTelemetryRequest* request,
    grpc::ServerWriter<granq::v1::TelemetrySample>* writer) {
  return Guard(metrics_, "StreamTelemetry", [&] {
    auto caller = Authenticate(context);
    if (!caller.ok()) return ToGrpcStatus(caller.status);
    if (Status s = Authorize(caller.value, request->run_id()); !s.ok()) return ToGrpcStatus(s);
    manager_.hub().AddSubscriber(1);
    struct Leave {
      TelemetryHub& hub;
      ~Leave() { hub.AddSubscriber(-1); }
    } leave{manager_.hub()};
    int64_t next = request->from_seq();
    while (!context->IsCancelled()) {
      bool finished = false;
      auto batch = manager_.ReadTelemetry(request->run_id(), next, 256,
                                          std::chrono::milliseconds(200), &finished);
      if (!batch.ok()) return ToGrpcStatus(batch.status);
      for (const auto& sample : batch.value) {
        if (sample.seq() != next) continue;  // never a duplicate, never out of order
        if (!writer->Write(sample)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
        ++next;
      }
      if (finished) return grpc::Status::OK;
    }
    return grpc::Status(grpc::StatusCode::CANCELLED, "cancelled by the client");
  });
}

grpc::Status SimulationService::GetRdf(grpc::ServerContext* context,
                                       const granq::v1::GetRdfRequest* request,
                                       granq::v1::RadialDistribution* reply) {
  return Guard(metrics_, "GetRdf", [&] {
    auto caller = Authenticate(context);
    if (!caller.ok()) return ToGrpcStatus(caller.status);
    if (Status s = Authorize(caller.value, request->run_id()); !s.ok()) return ToGrpcStatus(s);
    auto result = manager_.GetRdf(request->run_id());
    if (result.ok()) *reply = std::move(result.value);
    return ToGrpcStatus(result.status);
  });
}

grpc::Status SimulationService::ListSnapshots(grpc::ServerContext* context,
                                              const granq::v1::ListSnapshotsRequest* request,
                                              granq::v1::ListSnapshotsResponse* reply) {
  return Guard(metrics_, "ListSnapshots", [&] {
    auto caller = Authenticate(context);
    if (!caller.ok()) return ToGrpcStatus(caller.status);
    if (Status s = Authorize(caller.value, request->run_id()); !s.ok()) return ToGrpcStatus(s);
    auto result = manager_.ListSnapshots(request->run_id());
    if (result.ok()) *reply = std::move(result.value);
    return ToGrpcStatus(result.status);
  });
}

grpc::Status SimulationService::GetSnapshot(grpc::ServerContext* context,
                                            const granq::v1::GetSnapshotRequest* request,
                                            grpc::ServerWriter<granq::v1::SnapshotChunk>* writer) {
  return Guard(metrics_, "GetSnapshot", [&] {
    auto caller = Authenticate(context);
    if (!caller.ok()) return ToGrpcStatus(caller.status);
    if (Status s = Authorize(caller.value, request->run_id()); !s.ok()) return ToGrpcStatus(s);
    if (request->index() < -1) {
      return ToGrpcStatus(
          {StatusCode::kInvalidArgument,
           "index = " + std::to_string(request->index()) + ": must be >= 0, or -1 for the latest"});
    }
    if (snapshots_in_flight_.fetch_add(1) >= kMaxConcurrentSnapshots) {
      snapshots_in_flight_.fetch_sub(1);
      return ToGrpcStatus(
          {StatusCode::kResourceExhausted, "at most " + std::to_string(kMaxConcurrentSnapshots) +
                                               " snapshot downloads at a time; retry shortly"});
    }
    struct Release {
      std::atomic<int>& count;
      ~Release() { count.fetch_sub(1); }
    } release{snapshots_in_flight_};
    std::string xyz;
    auto header = manager_.SnapshotHeader(request->run_id(), request->index(), &xyz);
    if (!header.ok()) return ToGrpcStatus(header.status);
    const granq::Snapshot snapshot = granq::FromExtendedXyz(xyz);
    const int64_t n = snapshot.position.rows();
    for (int64_t first = 0; first == 0 || first < n; first += kParticlesPerChunk) {
      if (context->IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "cancelled");
      granq::v1::SnapshotChunk chunk = header.value;
      chunk.set_box_length(snapshot.box_length);
      chunk.set_diameter(snapshot.diameter);
      chunk.set_first_particle(first);
      const int64_t last = std::min<int64_t>(n, first + kParticlesPerChunk);
      for (int64_t i = first; i < last; ++i) {
        for (int k = 0; k < 3; ++k) {
          chunk.add_positions(snapshot.position(i, k));
          chunk.add_velocities(snapshot.velocity(i, k));
          chunk.add_angular_velocities(snapshot.angular_velocity(i, k));
        }
      }
      if (!writer->Write(chunk)) return grpc::Status(grpc::StatusCode::CANCELLED, "client gone");
      if (n == 0) break;
    }
    return grpc::Status::OK;
  });
}

}  // namespace granq::server
