#include "server/http_server.hpp"

#include <httplib.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "rpc/methods.hpp"
#include "server/config.hpp"
#include "server/http_api.hpp"
#include "server/http_body.hpp"
#include "server/http_listener.hpp"
#include "server/method_registry.hpp"
#include "server/status.hpp"

namespace safetymap::server {

const char* const kContentSecurityPolicy =
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
    "connect-src 'self'; font-src 'self'; object-src 'none'; base-uri 'none'; "
    "frame-ancestors 'none'; form-action 'self'";

namespace {

namespace fs = std::filesystem;

// The URL path of the chart library, and where npm puts it under node_modules/.
constexpr const char* kPlotlyUrl = "/vendor/plotly.min.js";
constexpr const char* kPlotlyPackageDir = "plotly.js-cartesian-dist-min";
constexpr const char* kPlotlyFile = "plotly-cartesian.min.js";
using Clock = std::chrono::steady_clock;

// The endpoint's bounds (docs/security.md, "HTTP"); the loop's own are in http_listener.cpp.
constexpr std::size_t kMaxHeadBytes = 32 << 10;  // request line and headers together
constexpr std::size_t kMaxHeaderLines = 100;
constexpr int kKeepAliveRequests = 100;  // requests on one connection

std::string timeout_message(Clock::duration request_time) {
  std::ostringstream seconds;
  seconds << std::chrono::duration<double>(request_time).count();
  return "request: not received within " + seconds.str() + " s (--http-request-seconds)";
}

std::string head_message() {
  return "request head: over " + std::to_string(kMaxHeaderLines) + " header lines or " +
         std::to_string(kMaxHeadBytes) + " bytes, the largest request head";
}

const char* content_type(const fs::path& file) {
  const std::string ext = file.extension().string();
  if (ext == ".html") return "text/html; charset=utf-8";
  if (ext == ".js" || ext == ".mjs") return kJavaScriptType;
  if (ext == ".css") return "text/css; charset=utf-8";
  if (ext == ".json") return kJsonType;
  if (ext == ".svg") return "image/svg+xml";
  if (ext == ".png") return "image/png";
  if (ext == ".ico") return "image/x-icon";
  if (ext == ".txt") return "text/plain; charset=utf-8";
  return "application/octet-stream";
}

void not_found(httplib::Response& res) {
  res.status = 404;
  res.set_content("not found\n", "text/plain; charset=utf-8");
}

// `relative` (a URL path, already percent-decoded, without its leading '/') under `root` (a
// canonical directory): only a regular file whose real path, after every symbolic link, is
// inside the root. Anything else, directories included, is 404.
void serve_file(const fs::path& root, const std::string& relative, const httplib::Request& req,
                httplib::Response& res) {
  if (relative.empty() || relative.find('\0') != std::string::npos ||
      relative.find('\\') != std::string::npos) {
    not_found(res);
    return;
  }
  std::stringstream segments(relative);
  std::string segment;
  while (std::getline(segments, segment, '/')) {
    if (segment.empty() || segment == "." || segment == "..") {  // also "//": an absolute path
      not_found(res);
      return;
    }
  }
  std::error_code error;
  const fs::path real = fs::canonical(root / relative, error);
  const std::string inside = root.string() + "/";
  if (error || real.string().compare(0, inside.size(), inside) != 0 ||
      !fs::is_regular_file(real, error)) {
    not_found(res);
    return;
  }
  std::ifstream file(real, std::ios::binary);
  std::stringstream text;
  text << file.rdbuf();
  if (!file) {
    not_found(res);
    return;
  }
  res.status = 200;
  set_body(req, res, text.str(), content_type(real));
}

fs::path canonical_dir(const std::string& dir, const std::string& flag) {
  std::error_code error;
  const fs::path real = fs::canonical(dir, error);
  if (error || !fs::is_directory(real)) {
    throw std::runtime_error(flag + ": '" + dir + "' is not a directory");
  }
  return real;
}

std::unique_ptr<httplib::Server> make_server(const ServerConfig& config) {
  ListenerBounds bounds;
  bounds.max_connections = static_cast<std::size_t>(config.http_max_connections);
  bounds.max_connections_per_peer = static_cast<std::size_t>(config.http_max_connections_per_peer);
  bounds.request_time = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(config.http_request_s));
  bounds.max_head_bytes = kMaxHeadBytes;
  bounds.max_header_lines = kMaxHeaderLines;
  bounds.body_limit = static_cast<std::size_t>(config.request_limit());
  bounds.keep_alive_requests = kKeepAliveRequests;
  bounds.connections = "HTTP connections";
  bounds.max_connections_flag = " (--http-max-connections)";
  bounds.per_peer_flag = " (--http-max-connections-per-peer)";
  bounds.timeout_message = timeout_message(bounds.request_time);
  bounds.head_message = head_message();
  if (config.tls_cert.empty()) return make_bounded_server(bounds, nullptr);
  const ListenerTls tls{config.tls_cert, config.tls_key, config.tls_client_ca};
  auto server = make_bounded_server(bounds, &tls);
  if (!server->is_valid()) {
    throw std::runtime_error("http-listen: cannot use --tls-cert '" + config.tls_cert +
                             "' and --tls-key '" + config.tls_key + "' for HTTPS");
  }
  return server;
}

bool is_api_path(const std::string& path) {
  return path.rfind("/v1/", 0) == 0;
}

std::string lowercase(std::string text) {
  for (char& c : text) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return text;
}

// A body follows the head: the rest of the connection is that body unless it is read.
bool declares_body(const httplib::Request& req) {
  return req.has_header("Transfer-Encoding") ||
         std::strtoull(req.get_header_value("Content-Length").c_str(), nullptr, 10) > 0;
}

// A refusal before the body is read; the connection ends after it when a body follows.
void refuse(const httplib::Request& req, httplib::Response& res, int http_status,
            grpc::StatusCode code, const std::string& message) {
  res.status = http_status;
  if (is_api_path(req.path)) {
    res.set_header("Cache-Control", "no-store");
    res.set_content(json_error_body({code, message}), kJsonType);
  } else {
    res.set_content(message + "\n", "text/plain; charset=utf-8");
  }
  if (declares_body(req)) close_after_answer(res);
}

// The Host values that name this server as the connection reached it: the local address and
// port (an IP address, which DNS rebinding cannot forge), localhost with the port on a loopback
// address, the same without the port on the scheme's default port, and --http-allow-host.
bool accepted_host(const std::string& host, const httplib::Request& req, bool tls,
                   const std::vector<std::string>& allowed) {
  if (std::find(allowed.begin(), allowed.end(), host) != allowed.end()) return true;
  std::vector<std::string> names = {
      req.local_addr.find(':') != std::string::npos ? "[" + req.local_addr + "]" : req.local_addr};
  if (is_loopback_host(req.local_addr)) names.push_back("localhost");
  const bool default_port = req.local_port == (tls ? 443 : 80);
  const std::string port = ":" + std::to_string(req.local_port);
  return std::any_of(names.begin(), names.end(), [&](const std::string& name) {
    return host == name + port || (default_port && host == name);
  });
}

// Host, Origin, the method and the declared body, before any of the body is read. Unhandled
// when the request may go on.
httplib::Server::HandlerResponse check_request_head(const ServerConfig& config, bool tls,
                                                    const httplib::Request& req,
                                                    httplib::Response& res) {
  using Handled = httplib::Server::HandlerResponse;
  if (RequestState* request = current_request()) request->in_head = false;
  const std::string host = lowercase(req.get_header_value("Host"));
  if (req.get_header_value_count("Host") != 1 ||
      !accepted_host(host, req, tls, config.http_allow_hosts)) {
    refuse(req, res, 403, grpc::StatusCode::PERMISSION_DENIED,
           "Host: '" + req.get_header_value("Host") +
               "' is not this server's address; list it with --http-allow-host");
    return Handled::Handled;
  }
  if (req.has_header("Origin")) {
    const std::string origin = lowercase(req.get_header_value("Origin"));
    const std::string own = (tls ? "https://" : "http://") + host;
    const auto& allowed = config.http_allow_origins;
    if (req.get_header_value_count("Origin") != 1 ||
        (origin != own && std::find(allowed.begin(), allowed.end(), origin) == allowed.end())) {
      refuse(req, res, 403, grpc::StatusCode::PERMISSION_DENIED,
             "Origin: '" + req.get_header_value("Origin") + "' is not this server's origin (" +
                 own + "); list it with --http-allow-origin");
      return Handled::Handled;
    }
  }
  if (req.method != "GET" && req.method != "HEAD" && req.method != "POST") {
    refuse(req, res, 405, grpc::StatusCode::UNIMPLEMENTED,
           req.method + " is not served: the JSON API takes POST, the dashboard GET and HEAD");
    return Handled::Handled;
  }
  if (req.method != "POST") {
    if (!declares_body(req)) return Handled::Unhandled;
    refuse(req, res, 400, grpc::StatusCode::INVALID_ARGUMENT,
           req.method + " request with a body: only POST takes one");
    return Handled::Handled;
  }
  const std::size_t limit = static_cast<std::size_t>(config.request_limit());
  if (!req.has_header("Transfer-Encoding") &&
      std::strtoull(req.get_header_value("Content-Length").c_str(), nullptr, 10) > limit) {
    if (RequestState* request = current_request()) request->body_too_large = true;
    close_after_answer(res);
    res.status = 413;  // the error handler writes the answer
    return Handled::Handled;
  }
  if (req.is_multipart_form_data()) {
    refuse(req, res, 415, grpc::StatusCode::INVALID_ARGUMENT,
           "Content-Type: '" + req.get_header_value("Content-Type") +
               "' is not taken; the JSON API takes application/json");
    return Handled::Handled;
  }
  return Handled::Unhandled;
}

// Every POST: a method of the JSON API with its body read up to the request limit (as it
// arrives, de-chunked and inflated), else 404 with the body left unread.
void serve_post(ServerState& state, std::size_t limit, const httplib::Request& req,
                httplib::Response& res, const httplib::ContentReader& content) {
  if (!json_api_serves(req.path)) {
    res.status = 404;  // the error handler writes the answer
    if (declares_body(req)) close_after_answer(res);
    return;
  }
  // The body counts on the memory budget as it arrives (before the token is checked, so against
  // the connection's share), for the memory it holds: the string's capacity.
  Admission::Ticket body_ticket;
  open_body_ticket(state, req, body_ticket);
  std::string body;
  std::string refusal;
  const bool complete = content([&](const char* data, std::size_t length) {
    if (body.size() + length > limit) {
      if (RequestState* request = current_request()) request->body_too_large = true;
      return false;
    }
    if (body.size() + length > body.capacity()) {
      const std::size_t capacity =
          std::min(limit, std::max(2 * body.capacity(), body.size() + length));
      try {
        body_ticket.reserve(capacity - body.capacity(), "the request body as it arrives");
      } catch (const LimitExceeded& e) {
        refusal = e.what();
        return false;
      }
      body.reserve(capacity);
    }
    body.append(data, length);
    return true;
  });
  if (!refusal.empty()) {
    refuse(req, res, http_status_of(grpc::StatusCode::RESOURCE_EXHAUSTED),
           grpc::StatusCode::RESOURCE_EXHAUSTED, refusal);
    close_after_answer(res);
    return;
  }
  if (!complete) {  // httplib set the status; the error handler writes the answer
    close_after_answer(res);
    if (res.status < 400) res.status = 400;
    return;
  }
  // The handlers read the body from the request, which httplib owns and hands out as const.
  const_cast<httplib::Request&>(req).body = std::move(body);
  serve_json_api(state, req, res);
}

}  // namespace

std::string shipped_web_dir() {
  if (const char* dir = std::getenv("SAFETYMAP_WEB_DIR"); dir && *dir) return dir;
  return SAFETYMAP_DEFAULT_WEB_DIR;
}

std::string node_modules_dir() {
  if (const char* dir = std::getenv("SAFETYMAP_NODE_MODULES_DIR"); dir && *dir) return dir;
  return SAFETYMAP_DEFAULT_NODE_MODULES_DIR;
}

HttpServer::HttpServer(const ServerConfig& config, ServerState& state)
    : server_(make_server(config)), tls_(!config.tls_cert.empty()) {
  const fs::path root =
      canonical_dir(config.http_root.empty() ? shipped_web_dir() : config.http_root, "http-root");
  const fs::path plotly_dir = fs::path(node_modules_dir()) / kPlotlyPackageDir;

  httplib::Server& server = *server_;
  check_json_api_table(method_rows());
  server.set_default_headers({
      {"Content-Security-Policy", kContentSecurityPolicy},
      {"X-Content-Type-Options", "nosniff"},
      {"Referrer-Policy", "no-referrer"},
      {"X-Frame-Options", "DENY"},
      {"Cross-Origin-Opener-Policy", "same-origin"},
      {"Cross-Origin-Resource-Policy", "same-origin"},
  });
  server.set_payload_max_length(static_cast<std::size_t>(config.request_limit()));
  const std::size_t limit = static_cast<std::size_t>(config.request_limit());
  const Clock::duration request_time = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(config.http_request_s));
  const bool tls = tls_;
  server.set_pre_routing_handler(
      [config, tls](const httplib::Request& req, httplib::Response& res) {
        return check_request_head(config, tls, req, res);
      });
  server.set_error_handler(
      [limit, request_time](const httplib::Request& req, httplib::Response& res) {
        if (!res.body.empty()) return;
        std::string message;
        grpc::StatusCode code = grpc::StatusCode::INVALID_ARGUMENT;
        if (const int cut = cut_request_status(res)) res.status = cut;
        if (res.status == 413) {
          code = grpc::StatusCode::RESOURCE_EXHAUSTED;
          message = "request body: larger than the largest request, " + std::to_string(limit) +
                    " bytes (--max-request-bytes)";
        } else if (res.status == 431) {
          code = grpc::StatusCode::RESOURCE_EXHAUSTED;
          message = head_message();
        } else if (res.status == 408) {
          code = grpc::StatusCode::DEADLINE_EXCEEDED;
          message = timeout_message(request_time);
        } else if (res.status == 415) {
          message = "Content-Encoding: '" + req.get_header_value("Content-Encoding") +
                    "' is not taken; send gzip, deflate, br or none";
        } else if (res.status == 404) {
          code = grpc::StatusCode::UNIMPLEMENTED;
          message = "'" + req.method + " " + req.path +
                    "' is not a method of safetymap.v1.SafetyMap; call POST /v1/<Method>";
        } else {
          message = "malformed HTTP request (" + std::to_string(res.status) + ")";
        }
        if (!is_api_path(req.path)) {
          res.set_content(res.status == 404 ? std::string("not found\n") : message + "\n",
                          "text/plain; charset=utf-8");
          return;
        }
        const int http_status = res.status;
        res.set_header("Cache-Control", "no-store");
        res.set_content(json_error_body({code, message}), kJsonType);
        res.status = http_status == 404 ? http_status_of(code) : http_status;
      });
  server.set_exception_handler(
      [](const httplib::Request&, httplib::Response& res, std::exception_ptr error) {
        std::string what = "unknown exception";
        try {
          std::rethrow_exception(error);
        } catch (const std::exception& e) {
          what = e.what();
        } catch (...) {
        }
        res.status = 500;
        res.set_content(json_error_body({grpc::StatusCode::INTERNAL, "internal error: " + what}),
                        kJsonType);
      });

  server.Post(".*", [&state, limit](const httplib::Request& req, httplib::Response& res,
                                    const httplib::ContentReader& content) {
    serve_post(state, limit, req, res, content);
  });
  server.Get(kPlotlyUrl, [plotly_dir](const httplib::Request& req, httplib::Response& res) {
    std::error_code error;
    const fs::path real = fs::canonical(plotly_dir, error);
    if (error) {
      res.status = 404;
      res.set_content("the chart library is not installed: run scripts/install-deps.sh\n",
                      "text/plain; charset=utf-8");
      return;
    }
    serve_file(real, kPlotlyFile, req, res);
    // Fixed by package-lock.json: browsers may keep it (and its compiled code) for an hour.
    if (res.status == 200) res.set_header("Cache-Control", "public, max-age=3600");
  });
  server.Get(R"(/.*)", [root](const httplib::Request& req, httplib::Response& res) {
    const std::string relative = req.path == "/" ? "index.html" : req.path.substr(1);
    serve_file(root, relative, req, res);
  });

  HttpAddress address;
  try {
    address = parse_http_address(config.http_listen);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error("http-listen: '" + config.http_listen + "': " + e.what());
  }
  address_ = bind_bounded_server(server, address, "http-listen");
  start_bounded_server(server, thread_);
}

HttpServer::~HttpServer() {
  stop();
}

void HttpServer::stop() {
  if (!thread_.joinable()) return;
  cancel_json_api_calls();  // what the grace period left running
  server_->stop();
  thread_.join();
}

}  // namespace safetymap::server
