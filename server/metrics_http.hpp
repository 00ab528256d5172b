#pragma once
// A minimal HTTP/1.1 server for Prometheus scrapes on POSIX sockets: one thread answers
// GET (or HEAD) /metrics with the text exposition, 404 for other paths, 405 for other
// methods, one request per connection (Connection: close). stop() ends it at once.
#include <functional>
#include <string>
#include <thread>

namespace safetymap::server {

struct HttpAddress {
  std::string host;  // numeric IPv4/IPv6 or a name; empty: 127.0.0.1
  int port = 0;      // 0: any free port
};

/// Parses "PORT", ":PORT", "HOST:PORT" or "[IPV6]:PORT". Throws std::invalid_argument saying
/// what is wrong.
HttpAddress parse_http_address(const std::string& text);

/// True for an empty host, "localhost", 127.0.0.0/8, ::1 and ::ffff:127.x.y.z.
bool is_loopback_host(const std::string& host);

class MetricsHttpServer {
 public:
  /// Binds and listens, then serves `render()` from its own thread. Throws std::runtime_error
  /// naming the address when it cannot listen.
  MetricsHttpServer(const HttpAddress& address, std::function<std::string()> render);
  ~MetricsHttpServer();
  MetricsHttpServer(const MetricsHttpServer&) = delete;
  MetricsHttpServer& operator=(const MetricsHttpServer&) = delete;

  /// The bound address, e.g. "127.0.0.1:9464" or "[::1]:9464".
  const std::string& address() const { return address_; }
  /// Stops serving and joins the thread; a scrape being answered is cut short. Idempotent.
  void stop();

 private:
  void serve();
  void answer(int client);

  std::function<std::string()> render_;
  int listen_fd_ = -1;
  int wake_read_ = -1, wake_write_ = -1;  // a pipe: stop() writes, serve() wakes
  std::string address_;
  std::thread thread_;
};

}  // namespace safetymap::server
