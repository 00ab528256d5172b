#include "server/daemon.hpp"

#include <atomic>
#include <cmath>

#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <mutex>
#include <sstream>
#include <thread>

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/impl/server_builder_option.h>
#include <grpcpp/impl/server_builder_plugin.h>

#include "core/common/cpu.hpp"
#include "core/common/version.hpp"
#include "rpc/grpc_runtime.hpp"
#include "rpc/methods.hpp"
#include "server/grpc_service.hpp"
#include "server/http_server.hpp"
#include "server/logging.hpp"
#include "server/malloc_retention.hpp"
#include "server/method_registry.hpp"
#include "server/metrics_http.hpp"
#include "storage/store_url.hpp"

namespace safetymap::server {
namespace {

constexpr const char* kServiceName = ::safetymap::v1::SafetyMap::service_full_name();

// Keeps reflection off unless asked for, even if linking registered its plugin.
class WithoutReflection final : public grpc::ServerBuilderOption {
 public:
  void UpdateArguments(grpc::ChannelArguments*) override {}
  void UpdatePlugins(std::vector<std::unique_ptr<grpc::ServerBuilderPlugin>>* plugins) override {
    std::erase_if(*plugins, [](const auto& p) { return p->name() == "proto_server_reflection"; });
  }
};

// The database as logs show it: a file path, or a DSN with any password as *** (the config
// check has parsed config.db already).
std::string shown_db(const ServerConfig& config) {
  return storage::parse_store_location(config.db).display;
}

std::string read_file(const std::string& path, const char* what) {
  std::ifstream file(path);
  if (!file) throw std::runtime_error(std::string(what) + ": cannot read '" + path + "'");
  std::stringstream text;
  text << file.rdbuf();
  return text.str();
}

std::shared_ptr<grpc::ServerCredentials> credentials(const ServerConfig& config) {
  if (config.tls_cert.empty()) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions options(
      config.tls_client_ca.empty() ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                   : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  options.pem_key_cert_pairs.push_back(
      {read_file(config.tls_key, "--tls-key"), read_file(config.tls_cert, "--tls-cert")});
  if (!config.tls_client_ca.empty())
    options.pem_root_certs = read_file(config.tls_client_ca, "--tls-client-ca");
  return grpc::SslServerCredentials(options);
}

void write_port_file(const std::string& path, int port) {
  const std::string temp = path + ".tmp";
  std::ofstream(temp) << port << "\n";
  std::filesystem::rename(temp, path);
}

WorkerPoolOptions pool_options(const ServerConfig& config) {
  WorkerPoolOptions pool;
  const std::size_t cores = std::max(1u, std::thread::hardware_concurrency());
  pool.threads = config.threads > 0 ? static_cast<std::size_t>(config.threads)
                                    : std::max<std::size_t>(4, 2 * cores);
  pool.max_queue = static_cast<std::size_t>(config.max_queue);
  pool.max_queue_per_caller = static_cast<std::size_t>(config.max_queue_per_caller);
  return pool;
}

// Map builds and whole-map calls: a lower CPU priority, a limit of running calls per caller.
WorkerPoolOptions heavy_pool_options(const ServerConfig& config) {
  WorkerPoolOptions pool = pool_options(config);
  const std::size_t cores = std::max(1u, std::thread::hardware_concurrency());
  pool.threads = config.heavy_threads > 0 ? static_cast<std::size_t>(config.heavy_threads)
                                          : std::max<std::size_t>(4, cores);
  pool.max_running_per_caller = static_cast<std::size_t>(config.max_heavy_calls_per_caller);
  pool.nice = 10;
  return pool;
}

AdmissionLimits admission_limits(const ServerConfig& config) {
  AdmissionLimits limits;
  limits.call_bytes = static_cast<std::size_t>(config.max_memory - config.map_cache_bytes);
  limits.caller_bytes = config.max_caller_memory > 0
                            ? static_cast<std::size_t>(config.max_caller_memory)
                            : limits.call_bytes / 2;
  return limits;
}

StreamLimits stream_limits(const ServerConfig& config) {
  StreamLimits limits;
  limits.per_caller = static_cast<std::size_t>(config.max_speed_limit_streams_per_caller);
  limits.per_connection = static_cast<std::size_t>(config.max_speed_limit_streams_per_connection);
  limits.idle_s = config.stream_idle_s;
  return limits;
}

engine::ServiceLimits service_limits(const ServerConfig& config) {
  engine::ServiceLimits limits;
  limits.map.max_samples = config.max_samples;
  limits.map.max_directions = static_cast<int>(config.max_directions);
  limits.max_urdf_bytes = static_cast<std::size_t>(config.max_urdf_bytes);
  limits.max_name_bytes = static_cast<std::size_t>(config.max_name_bytes);
  const auto as_int = [](std::int64_t v) {
    return static_cast<int>(std::min<std::int64_t>(v, INT32_MAX));
  };
  limits.model.max_links = as_int(config.max_links);
  limits.model.max_joints = as_int(config.max_joints);
  limits.model.max_xml_depth = as_int(config.max_xml_depth);
  limits.map_cache_bytes = static_cast<std::size_t>(config.map_cache_bytes);
  return limits;
}

RequestLimits request_limits(const ServerConfig& config) {
  RequestLimits limits;
  limits.max_batch = static_cast<std::size_t>(config.max_batch);
  limits.max_points = static_cast<std::size_t>(config.max_points);
  limits.max_regions = static_cast<std::size_t>(config.max_regions);
  limits.max_name_bytes = static_cast<std::size_t>(config.max_name_bytes);
  limits.max_message_bytes = static_cast<std::size_t>(config.max_message_bytes);
  limits.build_threads = config.build_threads;
  limits.trajectory_threads = config.trajectory_threads;
  limits.max_trajectory_grid = static_cast<int>(config.max_trajectory_grid);
  limits.max_trajectory_output_samples =
      static_cast<std::size_t>(config.max_trajectory_output_samples);
  return limits;
}

// A database that stopped answering in time, once per stall, and once it answers again.
void log_database_stall(const storage::DatabaseStall& stall) {
  if (stall.stalled) {
    log_event(spdlog::level::warn, "database_stalled",
              {LogField::text("db", stall.database), LogField::text("operation", stall.operation),
               LogField::number("silent_s", stall.duration.count() / 1000.0),
               LogField::text("note",
                              "no answer within the call's deadline; calls that need the database "
                              "get UNAVAILABLE, cached answers go on")});
  } else {
    log_event(spdlog::level::info, "database_answering",
              {LogField::text("db", stall.database),
               LogField::number("stalled_s", stall.duration.count() / 1000.0)});
  }
}

// Opens the database read-write; one this process may not write is served read-only. The
// password of --db-password-file goes to libpq apart from the DSN; logs show the DSN redacted.
storage::OpenedStore open_store(const ServerConfig& config, const DaemonHooks& hooks) {
  storage::StoreOptions options;
  options.max_size_bytes = config.db_max_bytes;
  options.max_size_name = "--db-max-bytes";
  options.postgres_prepared_statements = static_cast<std::size_t>(config.db_prepared_statements);
  if (!config.db_password_file.empty()) {
    options.password = storage::read_password_file(config.db_password_file);
  }
  options.test_after_write = hooks.after_write;
  options.timeout = std::chrono::milliseconds(std::llround(config.db_timeout_s * 1000));
  options.on_stall = log_database_stall;
  try {
    return storage::open_store(config.db, options);
  } catch (const storage::StorageError& e) {
    if (e.kind() != storage::ErrorKind::kReadOnly) throw;
    log_event(spdlog::level::warn, "database_read_only",
              {LogField::text("db", shown_db(config)), LogField::text("error", e.what()),
               LogField::text("mode", "serving reads; writes get FAILED_PRECONDITION")});
  }
  options.read_only = true;
  return storage::open_store(config.db, options);
}

int wait_for_signal(const sigset_t& signals) {
  int signal = 0;
  while (sigwait(&signals, &signal) != 0) {
  }
  return signal;
}

// Blocks the stop signals in every thread (gRPC's included, so start this first); the main
// thread waits for them in wait_for_signal.
sigset_t block_stop_signals() {
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);
  std::signal(SIGPIPE, SIG_IGN);
  return signals;
}

// Loads the tokens, then builds and starts the gRPC server with `service`; sets `port`. Null
// (after logging start_failed) when a token, a TLS file or the address is refused.
std::unique_ptr<grpc::Server> start_grpc_server(const ServerConfig& config, ServerState& state,
                                                GrpcService& service, int& port) {
  std::unique_ptr<grpc::Server> server;
  try {
    // A method without a row (role, pool, streaming kind) stops the start.
    check_method_registry(rpc::service_descriptor());
    state.tokens = TokenTable::load(config.tokens_file);
    grpc::EnableDefaultHealthCheckService(true);
    if (config.reflection) grpc::reflection::InitProtoReflectionServerBuilderPlugin();
    grpc::ServerBuilder builder;
    if (!config.reflection) builder.SetOption(std::make_unique<WithoutReflection>());
    builder.AddListeningPort(config.listen, credentials(config), &port);
    // gRPC sets SO_REUSEPORT by default: a second server would then share a busy port.
    builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
    // Compressed requests are refused at their headers (UNIMPLEMENTED, "Compression algorithm
    // 'gzip' is disabled"): gRPC inflates a message whole before it checks the receive limit.
    // Replies stay uncompressed, as before.
    builder.SetCompressionAlgorithmSupportStatus(GRPC_COMPRESS_DEFLATE, false);
    builder.SetCompressionAlgorithmSupportStatus(GRPC_COMPRESS_GZIP, false);
    // The receive limit, checked on the message's length before it is parsed.
    builder.SetMaxReceiveMessageSize(
        static_cast<int>(std::min<std::int64_t>(config.request_limit(), INT32_MAX)));
    builder.SetMaxSendMessageSize(
        static_cast<int>(std::min<std::int64_t>(config.max_message_bytes, INT32_MAX)));
    // A connection that takes nothing (not even pings) is closed after the stalled-reply time.
    const int stalled_ms = static_cast<int>(std::min(config.stalled_reply_s * 1000, 2e9));
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, std::max(stalled_ms, 1000));
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, std::max(stalled_ms, 1000));
    builder.AddChannelArgument(
        GRPC_ARG_MAX_CONCURRENT_STREAMS,
        static_cast<int>(std::min<std::int64_t>(config.max_streams_per_connection, INT32_MAX)));
    builder.RegisterService(&service);
    server = builder.BuildAndStart();
  } catch (const std::exception& e) {
    log_event(spdlog::level::critical, "start_failed", {LogField::text("error", e.what())});
    return nullptr;
  }
  if (!server || port == 0) {
    log_event(spdlog::level::critical, "start_failed",
              {LogField::text("error", "cannot listen on " + config.listen +
                                           ": the address is in use (another server on this port?) "
                                           "or cannot be bound here")});
    return nullptr;
  }
  return server;
}

// The overall health status and the service's.
void set_serving(grpc::HealthCheckServiceInterface& health, bool serving) {
  health.SetServingStatus(serving);
  health.SetServingStatus(kServiceName, serving);
}

// The "listening" line, then how callers are authenticated (a warning when they are not, or
// when tokens cross the network in plaintext).
void log_listening(const ServerConfig& config, const ServerState& state, int port) {
  const std::string host = config.listen.substr(0, config.listen.rfind(':'));
  log_event(spdlog::level::info, "listening",
            {LogField::text("address", host + ":" + std::to_string(port)),
             LogField::text("tls", config.tls_cert.empty()        ? "off"
                                   : config.tls_client_ca.empty() ? "on"
                                                                  : "mutual"),
             LogField::text("reflection", config.reflection ? "on" : "off"),
             LogField::integer("workers", static_cast<long long>(state.pool.threads())),
             LogField::integer("heavy_workers", static_cast<long long>(state.heavy_pool.threads())),
             LogField::integer("max_memory", static_cast<long long>(config.max_memory))});
  if (state.tokens.enabled()) {
    log_event(spdlog::level::info, "auth",
              {LogField::text("mode", "token"),
               LogField::integer("admin_tokens",
                                 static_cast<long long>(state.tokens.count(Role::kAdmin))),
               LogField::integer("reader_tokens",
                                 static_cast<long long>(state.tokens.count(Role::kReader)))});
    if (config.tls_cert.empty()) {
      log_event(spdlog::level::warn, "auth_without_tls",
                {LogField::text(
                    "note",
                    "bearer tokens cross the network in plaintext; use --tls-cert and --tls-key")});
    }
  } else {
    log_event(spdlog::level::warn, "auth",
              {LogField::text("mode", "off"),
               LogField::text("note", std::string("no tokens configured (--tokens-file, ") +
                                          kAdminTokensEnv + ", " + kReaderTokensEnv +
                                          "); every caller may register, delete and build")});
  }
}

// Health: SERVING once started. The service's status (readiness) is NOT_SERVING while the
// shared database is unreachable and the engine holds nothing to answer from (no cached robot or
// map); the server's overall status (liveness) stays SERVING then, since the replica reconnects
// by itself and a restart could not even open the database. Decided when the change listener
// loses the database (kLost) and again once it is back (kMissed, after the cache was checked).
class ServingState {
 public:
  explicit ServingState(grpc::HealthCheckServiceInterface& health) : health_(health) {}
  void started() {
    update([&] { started_ = true; });
  }
  void reachable(bool reachable, bool has_cached_answers) {
    update([&] {
      reachable_ = reachable;
      cached_ = has_cached_answers;
    });
  }

 private:
  template <typename Change>
  void update(Change&& change) {
    std::lock_guard lock(mutex_);
    change();
    health_.SetServingStatus(started_);
    health_.SetServingStatus(kServiceName, started_ && (reachable_ || cached_));
  }
  grpc::HealthCheckServiceInterface& health_;
  std::mutex mutex_;
  bool started_ = false, reachable_ = true, cached_ = false;
};

// A change another replica made on the shared database, or the listener losing or finding it
// again: deletions leave the caches; on (re)connecting the cache keeps what is still stored.
void on_store_change(const storage::StoreChange& change, engine::Service& engine,
                     ServingState& serving, const std::string& db) {
  using Kind = storage::StoreChange::Kind;
  if (change.kind == Kind::kRobotDeleted || change.kind == Kind::kMapDeleted) {
    engine.forget_robot(change.robot_id);
  } else if (change.kind == Kind::kRobotStored) {
    // A further name: the record changed (or this replica's own write came back). Read anew now,
    // while the store answers, so that an outage later still finds the robot by name.
    try {
      engine.refresh_robot_record(change.robot_id);
    } catch (const std::exception&) {
      engine.forget_robot_record(change.robot_id);
    }
  } else if (change.kind == Kind::kLost) {
    const bool cached = engine.has_cached_answers();
    serving.reachable(false, cached);
    log_event(spdlog::level::warn, "database_unreachable",
              {LogField::text("db", db),
               LogField::text("service_health", cached ? "SERVING" : "NOT_SERVING"),
               LogField::text("note", cached ? "answering what is cached; writes and cache misses "
                                               "get UNAVAILABLE"
                                             : "nothing cached to answer from")});
  } else if (change.kind == Kind::kMissed) {
    try {
      const engine::CacheCheck check = engine.revalidate_cache();
      if (check.robots_kept + check.robots_dropped + check.maps_kept + check.maps_dropped > 0) {
        log_event(
            spdlog::level::info, "cache_checked",
            {LogField::integer("robots_kept", static_cast<long long>(check.robots_kept)),
             LogField::integer("robots_dropped", static_cast<long long>(check.robots_dropped)),
             LogField::integer("maps_kept", static_cast<long long>(check.maps_kept)),
             LogField::integer("maps_dropped", static_cast<long long>(check.maps_dropped))});
      }
    } catch (const std::exception& e) {
      engine.forget_robot(std::nullopt);
      log_event(spdlog::level::warn, "cache_dropped",
                {LogField::text("error", e.what()),
                 LogField::text("note", "the cache could not be checked; it is read again")});
    }
    serving.reachable(true, engine.has_cached_answers());
  }
}

// The database, the engine over it and the handlers over the engine; closed in that order's
// reverse.
struct Backend {
  std::unique_ptr<storage::Store> store;
  std::unique_ptr<engine::Service> engine;
  std::unique_ptr<Handlers> handlers;

  void close() {
    if (store) store->watch_changes(nullptr);  // no notification may reach a closed engine
    handlers.reset();
    engine.reset();
    store.reset();  // closes the database
  }
};

// Opens the backend (registering the shipped robots in a new database, warning of stored
// names that break today's rules); false after logging database_failed.
bool open_backend(const ServerConfig& config, const DaemonHooks& hooks, Backend& backend,
                  ServingState& serving) {
  try {
    storage::OpenedStore opened = open_store(config, hooks);
    const bool is_new = opened.created;
    backend.store = std::move(opened.store);
    backend.engine = std::make_unique<engine::Service>(*backend.store, service_limits(config));
    engine::Service& engine = *backend.engine;
    if (is_new && config.shipped_robots) {
      std::string names;
      for (const std::string& name : engine.register_shipped_robots())
        names += (names.empty() ? "" : ",") + name;
      log_event(spdlog::level::info, "registered_shipped_robots",
                {LogField::text("robots", names)});
    }
    for (const engine::Service::NameIssue& issue : engine.stored_name_issues()) {
      log_event(
          spdlog::level::warn, "robot_name_nonconforming",
          {LogField::integer("robot_id", issue.robot_id), LogField::text("problem", issue.problem),
           LogField::text("note",
                          "kept as stored; reach it by id, or delete and register it again")});
    }
    // Writes of other replicas on a shared database: their deletions leave this one's caches.
    backend.store->watch_changes(
        [&engine, &serving, db = shown_db(config)](const storage::StoreChange& change) {
          on_store_change(change, engine, serving, db);
        });
    backend.handlers = std::make_unique<Handlers>(engine, request_limits(config));
  } catch (const std::exception& e) {
    log_event(spdlog::level::critical, "database_failed",
              {LogField::text("db", shown_db(config)), LogField::text("error", e.what())});
    return false;
  }
  return true;
}

// The Prometheus endpoint when --metrics-listen is set (else `out` stays null); false after
// logging start_failed when it cannot listen.
bool start_metrics_http(const ServerConfig& config, ServerState& state, engine::Service& engine,
                        std::unique_ptr<MetricsHttpServer>& out) {
  if (config.metrics_listen.empty()) return true;
  try {
    out = std::make_unique<MetricsHttpServer>(
        parse_http_address(config.metrics_listen), [&state, &engine, &config] {
          ScrapeInputs in;
          in.cache = engine.cache_stats();
          in.cache_capacity_bytes = engine.limits().map_cache_bytes;
          in.calls_in_flight = state.calls_in_flight.load();
          in.memory_reserved_bytes = state.admission.in_use();
          in.memory_budget_bytes = state.admission.limits().call_bytes;
          in.unsent_replies = state.unsent.size();
          const WorkerPool::Load blocking = state.pool.load(), heavy = state.heavy_pool.load();
          in.pools = {{"blocking", blocking.running, blocking.queued},
                      {"heavy", heavy.running, heavy.queued}};
          const storage::StoreLocation db = storage::parse_store_location(config.db);
          if (db.backend == storage::Backend::kSqlite) {
            in.db_path = db.target;  // file sizes; a PostgreSQL database has none here
          }
          return state.metrics.render(in);
        });
    log_event(spdlog::level::info, "metrics_listening",
              {LogField::text("address", out->address())});
  } catch (const std::exception& e) {
    log_event(spdlog::level::critical, "start_failed", {LogField::text("error", e.what())});
    return false;
  }
  return true;
}

// The dashboard and JSON API when --http-listen is set (else `out` stays null); false after
// logging start_failed when it cannot listen.
bool start_http(const ServerConfig& config, ServerState& state, std::unique_ptr<HttpServer>& out) {
  if (config.http_listen.empty()) return true;
  try {
    out = std::make_unique<HttpServer>(config, state);
    log_event(spdlog::level::info, "http_listening",
              {LogField::text("address", out->address()),
               LogField::text("tls", out->tls() ? "on" : "off")});
  } catch (const std::exception& e) {
    log_event(spdlog::level::critical, "start_failed", {LogField::text("error", e.what())});
    return false;
  }
  return true;
}

// Cancels the replies that a client leaves unread for --stalled-reply-seconds, and ends the
// streams without a first message after --stream-idle-seconds, from its own thread, until stop().
class StalledReplyWatchdog {
 public:
  StalledReplyWatchdog(ServerState& state, double stalled_reply_s)
      : thread_([this, &state, stalled_reply_s] { watch(state, stalled_reply_s); }) {}
  ~StalledReplyWatchdog() { stop(); }
  StalledReplyWatchdog(const StalledReplyWatchdog&) = delete;
  StalledReplyWatchdog& operator=(const StalledReplyWatchdog&) = delete;

  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }

 private:
  void watch(ServerState& state, double stalled_reply_s) {
    const auto age = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(stalled_reply_s));
    while (!stop_) {
      if (const std::size_t n = state.unsent.cancel_older_than(age); n > 0) {
        log_event(spdlog::level::warn, "stalled_replies_cancelled",
                  {LogField::integer("calls", static_cast<long long>(n)),
                   LogField::number("waited_s", stalled_reply_s)});
      }
      if (const std::size_t n = state.end_idle_streams(); n > 0) {
        log_event(spdlog::level::warn, "idle_streams_ended",
                  {LogField::integer("streams", static_cast<long long>(n)),
                   LogField::number("waited_s", state.stream_limits.idle_s)});
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
  }

  std::atomic<bool> stop_{false};
  std::thread thread_;  // last: starts once stop_ exists
};

// After a stop signal: NOT_SERVING, cancel builds, refuse new calls, give those in flight the
// grace period, then cancel what is left and close every connection. Returns when the server
// has stopped; `begin` is when the shutdown began.
void drain_and_stop(const ServerConfig& config, ServerState& state, grpc::Server& server,
                    int signal, std::chrono::steady_clock::time_point begin) {
  server.GetHealthCheckService()->Shutdown();  // every service NOT_SERVING from now on
  const std::size_t builds = state.cancel_builds();
  const std::size_t streams = state.cancel_streams();
  log_event(spdlog::level::info, "shutting_down",
            {LogField::text("signal", signal == SIGTERM ? "SIGTERM" : "SIGINT"),
             LogField::integer("builds_cancelled", static_cast<long long>(builds)),
             LogField::integer("streams_cancelled", static_cast<long long>(streams)),
             LogField::number("grace_s", config.shutdown_grace_s)});
  // Calls that arrive from now on are refused (UNAVAILABLE); those in flight get the grace
  // period. Then Shutdown cancels what is left (a call racing with it may see CANCELLED) and
  // closes every connection at once (clients would otherwise keep idle ones open for seconds).
  const auto grace_end =
      begin + std::chrono::milliseconds(static_cast<std::int64_t>(config.shutdown_grace_s * 1000));
  while (state.calls_in_flight > 0 && std::chrono::steady_clock::now() < grace_end) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  server.Shutdown(std::chrono::system_clock::now());
  server.Wait();
}

}  // namespace

int run_daemon(const ServerConfig& config, const DaemonHooks& hooks) {
  const sigset_t signals = block_stop_signals();
  bound_malloc_retention();
  ServerState state(pool_options(config), heavy_pool_options(config), admission_limits(config));
  state.stream_limits = stream_limits(config);
  GrpcService service(state);
  int port = 0;
  const std::unique_ptr<grpc::Server> server = start_grpc_server(config, state, service, port);
  if (!server) return 1;
  grpc::HealthCheckServiceInterface& health = *server->GetHealthCheckService();
  set_serving(health, false);
  log_listening(config, state, port);
  if (!config.port_file.empty()) write_port_file(config.port_file, port);

  // Open the store and the engine while health says NOT_SERVING.
  ServingState serving(health);
  Backend backend;
  std::unique_ptr<MetricsHttpServer> metrics_http;  // started once the engine is open
  std::unique_ptr<HttpServer> http;
  if (!open_backend(config, hooks, backend, serving) ||
      !start_metrics_http(config, state, *backend.engine, metrics_http) ||
      !start_http(config, state, http)) {
    health.Shutdown();
    server->Shutdown(std::chrono::system_clock::now());
    state.pool.stop();
    state.heavy_pool.stop();
    return 1;
  }
  state.handlers = backend.handlers.get();
  serving.started();
  log_event(
      spdlog::level::info, "serving",
      {LogField::text("db", shown_db(config)),
       LogField::integer("robots", static_cast<long long>(backend.engine->list_robots().size())),
       LogField::integer("maps",
                         static_cast<long long>(backend.engine->list_maps(std::nullopt).size()))});

  StalledReplyWatchdog watchdog(state, config.stalled_reply_s);
  const int signal = wait_for_signal(signals);
  const auto begin = std::chrono::steady_clock::now();
  drain_and_stop(config, state, *server, signal, begin);
  if (http) http->stop();
  watchdog.stop();
  state.pool.stop();
  state.heavy_pool.stop();
  if (metrics_http) metrics_http->stop();
  state.handlers = nullptr;
  backend.close();
  log_event(spdlog::level::info, "stopped",
            {LogField::number(
                "shutdown_s",
                std::chrono::duration<double>(std::chrono::steady_clock::now() - begin).count())});
  return 0;
}

int daemon_main(int argc, char** argv, const DaemonHooks& hooks) {
  if (const std::string cpu = safetymap::unsupported_cpu_message("safetymapd"); !cpu.empty()) {
    std::cerr << cpu << "\n";
    return 2;
  }
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--version") {
      std::cout << "safetymapd " << safetymap::kVersion << "\n";
      return 0;
    }
  }
  rpc::configure_grpc_runtime();
  ServerConfig config;
  bool help = false;
  try {
    config = parse_config(argc, argv, help);
    if (help) {
      std::cout << config_usage() << "  --version\n      print the version and exit\n";
      return 0;
    }
    setup_logging(config.log_level,
                  config.log_format == "json" ? LogFormat::kJson : LogFormat::kText);
  } catch (const std::exception& e) {
    std::cerr << "safetymapd: " << e.what() << "\n";
    return 2;
  }
  return run_daemon(config, hooks);
}

}  // namespace safetymap::server
