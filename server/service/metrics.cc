#include "service/metrics.h"

#include <cstdio>

namespace granq::server {
namespace {

std::string Number(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.9g", v);
  return buffer;
}

void Header(const char* name, const char* type, const char* help, std::string* out) {
  *out += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " " + type + "\n";
}

}  // namespace

std::string PrometheusLabel(const std::string& value) {
  std::string out;
  for (char c : value) {
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '"') {
      out += "\\\"";
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out += c;
    }
  }
  return out;
}

void LatencyHistogram::Observe(double seconds) {
  size_t k = 0;
  while (k < kBounds.size() && seconds > kBounds[k]) ++k;
  ++counts_[k];
  sum_ += seconds;
  ++count_;
}

void LatencyHistogram::Render(const std::string& name, const std::string& labels,
                              std::string* out) const {
  uint64_t cumulative = 0;
  for (size_t k = 0; k < kBounds.size(); ++k) {
    cumulative += counts_[k];
    *out += name + "_bucket{" + labels + "le=\"" + Number(kBounds[k]) + "\"} " +
            std::to_string(cumulative) + "\n";
  }
  cumulative += counts_[kBounds.size()];
  *out += name + "_bucket{" + labels + "le=\"+Inf\"} " + std::to_string(cumulative) + "\n";
  std::string plain;  // the labels without the trailing comma, braced
  if (!labels.empty()) {
    plain = "{";
    plain.append(labels, 0, labels.size() - 1);
    plain += "}";
  }
  *out += name + "_sum" + plain + " " + Number(sum_) + "\n";
  *out += name + "_count" + plain + " " + std::to_string(count_) + "\n";
}

void Metrics::ObserveRpc(const std::string& method, const std::string& code, double seconds) {
  std::lock_guard lock(mutex_);
  ++rpc_counts_[{method, code}];
  rpc_latency_[method].Observe(seconds);
}

void Metrics::ObserveCommit(double seconds) {
  std::lock_guard lock(mutex_);
  commit_latency_.Observe(seconds);
}

std::string Metrics::Render(const NodeState& node) const {
  std::string out;
  Header("granq_runs", "gauge", "Runs in the store by state.", &out);
  for (const auto& [state, count] : node.runs_by_state)
    out += "granq_runs{state=\"" + PrometheusLabel(state) + "\"} " + std::to_string(count) + "\n";
  Header("granq_queue_length", "gauge", "Queued runs per user.", &out);
  for (const auto& [user, count] : node.queued_by_user)
    out += "granq_queue_length{user=\"" + PrometheusLabel(user) + "\"} " + std::to_string(count) +
           "\n";
  Header("granq_running_runs", "gauge", "Runs executing now.", &out);
  out += "granq_running_runs " + std::to_string(node.running.size()) + "\n";
  Header("granq_run_steps_per_second", "gauge",
         "Simulation steps per wall-clock second of a running run.", &out);
  for (const auto& r : node.running)
    out += "granq_run_steps_per_second{run=\"" + PrometheusLabel(r.run_id) + "\",user=\"" +
           PrometheusLabel(r.owner) + "\"} " + Number(r.steps_per_second) + "\n";
  Header("granq_run_collisions_per_second", "gauge",
         "Hard-sphere collisions per wall-clock second of a running run.", &out);
  for (const auto& r : node.running)
    out += "granq_run_collisions_per_second{run=\"" + PrometheusLabel(r.run_id) + "\",user=\"" +
           PrometheusLabel(r.owner) + "\"} " + Number(r.collisions_per_second) + "\n";
  Header("granq_run_step", "gauge", "Current step of a running run.", &out);
  for (const auto& r : node.running)
    out += "granq_run_step{run=\"" + PrometheusLabel(r.run_id) + "\",user=\"" +
           PrometheusLabel(r.owner) + "\"} " + std::to_string(r.step) + "\n";
  Header("granq_telemetry_subscribers", "gauge",
         "Open telemetry streams (gRPC StreamTelemetry and SSE feeds).", &out);
  out += "granq_telemetry_subscribers " + std::to_string(node.telemetry_subscribers) + "\n";
  Header("granq_paused_runs", "gauge",
         "Running runs paused because their outputs cannot be written (full disk, I/O error).",
         &out);
  out += "granq_paused_runs " + std::to_string(node.paused_runs) + "\n";
  if (node.data_dir_free_bytes >= 0) {
    Header("granq_data_dir_free_bytes", "gauge",
           "Bytes available to granqd on the data dir's file system.", &out);
    out += "granq_data_dir_free_bytes " + std::to_string(node.data_dir_free_bytes) + "\n";
  }

  std::lock_guard lock(mutex_);
  Header("granq_rpc_requests_total", "counter", "Finished gRPC calls by method and status code.",
         &out);
  for (const auto& [key, count] : rpc_counts_)
    out += "granq_rpc_requests_total{method=\"" + PrometheusLabel(key.first) + "\",code=\"" +
           PrometheusLabel(key.second) + "\"} " + std::to_string(count) + "\n";
  Header("granq_rpc_duration_seconds", "histogram", "Latency of gRPC calls by method.", &out);
  for (const auto& [method, histogram] : rpc_latency_)
    histogram.Render("granq_rpc_duration_seconds", "method=\"" + PrometheusLabel(method) + "\",",
                     &out);
  Header("granq_sqlite_commit_duration_seconds", "histogram",
         "Latency of the store's write transactions (each an fsync).", &out);
  commit_latency_.Render("granq_sqlite_commit_duration_seconds", "", &out);
  return out;
}

}  // namespace granq::server
