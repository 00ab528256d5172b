#include "server/http_server.hpp"

#include <httplib.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "server/config.hpp"
#include "server/http_api.hpp"
#include "server/http_body.hpp"
#include "server/metrics_http.hpp"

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
constexpr std::size_t kHttpThreads = 32;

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

std::string shown_address(const std::string& host, int port) {
  return (host.find(':') != std::string::npos ? "[" + host + "]" : host) + ":" +
         std::to_string(port);
}

std::unique_ptr<httplib::Server> make_server(const ServerConfig& config) {
  if (config.tls_cert.empty()) return std::make_unique<httplib::Server>();
  auto server = std::make_unique<httplib::SSLServer>(
      config.tls_cert.c_str(), config.tls_key.c_str(),
      config.tls_client_ca.empty() ? nullptr : config.tls_client_ca.c_str());
  if (!server->is_valid()) {
    throw std::runtime_error("http-listen: cannot use --tls-cert '" + config.tls_cert +
                             "' and --tls-key '" + config.tls_key + "' for HTTPS");
  }
  return server;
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
  // Each connection holds a thread while it is open: a Server-Sent Events stream for its
  // build's life, an idle keep-alive connection for at most 5 s.
  server.new_task_queue = [] { return new httplib::ThreadPool(kHttpThreads); };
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
  server.set_error_handler([limit](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;
    if (req.path.rfind("/v1/", 0) != 0) {
      res.set_content(res.status == 404 ? std::string("not found\n")
                                        : "HTTP error " + std::to_string(res.status) + "\n",
                      "text/plain; charset=utf-8");
      return;
    }
    grpc::Status status;
    if (res.status == 413) {
      status = {grpc::StatusCode::RESOURCE_EXHAUSTED,
                "request body: larger than the largest request, " + std::to_string(limit) +
                    " bytes (--max-request-bytes)"};
    } else if (res.status == 404) {
      status = {grpc::StatusCode::UNIMPLEMENTED,
                "'" + req.method + " " + req.path +
                    "' is not a method of safetymap.v1.SafetyMap; call POST /v1/<Method>"};
    } else {
      status = {grpc::StatusCode::INVALID_ARGUMENT,
                "malformed HTTP request (" + std::to_string(res.status) + ")"};
    }
    const int code = res.status;
    res.set_content(json_error_body(status), kJsonType);
    res.status = code == 404 ? http_status_of(status.error_code()) : code;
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

  add_json_api(server, state);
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
  const std::string host = address.host.empty() ? "127.0.0.1" : address.host;
  int port = address.port;
  if (port == 0) {
    port = server.bind_to_any_port(host);
  } else if (!server.bind_to_port(host, port)) {
    port = -1;
  }
  if (port <= 0) {
    throw std::runtime_error("http-listen: cannot listen on " + shown_address(host, address.port) +
                             " (in use, or not an address of this machine)");
  }
  address_ = shown_address(host, port);
  thread_ = std::thread([this] { server_->listen_after_bind(); });
  // stop() must not come before the server runs: it would then never end.
  for (int i = 0; i < 5000 && !server_->is_running(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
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
