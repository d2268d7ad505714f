// granqd: the granq simulation daemon (docs/service.md).
//   granqd [--listen ADDR] [--data-dir DIR] [--workers K]
// Defaults: 127.0.0.1:50051, ./granq-data, one worker per core. Serves granq.v1.Simulation, the
// standard gRPC health service and server reflection. One daemon per data dir (a lock) and per
// port (no SO_REUSEPORT). SIGTERM/SIGINT: health NOT_SERVING, running runs checkpointed and
// requeued, then the server stops (2 s grace for streams). SIGHUP re-reads the tokens file.
#include <arpa/inet.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <pthread.h>
#include <signal.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <variant>

#include "granq/cli/command_line.h"
#include "granq/cli/openmp_waits.h"
#include "granq/formats/files.h"
#include "granq/v1/wire_limits.h"
#include "http/http_server.h"
#include "service/auth.h"
#include "service/job_manager.h"
#include "service/log.h"
#include "service/simulation_service.h"
#include "service/slurm_executor.h"

namespace {

namespace fs = std::filesystem;

// The footer of `granqd --help`.
constexpr char kFooter[] =
    "Signals: SIGTERM/SIGINT checkpoint the running runs and stop; SIGHUP re-reads --tokens.\n"
    "Exit codes: 0 stopped on a signal; 1 could not start (port taken, data dir locked or\n"
    "unreadable); 2 bad usage.\n"
    "Operator's guide: docs/service.md.";
struct Options {
  std::string tokens;
  std::string tls_cert, tls_key;
  int64_t max_queued = 1000, max_running = 0, max_particles = 0, max_steps = 0;
  int64_t max_streams_per_user = 64, max_streams = 1024, min_free_mb = 100;
  std::string listen = "127.0.0.1:50051";
  std::string data_dir = "granq-data";
  int workers = 0;
  std::string http;  // HOST:PORT, empty = off
  std::string executor = "local";
  std::string shared_dir, slurm_partition, slurm_account, slurm_extra, slurm_worker;
  int max_requeue = 3;
};

bool IsLoopback(const std::string& address) {
  const auto colon = address.rfind(':');
  if (colon == std::string::npos) return false;
  const std::string host = address.substr(0, colon);
  if (host == "localhost" || host == "[::1]") return true;
  in_addr ip{};
  return inet_pton(AF_INET, host.c_str(), &ip) == 1 && (ntohl(ip.s_addr) >> 24) == 127;
}

// granqd add-token USER [--admin] --tokens FILE: appends the hash, prints the token once.
int AddToken(const std::string& user, const std::string& file, bool admin) {
  try {
    const std::string token = granq::server::Authenticator::AddToken(file, user, admin);
    std::printf("%s\n", token.c_str());
    std::fprintf(stderr,
                 "granqd: added %s %s to %s; the token above is shown only now. Send SIGHUP to a "
                 "running granqd to load it.\n",
                 admin ? "admin" : "user", user.c_str(), file.c_str());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "granqd add-token: %s\n", e.what());
    return 1;
  }
}

// A validator for the integer limits: "must be an integer in [0, MAX] (0 = WHAT)".
CLI::Validator Limit(long long max, const char* max_text, const char* zero) {
  return CLI::Validator(
      [=](std::string& v) -> std::string {
        char* end = nullptr;
        const long long k = std::strtoll(v.c_str(), &end, 10);
        if (v.empty() || *end != '\0' || k < 0 || k > max) {
          return std::string("must be an integer in [0, ") + max_text + "] (0 = " + zero + ")";
        }
        return "";
      },
      std::string("0..") + max_text);
}

// The daemon's options, or the exit code when it must not start (help, version, bad usage).
std::variant<Options, int> Parse(int argc, char** argv) {
  Options o;
  CLI::App app{
      "granqd: the granq simulation daemon. Serves granq.v1.Simulation over gRPC (with "
      "the standard health and reflection services), keeps its runs in SQLite under "
      "--data-dir, and resumes them after a restart.",
      "granqd"};
  app.set_version_flag("--version", granq::cli::VersionLine("granqd"),
                       "print the version and exit");
  app.footer(kFooter);
  app.add_option("--listen", o.listen, "gRPC address; only loopback addresses without --tokens")
      ->capture_default_str()
      ->type_name("HOST:PORT");
  app.add_option("--data-dir", o.data_dir, "the SQLite job store and the run files")
      ->capture_default_str()
      ->type_name("DIR");
  app.add_option("--workers", o.workers,
                 "the local executor's core budget: runs are packed by resources.cores "
                 "(default: cores)")
      ->check(CLI::Range(1, 1024))
      ->type_name("K");
  app.add_option("--executor", o.executor,
                 "where runs execute: local (threads of granqd) or slurm (batch jobs; "
                 "docs/slurm.md)")
      ->check(CLI::IsMember({"local", "slurm"}))
      ->capture_default_str();
  app.add_option("--shared-dir", o.shared_dir,
                 "slurm: a directory at the same path on this host and the compute nodes, "
                 "where jobs write their journals (required with --executor slurm)")
      ->type_name("DIR");
  app.add_option("--slurm-partition", o.slurm_partition, "slurm: sbatch --partition")
      ->type_name("NAME");
  app.add_option("--slurm-account", o.slurm_account, "slurm: sbatch --account")->type_name("NAME");
  app.add_option("--slurm-extra", o.slurm_extra,
                 "slurm: more sbatch arguments, separated by spaces (no shell: no quoting)")
      ->type_name("ARGS");
  app.add_option("--slurm-worker", o.slurm_worker,
                 "slurm: granq-sim as the compute nodes see it (default: the one beside granqd)")
      ->type_name("PATH");
  app.add_option("--max-requeue", o.max_requeue,
                 "slurm: resubmissions of a failed job (from its last checkpoint) before the run "
                 "fails")
      ->check(CLI::Range(0, 100))
      ->capture_default_str();
  app.add_option("--tokens", o.tokens,
                 "bearer tokens, a 'USER ROLE SHA256HEX' line each (re-read on SIGHUP); "
                 "without it every call is the one local user")
      ->type_name("FILE");
  app.add_option("--tls-cert", o.tls_cert, "serve TLS: PEM certificate chain (with --tls-key)")
      ->type_name("FILE");
  app.add_option("--tls-key", o.tls_key, "serve TLS: PEM private key (with --tls-cert)")
      ->type_name("FILE");
  app.add_option("--http", o.http,
                 "metrics, the JSON/SSE API and the dashboard on [HOST:]PORT (HOST 127.0.0.1 "
                 "unless given; others need --tokens); default off")
      ->type_name("[HOST:]PORT");
  const long long k12 = 1'000'000'000'000LL, k6 = 1'000'000LL;
  app.add_option("--max-queued-per-user", o.max_queued, "runs a user may have queued")
      ->check(Limit(k12, "10^12", "no limit"))
      ->capture_default_str();
  app.add_option("--max-running-per-user", o.max_running, "runs of a user running at once")
      ->check(Limit(k12, "10^12", "no limit"))
      ->capture_default_str();
  app.add_option("--max-particles", o.max_particles, "particles per run")
      ->check(Limit(k12, "10^12", "no limit"))
      ->capture_default_str();
  app.add_option("--max-steps", o.max_steps, "steps per run")
      ->check(Limit(k12, "10^12", "no limit"))
      ->capture_default_str();
  app.add_option("--max-streams-per-user", o.max_streams_per_user,
                 "telemetry streams of a user open at once (gRPC and SSE together)")
      ->check(Limit(k6, "10^6", "no limit"))
      ->capture_default_str();
  app.add_option("--max-streams", o.max_streams, "telemetry streams open at once, all users")
      ->check(Limit(k6, "10^6", "no limit"))
      ->capture_default_str();
  app.add_option("--min-free-mb", o.min_free_mb,
                 "refuse new runs, and pause writing ones, below this much free space in the "
                 "data dir's file system")
      ->check(Limit(k12, "10^12", "no floor"))
      ->capture_default_str();
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "operator log on stderr: debug, info, warning, error")
      ->capture_default_str();

  // granqd add-token USER [--admin] --tokens FILE
  auto* add_token = app.add_subcommand(
      "add-token",
      "append USER's new token (its SHA-256) to FILE, created or kept at mode 0600, and print "
      "the token once; SIGHUP makes a running granqd load it");
  std::string user, token_file;
  bool admin = false;
  add_token->add_option("USER", user, "the user name the token stands for")->required();
  add_token->add_option("--tokens", token_file, "the tokens file")->required()->type_name("FILE");
  add_token->add_flag("--admin", admin, "an admin token (sees and cancels every user's runs)");
  add_token->footer("Exit codes: 0 added; 1 the file cannot be written; 2 bad usage.");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return granq::cli::ReportParse(app, e);
  }
  if (add_token->parsed()) return AddToken(user, token_file, admin);
  const auto level = granq::server::ParseLogLevel(log_level);
  if (!level) {
    std::fprintf(stderr, "granqd: --log-level = %s: must be debug, info, warning or error\n",
                 log_level.c_str());
    return 2;
  }
  granq::server::SetLogLevel(*level);
  if (!o.http.empty() && o.http.find(':') == std::string::npos) o.http = "127.0.0.1:" + o.http;
  if (!IsLoopback(o.listen) && o.tokens.empty()) {
    std::fprintf(stderr,
                 "granqd: refusing to listen on %s: without --tokens granqd serves only "
                 "loopback addresses (127.0.0.1, localhost, [::1])\n",
                 o.listen.c_str());
    return 2;
  }
  if (!o.http.empty()) {
    const auto colon = o.http.rfind(':');
    char* end = nullptr;
    const long port = std::strtol(o.http.c_str() + colon + 1, &end, 10);
    if (colon == 0 || *end != '\0' || end == o.http.c_str() + colon + 1 || port < 0 ||
        port > 65535) {
      std::fprintf(stderr, "granqd: --http = %s: must be PORT or HOST:PORT, PORT in [0, 65535]\n",
                   o.http.c_str());
      return 2;
    }
    if (!IsLoopback(o.http) && o.tokens.empty()) {
      std::fprintf(stderr,
                   "granqd: refusing HTTP on %s: without --tokens granqd serves only loopback "
                   "addresses (127.0.0.1, localhost, [::1])\n",
                   o.http.c_str());
      return 2;
    }
  }
  if (o.tls_cert.empty() != o.tls_key.empty()) {
    std::fprintf(stderr, "granqd: --tls-cert and --tls-key go together\n");
    return 2;
  }
  if (o.workers == 0) o.workers = std::max(1u, std::thread::hardware_concurrency());
  if (o.executor == "slurm" && o.shared_dir.empty()) {
    std::fprintf(stderr,
                 "granqd: --executor slurm needs --shared-dir DIR, a directory that the compute "
                 "nodes see at the same path\n");
    return 2;
  }
  if (o.executor != "slurm" &&
      (!o.shared_dir.empty() || !o.slurm_partition.empty() || !o.slurm_account.empty() ||
       !o.slurm_extra.empty() || !o.slurm_worker.empty())) {
    std::fprintf(stderr, "granqd: --shared-dir and --slurm-* options need --executor slurm\n");
    return 2;
  }
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  granq::EnsureOpenMpWaits(argv);  // libgomp's spin count, before any OpenMP region
  const auto parsed = Parse(argc, argv);
  if (const int* code = std::get_if<int>(&parsed)) return *code;
  const Options* options = &std::get<Options>(parsed);
  // Signals are taken by one thread with sigwait; block them everywhere else first.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  try {
    granq::server::ManagerOptions manager_options;
    manager_options.data_dir = options->data_dir;
    manager_options.workers = options->workers;
    manager_options.max_queued_per_user =
        static_cast<int>(std::min<int64_t>(options->max_queued, 1 << 30));
    manager_options.max_running_per_user =
        static_cast<int>(std::min<int64_t>(options->max_running, 1 << 30));
    manager_options.max_particles = options->max_particles;
    manager_options.max_steps = options->max_steps;
    manager_options.max_streams_per_user = static_cast<int>(options->max_streams_per_user);
    manager_options.max_streams = static_cast<int>(options->max_streams);
    manager_options.min_free_bytes = options->min_free_mb * 1'000'000;
    if (options->executor == "slurm") {
      granq::server::SlurmOptions slurm;
      slurm.shared_dir = fs::absolute(options->shared_dir);
      slurm.partition = options->slurm_partition;
      slurm.account = options->slurm_account;
      std::istringstream words(options->slurm_extra);
      for (std::string word; words >> word;) slurm.extra.push_back(word);
      slurm.max_requeue = options->max_requeue;
      slurm.worker = options->slurm_worker.empty()
                         ? fs::read_symlink("/proc/self/exe").parent_path() / "granq-sim"
                         : fs::path(options->slurm_worker);
      granq::server::SlurmExecutor(slurm).CheckCluster();  // fails fast, with the reason
      manager_options.executor = [slurm] {
        return std::make_unique<granq::server::SlurmExecutor>(slurm);
      };
    }
    granq::server::JobManager manager(manager_options);
    std::unique_ptr<granq::server::Authenticator> authenticator =
        options->tokens.empty() ? std::make_unique<granq::server::Authenticator>()
                                : std::make_unique<granq::server::Authenticator>(options->tokens);
    granq::server::Metrics metrics;
    manager.store().SetWriteObserver(
        [&metrics](double seconds) { metrics.ObserveCommit(seconds); });
    granq::server::SimulationService service(manager, *authenticator, &metrics);
    std::unique_ptr<granq::server::HttpServer> http;
    if (!options->http.empty()) {
      const auto colon = options->http.rfind(':');
      std::string host = options->http.substr(0, colon);
      if (host.size() > 2 && host.front() == '[' && host.back() == ']')
        host = host.substr(1, host.size() - 2);
      // Room for every event stream the node allows, and as many threads for other requests.
      const size_t http_threads =
          options->max_streams > 0 ? static_cast<size_t>(options->max_streams) + 64 : 4096;
      http = std::make_unique<granq::server::HttpServer>(manager, *authenticator, metrics,
                                                         http_threads);
      std::string error;
      if (!http->Bind(host, std::atoi(options->http.c_str() + colon + 1), &error)) {
        std::fprintf(stderr, "granqd: %s\n", error.c_str());
        return 1;
      }
    }

    grpc::EnableDefaultHealthCheckService(true);
    grpc::reflection::InitProtoReflectionServerBuilderPlugin();
    grpc::ServerBuilder builder;
    int port = 0;
    std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
    if (!options->tls_cert.empty()) {
      grpc::SslServerCredentialsOptions ssl;
      ssl.pem_key_cert_pairs.push_back(
          {granq::ReadFile(options->tls_key), granq::ReadFile(options->tls_cert)});
      credentials = grpc::SslServerCredentials(ssl);
    } else if (!IsLoopback(options->listen)) {
      std::fprintf(stderr,
                   "granqd: warning: tokens cross the network in clear without TLS "
                   "(--tls-cert/--tls-key)\n");
    }
    builder.AddListeningPort(options->listen, credentials, &port);
    builder.RegisterService(&service);
    // One daemon per port: without SO_REUSEPORT a second granqd fails to bind instead of
    // taking half the connections.
    builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
    // The limits every client shares (granq/v1/wire_limits.h).
    builder.SetMaxReceiveMessageSize(granq::v1::kMaxRequestBytes);
    builder.SetMaxSendMessageSize(granq::v1::kMaxReplyBytes);
    std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
    if (!server || port == 0) {
      granq::server::Log(granq::server::LogLevel::kError,
                         "cannot listen on %s (is another granqd serving that port?)",
                         options->listen.c_str());
      return 1;
    }
    manager.Start();
    granq::server::Log(
        granq::server::LogLevel::kInfo, "serving on %s (data dir %s, %s executor%s, granq %s)",
        options->listen.c_str(), options->data_dir.c_str(), options->executor.c_str(),
        options->executor == "local" ? (", " + std::to_string(options->workers) + " cores").c_str()
                                     : (", shared dir " + options->shared_dir).c_str(),
        GRANQ_VERSION);
    if (http) {
      http->Start();
      granq::server::Log(granq::server::LogLevel::kInfo,
                         "HTTP (metrics, API, dashboard) on http://%s:%d/",
                         options->http.substr(0, options->http.rfind(':')).c_str(), http->port());
    }

    int signal_number = 0;
    while (true) {
      sigwait(&signals, &signal_number);
      if (signal_number != SIGHUP) break;
      if (!authenticator->enabled()) continue;
      const auto reloaded = authenticator->Reload();
      if (reloaded.ok()) {
        granq::server::Log(granq::server::LogLevel::kInfo, "SIGHUP: %zu token(s) loaded from %s",
                           authenticator->size(), options->tokens.c_str());
        service.TokensReloaded();  // streams of revoked tokens end now
      } else {
        granq::server::Log(granq::server::LogLevel::kWarning,
                           "SIGHUP: tokens NOT reloaded, keeping the %zu loaded before: %s",
                           authenticator->size(), reloaded.message.c_str());
      }
    }
    granq::server::Log(granq::server::LogLevel::kInfo, "%s: shutting down",
                       signal_number == SIGTERM ? "SIGTERM" : "SIGINT");
    server->GetHealthCheckService()->SetServingStatus(false);
    if (http) http->Stop();
    manager.Shutdown();  // checkpoints and requeues running runs
    server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
    granq::server::Log(granq::server::LogLevel::kInfo, "stopped");
    return 0;
  } catch (const std::exception& e) {
    granq::server::Log(granq::server::LogLevel::kError, "%s", e.what());
    return 1;
  }
}
