#include "cli.h"

#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/time_util.h>
#include <grpcpp/grpcpp.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <numbers>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "granq/cli/command_line.h"
#include "granq/formats/csv.h"
#include "granq/formats/extended_xyz.h"
#include "granq/formats/files.h"
#include "granq/model/defaults.h"
#include "granq/model/kinetics.h"
#include "granq/v1/simulation_service.grpc.pb.h"
#include "granq/v1/wire_limits.h"
#include "report/gnuplot.h"
#include "report/study_report.h"
#include "wire/json_text.h"
#include "wire/records.h"
#include "wire/spec_json.h"

namespace granq::client {
namespace {

using granq::v1::Run;
using granq::wire::FromProto;

// The footer of `granq --help`: what the exit code says (cli.h).
constexpr char kExitCodes[] =
    R"(Global options (--server, --token, --tls-ca, --json) go before or after the verb.
Environment: GRANQ_SERVER, GRANQ_TOKEN and GRANQ_TLS_CA are the defaults of --server,
--token and --tls-ca.
Exit codes: 0 done; 1 an error on this side (a file that cannot be written, say);
2 bad usage or INVALID_ARGUMENT; 3 NOT_FOUND; 4 FAILED_PRECONDITION (not possible now);
5 PERMISSION_DENIED or UNAUTHENTICATED; 6 RESOURCE_EXHAUSTED (a quota or limit);
7 UNAVAILABLE (granqd not reachable); 8 DEADLINE_EXCEEDED; 9 CANCELLED;
10 the watched run or study FAILED; 11 the watched run or study was CANCELLED;
12 study report written without (some of) its figures (gnuplot missing or failing).)";

// The verbs, for an unknown verb's message.
constexpr char kVerbList[] =
    "submit, list, show, watch, cancel, telemetry, rdf, snapshot, plot, study";

// Exit code and wording of each gRPC status the CLI distinguishes (cli.h lists the codes).
struct CodeInfo {
  int exit_code;
  const char* name;
};

CodeInfo Describe(grpc::StatusCode code) {
  static const std::map<grpc::StatusCode, CodeInfo> table = {
      {grpc::StatusCode::OK, {0, "ok"}},
      {grpc::StatusCode::INVALID_ARGUMENT, {2, "invalid argument"}},
      {grpc::StatusCode::NOT_FOUND, {3, "not found"}},
      {grpc::StatusCode::FAILED_PRECONDITION, {4, "not possible now"}},
      {grpc::StatusCode::PERMISSION_DENIED, {5, "permission denied"}},
      {grpc::StatusCode::UNAUTHENTICATED, {5, "not authenticated"}},
      {grpc::StatusCode::RESOURCE_EXHAUSTED, {6, "limit reached"}},
      {grpc::StatusCode::UNAVAILABLE, {7, "server unavailable"}},
      {grpc::StatusCode::DEADLINE_EXCEEDED, {8, "timed out"}},
      {grpc::StatusCode::CANCELLED, {9, "cancelled"}}};
  const auto it = table.find(code);
  return it == table.end() ? CodeInfo{1, "error"} : it->second;
}

int Fail(const grpc::Status& s, const std::string& server) {
  if (s.error_code() == grpc::StatusCode::UNAVAILABLE) {
    std::fprintf(stderr, "granq: cannot reach granqd at %s (%s); is it running?\n", server.c_str(),
                 s.error_message().c_str());
  } else {
    std::fprintf(stderr, "granq: %s: %s\n", Describe(s.error_code()).name,
                 s.error_message().c_str());
  }
  return Describe(s.error_code()).exit_code;
}

// Protobuf's JSON mapping with every field, zero-valued ones included (a sample at step 0 has
// "step": "0", not no step); `pretty` for one object on many lines, else one line.
std::string Json(const google::protobuf::Message& m, bool pretty = true) {
  std::string out;
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = pretty;
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = false;
  (void)google::protobuf::util::MessageToJsonString(m, &out, options);
  return out;
}

std::string Timestamp(const google::protobuf::Timestamp& t) {
  if (t.seconds() == 0 && t.nanos() == 0) return "-";
  return google::protobuf::util::TimeUtil::ToString(t);
}

struct Context {
  std::string server;
  std::string token;
  bool json = false;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<granq::v1::Simulation::Stub> stub;

  void Prepare(grpc::ClientContext& ctx) const {
    if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + token);
  }
};

void PrintRun(const Run& run) {
  std::printf("run %s  %s  owner %s  %s\n", run.id().c_str(),
              granq::v1::RunState_Name(run.state()).c_str(), run.owner().c_str(),
              run.spec().name().c_str());
  std::printf("  progress %.1f %%  step %" PRId64 "  t = %.6g  T = %.6g  samples %" PRId64 "\n",
              100.0 * run.progress(), run.step(), run.time(), run.temperature(),
              run.telemetry_samples());
  std::printf("  submitted %s  started %s  finished %s\n", Timestamp(run.submit_time()).c_str(),
              Timestamp(run.start_time()).c_str(), Timestamp(run.finish_time()).c_str());
  const auto& c = run.coulomb();
  if (!c.method().empty()) {
    std::printf("  coulomb %s", c.method().c_str());
    if (c.alpha() > 0) {
      std::printf("  alpha %.4g  r_c %.4g  n_max %d  mesh %d  order %d  est. error %.2e", c.alpha(),
                  c.real_cutoff(), c.k_cutoff(), c.mesh(), c.assignment_order(),
                  c.estimated_error());
    }
    std::printf("\n");
  }
  const auto& r = run.spec().resources();
  if (r.has_cores() || !run.executor().empty()) {
    std::printf("  resources %d core(s)", r.cores());
    if (r.has_memory_mb()) std::printf("  %" PRId64 " MB", r.memory_mb());
    if (r.has_time_limit()) {
      std::printf("  time limit %" PRId64 " min", (r.time_limit().seconds() + 59) / 60);
    }
    if (!run.executor().empty()) std::printf("  executor %s", run.executor().c_str());
    if (!run.job_id().empty()) {
      std::printf(" job %s (attempt %d)", run.job_id().c_str(), run.attempt() + 1);
    }
    std::printf("\n");
  }
  for (const auto& w : run.warnings()) std::printf("  warning: %s\n", w.c_str());
  if (!run.error().empty()) std::printf("  error: %s\n", run.error().c_str());
}

void SampleHeader() {
  std::printf("%8s %10s %10s %11s %11s %10s %9s %7s %8s %6s\n", "seq", "step", "time", "T", "E_pot",
              "collisions", "omega", "om/omE", "Gamma", "done");
}

// Follows a run's telemetry from `from_seq` until it ends. Reconnects (from the next seq) when
// the server goes away mid-stream, up to a minute.
// A 30-character bar for the fraction done.
std::string Bar(double fraction) {
  const int filled = static_cast<int>(30 * std::clamp(fraction, 0.0, 1.0) + 0.5);
  return "[" + std::string(filled, '#') + std::string(30 - filled, '.') + "]";
}

int Watch(Context& c, const std::string& run_id, int64_t from_seq) {
  int64_t next = from_seq;
  const bool interactive = isatty(STDERR_FILENO) != 0;
  if (!c.json) SampleHeader();
  int attempts = 0;
  while (true) {
    grpc::ClientContext ctx;
    c.Prepare(ctx);
    granq::v1::StreamTelemetryRequest request;
    request.set_run_id(run_id);
    request.set_from_seq(next);
    auto reader = c.stub->StreamTelemetry(&ctx, request);
    granq::v1::TelemetrySample s;
    while (reader->Read(&s)) {
      attempts = 0;
      next = s.seq() + 1;
      if (c.json) {
        std::printf("%s\n", Json(s, false).c_str());
      } else {
        const double progress = s.progress();
        if (interactive) std::fprintf(stderr, "\r\033[K");
        std::printf("%8" PRId64 " %10" PRId64 " %10.4g %11.5g %11.5g %10" PRId64
                    " %9.4g %7.4f %8.4g %5.1f%%\n",
                    s.seq(), s.step(), s.time(), s.temperature(), s.potential_energy(),
                    s.collisions(), s.collision_rate(), s.enskog_ratio(), s.coupling(),
                    100.0 * progress);
        if (interactive) {
          std::fflush(stdout);
          std::fprintf(stderr, "%s %5.1f%%", Bar(progress).c_str(), 100.0 * progress);
        }
      }
      std::fflush(stdout);
    }
    const grpc::Status status = reader->Finish();
    if (status.ok()) break;
    if (status.error_code() == grpc::StatusCode::UNAVAILABLE && ++attempts < 60) {
      sleep(1);
      continue;
    }
    return Fail(status, c.server);
  }
  grpc::ClientContext ctx;
  c.Prepare(ctx);
  granq::v1::GetRunRequest request;
  request.set_run_id(run_id);
  Run run;
  if (auto s = c.stub->GetRun(&ctx, request, &run); !s.ok()) return Fail(s, c.server);
  if (interactive && !c.json) {
    std::fprintf(stderr, "\r\033[K%s %s\n", Bar(run.progress()).c_str(),
                 granq::v1::RunState_Name(run.state()).c_str());
  }
  if (!c.json) {
    std::printf("run %s %s at step %" PRId64 ", t = %.6g, T = %.6g\n", run.id().c_str(),
                granq::v1::RunState_Name(run.state()).c_str(), run.step(), run.time(),
                run.temperature());
    for (const auto& w : run.warnings()) std::printf("warning: %s\n", w.c_str());
    if (!run.error().empty()) std::printf("error: %s\n", run.error().c_str());
  }
  if (run.state() == granq::v1::FAILED) return 10;
  if (run.state() == granq::v1::CANCELLED) return 11;
  return 0;
}

int CannotWrite(const std::string& path) {
  std::fprintf(stderr, "granq: cannot write %s\n", path.c_str());
  return 1;
}

// A random UUID (version 4), the request_id of a submit.
std::string NewRequestId() {
  std::random_device device;
  unsigned char bytes[16];
  for (auto& b : bytes) b = static_cast<unsigned char>(device() & 0xff);
  bytes[6] = static_cast<unsigned char>((bytes[6] & 0x0f) | 0x40);
  bytes[8] = static_cast<unsigned char>((bytes[8] & 0x3f) | 0x80);
  char text[40];
  int n = 0;
  for (int k = 0; k < 16; ++k) {
    if (k == 4 || k == 6 || k == 8 || k == 10) text[n++] = '-';
    n += std::snprintf(text + n, sizeof text - n, "%02x", bytes[k]);
  }
  return std::string(text, static_cast<size_t>(n));
}

using Stub = granq::v1::Simulation::Stub;

// A submit (SubmitRun or SubmitStudy) retried once, with the same request_id, when granqd did not
// answer: the key makes the retry return what the first try made if its reply was lost.
template <typename Request, typename Reply>
grpc::Status SubmitWithRetry(Context& c, const Request& request, Reply* reply,
                             grpc::Status (Stub::*submit)(grpc::ClientContext*, const Request&,
                                                          Reply*)) {
  grpc::Status status;
  for (int attempt = 0; attempt < 2; ++attempt) {
    grpc::ClientContext ctx;
    c.Prepare(ctx);
    status = (c.stub.get()->*submit)(&ctx, request, reply);
    if (status.error_code() != grpc::StatusCode::UNAVAILABLE || attempt > 0) break;
    std::fprintf(stderr,
                 "granq: granqd at %s did not answer (%s); retrying once with the same "
                 "request id %s\n",
                 c.server.c_str(), status.error_message().c_str(), request.request_id().c_str());
    c.channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(30));
  }
  return status;
}

// The run and its stored telemetry: the whole stream of a run that has ended, otherwise the
// samples stored so far (without following the run).
grpc::Status StoredTelemetry(Context& c, const std::string& run_id, Run* run,
                             std::vector<granq::v1::TelemetrySample>* samples) {
  grpc::ClientContext ctx;
  c.Prepare(ctx);
  granq::v1::GetRunRequest get;
  get.set_run_id(run_id);
  if (auto s = c.stub->GetRun(&ctx, get, run); !s.ok()) return s;
  const bool ended = run->state() == granq::v1::SUCCEEDED || run->state() == granq::v1::FAILED ||
                     run->state() == granq::v1::CANCELLED;
  const int64_t available = run->telemetry_samples();
  if (!ended && available == 0) return grpc::Status::OK;
  grpc::ClientContext stream_ctx;
  c.Prepare(stream_ctx);
  granq::v1::StreamTelemetryRequest request;
  request.set_run_id(run_id);
  auto reader = c.stub->StreamTelemetry(&stream_ctx, request);
  granq::v1::TelemetrySample sample;
  while ((ended || static_cast<int64_t>(samples->size()) < available) && reader->Read(&sample))
    samples->push_back(sample);
  if (!ended) stream_ctx.TryCancel();
  const auto status = reader->Finish();
  if (!status.ok() && status.error_code() != grpc::StatusCode::CANCELLED) return status;
  return grpc::Status::OK;
}

// granq plot: four panels by gnuplot (pngcairo, svg or pdfcairo): T(t) on log-log axes with Haff's
// law for the run's parameters, T(t) = T0 / (1 + t/t0)^2 with 1/t0 = (1 - e^2) omega_E(T0) / 6
// (docs/physics.md, Checks; the neutral gas's law, the reference for a charged one); the collision
// rate and omega / omega_Enskog; and g(r) (eqs. 3.14-3.15) when the run has one.
int Plot(Context& c, const std::string& run_id, const std::string& out) {
  const auto dot = out.rfind('.');
  const std::string ext = dot == std::string::npos ? "" : out.substr(dot);
  std::string terminal;
  if (ext == ".png") {
    terminal = "pngcairo size 1400,1000 enhanced font 'Sans,11'";
  } else if (ext == ".svg") {
    terminal = "svg size 1400,1000 enhanced font 'Sans,11' background '#ffffff'";
  } else {
    terminal = "pdfcairo size 14in,10in enhanced font 'Sans,11'";  // .pdf (checked by the parser)
  }
  Run run;
  std::vector<granq::v1::TelemetrySample> samples;
  if (auto s = StoredTelemetry(c, run_id, &run, &samples); !s.ok()) return Fail(s, c.server);
  if (samples.size() < 2) {
    std::fprintf(stderr, "granq: run %s has %zu telemetry samples; nothing to plot yet\n",
                 run_id.c_str(), samples.size());
    return 4;
  }
  granq::v1::RadialDistribution rdf;
  {
    grpc::ClientContext ctx;
    c.Prepare(ctx);
    granq::v1::GetRdfRequest request;
    request.set_run_id(run_id);
    if (!c.stub->GetRdf(&ctx, request, &rdf).ok()) rdf.Clear();  // no g(r) (yet): no panel
  }
  // The stored spec has its defaults applied; the kinetic formulas are the engine's.
  const auto& spec = run.spec();
  const double diameter = spec.has_diameter() ? spec.diameter() : granq::kDefaultDiameter;
  const double mass = spec.has_mass() ? spec.mass() : granq::kDefaultMass;
  const double e = spec.has_restitution() ? spec.restitution() : granq::kDefaultRestitution;
  const double charge = spec.has_charge() ? spec.charge() : granq::kDefaultCharge;
  const double length =
      spec.has_box_length()
          ? spec.box_length()
          : granq::kinetics::BoxLength(spec.particles(), diameter, spec.packing_fraction());
  const double n = granq::kinetics::NumberDensity(spec.particles(), length);
  const double nu = granq::kinetics::PackingFraction(n, diameter);
  const double t0 = samples.front().temperature();
  const double inv_t0 = granq::kinetics::HaffInverseTime(
      e, granq::kinetics::EnskogFrequency(diameter, n, nu, t0, mass));

  std::string script =
      "set terminal " + terminal + "\nset output " + granq::report::GnuplotQuoted(out) + "\n";
  script += "$T << EOD\n";
  char line[256];
  for (const auto& s : samples) {
    const double haff = granq::kinetics::HaffTemperature(t0, inv_t0, s.time());
    std::snprintf(line, sizeof line, "%.10g %.10g %.10g %.10g %.10g %.10g\n", s.time(),
                  s.temperature(), haff, s.collision_rate(), s.enskog_ratio(), s.coupling());
    script += line;
  }
  script += "EOD\n";
  const bool has_rdf = rdf.g_size() > 0;
  if (has_rdf) {
    script += "$G << EOD\n";
    for (int k = 0; k < rdf.g_size(); ++k) {
      std::snprintf(line, sizeof line, "%.10g %.10g\n", rdf.r(k) / diameter, rdf.g(k));
      script += line;
    }
    script += "EOD\n";
  }
  std::snprintf(line, sizeof line, "N = %lld, ν = %.3g, e_n = %.3g, q = %.3g, T_0 = %.3g, %s",
                static_cast<long long>(spec.particles()), nu, e, charge, t0,
                granq::v1::RunState_Name(run.state()).c_str());
  // Reduced units, as on the dashboard: lengths in d, masses in m, energies in epsilon (k_B = 1,
  // pair energy q^2 / r), times in tau = d sqrt(m / epsilon).
  std::string title = "run " + run_id + ": " + line;
  std::string escaped;
  for (char ch : title)
    escaped += ch == '"' || ch == '\\' ? std::string("\\") + ch : std::string(1, ch);
  script += "set encoding utf8\nset multiplot layout 2,2 title \"" + escaped +
            "\\nunits: lengths in d, masses in m, energies and T in ε (k_B = 1, pair energy "
            "q^2/r), time τ = d √(m/ε)\"\nset grid\nset key top right\n";
  // 1 / t0 = 0 for an elastic gas: no cooling, no Haff time.
  if (inv_t0 > 0) {
    std::snprintf(line, sizeof line, "Haff: T_0 / (1 + t/t_0)^2, t_0 = %.4g τ (neutral gas)",
                  1.0 / inv_t0);
  } else {
    std::snprintf(line, sizeof line, "Haff: T = T_0 (elastic, no cooling)");
  }
  const std::string haff_title = line;
  // T(t): log-log (t > 0 only), Haff's law dashed. The rates start at the first window (t > 0).
  script +=
      "set logscale xy\nset xlabel 'time t  [τ]  (log)'\n"
      "set ylabel 'granular temperature T  [ε]  (log)'\n"
      "set title 'T(t) and Haff''s law'\nset key bottom left\n"
      "plot $T using ($1 > 0 ? $1 : 1/0):2 with linespoints pt 7 ps 0.4 lw 2 title 'T(t)', "
      "$T using ($1 > 0 ? $1 : 1/0):3 with lines dt 2 lw 2 title " +
      granq::report::GnuplotQuoted(haff_title) +
      "\n"
      "unset logscale\nset key top right\nset xlabel 'time t  [τ]'\n";
  script +=
      "set title 'collision rate'\nset ylabel 'collisions per particle  ω  [1/τ]'\n"
      "plot $T using ($1 > 0 ? $1 : 1/0):4 with lines lw 2 title 'ω(t)'\n";
  script +=
      "set title 'against Enskog, and coupling'\nset ylabel 'ω / ω_E  (dimensionless)'\n"
      "set y2label 'Γ  (dimensionless)'\nset y2tics\nset ytics nomirror\n"
      "plot $T using ($1 > 0 ? $1 : 1/0):5 with lines lw 2 title 'ω / ω_E', "
      "$T using 1:6 axes x1y2 with lines lw 2 title 'Γ(t)'\n"
      "unset y2tics\nunset y2label\nset ytics mirror\n";
  if (has_rdf) {
    std::snprintf(line, sizeof line, "g(r), %d samples up to t = %.4g τ", rdf.samples(),
                  rdf.time());
    script += "set title " + granq::report::GnuplotQuoted(line) +
              "\nset xlabel 'distance r  [d]'\nset ylabel 'g(r)'\n"
              "plot $G using 1:2 with lines lw 2 title 'g(r)', 1 with lines dt 3 title ''\n";
  }
  script += "unset multiplot\n";

  // gnuplot falls back to its stdout when it cannot open the output: check the path first, and
  // never let its output reach the terminal; what it says on stderr is kept for the error.
  {
    std::FILE* probe = std::fopen(out.c_str(), "w");
    if (probe == nullptr) {
      std::fprintf(stderr, "granq: plot: cannot write %s: %s\n", out.c_str(), std::strerror(errno));
      return 1;
    }
    std::fclose(probe);
  }
  const auto drawn = granq::report::RunGnuplot(script);
  if (!drawn.ok) {
    if (drawn.missing) {
      std::fprintf(stderr, "granq: plot needs gnuplot (Debian package gnuplot-nox)\n");
    } else {
      std::fprintf(stderr, "granq: plot: gnuplot exited with status %d writing %s%s%s\n",
                   drawn.exit_code, out.c_str(), drawn.messages.empty() ? "" : ":\n",
                   drawn.messages.c_str());
    }
    std::remove(out.c_str());
    return 1;
  }
  if (c.json) {
    std::printf("{\"run\": \"%s\", \"file\": %s, \"samples\": %zu, \"rdf\": %s}\n", run_id.c_str(),
                granq::wire::JsonString(out).c_str(), samples.size(), has_rdf ? "true" : "false");
  } else {
    std::printf("wrote %s: T(t) with Haff's law, collision rate%s of run %s (%zu samples)\n",
                out.c_str(), has_rdf ? ", g(r)" : "", run_id.c_str(), samples.size());
  }
  return 0;
}

// The arguments of every verb; CLI11 fills the ones of the verb given.
struct Arguments {
  std::string spec_path;
  bool watch = false;
  std::string state;
  std::string run_id;
  int64_t from_seq = 0;
  std::string csv, xyz, out;
  int index = -1;
  int frame = -1;  // g(r) frame; -1 = the latest
  std::string study_id;
};

int Submit(Context& c, const Arguments& a) {
  granq::v1::SubmitRunRequest request;
  std::string error;
  if (!granq::wire::ReadRunSpecFile(a.spec_path, request.mutable_spec(), &error)) {
    std::fprintf(stderr, "granq submit: %s\n", error.c_str());
    return 2;
  }
  // An idempotency key: a retry after a lost reply returns the run the first try made.
  request.set_request_id(NewRequestId());
  Run run;
  const grpc::Status status = SubmitWithRetry(c, request, &run, &Stub::SubmitRun);
  if (!status.ok()) return Fail(status, c.server);
  if (c.json && !a.watch) {
    std::printf("%s\n", Json(run).c_str());
  } else if (!c.json) {
    std::printf("submitted run %s (%s)\n", run.id().c_str(),
                granq::v1::RunState_Name(run.state()).c_str());
  }
  return a.watch ? Watch(c, run.id(), 0) : 0;
}

int List(Context& c, const Arguments& a) {
  granq::v1::ListRunsRequest request;
  if (!a.state.empty()) {
    granq::v1::RunState state = granq::v1::RUN_STATE_UNSPECIFIED;
    granq::v1::RunState_Parse(a.state, &state);  // the parser checked the name
    request.set_state(state);
  }
  granq::v1::ListRunsResponse all_runs;
  do {
    grpc::ClientContext ctx;
    c.Prepare(ctx);
    granq::v1::ListRunsResponse page;
    if (auto s = c.stub->ListRuns(&ctx, request, &page); !s.ok()) return Fail(s, c.server);
    for (auto& r : *page.mutable_runs()) *all_runs.add_runs() = std::move(r);
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty());
  if (c.json) {
    std::printf("%s\n", Json(all_runs).c_str());
    return 0;
  }
  std::printf("%-14s %-10s %7s %10s %11s  %s\n", "RUN", "STATE", "PROG", "STEP", "T", "NAME");
  for (const auto& r : all_runs.runs()) {
    std::printf("%-14s %-10s %6.1f%% %10" PRId64 " %11.5g  %s\n", r.id().c_str(),
                granq::v1::RunState_Name(r.state()).c_str(), 100 * r.progress(), r.step(),
                r.temperature(), r.spec().name().c_str());
  }
  return 0;
}

int ShowOrCancel(Context& c, const Arguments& a, bool cancel) {
  grpc::ClientContext ctx;
  c.Prepare(ctx);
  Run run;
  grpc::Status s;
  if (!cancel) {
    granq::v1::GetRunRequest request;
    request.set_run_id(a.run_id);
    s = c.stub->GetRun(&ctx, request, &run);
  } else {
    granq::v1::CancelRunRequest request;
    request.set_run_id(a.run_id);
    s = c.stub->CancelRun(&ctx, request, &run);
  }
  if (!s.ok()) return Fail(s, c.server);
  if (c.json) {
    std::printf("%s\n", Json(run).c_str());
  } else if (cancel) {
    std::printf("cancelling run %s (was %s)\n", run.id().c_str(),
                granq::v1::RunState_Name(run.state()).c_str());
  } else {
    PrintRun(run);
  }
  return 0;
}

int Telemetry(Context& c, const Arguments& a) {
  Run run;
  std::vector<granq::v1::TelemetrySample> samples;
  if (auto s = StoredTelemetry(c, a.run_id, &run, &samples); !s.ok()) return Fail(s, c.server);
  std::string csv = granq::TelemetryCsvHeader() + "\n";
  for (const auto& sample : samples) csv += granq::TelemetryCsvRow(FromProto(sample)) + "\n";
  std::ofstream out(a.csv);
  if (!(out << csv) || !out.flush()) return CannotWrite(a.csv);
  if (c.json) {
    std::printf("{\"run\": \"%s\", \"file\": %s, \"samples\": %zu}\n", a.run_id.c_str(),
                granq::wire::JsonString(a.csv).c_str(), samples.size());
  } else {
    std::printf("wrote %zu samples to %s\n", samples.size(), a.csv.c_str());
  }
  return 0;
}

int Rdf(Context& c, const Arguments& a) {
  grpc::ClientContext ctx;
  c.Prepare(ctx);
  granq::v1::GetRdfRequest request;
  request.set_run_id(a.run_id);
  if (a.frame >= 0) request.set_frame(a.frame);
  granq::v1::RadialDistribution rdf;
  if (auto s = c.stub->GetRdf(&ctx, request, &rdf); !s.ok()) return Fail(s, c.server);
  const std::string csv = granq::RadialDistributionCsv(FromProto(rdf));
  if (!a.csv.empty()) {
    std::ofstream out(a.csv);
    if (!(out << csv) || !out.flush()) return CannotWrite(a.csv);
  }
  if (c.json) {
    std::printf("%s\n", Json(rdf).c_str());
  } else if (!a.csv.empty()) {
    std::printf("wrote g(r) frame %d of %d of run %s (%d samples, step %" PRId64 ") to %s\n",
                rdf.frame(), rdf.frames(), a.run_id.c_str(), rdf.samples(), rdf.step(),
                a.csv.c_str());
  } else {
    std::fputs(csv.c_str(), stdout);
  }
  return 0;
}

int SnapshotVerb(Context& c, const Arguments& a) {
  granq::v1::GetSnapshotRequest request;
  request.set_run_id(a.run_id);
  request.set_index(a.index);
  grpc::ClientContext ctx;
  c.Prepare(ctx);
  auto reader = c.stub->GetSnapshot(&ctx, request);
  granq::v1::SnapshotChunk chunk;
  granq::Snapshot snapshot;
  bool consistent = true;
  while (reader->Read(&chunk)) {
    consistent = granq::wire::AddSnapshotChunk(chunk, &snapshot) && consistent;
  }
  if (auto s = reader->Finish(); !s.ok()) return Fail(s, c.server);
  if (!consistent) {
    std::fprintf(stderr, "granq snapshot: granqd sent chunks that do not fit together\n");
    return 1;
  }
  std::ofstream out(a.xyz);
  if (!(out << granq::ToExtendedXyz(snapshot)) || !out.flush()) return CannotWrite(a.xyz);
  if (c.json) {
    std::printf("{\"run\": \"%s\", \"index\": %d, \"step\": %" PRId64
                ", \"time\": %.17g, \"particles\": %td, \"file\": %s}\n",
                a.run_id.c_str(), chunk.info().index(), snapshot.step, snapshot.time,
                static_cast<ptrdiff_t>(snapshot.position.rows()),
                granq::wire::JsonString(a.xyz).c_str());
  } else {
    std::printf("wrote snapshot %d of run %s (step %" PRId64 ", %td particles) to %s\n",
                chunk.info().index(), a.run_id.c_str(), snapshot.step,
                static_cast<ptrdiff_t>(snapshot.position.rows()), a.xyz.c_str());
  }
  return 0;
}

// ---- granq study (docs/studies.md) ------------------------------------------------------------

bool Ended(granq::v1::RunState state) {
  return state == granq::v1::SUCCEEDED || state == granq::v1::FAILED ||
         state == granq::v1::CANCELLED;
}

// Exit code of a watched study that ended (as of a watched run: 10 FAILED, 11 CANCELLED).
int StudyExitCode(granq::v1::RunState state) {
  if (state == granq::v1::FAILED) return 10;
  if (state == granq::v1::CANCELLED) return 11;
  return 0;
}

std::string Counts(const granq::v1::StudyRunCounts& c) {
  char text[160];
  std::snprintf(text, sizeof text, "%d queued, %d running, %d succeeded, %d failed, %d cancelled",
                c.queued(), c.running(), c.succeeded(), c.failed(), c.cancelled());
  return text;
}

std::string Coordinates(const google::protobuf::RepeatedPtrField<granq::v1::StudyCoordinate>& cs) {
  std::string out;
  for (const auto& c : cs) {
    if (!out.empty()) out.append(", ");
    out.append(c.field()).append(" = ").append(c.value());
  }
  return out.empty() ? "(base)" : out;
}

bool SameCounts(const granq::v1::StudyRunCounts& a, const granq::v1::StudyRunCounts& b) {
  return a.queued() == b.queued() && a.running() == b.running() && a.succeeded() == b.succeeded() &&
         a.failed() == b.failed() && a.cancelled() == b.cancelled();
}

void PrintStudyHeader(const granq::v1::Study& s) {
  std::printf("study %s  %s  owner %s  %s\n", s.id().c_str(),
              granq::v1::RunState_Name(s.state()).c_str(), s.owner().c_str(),
              s.spec().name().c_str());
  std::printf("  %d points x %d replicas = %" PRId64 " runs: %s\n", s.points(), s.replicas(),
              s.runs(), Counts(s.counts()).c_str());
  std::printf("  submitted %s  finished %s\n", Timestamp(s.submit_time()).c_str(),
              Timestamp(s.finish_time()).c_str());
}

void PrintPointTable(const granq::v1::Study& s) {
  std::printf("%6s %6s %7s %9s %6s %9s  %s\n", "POINT", "QUEUED", "RUNNING", "SUCCEEDED", "FAILED",
              "CANCELLED", "COORDINATES");
  for (const auto& p : s.point_status()) {
    std::printf("%6d %6d %7d %9d %6d %9d  %s\n", p.point(), p.counts().queued(),
                p.counts().running(), p.counts().succeeded(), p.counts().failed(),
                p.counts().cancelled(), Coordinates(p.coordinates()).c_str());
  }
}

grpc::Status GetStudy(Context& c, const std::string& id, granq::v1::Study* study) {
  grpc::ClientContext ctx;
  c.Prepare(ctx);
  granq::v1::GetStudyRequest request;
  request.set_study_id(id);
  return c.stub->GetStudy(&ctx, request, study);
}

// Polls the study until it ends (a study has no stream of its own), printing each point whose
// counts changed and the whole study's; a minute of UNAVAILABLE is waited out as Watch does.
int WatchStudy(Context& c, const std::string& id) {
  granq::v1::Study last;
  bool first = true;
  int attempts = 0;
  double pause = 0.2;  // seconds; up to 2 s between polls
  while (true) {
    granq::v1::Study study;
    if (auto s = GetStudy(c, id, &study); !s.ok()) {
      if (s.error_code() == grpc::StatusCode::UNAVAILABLE && ++attempts < 60) {
        sleep(1);
        continue;
      }
      return Fail(s, c.server);
    }
    attempts = 0;
    const bool changed =
        first || study.state() != last.state() || !SameCounts(study.counts(), last.counts());
    if (changed && c.json) {
      std::printf("%s\n", Json(study, false).c_str());
    } else if (changed) {
      for (const auto& p : study.point_status()) {
        bool same = false;
        if (!first) {
          for (const auto& q : last.point_status()) {
            if (q.point() == p.point()) same = SameCounts(p.counts(), q.counts());
          }
        }
        if (!same) {
          std::printf("point %d (%s): %s\n", p.point(), Coordinates(p.coordinates()).c_str(),
                      Counts(p.counts()).c_str());
        }
      }
      std::printf("study %s %s: %d of %" PRId64 " runs ended (%s)\n", study.id().c_str(),
                  granq::v1::RunState_Name(study.state()).c_str(),
                  study.counts().succeeded() + study.counts().failed() + study.counts().cancelled(),
                  study.runs(), Counts(study.counts()).c_str());
    }
    std::fflush(stdout);
    first = false;
    if (Ended(study.state())) return StudyExitCode(study.state());
    last = std::move(study);
    usleep(static_cast<useconds_t>(pause * 1e6));
    pause = std::min(2.0, pause * 1.5);
  }
}

int StudySubmit(Context& c, const Arguments& a) {
  granq::v1::SubmitStudyRequest request;
  std::string error;
  if (!granq::wire::ReadStudySpecFile(a.spec_path, request.mutable_study(), &error)) {
    std::fprintf(stderr, "granq study submit: %s\n", error.c_str());
    return 2;
  }
  request.set_request_id(NewRequestId());  // a retry returns the study the first try made
  granq::v1::Study study;
  const grpc::Status status = SubmitWithRetry(c, request, &study, &Stub::SubmitStudy);
  if (!status.ok()) return Fail(status, c.server);
  if (c.json && !a.watch) {
    std::printf("%s\n", Json(study).c_str());
  } else if (!c.json) {
    std::printf("submitted study %s (%s): %d points x %d replicas = %" PRId64 " runs\n",
                study.id().c_str(), granq::v1::RunState_Name(study.state()).c_str(), study.points(),
                study.replicas(), study.runs());
  }
  return a.watch ? WatchStudy(c, study.id()) : 0;
}

int StudyList(Context& c) {
  granq::v1::ListStudiesRequest request;
  granq::v1::ListStudiesResponse all;
  do {
    grpc::ClientContext ctx;
    c.Prepare(ctx);
    granq::v1::ListStudiesResponse page;
    if (auto s = c.stub->ListStudies(&ctx, request, &page); !s.ok()) return Fail(s, c.server);
    for (auto& study : *page.mutable_studies()) *all.add_studies() = std::move(study);
    request.set_page_token(page.next_page_token());
  } while (!request.page_token().empty());
  if (c.json) {
    std::printf("%s\n", Json(all).c_str());
    return 0;
  }
  std::printf("%-14s %-10s %6s %7s %9s %6s  %s\n", "STUDY", "STATE", "POINTS", "RUNS", "SUCCEEDED",
              "FAILED", "NAME");
  for (const auto& s : all.studies()) {
    std::printf("%-14s %-10s %6d %7" PRId64 " %9d %6d  %s\n", s.id().c_str(),
                granq::v1::RunState_Name(s.state()).c_str(), s.points(), s.runs(),
                s.counts().succeeded(), s.counts().failed(), s.spec().name().c_str());
  }
  return 0;
}

int StudyShowOrCancel(Context& c, const Arguments& a, bool cancel) {
  granq::v1::Study study;
  grpc::Status s;
  if (cancel) {
    grpc::ClientContext ctx;
    c.Prepare(ctx);
    granq::v1::CancelStudyRequest request;
    request.set_study_id(a.study_id);
    s = c.stub->CancelStudy(&ctx, request, &study);
  } else {
    s = GetStudy(c, a.study_id, &study);
  }
  if (!s.ok()) return Fail(s, c.server);
  if (c.json) {
    std::printf("%s\n", Json(study).c_str());
  } else if (cancel) {
    std::printf("cancelling study %s (was %s; its runs not yet ended are cancelled)\n",
                study.id().c_str(), granq::v1::RunState_Name(study.state()).c_str());
  } else {
    PrintStudyHeader(study);
    PrintPointTable(study);
  }
  return 0;
}

// granq study report: the study's results (GetStudyResults; partial while it runs) written by
// the report writer granq-sim --study uses too (report/study_report.h).
int StudyReport(Context& c, const Arguments& a) {
  granq::v1::Study study;
  if (auto s = GetStudy(c, a.study_id, &study); !s.ok()) return Fail(s, c.server);
  granq::v1::StudyResults results;
  {
    grpc::ClientContext ctx;
    c.Prepare(ctx);
    granq::v1::GetStudyResultsRequest request;
    request.set_study_id(a.study_id);
    if (auto s = c.stub->GetStudyResults(&ctx, request, &results); !s.ok())
      return Fail(s, c.server);
  }
  granq::report::ReportOutcome outcome;
  try {
    outcome = granq::report::WriteStudyReport(a.out, study.spec(), results);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "granq study report: %s\n", e.what());
    return 1;
  }
  int runs = 0;
  for (const auto& p : results.points()) runs += p.replicas();
  if (c.json) {
    std::printf(
        "{\"study\": \"%s\", \"state\": \"%s\", \"dir\": %s, \"points\": %d, "
        "\"runs\": %d, \"figures\": %s, \"files\": %zu}\n",
        study.id().c_str(), granq::v1::RunState_Name(results.state()).c_str(),
        granq::wire::JsonString(a.out).c_str(), results.points_size(), runs,
        outcome.figures_complete ? "true" : "false", outcome.files.size());
  } else {
    std::printf(
        "wrote the report of study %s (%s; %d points, %d runs succeeded) to %s/: "
        "report.html, summary.csv, runs.csv, points/%s\n",
        study.id().c_str(), granq::v1::RunState_Name(results.state()).c_str(),
        results.points_size(), runs, a.out.c_str(), outcome.figures_complete ? ", figures/" : "");
    if (!Ended(results.state())) {
      std::printf(
          "the study is still %s: the report covers the runs that have succeeded so "
          "far\n",
          granq::v1::RunState_Name(results.state()).c_str());
    }
  }
  if (!outcome.figures_complete) {
    std::fprintf(stderr, "granq study report: written without (some) figures: %s\n",
                 outcome.figures_problem.c_str());
    return 12;
  }
  return 0;
}

// A bash completion of the verbs and of each verb's flags, from the parser itself.
std::string BashCompletion(const CLI::App& app) {
  std::string verbs, cases;
  for (const CLI::App* verb : app.get_subcommands({})) {
    verbs += verb->get_name() + " ";
    std::string flags;
    // A verb with verbs of its own (study): those, and all of their flags.
    std::vector<const CLI::App*> parts = {verb};
    for (const CLI::App* sub : verb->get_subcommands({})) {
      flags += sub->get_name() + " ";
      parts.push_back(sub);
    }
    std::set<std::string> seen;
    for (const CLI::App* part : parts) {
      for (const CLI::Option* o : part->get_options()) {
        for (const auto& name : o->get_lnames()) {
          if (name != "help" && name != "help-all" && seen.insert(name).second) {
            flags += "--" + name + " ";
          }
        }
      }
    }
    cases += "    " + verb->get_name() + ") words=\"" + flags + "$global\" ;;\n";
  }
  return "# bash completion for granq: source it, or install it as\n"
         "# /usr/share/bash-completion/completions/granq\n"
         "_granq() {\n"
         "  local cur=${COMP_WORDS[COMP_CWORD]} verb= words i\n"
         "  local global=\"--server --token --tls-ca --json --help\"\n"
         "  for ((i = 1; i < COMP_CWORD; i++)); do\n"
         "    case ${COMP_WORDS[i]} in\n"
         "      --server|--token|--tls-ca) ((i++)) ;;\n"
         "      -*) ;;\n"
         "      *) verb=${COMP_WORDS[i]}; break ;;\n"
         "    esac\n"
         "  done\n"
         "  case $verb in\n" +
         cases + "    *) words=\"" + verbs +
         "$global --version --help-all\" ;;\n"
         "  esac\n"
         "  COMPREPLY=($(compgen -W \"$words\" -- \"$cur\"))\n"
         "  [[ $cur == -* || -n $verb ]] || return 0\n"
         "  [[ ${#COMPREPLY[@]} -gt 0 ]] || COMPREPLY=($(compgen -f -- \"$cur\"))\n"
         "}\n"
         "complete -o default -F _granq granq\n";
}

}  // namespace

int RunCli(const std::vector<std::string>& all) {
  Context c;
  const char* env_server = std::getenv("GRANQ_SERVER");
  c.server = env_server != nullptr && *env_server != '\0' ? env_server : "127.0.0.1:50051";
  if (const char* t = std::getenv("GRANQ_TOKEN")) c.token = t;
  std::string tls_ca;
  if (const char* ca = std::getenv("GRANQ_TLS_CA")) tls_ca = ca;

  CLI::App app{"granq: submit runs to granqd, follow them live, fetch their results.", "granq"};
  app.set_version_flag("--version", granq::cli::VersionLine("granq"), "print the version and exit");
  app.set_help_all_flag("--help-all", "print the help of every verb and exit");
  app.require_subcommand(1, 1);
  app.fallthrough();  // global options after the verb, too
  app.footer(kExitCodes);
  app.add_option("--server", c.server, "granqd's gRPC address HOST:PORT")
      ->capture_default_str()
      ->type_name("HOST:PORT");
  app.add_option("--token", c.token, "bearer token of the user (granqd add-token prints one)")
      ->type_name("TOKEN");
  app.add_option("--tls-ca", tls_ca, "connect with TLS, trusting this CA certificate (PEM)")
      ->type_name("FILE");
  app.add_flag("--json", c.json, "print protobuf JSON (zero values too; streams: a line each)");

  Arguments a;
  auto* submit =
      app.add_subcommand("submit", "submit a run (spec: protobuf JSON, docs/interfaces.md)");
  submit->add_option("SPEC", a.spec_path, "the run spec, a JSON file")->required();
  submit->add_flag("--watch", a.watch, "follow the run's telemetry until it ends (as watch)");
  auto* list = app.add_subcommand("list", "your runs (all runs for an admin), newest first");
  list->add_option("--state", a.state, "only runs in this state")
      ->check(CLI::IsMember({"QUEUED", "RUNNING", "SUCCEEDED", "FAILED", "CANCELLED"}));
  auto* show = app.add_subcommand("show", "one run: state, progress, Coulomb parameters, warnings");
  auto* watch =
      app.add_subcommand("watch", "live telemetry, a line per sample, until the run ends");
  watch->add_option("--from", a.from_seq, "first sample to show (its seq)")
      ->check(
          [](const std::string& v) -> std::string {
            return !v.empty() && v[0] != '-' ? "" : "must be a sequence number >= 0";
          },
          "SEQ >= 0")
      ->capture_default_str();
  auto* cancel = app.add_subcommand("cancel", "cancel a queued or running run");
  auto* telemetry = app.add_subcommand("telemetry", "every stored telemetry sample as CSV");
  telemetry->add_option("--csv", a.csv, "the CSV file to write")->required()->type_name("FILE");
  auto* rdf = app.add_subcommand("rdf", "the run's g(r) (seed eqs. 3.14-3.15), as CSV");
  rdf->add_option("--csv", a.csv, "write to this file instead of stdout")->type_name("FILE");
  rdf->add_option("--frame", a.frame,
                  "an earlier frame: the average as it stood at that g(r) sample (0 = first); "
                  "-1 = the latest")
      ->check(CLI::Range(-1, 1 << 30))
      ->capture_default_str();
  auto* snapshot = app.add_subcommand("snapshot", "a snapshot as extended XYZ (for ASE and OVITO)");
  snapshot->add_option("--index", a.index, "which snapshot (granq show lists them); -1 = latest")
      ->check(CLI::Range(-1, 1000000000))
      ->capture_default_str();
  snapshot->add_option("--xyz", a.xyz, "the file to write")->required()->type_name("FILE");
  auto* plot = app.add_subcommand("plot", "T(t) with Haff's law, rates, Gamma and g(r) (gnuplot)");
  plot->add_option("--out", a.out, "the image: .png, .svg or .pdf")
      ->required()
      ->type_name("FILE")
      ->check(
          [](const std::string& path) -> std::string {
            for (const char* ext : {".png", ".svg", ".pdf"}) {
              const std::string e = ext;
              if (path.size() > e.size() && path.compare(path.size() - e.size(), e.size(), e) == 0)
                return "";
            }
            return "must end in .png, .svg or .pdf";
          },
          "FILE.png|FILE.svg|FILE.pdf");
  for (CLI::App* verb : {show, watch, cancel, telemetry, rdf, snapshot, plot}) {
    verb->add_option("RUN", a.run_id, "the run's id (granq list shows them)")->required();
  }
  auto* completion =
      app.add_subcommand("completion", "print a bash completion script for granq and exit");
  auto* study =
      app.add_subcommand("study", "studies: many runs over a grid of parameters (docs/studies.md)");
  study->require_subcommand(1, 1);
  study->fallthrough();
  auto* study_submit = study->add_subcommand(
      "submit", "STUDY.json [--watch]: submit a study (StudySpec JSON, docs/studies.md)");
  study_submit->add_option("STUDY", a.spec_path, "the study, a JSON file")
      ->required()
      ->type_name("STUDY.json");
  study_submit->add_flag("--watch", a.watch,
                         "print the progress of each point until the study ends (as study watch)");
  auto* study_list = study->add_subcommand("list", "your studies (all for an admin), newest first");
  auto* study_show =
      study->add_subcommand("show", "ID: one study: state, run counts, and a line per point");
  auto* study_watch = study->add_subcommand(
      "watch", "ID: progress per point until the study ends; exit 10 if it FAILED");
  auto* study_cancel =
      study->add_subcommand("cancel", "ID: cancel every run of the study not yet ended");
  auto* study_report = study->add_subcommand(
      "report", "ID --out DIR: the study's report: CSV, SVG figures (gnuplot), report.html");
  study_report->add_option("--out", a.out, "the report's directory (created)")
      ->required()
      ->type_name("DIR");
  for (CLI::App* verb : {study_show, study_watch, study_cancel, study_report}) {
    verb->add_option("ID", a.study_id, "the study's id (granq study list shows them)")->required();
  }
  for (CLI::App* verb :
       {study_submit, study_list, study_show, study_watch, study_cancel, study_report}) {
    verb->fallthrough();
  }

  std::vector<std::string> reversed(all.rbegin(), all.rend());  // CLI11 parses from the back
  try {
    app.parse(reversed);
  } catch (const CLI::ParseError& e) {
    // An unknown verb gets its own message: CLI11 would only say that it was not expected.
    if (granq::cli::ParsedVerb(app).empty()) {
      for (size_t i = 0; i < all.size(); ++i) {
        const std::string& word = all[i];
        if (word == "--server" || word == "--token" || word == "--tls-ca") {
          ++i;
        } else if (word.empty() || word[0] != '-') {
          std::fprintf(stderr,
                       "granq: unknown verb %s (verbs: %s)\nRun 'granq --help' for "
                       "the options.\n",
                       word.c_str(), kVerbList);
          return 2;
        }
      }
    }
    if (all.empty()) {
      std::fputs(app.help().c_str(), stderr);
      return 2;
    }
    return granq::cli::ReportParse(app, e);
  }
  if (completion->parsed()) {
    std::fputs(BashCompletion(app).c_str(), stdout);
    return 0;
  }

  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  if (!tls_ca.empty()) {
    std::ifstream in(tls_ca);
    if (!in) {
      std::fprintf(stderr, "granq: --tls-ca: cannot read %s\n", tls_ca.c_str());
      return 2;
    }
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    credentials = grpc::SslCredentials(ssl);
  }
  // The message size limits granqd uses too (a FULL GetRun of a large inline spec fits).
  grpc::ChannelArguments channel_args;
  channel_args.SetMaxReceiveMessageSize(granq::v1::kMaxReplyBytes);
  channel_args.SetMaxSendMessageSize(granq::v1::kMaxRequestBytes);
  c.channel = grpc::CreateCustomChannel(c.server, credentials, channel_args);
  c.stub = granq::v1::Simulation::NewStub(c.channel);

  if (study->parsed()) {
    if (study_submit->parsed()) return StudySubmit(c, a);
    if (study_list->parsed()) return StudyList(c);
    if (study_show->parsed()) return StudyShowOrCancel(c, a, false);
    if (study_cancel->parsed()) return StudyShowOrCancel(c, a, true);
    if (study_watch->parsed()) return WatchStudy(c, a.study_id);
    return StudyReport(c, a);
  }
  if (submit->parsed()) return Submit(c, a);
  if (list->parsed()) return List(c, a);
  if (show->parsed()) return ShowOrCancel(c, a, false);
  if (cancel->parsed()) return ShowOrCancel(c, a, true);
  if (watch->parsed()) return Watch(c, a.run_id, a.from_seq);
  if (telemetry->parsed()) return Telemetry(c, a);
  if (rdf->parsed()) return Rdf(c, a);
  if (snapshot->parsed()) return SnapshotVerb(c, a);
  return Plot(c, a.run_id, a.out);
}

}  // namespace granq::client
