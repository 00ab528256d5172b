#include "server/metrics_http.hpp"

#include <httplib.h>

#include <chrono>
#include <stdexcept>

#include "server/config.hpp"
#include "server/http_listener.hpp"

namespace safetymap::server {
namespace {

constexpr const char* kExpositionType = "text/plain; version=0.0.4; charset=utf-8";
constexpr const char* kTextType = "text/plain";

// The endpoint's bounds (docs/observability.md, "HTTP").
ListenerBounds metrics_bounds() {
  ListenerBounds bounds;
  bounds.max_connections = 8;
  bounds.max_connections_per_peer = 4;
  bounds.request_time = std::chrono::seconds(5);  // a slow client cannot hold a thread longer
  bounds.max_head_bytes = 8 << 10;
  bounds.max_header_lines = 100;
  bounds.body_limit = 0;  // no method that takes a body is served
  bounds.keep_alive_requests = 1;
  bounds.connections = "metrics connections";
  bounds.timeout_message = "request: not received within 5 s";
  bounds.head_message = "request too large";
  return bounds;
}

// The body as it is: cpp-httplib would compress text/* itself for a client that accepts it.
void set_text(httplib::Response& res, std::string body, const char* content_type) {
  const std::size_t length = body.size();
  res.set_content_provider(
      length, content_type,
      [body = std::move(body)](std::size_t offset, std::size_t size, httplib::DataSink& sink) {
        return sink.write(body.data() + offset, size);
      });
}

// Any method but GET and HEAD, before its body is read.
httplib::Server::HandlerResponse check_method(const httplib::Request& req, httplib::Response& res) {
  if (req.method == "GET" || req.method == "HEAD")
    return httplib::Server::HandlerResponse::Unhandled;
  res.status = 405;
  res.set_header("Allow", "GET, HEAD");
  set_text(res, "only GET and HEAD\n", kTextType);
  if (RequestState* request = current_request()) request->close_after = true;  // a body may follow
  return httplib::Server::HandlerResponse::Handled;
}

// cpp-httplib ends each connection after one answer here and says so: one Connection header.
void close_once(httplib::Response& res) {
  res.headers.erase("Connection");
}

void answer_error(const httplib::Request& req, httplib::Response& res) {
  if (res.has_header("Content-Type")) return;  // written by a handler
  if (const int cut = cut_request_status(res)) res.status = cut;
  close_once(res);
  // A request line with a method cpp-httplib does not know (it refuses it as malformed).
  if (res.status == 400 && req.version.rfind("HTTP/", 0) == 0 && req.method != "GET" &&
      req.method != "HEAD") {
    check_method(req, res);
    return;
  }
  switch (res.status) {
    case 404:
      set_text(res, "not found; metrics are at /metrics\n", kTextType);
      break;
    case 400:
      set_text(res, "malformed request line\n", kTextType);
      break;
    case 431:
      set_text(res, metrics_bounds().head_message + "\n", kTextType);
      break;
    case 408:
      set_text(res, metrics_bounds().timeout_message + "\n", kTextType);
      break;
    default:
      set_text(res, "malformed HTTP request (" + std::to_string(res.status) + ")\n", kTextType);
  }
}

}  // namespace

MetricsHttpServer::MetricsHttpServer(const HttpAddress& address,
                                     std::function<std::string()> render)
    : server_(make_bounded_server(metrics_bounds(), nullptr)) {
  httplib::Server& server = *server_;
  server.set_pre_routing_handler(check_method);
  server.set_error_handler(answer_error);
  server.Get("/metrics",
             [render = std::move(render)](const httplib::Request&, httplib::Response& res) {
               try {
                 std::string text = render();
                 res.status = 200;
                 set_text(res, std::move(text), kExpositionType);
               } catch (const std::exception& e) {
                 res.status = 500;
                 set_text(res, std::string(e.what()) + "\n", kTextType);
               }
             });
  address_ = bind_bounded_server(server, address, "metrics-listen");
  start_bounded_server(server, thread_);
}

MetricsHttpServer::~MetricsHttpServer() {
  stop();
}

void MetricsHttpServer::stop() {
  if (!thread_.joinable()) return;
  server_->stop();
  thread_.join();
}

}  // namespace safetymap::server
