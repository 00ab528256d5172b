#pragma once
// The Prometheus endpoint (--metrics-listen): its own listener on the bounded cpp-httplib loop
// of http_listener.hpp, plain HTTP/1.1. GET (or HEAD) /metrics answers the text exposition, any
// other path 404, any other method 405; one request per connection (Connection: close), each
// within 5 s and a head of 8 KiB, at most 8 connections at once and 4 per client address.
#include <functional>
#include <memory>
#include <string>
#include <thread>

namespace httplib {
class Server;
}

namespace safetymap::server {

struct HttpAddress;

class MetricsHttpServer {
 public:
  /// Binds and listens, then serves `render()` from its own threads. Throws std::runtime_error
  /// naming the address when it cannot listen.
  MetricsHttpServer(const HttpAddress& address, std::function<std::string()> render);
  ~MetricsHttpServer();
  MetricsHttpServer(const MetricsHttpServer&) = delete;
  MetricsHttpServer& operator=(const MetricsHttpServer&) = delete;

  /// The bound address, e.g. "127.0.0.1:9464" or "[::1]:9464".
  const std::string& address() const { return address_; }
  /// Stops listening and waits for the answers being written. Idempotent.
  void stop();

 private:
  std::unique_ptr<httplib::Server> server_;
  std::string address_;
  std::thread thread_;
};

}  // namespace safetymap::server
