// granqd's HTTP side through a real daemon: Prometheus metrics that parse and move while a run
// runs, the JSON view, the SSE telemetry feed resumed with Last-Event-ID (no gaps, no
// duplicates, the same samples as the gRPC stream), and the same tokens as gRPC.
#include <google/protobuf/util/json_util.h>

#include <chrono>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "daemon_harness.h"

// Last: it includes <resolv.h>, whose `_res` macro breaks Eigen headers included after it.
#include <httplib.h>

namespace {

using namespace granq_test;

// One sample line of the text exposition format: name, labels, value.
struct MetricLine {
  std::string name;
  std::map<std::string, std::string> labels;
  double value = 0.0;
};

// Parses the Prometheus text format 0.0.4 strictly: every line is a HELP or TYPE comment or a
// sample `name{label="value",...} number`; every sample's family was TYPEd before it.
std::vector<MetricLine> ParsePrometheus(const std::string& text, std::string* error) {
  static const std::regex help(R"(^# HELP [a-zA-Z_:][a-zA-Z0-9_:]* .*$)");
  static const std::regex type(
      R"(^# TYPE ([a-zA-Z_:][a-zA-Z0-9_:]*) (counter|gauge|histogram|summary|untyped)$)");
  static const std::regex sample(
      R"(^([a-zA-Z_:][a-zA-Z0-9_:]*)(\{(.*)\})? ([-+]?([0-9.]+([eE][-+]?[0-9]+)?|Inf|NaN))$)");
  static const std::regex label(R"re(([a-zA-Z_][a-zA-Z0-9_]*)="((?:[^"\\]|\\.)*)",?)re");
  std::vector<MetricLine> out;
  std::map<std::string, std::string> types;
  std::istringstream in(text);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    std::smatch m;
    if (std::regex_match(line, m, type)) {
      types[m[1]] = m[2];
    } else if (std::regex_match(line, help)) {
    } else if (std::regex_match(line, m, sample)) {
      MetricLine metric;
      metric.name = m[1];
      metric.value = std::stod(m[4]);
      const std::string labels = m[3];
      for (auto it = std::sregex_iterator(labels.begin(), labels.end(), label);
           it != std::sregex_iterator(); ++it) {
        metric.labels[(*it)[1]] = (*it)[2];
      }
      std::string family = metric.name;
      for (const char* suffix : {"_bucket", "_sum", "_count"}) {
        const std::string s(suffix);
        if (!types.count(family) && family.size() > s.size() &&
            family.compare(family.size() - s.size(), s.size(), s) == 0)
          family = family.substr(0, family.size() - s.size());
      }
      if (!types.count(family)) {
        *error = "line " + std::to_string(number) + ": no TYPE for " + metric.name;
        return {};
      }
      out.push_back(metric);
    } else {
      *error = "line " + std::to_string(number) + " is not in the text format: " + line;
      return {};
    }
  }
  return out;
}

double Value(const std::vector<MetricLine>& metrics, const std::string& name,
             const std::map<std::string, std::string>& labels = {}, double missing = -1.0) {
  for (const auto& m : metrics) {
    if (m.name != name) continue;
    bool match = true;
    for (const auto& [k, v] : labels) match = match && m.labels.count(k) && m.labels.at(k) == v;
    if (match) return m.value;
  }
  return missing;
}

int HttpPortOf(const std::string& flag) { return std::stoi(flag.substr(flag.rfind(':') + 1)); }

class Http : public Service {
 protected:
  // A daemon with --http on another free loopback port.
  std::unique_ptr<Daemon> StartDaemon(std::string tokens = "") {
    http_ = "127.0.0.1:" + std::to_string(FreePort());
    return std::make_unique<Daemon>(dir_ / "data", 1, std::move(tokens),
                                    std::vector<std::string>{"--http", http_});
  }
  httplib::Client Client() {
    httplib::Client c("127.0.0.1", HttpPortOf(http_));
    c.set_read_timeout(30, 0);
    return c;
  }
  std::vector<MetricLine> Scrape(httplib::Client& client) {
    auto res = client.Get("/metrics");
    EXPECT_TRUE(res) << "no answer from /metrics";
    if (!res) return {};
    EXPECT_EQ(res->status, 200) << res->body;
    EXPECT_EQ(res->get_header_value("Content-Type").rfind("text/plain; version=0.0.4", 0), 0u);
    std::string error;
    auto metrics = ParsePrometheus(res->body, &error);
    EXPECT_TRUE(error.empty()) << error;
    return metrics;
  }
  std::string http_;
};

// A run long enough to be scraped while it runs (a few seconds on one core).
constexpr char kLongSpec[] = R"({"name": "http-long", "particles": 500, "packingFraction": 0.1,
  "charge": 0.5, "restitution": 0.95, "seed": 5, "stop": {"steps": 1000000},
  "output": {"telemetryEvery": 100, "rdfEvery": 2000}})";

TEST_F(Http, MetricsParseAsPrometheusTextAndMoveWhileARunRuns) {
  auto d = StartDaemon();
  auto client = Client();
  auto before = Scrape(client);
  ASSERT_FALSE(before.empty());
  EXPECT_EQ(Value(before, "granq_running_runs"), 0.0);
  EXPECT_EQ(Value(before, "granq_runs", {{"state", "RUNNING"}}), 0.0);

  const RunProto run = Submit(*d, Spec(kLongSpec));
  Submit(*d, Spec(kLongSpec));  // queued behind it: one worker
  // Wait until the run has reported a rate (windows of >= 1 s of wall time).
  std::vector<MetricLine> during;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < deadline) {
    during = Scrape(client);
    if (Value(during, "granq_run_steps_per_second", {{"run", run.id()}}, 0.0) > 0.0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  EXPECT_EQ(Value(during, "granq_running_runs"), 1.0);
  EXPECT_EQ(Value(during, "granq_runs", {{"state", "RUNNING"}}), 1.0);
  EXPECT_EQ(Value(during, "granq_runs", {{"state", "QUEUED"}}), 1.0);
  EXPECT_EQ(Value(during, "granq_queue_length", {{"user", "local"}}), 1.0);
  EXPECT_GT(Value(during, "granq_run_steps_per_second", {{"run", run.id()}, {"user", "local"}}),
            0.0);
  EXPECT_GE(Value(during, "granq_run_collisions_per_second", {{"run", run.id()}}), 0.0);
  EXPECT_EQ(Value(during, "granq_rpc_requests_total", {{"method", "SubmitRun"}, {"code", "OK"}}),
            2.0);
  // The run commits telemetry while it runs: the commit histogram moves between scrapes.
  const double commits = Value(during, "granq_sqlite_commit_duration_seconds_count");
  const double step = Value(during, "granq_run_step", {{"run", run.id()}});
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  auto later = Scrape(client);
  EXPECT_GT(Value(later, "granq_sqlite_commit_duration_seconds_count"), commits);
  EXPECT_GT(Value(later, "granq_run_step", {{"run", run.id()}}), step);
  // Histogram buckets are cumulative and end with +Inf = count.
  EXPECT_EQ(Value(later, "granq_sqlite_commit_duration_seconds_bucket", {{"le", "+Inf"}}),
            Value(later, "granq_sqlite_commit_duration_seconds_count"));

  // A subscriber shows up; a failed call is counted under its code.
  Get(*d, "no-such-run");
  grpc::ClientContext ctx;
  granq::v1::StreamTelemetryRequest request;
  request.set_run_id(run.id());
  auto reader = d->stub().StreamTelemetry(&ctx, request);
  granq::v1::TelemetrySample sample;
  ASSERT_TRUE(reader->Read(&sample));
  auto streaming = Scrape(client);
  EXPECT_GE(Value(streaming, "granq_telemetry_subscribers"), 1.0);
  EXPECT_EQ(
      Value(streaming, "granq_rpc_requests_total", {{"method", "GetRun"}, {"code", "NOT_FOUND"}}),
      1.0);
  ctx.TryCancel();
  reader->Finish();
}

// Reads an event stream; stops after `max` sample events (max < 0: until the end event).
struct Events {
  std::vector<int64_t> ids;
  std::vector<std::string> data;
  std::string end;  // data of the end event
};
Events ReadEvents(httplib::Client& client, const std::string& path, const httplib::Headers& headers,
                  int max) {
  Events events;
  std::string buffer;
  client.Get(path, headers, [&](const char* data, size_t length) {
    buffer.append(data, length);
    size_t split;
    while ((split = buffer.find("\n\n")) != std::string::npos) {
      const std::string block = buffer.substr(0, split);
      buffer.erase(0, split + 2);
      std::istringstream lines(block);
      std::string line, id, event, payload;
      while (std::getline(lines, line)) {
        if (line.rfind("id: ", 0) == 0) id = line.substr(4);
        if (line.rfind("event: ", 0) == 0) event = line.substr(7);
        if (line.rfind("data: ", 0) == 0) payload = line.substr(6);
      }
      if (event == "sample") {
        events.ids.push_back(std::stoll(id));
        events.data.push_back(payload);
        if (max >= 0 && static_cast<int>(events.ids.size()) >= max) return false;
      } else if (event == "end") {
        events.end = payload;
        return false;
      }
    }
    return true;
  });
  return events;
}

TEST_F(Http, EventStreamResumedWithLastEventIdHasNoGapsOrDuplicates) {
  auto d = StartDaemon();
  auto client = Client();
  const RunProto run = Submit(*d, Spec(R"({"particles": 300, "packingFraction": 0.1,
    "charge": 0.5, "restitution": 0.9, "seed": 8, "stop": {"steps": 20000},
    "output": {"telemetryEvery": 20}})"));
  const std::string path = "/api/runs/" + run.id() + "/telemetry";
  // Disconnect after 137 samples, while the run is still going.
  const Events first = ReadEvents(client, path, {}, 137);
  ASSERT_EQ(first.ids.size(), 137u);
  // Resume as a browser's EventSource does, after the last id it saw.
  const Events rest =
      ReadEvents(client, path, {{"Last-Event-ID", std::to_string(first.ids.back())}}, -1);
  std::vector<int64_t> ids = first.ids;
  ids.insert(ids.end(), rest.ids.begin(), rest.ids.end());
  ASSERT_EQ(ids.size(), 1001u);  // steps 0, 20, ..., 20000
  for (size_t k = 0; k < ids.size(); ++k) ASSERT_EQ(ids[k], static_cast<int64_t>(k));
  EXPECT_NE(rest.end.find("\"SUCCEEDED\""), std::string::npos) << rest.end;
  EXPECT_NE(rest.end.find("\"samples\": 1001"), std::string::npos) << rest.end;

  // The same samples as the gRPC stream, field by field (JSON of the same messages).
  grpc::ClientContext ctx;
  granq::v1::StreamTelemetryRequest request;
  request.set_run_id(run.id());
  auto reader = d->stub().StreamTelemetry(&ctx, request);
  granq::v1::TelemetrySample sample;
  std::vector<std::string> data = first.data;
  data.insert(data.end(), rest.data.begin(), rest.data.end());
  size_t k = 0;
  for (; reader->Read(&sample); ++k) {
    ASSERT_LT(k, data.size());
    granq::v1::TelemetrySample parsed;
    ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(data[k], &parsed).ok()) << data[k];
    EXPECT_EQ(parsed.SerializeAsString(), sample.SerializeAsString()) << "seq " << k;
  }
  EXPECT_EQ(k, data.size());

  // ?from= starts anywhere; a finished run's feed ends after its samples.
  const Events tail = ReadEvents(client, path + "?from=990", {}, -1);
  ASSERT_EQ(tail.ids.size(), 11u);
  EXPECT_EQ(tail.ids.front(), 990);
  // Bad resume points are refused naming the field.
  auto bad = client.Get(path.c_str(), {{"Last-Event-ID", "-4"}});
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400);
  EXPECT_NE(bad->body.find("Last-Event-ID"), std::string::npos);
}

TEST_F(Http, JsonViewsOfRunsAndRdf) {
  auto d = StartDaemon();
  auto client = Client();
  const RunProto run = Submit(*d, Spec(R"({"particles": 200, "packingFraction": 0.1,
    "seed": 4, "stop": {"steps": 2000}, "output": {"telemetryEvery": 100, "rdfEvery": 500}})"));
  Events all = ReadEvents(client, "/api/runs/" + run.id() + "/telemetry", {}, -1);
  ASSERT_EQ(all.ids.size(), 21u);
  auto list = client.Get("/api/runs");
  ASSERT_TRUE(list);
  EXPECT_EQ(list->status, 200);
  granq::v1::ListRunsResponse runs;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(list->body, &runs).ok()) << list->body;
  ASSERT_EQ(runs.runs_size(), 1);
  EXPECT_EQ(runs.runs(0).id(), run.id());
  EXPECT_EQ(runs.runs(0).state(), granq::v1::SUCCEEDED);

  auto rdf = client.Get("/api/runs/" + run.id() + "/rdf");
  ASSERT_TRUE(rdf);
  EXPECT_EQ(rdf->status, 200);
  granq::v1::RadialDistribution g;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(rdf->body, &g).ok());
  EXPECT_EQ(g.g_size(), 100);
  EXPECT_EQ(g.samples(), 4);

  auto missing = client.Get("/api/runs/nope");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
  auto state = client.Get("/api/runs?state=DONE");
  ASSERT_TRUE(state);
  EXPECT_EQ(state->status, 400);
  EXPECT_NE(state->body.find("state"), std::string::npos);
}

TEST_F(Http, DashboardIsEmbeddedWithTypesAndAPolicyAgainstOtherOrigins) {
  auto d = StartDaemon();
  auto client = Client();
  auto page = client.Get("/");
  ASSERT_TRUE(page);
  EXPECT_EQ(page->status, 200);
  EXPECT_EQ(page->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_NE(page->body.find("/assets/dashboard.js"), std::string::npos);
  const std::string policy = page->get_header_value("Content-Security-Policy");
  EXPECT_NE(policy.find("default-src 'none'"), std::string::npos) << policy;
  EXPECT_NE(policy.find("script-src 'self'"), std::string::npos) << policy;
  EXPECT_NE(policy.find("connect-src 'self'"), std::string::npos) << policy;
  EXPECT_EQ(policy.find("http"), std::string::npos) << "no other origin: " << policy;
  EXPECT_EQ(page->get_header_value("X-Content-Type-Options"), "nosniff");
  // Every asset the page names is served, with its type, and nothing from elsewhere is named.
  const std::map<std::string, std::string> types = {
      {"/assets/dashboard.js", "text/javascript; charset=utf-8"},
      {"/assets/dashboard.css", "text/css; charset=utf-8"},
      {"/assets/uPlot.iife.min.js", "text/javascript; charset=utf-8"},
      {"/assets/uPlot.min.css", "text/css; charset=utf-8"},
      {"/assets/favicon.svg", "image/svg+xml"}};
  for (const auto& [path, type] : types) {
    EXPECT_NE(page->body.find(path), std::string::npos) << path;
    auto asset = client.Get(path);
    ASSERT_TRUE(asset) << path;
    EXPECT_EQ(asset->status, 200) << path;
    EXPECT_EQ(asset->get_header_value("Content-Type"), type) << path;
    EXPECT_GT(asset->body.size(), 100u) << path;
    EXPECT_FALSE(asset->get_header_value("Content-Security-Policy").empty()) << path;
    // Revalidation by ETag.
    const std::string etag = asset->get_header_value("ETag");
    ASSERT_FALSE(etag.empty()) << path;
    auto again = client.Get(path, httplib::Headers{{"If-None-Match", etag}});
    ASSERT_TRUE(again);
    EXPECT_EQ(again->status, 304) << path;
  }
  EXPECT_EQ(page->body.find("http://"), std::string::npos);
  EXPECT_EQ(page->body.find("https://"), std::string::npos);
  EXPECT_NE(client.Get("/assets/uPlot.iife.min.js")->body.find("uPlot"), std::string::npos);
  auto missing = client.Get("/assets/nothing.js");
  ASSERT_TRUE(missing);
  EXPECT_EQ(missing->status, 404);
}

TEST_F(Http, SameTokensAsGrpcAndRefusedOffLoopbackWithout) {
  const fs::path tokens = dir_ / "tokens";
  std::ofstream(tokens) << "# granq tokens\n";
  auto add = [&](const std::string& args) {
    int status = 0;
    std::string token = Capture(std::string(GRANQD_BINARY) + " add-token " + args + " --tokens " +
                                    tokens.string() + " 2>/dev/null",
                                &status);
    while (!token.empty() && (token.back() == '\n' || token.back() == ' ')) token.pop_back();
    EXPECT_EQ(status, 0);
    return token;
  };
  const std::string alice = add("alice"), bob = add("bob"), root = add("root --admin");
  auto d = StartDaemon(tokens.string());
  auto client = Client();
  auto as = [](const std::string& token) {
    return httplib::Headers{{"Authorization", "Bearer " + token}};
  };
  // Submit as alice over gRPC.
  grpc::ClientContext ctx;
  ctx.AddMetadata("authorization", "Bearer " + alice);
  granq::v1::SubmitRunRequest request;
  *request.mutable_spec() = Spec(R"({"particles": 100, "packingFraction": 0.1, "seed": 2,
    "stop": {"steps": 500}})");
  RunProto run;
  ASSERT_TRUE(d->stub().SubmitRun(&ctx, request, &run).ok());

  auto anonymous = client.Get("/api/runs");
  ASSERT_TRUE(anonymous);
  EXPECT_EQ(anonymous->status, 401);
  EXPECT_EQ(client.Get("/api/runs", as("not-a-token"))->status, 401);
  EXPECT_EQ(client.Get("/api/runs/" + run.id(), as(alice))->status, 200);
  EXPECT_EQ(client.Get("/api/runs/" + run.id(), as(bob))->status, 403);
  EXPECT_EQ(client.Get("/api/runs/" + run.id() + "/telemetry", as(bob))->status, 403);
  EXPECT_EQ(client.Get("/api/runs/" + run.id(), as(root))->status, 200);
  EXPECT_EQ(client.Get("/metrics", as(alice))->status, 403);
  EXPECT_EQ(client.Get("/metrics", as(root))->status, 200);
  // Bob's list does not show alice's run.
  auto bobs = client.Get("/api/runs", as(bob));
  granq::v1::ListRunsResponse runs;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(bobs->body, &runs).ok());
  EXPECT_EQ(runs.runs_size(), 0);

  // Without tokens, HTTP off loopback is refused at start, naming the flag.
  int status = 0;
  const std::string out =
      Capture(std::string(GRANQD_BINARY) + " --listen 127.0.0.1:" + std::to_string(FreePort()) +
                  " --http 0.0.0.0:" + std::to_string(FreePort()) + " --data-dir " +
                  (dir_ / "other").string() + " 2>&1",
              &status);
  EXPECT_NE(status, 0);
  EXPECT_NE(out.find("refusing HTTP on 0.0.0.0"), std::string::npos) << out;
  const std::string bad =
      Capture(std::string(GRANQD_BINARY) + " --http 127.0.0.1:99999 2>&1", &status);
  EXPECT_NE(status, 0);
  EXPECT_NE(bad.find("--http"), std::string::npos) << bad;
}

}  // namespace
