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
#include <optional>
#include <string>
#include <thread>

#include "granq/io/output_directory.h"
#include "granq/v1/wire_limits.h"
#include "http/http_server.h"
#include "service/auth.h"
#include "service/job_manager.h"
#include "service/log.h"
#include "service/simulation_service.h"

namespace {

constexpr char kUsage[] =
    "usage: granqd [--listen HOST:PORT] [--data-dir DIR] [--workers K] [--tokens FILE]\n"
    "       granqd add-token USER [--admin] --tokens FILE\n"
    "  --tls-cert FILE --tls-key FILE   serve TLS (PEM certificate chain and private key)\n"
    "  --tokens    bearer tokens, one 'USER ROLE SHA256HEX' per line (re-read on SIGHUP);\n"
    "              without it every call is the single local user\n"
    "  --max-queued-per-user N (default 1000), --max-running-per-user N, --max-particles N,\n"
    "  --max-steps N: per-user and per-run quotas, 0 = no limit\n"
    "  --max-streams-per-user N (default 64), --max-streams N (default 1024): telemetry\n"
    "              streams open at once (gRPC and SSE together), 0 = no limit\n"
    "  --min-free-mb N  refuse new runs (and refuse to start) while the data dir's file\n"
    "              system has less than N MB free (default 100; 0 = never)\n"
    "  --log-level debug|info|warning|error   operator log on stderr (default info)\n"
    "  --listen    address to serve on (default 127.0.0.1:50051); only loopback addresses\n"
    "              until authentication is configured\n"
    "  --data-dir  where the SQLite job store and run files live (default ./granq-data)\n"
    "  --workers   runs simulated at once, one core each (default: the number of cores)\n"
    "  --http      [HOST:]PORT for metrics, the JSON/SSE API and the dashboard (default off;\n"
    "              HOST defaults to 127.0.0.1; other hosts need --tokens, as --listen)\n";

struct Options {
  std::string tokens;
  std::string tls_cert, tls_key;
  int64_t max_queued = 1000, max_running = 0, max_particles = 0, max_steps = 0;
  int64_t max_streams_per_user = 64, max_streams = 1024, min_free_mb = 100;
  std::string listen = "127.0.0.1:50051";
  std::string data_dir = "granq-data";
  int workers = 0;
  std::string http;  // HOST:PORT, empty = off
};

bool IsLoopback(const std::string& address) {
  const auto colon = address.rfind(':');
  if (colon == std::string::npos) return false;
  const std::string host = address.substr(0, colon);
  if (host == "localhost" || host == "[::1]") return true;
  in_addr ip{};
  return inet_pton(AF_INET, host.c_str(), &ip) == 1 && (ntohl(ip.s_addr) >> 24) == 127;
}

std::optional<Options> Parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> const char* { return i + 1 < argc ? argv[++i] : nullptr; };
    if (arg == "-h" || arg == "--help") {
      std::fputs(kUsage, stdout);
      std::exit(0);
    } else if (arg == "--max-queued-per-user" || arg == "--max-running-per-user" ||
               arg == "--max-particles" || arg == "--max-steps" ||
               arg == "--max-streams-per-user" || arg == "--max-streams" ||
               arg == "--min-free-mb") {
      const char* v = value();
      char* end = nullptr;
      const bool small = arg == "--max-streams-per-user" || arg == "--max-streams";
      const long long limit = small ? 1'000'000LL : 1'000'000'000'000LL;
      const long long k = v == nullptr ? -1 : std::strtoll(v, &end, 10);
      if (v == nullptr || *v == '\0' || *end != '\0' || k < 0 || k > limit) {
        std::fprintf(stderr, "granqd: %s = %s: must be an integer in [0, %s] (0 = %s)\n",
                     arg.c_str(), v == nullptr ? "" : v, small ? "10^6" : "10^12",
                     arg == "--min-free-mb" ? "no floor" : "no limit");
        return std::nullopt;
      }
      if (arg == "--max-queued-per-user") o.max_queued = k;
      if (arg == "--max-running-per-user") o.max_running = k;
      if (arg == "--max-particles") o.max_particles = k;
      if (arg == "--max-steps") o.max_steps = k;
      if (arg == "--max-streams-per-user") o.max_streams_per_user = k;
      if (arg == "--max-streams") o.max_streams = k;
      if (arg == "--min-free-mb") o.min_free_mb = k;
    } else if (arg == "--log-level") {
      const char* v = value();
      const auto level = v == nullptr ? std::nullopt : granq::server::ParseLogLevel(v);
      if (!level) {
        std::fprintf(stderr, "granqd: --log-level = %s: must be debug, info, warning or error\n",
                     v == nullptr ? "" : v);
        return std::nullopt;
      }
      granq::server::SetLogLevel(*level);
    } else if (arg == "--listen" || arg == "--data-dir" || arg == "--workers" ||
               arg == "--tokens" || arg == "--tls-cert" || arg == "--tls-key" || arg == "--http") {
      const char* v = value();
      if (v == nullptr) {
        std::fprintf(stderr, "granqd: %s needs a value\n%s", arg.c_str(), kUsage);
        return std::nullopt;
      }
      if (arg == "--listen") o.listen = v;
      if (arg == "--http")
        o.http = std::string(v).find(':') == std::string::npos ? std::string("127.0.0.1:") + v
                                                               : std::string(v);
      if (arg == "--tokens") o.tokens = v;
      if (arg == "--tls-cert") o.tls_cert = v;
      if (arg == "--tls-key") o.tls_key = v;
      if (arg == "--data-dir") o.data_dir = v;
      if (arg == "--workers") {
        char* end = nullptr;
        const long k = std::strtol(v, &end, 10);
        if (*end != '\0' || k < 1 || k > 1024) {
          std::fprintf(stderr, "granqd: --workers = %s: must be an integer in [1, 1024]\n", v);
          return std::nullopt;
        }
        o.workers = static_cast<int>(k);
      }
    } else {
      std::fprintf(stderr, "granqd: unknown argument %s\n%s", arg.c_str(), kUsage);
      return std::nullopt;
    }
  }
  if (!IsLoopback(o.listen) && o.tokens.empty()) {
    std::fprintf(stderr,
                 "granqd: refusing to listen on %s: without --tokens granqd serves only "
                 "loopback addresses (127.0.0.1, localhost, [::1])\n",
                 o.listen.c_str());
    return std::nullopt;
  }
  if (!o.http.empty()) {
    const auto colon = o.http.rfind(':');
    char* end = nullptr;
    const long port = std::strtol(o.http.c_str() + colon + 1, &end, 10);
    if (colon == 0 || *end != '\0' || end == o.http.c_str() + colon + 1 || port < 0 ||
        port > 65535) {
      std::fprintf(stderr, "granqd: --http = %s: must be PORT or HOST:PORT, PORT in [0, 65535]\n",
                   o.http.c_str());
      return std::nullopt;
    }
    if (!IsLoopback(o.http) && o.tokens.empty()) {
      std::fprintf(stderr,
                   "granqd: refusing HTTP on %s: without --tokens granqd serves only loopback "
                   "addresses (127.0.0.1, localhost, [::1])\n",
                   o.http.c_str());
      return std::nullopt;
    }
  }
  if (o.tls_cert.empty() != o.tls_key.empty()) {
    std::fprintf(stderr, "granqd: --tls-cert and --tls-key go together\n");
    return std::nullopt;
  }
  if (o.workers == 0) o.workers = std::max(1u, std::thread::hardware_concurrency());
  return o;
}

}  // namespace

// granqd add-token USER [--admin] --tokens FILE: appends the hash, prints the token once.
int AddToken(int argc, char** argv) {
  std::string user, file;
  bool admin = false;
  for (int i = 2; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "-h" || arg == "--help") {
      std::fputs(
          "usage: granqd add-token USER [--admin] --tokens FILE\n"
          "  appends USER's new token (its SHA-256) to FILE, created or kept at mode 0600,\n"
          "  and prints the token once; SIGHUP makes a running granqd load it\n",
          stdout);
      return 0;
    } else if (arg == "--admin") {
      admin = true;
    } else if (arg == "--tokens" && i + 1 < argc) {
      file = argv[++i];
    } else if (user.empty() && arg[0] != '-') {
      user = arg;
    } else {
      std::fprintf(stderr, "granqd add-token: unexpected %s\n%s", arg.c_str(), kUsage);
      return 2;
    }
  }
  if (user.empty() || file.empty()) {
    std::fprintf(stderr, "granqd add-token: needs USER and --tokens FILE\n%s", kUsage);
    return 2;
  }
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

int main(int argc, char** argv) {
  if (argc >= 2 && std::string(argv[1]) == "add-token") return AddToken(argc, argv);
  const auto options = Parse(argc, argv);
  if (!options) return 2;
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
    granq::server::Log(granq::server::LogLevel::kInfo,
                       "serving on %s (data dir %s, %d workers, granq %s)", options->listen.c_str(),
                       options->data_dir.c_str(), options->workers, GRANQ_VERSION);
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
