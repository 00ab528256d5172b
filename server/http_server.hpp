#pragma once
// safetymapd's HTTP endpoint (--http-listen, on cpp-httplib): the JSON API of
// server/http_api.hpp, the dashboard's static files from --http-root, and the chart library
// from the build tree at /vendor/plotly.min.js. HTTPS with the gRPC certificate and key when
// they are given (and client certificates with --tls-client-ca). Every answer carries a strict
// Content-Security-Policy, X-Content-Type-Options: nosniff and Referrer-Policy: no-referrer
// (docs/security.md, "HTTP"). Each connection has a thread of its own, under caps overall and
// per peer; each request is bounded while it is read (head lines and bytes, body against the
// request limit, a whole-request deadline), and its Host and Origin must be the server's.
#include <cstddef>
#include <memory>
#include <string>
#include <thread>

namespace httplib {
class Server;
}

namespace safetymap::server {

class ServerState;
struct ServerConfig;

/// The dashboard's files shipped with the build: $SAFETYMAP_WEB_DIR, else the source tree's web/.
std::string shipped_web_dir();
/// The chart library installed by scripts/install-deps.sh (npm ci): $SAFETYMAP_NODE_MODULES_DIR,
/// else the build tree's node_modules/.
std::string node_modules_dir();

/// The Content-Security-Policy of every answer.
extern const char* const kContentSecurityPolicy;

class HttpServer {
 public:
  /// Binds config.http_listen and serves from its own threads. Throws std::runtime_error naming
  /// the flag and address when it cannot listen or read the TLS files.
  HttpServer(const ServerConfig& config, ServerState& state);
  ~HttpServer();
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  /// The bound address, e.g. "127.0.0.1:8080".
  const std::string& address() const { return address_; }
  bool tls() const { return tls_; }
  /// Cancels the JSON API's calls still running, stops listening and waits for the answers
  /// being written. Idempotent.
  void stop();

 private:
  std::unique_ptr<httplib::Server> server_;
  std::string address_;
  bool tls_ = false;
  std::thread thread_;
};

}  // namespace safetymap::server
