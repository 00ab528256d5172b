#pragma once
// The bounded connection loop under safetymapd's HTTP listeners (the dashboard and JSON API of
// http_server.hpp, the Prometheus endpoint of metrics_http.hpp), on cpp-httplib. Each
// connection has a thread of its own, under caps overall and per peer; each request is bounded
// while it is read (head lines and bytes, body against a limit, a whole-request deadline),
// keep-alive is bounded, and a refusal in the middle of a request closes the connection
// (docs/security.md, "HTTP").
#include <chrono>
#include <cstddef>
#include <memory>
#include <string>
#include <thread>

namespace httplib {
class Server;
struct Response;
}  // namespace httplib

namespace safetymap::server {

struct HttpAddress;

/// The bounds of one listener's connections and requests, and how its refusals name them.
struct ListenerBounds {
  std::size_t max_connections = 1;                     // open at once, overall
  std::size_t max_connections_per_peer = 1;            // and per client address
  std::chrono::steady_clock::duration request_time{};  // one request, from the wait for it
  std::size_t max_head_bytes = 0;                      // request line and headers together
  std::size_t max_header_lines = 0;
  std::size_t body_limit = 0;        // the largest body (chunk framing aside)
  int keep_alive_requests = 1;       // requests on one connection; 1: each answer closes it
  std::string connections;           // what the caps count, e.g. "HTTP connections"
  std::string max_connections_flag;  // how the refusal names the cap, e.g. " (--http-...)"
  std::string per_peer_flag;
  std::string timeout_message;  // the 408 answer's text
  std::string head_message;     // the 431 answer's text
};

/// A listener's TLS: its certificate and key files, and the CA of client certificates (empty:
/// none asked for).
struct ListenerTls {
  std::string cert, key, client_ca;
};

/// The request a connection's thread reads or answers: what it has read, by when it must have
/// arrived, why reading stopped.
struct RequestState {
  std::chrono::steady_clock::time_point deadline;
  bool in_head = true;  // until the pre-routing handler: the head is read
  std::size_t head_bytes = 0;
  std::size_t head_lines = 0;
  std::size_t body_bytes = 0;  // as sent: chunked framing and compressed bytes
  std::size_t written = 0;
  bool started = false;  // a byte of it was read
  bool timed_out = false;
  bool head_too_large = false;
  bool body_too_large = false;
  bool close_after = false;  // part of the request is unread: the connection ends after the answer
};

/// The request this thread reads or answers, for the handlers; nullptr outside one.
RequestState* current_request();

/// The connection ends after this answer (part of the request stays unread).
void close_after_answer(httplib::Response& res);

/// For an error handler: 408, 431 or 413 when the bounds cut the current request (the
/// connection then ends after the answer), else 0.
int cut_request_status(httplib::Response& res);

/// httplib's server, plain (`tls` null) or TLS, serving every connection within `bounds`.
/// A TLS server whose files cannot be used is returned with is_valid() false.
std::unique_ptr<httplib::Server> make_bounded_server(const ListenerBounds& bounds,
                                                     const ListenerTls* tls);

/// Binds `server` (of make_bounded_server) to `address` (no host: 127.0.0.1; port 0: a free
/// one), the port its own, with the system's largest backlog. Returns the bound address as shown
/// ("127.0.0.1:8080", "[::1]:9464"); throws std::runtime_error naming `flag` when it cannot.
std::string bind_bounded_server(httplib::Server& server, const HttpAddress& address,
                                const std::string& flag);

/// Serves on `thread` until server.stop(); returns once the server runs.
void start_bounded_server(httplib::Server& server, std::thread& thread);

}  // namespace safetymap::server
