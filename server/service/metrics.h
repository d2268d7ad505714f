// Counters and histograms of granqd for Prometheus, rendered in the text exposition
// format 0.0.4: RPCs by method and code with latencies, SQLite commit latency. The node's state
// (runs by state, queues, running runs' rates, telemetry subscribers) is not kept here but passed
// in by the caller at each scrape, read from the JobManager. Thread-safe.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

namespace granq::server {

// A cumulative histogram with fixed upper bounds in seconds.
class LatencyHistogram {
 public:
  static constexpr std::array<double, 12> kBounds = {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025,
                                                     0.05,   0.1,   0.25,   0.5,   1.0,  10.0};
  void Observe(double seconds);
  // Lines "<name>_bucket{<labels>le="..."} n", _sum and _count; `labels` is empty or ends
  // with a comma.
  void Render(const std::string& name, const std::string& labels, std::string* out) const;

 private:
  std::array<uint64_t, kBounds.size() + 1> counts_{};  // the last one is +Inf
  double sum_ = 0.0;
  uint64_t count_ = 0;
};

struct RunningRunMetrics {
  std::string run_id;
  std::string owner;
  double steps_per_second = 0.0;
  double collisions_per_second = 0.0;
  int64_t step = 0;
};

// What the JobManager reports at a scrape.
struct NodeState {
  std::map<std::string, int64_t> runs_by_state;  // state name -> count (all states present)
  std::map<std::string, size_t> queued_by_user;
  std::vector<RunningRunMetrics> running;
  int64_t telemetry_subscribers = 0;  // gRPC streams and SSE feeds
  int64_t paused_runs = 0;            // running runs waiting for failed writes to succeed
  int64_t data_dir_free_bytes = -1;   // -1 = unknown
};

class Metrics {
 public:
  void ObserveRpc(const std::string& method, const std::string& code, double seconds);
  void ObserveCommit(double seconds);

  std::string Render(const NodeState& node) const;

 private:
  mutable std::mutex mutex_;
  std::map<std::pair<std::string, std::string>, uint64_t> rpc_counts_;  // (method, code)
  std::map<std::string, LatencyHistogram> rpc_latency_;                 // by method
  LatencyHistogram commit_latency_;
};

// Escapes a label value for the text format (backslash, double quote, newline).
std::string PrometheusLabel(const std::string& value);

}  // namespace granq::server
