#include "cli.h"

#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/time_util.h>
#include <grpcpp/grpcpp.h>
#include <sys/wait.h>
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

#include "granq/io/output_directory.h"
#include "granq/observe/radial_distribution.h"
#include "granq/observe/snapshot.h"
#include "granq/observe/telemetry.h"
#include "granq/run_driver.h"
#include "granq/simulation.h"
#include "granq/v1/simulation_service.grpc.pb.h"
#include "granq/v1/wire_limits.h"
#include "service/proto_convert.h"
#include "spec/convert.h"
#include "spec/spec_json.h"
#include "spec/validate.h"

namespace granq::client {
namespace {

using granq::server::FromProto;
using granq::v1::Run;

constexpr char kUsage[] = R"(usage: granq [--server HOST:PORT] [--json] VERB ...
  submit SPEC.json [--watch]     submit a run (spec in protobuf JSON); --watch follows it
  list [--state STATE]           your runs, newest first (QUEUED, RUNNING, SUCCEEDED, ...)
  show RUN                       one run: state, progress, Coulomb parameters, warnings
  watch RUN [--from SEQ]         live telemetry, one line per sample, until the run ends
  cancel RUN                     cancel a queued or running run
  telemetry RUN --csv FILE       every telemetry sample as CSV
  rdf RUN [--csv FILE]           the run's g(r) (to stdout without --csv)
  snapshot RUN [--index K] --xyz FILE   a snapshot as extended XYZ (default: the latest)
  plot RUN --out FILE.png|FILE.svg     T(t) on log axes with Haff's law, the collision rate
                                 against Enskog's, and g(r), drawn by gnuplot
global: --server (env GRANQ_SERVER, default 127.0.0.1:50051), --token (env GRANQ_TOKEN),
        --tls-ca FILE (env GRANQ_TLS_CA: connect with TLS, trusting this CA), --json
)";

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
  // The run's spec gives the progress of each sample towards its stop condition.
  std::optional<granq::SimulationConfig> config;
  {
    grpc::ClientContext ctx;
    c.Prepare(ctx);
    granq::v1::GetRunRequest request;
    request.set_run_id(run_id);
    Run run;
    if (auto s = c.stub->GetRun(&ctx, request, &run); !s.ok()) return Fail(s, c.server);
    if (granq::spec::ValidateRunSpec(run.spec()).empty()) {
      config = granq::spec::ToSimulationConfig(run.spec());
    }
  }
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
        const double progress = config ? granq::RunProgress(*config, FromProto(s)) : 0.0;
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

std::optional<int64_t> ParseInt(const std::string& text) {
  char* end = nullptr;
  const long long v = std::strtoll(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0') return std::nullopt;
  return v;
}

int CannotWrite(const std::string& path) {
  std::fprintf(stderr, "granq: cannot write %s\n", path.c_str());
  return 1;
}

int Usage(const char* problem);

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

// A string as a JSON string literal.
std::string JsonQuoted(const std::string& text) {
  std::string out = "\"";
  for (unsigned char ch : text) {
    if (ch == '"' || ch == '\\') {
      out += '\\';
      out += static_cast<char>(ch);
    } else if (ch < 0x20) {
      char escaped[8];
      std::snprintf(escaped, sizeof escaped, "\\u%04x", ch);
      out += escaped;
    } else {
      out += static_cast<char>(ch);
    }
  }
  return out + "\"";
}

// A string as a gnuplot single-quoted literal.
std::string GnuplotQuoted(const std::string& text) {
  std::string out = "'";
  for (char ch : text) out += ch == '\'' ? std::string("''") : std::string(1, ch);
  return out + "'";
}

// granq plot: three panels by gnuplot (pngcairo or svg): T(t) on log-log axes with Haff's law
// for the run's parameters, T(t) = T0 / (1 + t/t0)^2 with 1/t0 = (1 - e^2) omega_E(T0) / 6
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
    return Usage("plot: --out must end in .png or .svg");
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
  const granq::SimulationConfig config = granq::spec::ToSimulationConfig(run.spec());
  const double length = granq::BoxLength(config);
  const double n = config.particles / (length * length * length);
  const double nu = n * std::numbers::pi * std::pow(config.diameter, 3) / 6.0;
  const double t0 = samples.front().temperature(), e = config.restitution;
  const double inv_t0 =
      (1 - e * e) * granq::EnskogFrequency(config.diameter, n, nu, t0, config.mass) / 6.0;

  std::string script = "set terminal " + terminal + "\nset output " + GnuplotQuoted(out) + "\n";
  script += "$T << EOD\n";
  char line[256];
  for (const auto& s : samples) {
    const double haff = t0 / std::pow(1 + s.time() * inv_t0, 2);
    std::snprintf(line, sizeof line, "%.10g %.10g %.10g %.10g %.10g %.10g\n", s.time(),
                  s.temperature(), haff, s.collision_rate(), s.enskog_ratio(), s.coupling());
    script += line;
  }
  script += "EOD\n";
  const bool has_rdf = rdf.g_size() > 0;
  if (has_rdf) {
    script += "$G << EOD\n";
    for (int k = 0; k < rdf.g_size(); ++k) {
      std::snprintf(line, sizeof line, "%.10g %.10g\n", rdf.r(k) / config.diameter, rdf.g(k));
      script += line;
    }
    script += "EOD\n";
  }
  std::snprintf(line, sizeof line,
                "N = %lld, {/Symbol n} = %.3g, e_n = %.3g, q = %.3g, T_0 = %.3g, %s",
                static_cast<long long>(config.particles), nu, e, config.charge, t0,
                granq::v1::RunState_Name(run.state()).c_str());
  script += "set multiplot layout 2,2 title " + GnuplotQuoted("run " + run_id + ": " + line) +
            "\nset grid\nset key top right\n";
  // T(t): log-log (t > 0 only), Haff's law dashed. The rates start at the first window (t > 0).
  script +=
      "set logscale xy\nset xlabel 't'\nset ylabel 'granular temperature T'\n"
      "set title 'T(t) and Haff''s law'\nset key bottom left\n"
      "plot $T using ($1 > 0 ? $1 : 1/0):2 with linespoints pt 7 ps 0.4 lw 2 title 'T(t)', "
      "$T using ($1 > 0 ? $1 : 1/0):3 with lines dt 2 lw 2 title "
      "'Haff: T_0 / (1 + t/t_0)^2 (neutral gas)'\n"
      "unset logscale\nset key top right\n";
  script +=
      "set title 'collision rate'\nset ylabel 'collisions per particle and time'\n"
      "plot $T using ($1 > 0 ? $1 : 1/0):4 with lines lw 2 title '{/Symbol w}(t)'\n";
  script +=
      "set title 'against Enskog, and coupling'\nset ylabel '{/Symbol w} / {/Symbol w}_E'\n"
      "set y2label '{/Symbol G}'\nset y2tics\nset ytics nomirror\n"
      "plot $T using ($1 > 0 ? $1 : 1/0):5 with lines lw 2 title '{/Symbol w} / {/Symbol w}_E', "
      "$T using 1:6 axes x1y2 with lines lw 2 title '{/Symbol G}(t)'\n"
      "unset y2tics\nunset y2label\nset ytics mirror\n";
  if (has_rdf) {
    std::snprintf(line, sizeof line, "g(r), %d samples up to t = %.4g", rdf.samples(), rdf.time());
    script += "set title " + GnuplotQuoted(line) +
              "\nset xlabel 'r / d'\nset ylabel 'g(r)'\n"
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
  char messages[] = "/tmp/granq-plot-XXXXXX";
  const int messages_fd = ::mkstemp(messages);
  if (messages_fd < 0) return CannotWrite(messages);
  ::close(messages_fd);
  const std::string command = "gnuplot > /dev/null 2> " + std::string(messages);
  FILE* gnuplot = ::popen(command.c_str(), "w");
  int status = -1;
  if (gnuplot != nullptr) {
    std::fwrite(script.data(), 1, script.size(), gnuplot);
    status = ::pclose(gnuplot);
  }
  std::string said;
  try {
    said = granq::ReadFile(messages);
  } catch (const std::exception&) {
  }
  ::unlink(messages);
  const int code = status >= 0 && WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (code != 0) {
    if (code == 127) {
      std::fprintf(stderr, "granq: plot needs gnuplot (Debian package gnuplot-nox)\n");
    } else {
      std::fprintf(stderr, "granq: plot: gnuplot exited with status %d writing %s%s%s\n", code,
                   out.c_str(), said.empty() ? "" : ":\n", said.c_str());
    }
    std::remove(out.c_str());
    return 1;
  }
  if (c.json) {
    std::printf("{\"run\": \"%s\", \"file\": %s, \"samples\": %zu, \"rdf\": %s}\n", run_id.c_str(),
                JsonQuoted(out).c_str(), samples.size(), has_rdf ? "true" : "false");
  } else {
    std::printf("wrote %s: T(t) with Haff's law, collision rate%s of run %s (%zu samples)\n",
                out.c_str(), has_rdf ? ", g(r)" : "", run_id.c_str(), samples.size());
  }
  return 0;
}

int Usage(const char* problem) {
  std::fprintf(stderr, "granq: %s\n%s", problem, kUsage);
  return 2;
}

}  // namespace

int RunCli(const std::vector<std::string>& all) {
  Context c;
  const char* env_server = std::getenv("GRANQ_SERVER");
  c.server = env_server != nullptr && *env_server != '\0' ? env_server : "127.0.0.1:50051";
  if (const char* t = std::getenv("GRANQ_TOKEN")) c.token = t;
  std::vector<std::string> args;
  std::map<std::string, std::string> flags;  // verb flags with values
  bool watch = false;
  for (size_t i = 0; i < all.size(); ++i) {
    const std::string& a = all[i];
    auto take = [&](const char* name) -> std::optional<std::string> {
      if (i + 1 >= all.size()) return std::nullopt;
      flags[name] = all[++i];
      return flags[name];
    };
    if (a == "-h" || a == "--help" || a == "help") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "--json") {
      c.json = true;
    } else if (a == "--watch") {
      watch = true;
    } else if (a == "--server" || a == "--token" || a == "--tls-ca" || a == "--state" ||
               a == "--from" || a == "--csv" || a == "--xyz" || a == "--index" || a == "--out") {
      if (!take(a.c_str())) return Usage((a + " needs a value").c_str());
    } else if (a.size() > 1 && a[0] == '-') {
      return Usage(("unknown option " + a).c_str());
    } else {
      args.push_back(a);
    }
  }
  if (flags.count("--server")) c.server = flags["--server"];
  if (flags.count("--token")) c.token = flags["--token"];
  if (args.empty()) return Usage("no verb given");
  std::string tls_ca;
  if (const char* ca = std::getenv("GRANQ_TLS_CA")) tls_ca = ca;
  if (flags.count("--tls-ca")) tls_ca = flags["--tls-ca"];
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  if (!tls_ca.empty()) {
    std::ifstream in(tls_ca);
    if (!in) return Usage(("--tls-ca: cannot read " + tls_ca).c_str());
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
  const std::string verb = args[0];
  static const std::set<std::string> kVerbs = {"submit",    "list", "show",     "watch", "cancel",
                                               "telemetry", "rdf",  "snapshot", "plot"};
  if (kVerbs.count(verb) == 0) return Usage(("unknown verb " + verb).c_str());
  auto need_run = [&]() -> std::optional<std::string> {
    if (args.size() < 2) return std::nullopt;
    return args[1];
  };

  if (verb == "submit") {
    if (args.size() < 2) return Usage("submit needs a spec file");
    granq::v1::SubmitRunRequest request;
    std::string error;
    if (!granq::spec::ReadRunSpecFile(args[1], request.mutable_spec(), &error)) {
      std::fprintf(stderr, "granq: %s\n", error.c_str());
      return 2;
    }
    // An idempotency key: a retry after a lost reply returns the run the first try made.
    request.set_request_id(NewRequestId());
    Run run;
    grpc::Status status;
    for (int attempt = 0; attempt < 2; ++attempt) {
      grpc::ClientContext ctx;
      c.Prepare(ctx);
      status = c.stub->SubmitRun(&ctx, request, &run);
      if (status.error_code() != grpc::StatusCode::UNAVAILABLE || attempt > 0) break;
      std::fprintf(stderr,
                   "granq: granqd at %s did not answer (%s); retrying once with the same "
                   "request id %s\n",
                   c.server.c_str(), status.error_message().c_str(), request.request_id().c_str());
      c.channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(30));
    }
    if (!status.ok()) return Fail(status, c.server);
    if (c.json && !watch) {
      std::printf("%s\n", Json(run).c_str());
    } else if (!c.json) {
      std::printf("submitted run %s (%s)\n", run.id().c_str(),
                  granq::v1::RunState_Name(run.state()).c_str());
    }
    return watch ? Watch(c, run.id(), 0) : 0;
  }
  if (verb == "list") {
    granq::v1::ListRunsRequest request;
    if (flags.count("--state")) {
      granq::v1::RunState state;
      if (!granq::v1::RunState_Parse(flags["--state"], &state)) {
        return Usage("--state: one of QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED");
      }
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
  const auto run_id = need_run();
  if (!run_id) return Usage((verb + " needs a run id").c_str());
  if (verb == "show" || verb == "cancel") {
    grpc::ClientContext ctx;
    c.Prepare(ctx);
    Run run;
    grpc::Status s;
    if (verb == "show") {
      granq::v1::GetRunRequest request;
      request.set_run_id(*run_id);
      s = c.stub->GetRun(&ctx, request, &run);
    } else {
      granq::v1::CancelRunRequest request;
      request.set_run_id(*run_id);
      s = c.stub->CancelRun(&ctx, request, &run);
    }
    if (!s.ok()) return Fail(s, c.server);
    if (c.json) {
      std::printf("%s\n", Json(run).c_str());
    } else if (verb == "cancel") {
      std::printf("cancelling run %s (was %s)\n", run.id().c_str(),
                  granq::v1::RunState_Name(run.state()).c_str());
    } else {
      PrintRun(run);
    }
    return 0;
  }
  if (verb == "watch") {
    int64_t from = 0;
    if (flags.count("--from")) {
      auto v = ParseInt(flags["--from"]);
      if (!v || *v < 0) return Usage("--from: a sequence number >= 0");
      from = *v;
    }
    return Watch(c, *run_id, from);
  }
  if (verb == "telemetry") {
    if (!flags.count("--csv")) return Usage("telemetry needs --csv FILE");
    std::ofstream out(flags["--csv"]);
    if (!out) return CannotWrite(flags["--csv"]);
    out << granq::TelemetryCsvHeader() << "\n";
    Run run;
    std::vector<granq::v1::TelemetrySample> samples;
    if (auto s = StoredTelemetry(c, *run_id, &run, &samples); !s.ok()) return Fail(s, c.server);
    for (const auto& sample : samples) out << granq::TelemetryCsvRow(FromProto(sample)) << "\n";
    if (!out) return CannotWrite(flags["--csv"]);
    if (c.json) {
      std::printf("{\"run\": \"%s\", \"file\": %s, \"samples\": %zu}\n", run_id->c_str(),
                  JsonQuoted(flags["--csv"]).c_str(), samples.size());
    } else {
      std::printf("wrote %zu samples to %s\n", samples.size(), flags["--csv"].c_str());
    }
    return 0;
  }
  if (verb == "plot") {
    if (!flags.count("--out")) return Usage("plot needs --out FILE.png or FILE.svg");
    return Plot(c, *run_id, flags["--out"]);
  }
  if (verb == "rdf") {
    grpc::ClientContext ctx;
    c.Prepare(ctx);
    granq::v1::GetRdfRequest request;
    request.set_run_id(*run_id);
    granq::v1::RadialDistribution rdf;
    if (auto s = c.stub->GetRdf(&ctx, request, &rdf); !s.ok()) return Fail(s, c.server);
    granq::RadialDistributionFrame frame;
    frame.r.assign(rdf.r().begin(), rdf.r().end());
    frame.g.assign(rdf.g().begin(), rdf.g().end());
    const std::string csv = granq::RadialDistributionCsv(frame);
    if (c.json) {
      std::printf("%s\n", Json(rdf).c_str());
    } else if (flags.count("--csv")) {
      std::ofstream out(flags["--csv"]);
      if (!(out << csv)) return CannotWrite(flags["--csv"]);
      std::printf("wrote g(r) of run %s (%d samples, step %" PRId64 ") to %s\n", run_id->c_str(),
                  rdf.samples(), rdf.step(), flags["--csv"].c_str());
    } else {
      std::fputs(csv.c_str(), stdout);
    }
    return 0;
  }
  if (verb == "snapshot") {
    if (!flags.count("--xyz")) return Usage("snapshot needs --xyz FILE");
    granq::v1::GetSnapshotRequest request;
    request.set_run_id(*run_id);
    request.set_index(-1);
    if (flags.count("--index")) {
      auto v = ParseInt(flags["--index"]);
      if (!v || *v < 0 || *v > 1000000000) return Usage("--index: a snapshot index >= 0");
      request.set_index(static_cast<int>(*v));
    }
    grpc::ClientContext ctx;
    c.Prepare(ctx);
    auto reader = c.stub->GetSnapshot(&ctx, request);
    granq::v1::SnapshotChunk chunk;
    granq::Snapshot snapshot;
    bool first = true;
    while (reader->Read(&chunk)) {
      if (first) {
        const int64_t n = chunk.info().particles();
        snapshot.step = chunk.info().step();
        snapshot.time = chunk.info().time();
        snapshot.box_length = chunk.box_length();
        snapshot.diameter = chunk.diameter();
        snapshot.position.resize(n, 3);
        snapshot.velocity.resize(n, 3);
        snapshot.angular_velocity.resize(n, 3);
        first = false;
      }
      const int64_t count = chunk.positions_size() / 3;
      for (int64_t i = 0; i < count; ++i) {
        const int64_t p = chunk.first_particle() + i;
        if (p >= snapshot.position.rows()) break;
        for (int k = 0; k < 3; ++k) {
          snapshot.position(p, k) = chunk.positions(3 * i + k);
          snapshot.velocity(p, k) = chunk.velocities(3 * i + k);
          snapshot.angular_velocity(p, k) = chunk.angular_velocities(3 * i + k);
        }
      }
    }
    if (auto s = reader->Finish(); !s.ok()) return Fail(s, c.server);
    std::ofstream out(flags["--xyz"]);
    if (!(out << granq::ToExtendedXyz(snapshot))) return CannotWrite(flags["--xyz"]);
    if (c.json) {
      std::printf("{\"run\": \"%s\", \"index\": %d, \"step\": %" PRId64
                  ", \"time\": %.17g, \"particles\": %td, \"file\": %s}\n",
                  run_id->c_str(), chunk.info().index(), snapshot.step, snapshot.time,
                  static_cast<ptrdiff_t>(snapshot.position.rows()),
                  JsonQuoted(flags["--xyz"]).c_str());
    } else {
      std::printf("wrote snapshot %d of run %s (step %" PRId64 ", %td particles) to %s\n",
                  chunk.info().index(), run_id->c_str(), snapshot.step,
                  static_cast<ptrdiff_t>(snapshot.position.rows()), flags["--xyz"].c_str());
    }
    return 0;
  }
  return Usage(("unknown verb " + verb).c_str());
}

}  // namespace granq::client
