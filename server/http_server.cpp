#include "server/http_server.hpp"

#include <fcntl.h>
#include <httplib.h>
#include <netdb.h>
#include <openssl/err.h>
#include <openssl/ssl.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <list>
#include <map>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <type_traits>
#include <vector>

#include "rpc/methods.hpp"
#include "server/config.hpp"
#include "server/http_api.hpp"
#include "server/http_body.hpp"
#include "server/method_registry.hpp"
#include "server/metrics_http.hpp"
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

// The bounds of every request and connection (docs/security.md, "HTTP").
constexpr std::size_t kMaxHeadBytes = 32 << 10;  // request line and headers together
constexpr std::size_t kMaxHeaderLines = 100;
constexpr std::size_t kBodyFramingBytes = 64 << 10;  // chunk sizes and trailers beyond the limit
constexpr int kKeepAliveRequests = 100;              // requests on one connection
constexpr auto kKeepAliveIdle = std::chrono::seconds(5);
constexpr auto kWriteStall = std::chrono::seconds(10);  // the client took no byte for this long
constexpr auto kLingerTime = std::chrono::seconds(1);
constexpr auto kRefusalLingerTime = std::chrono::milliseconds(100);
constexpr std::size_t kLingerBytes = 16 << 20;
constexpr auto kPollSlice = std::chrono::milliseconds(100);  // how soon a stopping server is seen
constexpr std::size_t kSpareThreads = 16;  // answer connections over the caps while all are busy
constexpr std::size_t kReadBufferBytes = 16 << 10;

// One request on a connection: what it has read, by when it must have arrived, why reading
// stopped.
struct RequestState {
  Clock::time_point deadline;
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

// The request this thread (a connection's) reads or answers, for the handlers.
thread_local RequestState* current_request = nullptr;

std::string timeout_message(Clock::duration request_time) {
  std::ostringstream seconds;
  seconds << std::chrono::duration<double>(request_time).count();
  return "request: not received within " + seconds.str() + " s (--http-request-seconds)";
}

std::string head_message() {
  return "request head: over " + std::to_string(kMaxHeaderLines) + " header lines or " +
         std::to_string(kMaxHeadBytes) + " bytes, the largest request head";
}

void close_after_answer(httplib::Response& res) {
  if (current_request) current_request->close_after = true;
  if (!res.has_header("Connection")) res.set_header("Connection", "close");
}

std::string numeric_address(const sockaddr_storage& address, socklen_t length, int& port) {
  char host[NI_MAXHOST] = "";
  char service[NI_MAXSERV] = "";
  port = 0;
  if (getnameinfo(reinterpret_cast<const sockaddr*>(&address), length, host, sizeof host, service,
                  sizeof service, NI_NUMERICHOST | NI_NUMERICSERV) != 0) {
    return "";
  }
  port = std::atoi(service);
  std::string text = host;
  if (text.rfind("::ffff:", 0) == 0 && text.find('.') != std::string::npos) text = text.substr(7);
  return text;
}

// One client connection as httplib reads and writes it: plain or TLS over a non-blocking
// socket, with a read buffer (httplib reads a request's head a byte at a time) and the current
// request's bounds, counted on every byte handed to httplib. Reads wait until the request's
// deadline at most, writes until the client has taken nothing for kWriteStall.
class Connection final : public httplib::Stream {
 public:
  Connection(socket_t fd, const std::atomic<socket_t>& listening, std::size_t body_limit)
      : fd_(fd), listening_(listening), body_limit_(body_limit), buffer_(kReadBufferBytes) {
    ::fcntl(fd_, F_SETFL, ::fcntl(fd_, F_GETFL) | O_NONBLOCK);
    sockaddr_storage address{};
    socklen_t length = sizeof address;
    if (::getpeername(fd_, reinterpret_cast<sockaddr*>(&address), &length) == 0)
      remote_ip_ = numeric_address(address, length, remote_port_);
    length = sizeof address;
    if (::getsockname(fd_, reinterpret_cast<sockaddr*>(&address), &length) == 0)
      local_ip_ = numeric_address(address, length, local_port_);
  }
  ~Connection() override {
    if (ssl_) SSL_free(ssl_);
  }
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  bool is_readable() const override { return buffered() || wait(POLLIN, Clock::now(), true); }
  bool is_writable() const override { return wait(POLLOUT, Clock::now() + kWriteStall, false); }
  ssize_t read(char* ptr, size_t size) override;
  ssize_t write(const char* ptr, size_t size) override;
  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    ip = remote_ip_;
    port = remote_port_;
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    ip = local_ip_;
    port = local_port_;
  }
  socket_t socket() const override { return fd_; }

  const std::string& remote_ip() const { return remote_ip_; }
  /// The TLS handshake, by `deadline`.
  bool start_tls(SSL_CTX* context, Clock::time_point deadline);
  /// Waits up to `idle` for the next request's first byte; false when none comes, the client
  /// closed or the server stops.
  bool wait_for_request(Clock::duration idle) const {
    return buffered() || wait(POLLIN, Clock::now() + idle, true);
  }
  /// The request that the next reads and writes belong to (nullptr: none).
  void begin(RequestState* request) { request_ = request; }
  /// A fixed plain-text answer, then the connection ends.
  void answer(int status, const char* reason, const std::string& message);
  /// After an answer that left part of the request unread: stop sending, then read and drop
  /// what the client still sends for a moment, so that it reads the answer rather than a reset.
  void linger(Clock::duration time);
  void end_tls() {
    if (!ssl_ || tls_ended_) return;
    tls_ended_ = true;
    ERR_clear_error();
    SSL_shutdown(ssl_);  // one try: the close_notify, if the socket takes it
  }

 private:
  bool buffered() const { return pos_ < end_ || (ssl_ && SSL_pending(ssl_) > 0); }
  // Waits for `events` until `until`; false then, or at once when `stop_early` and the server
  // stops.
  bool wait(short events, Clock::time_point until, bool stop_early) const {
    for (;;) {
      if (stop_early && listening_ == INVALID_SOCKET) return false;
      const auto left = until - Clock::now();
      const auto ms = std::chrono::ceil<std::chrono::milliseconds>(std::min<Clock::duration>(
          std::max<Clock::duration>(left, Clock::duration::zero()), kPollSlice));
      pollfd p{fd_, events, 0};
      const int ready = ::poll(&p, 1, static_cast<int>(ms.count()));
      if (ready > 0) return true;  // errors and hang-ups too: the next call tells
      if (ready < 0 && errno != EINTR) return false;
      if (left <= Clock::duration::zero()) return false;
    }
  }
  bool fill();

  socket_t fd_;
  const std::atomic<socket_t>& listening_;
  std::size_t body_limit_;
  SSL* ssl_ = nullptr;
  bool tls_ended_ = false;
  std::vector<char> buffer_;
  std::size_t pos_ = 0, end_ = 0;
  RequestState* request_ = nullptr;
  std::string remote_ip_, local_ip_;
  int remote_port_ = 0, local_port_ = 0;
};

bool Connection::start_tls(SSL_CTX* context, Clock::time_point deadline) {
  ssl_ = SSL_new(context);
  if (!ssl_ || SSL_set_fd(ssl_, fd_) != 1) return false;
  SSL_set_mode(ssl_, SSL_MODE_ENABLE_PARTIAL_WRITE | SSL_MODE_ACCEPT_MOVING_WRITE_BUFFER);
  for (;;) {
    ERR_clear_error();
    const int rc = SSL_accept(ssl_);
    if (rc == 1) return true;
    const int error = SSL_get_error(ssl_, rc);
    if (error != SSL_ERROR_WANT_READ && error != SSL_ERROR_WANT_WRITE) {
      tls_ended_ = true;  // no shutdown after a failed handshake
      return false;
    }
    if (!wait(error == SSL_ERROR_WANT_READ ? POLLIN : POLLOUT, deadline, true)) return false;
  }
}

// Refills the buffer, waiting until the request's deadline at most.
bool Connection::fill() {
  for (;;) {
    short want = POLLIN;
    if (ssl_) {
      ERR_clear_error();
      const int n = SSL_read(ssl_, buffer_.data(), static_cast<int>(buffer_.size()));
      if (n > 0) {
        pos_ = 0;
        end_ = static_cast<std::size_t>(n);
        return true;
      }
      const int error = SSL_get_error(ssl_, n);
      if (error == SSL_ERROR_WANT_WRITE) {
        want = POLLOUT;
      } else if (error != SSL_ERROR_WANT_READ) {
        tls_ended_ = error != SSL_ERROR_ZERO_RETURN;
        return false;
      }
    } else {
      const ssize_t n = ::recv(fd_, buffer_.data(), buffer_.size(), 0);
      if (n > 0) {
        pos_ = 0;
        end_ = static_cast<std::size_t>(n);
        return true;
      }
      if (n == 0) return false;
      if (errno == EINTR) continue;
      if (errno != EAGAIN && errno != EWOULDBLOCK) return false;
    }
    if (!wait(want, request_->deadline, true)) {
      if (Clock::now() >= request_->deadline) request_->timed_out = true;
      return false;
    }
  }
}

ssize_t Connection::read(char* ptr, size_t size) {
  if (!request_) return -1;
  if (size == 0) return 0;
  if (pos_ == end_ && !fill()) return -1;
  const std::size_t n = std::min(size, end_ - pos_);
  const char* from = buffer_.data() + pos_;
  RequestState& request = *request_;
  request.started = true;
  if (request.in_head) {
    request.head_bytes += n;
    request.head_lines += static_cast<std::size_t>(std::count(from, from + n, '\n'));
    // The request line, the headers and the empty line that ends them.
    if (request.head_bytes > kMaxHeadBytes || request.head_lines > kMaxHeaderLines + 2) {
      request.head_too_large = true;
      return -1;
    }
  } else {
    request.body_bytes += n;
    if (request.body_bytes > body_limit_ + kBodyFramingBytes) {
      request.body_too_large = true;
      return -1;
    }
  }
  std::memcpy(ptr, from, n);
  pos_ += n;
  return static_cast<ssize_t>(n);
}

ssize_t Connection::write(const char* ptr, size_t size) {
  std::size_t sent = 0;
  while (sent < size) {
    short want = POLLOUT;
    if (ssl_) {
      ERR_clear_error();
      const int n = SSL_write(ssl_, ptr + sent,
                              static_cast<int>(std::min<std::size_t>(size - sent, 1 << 20)));
      if (n > 0) {
        sent += static_cast<std::size_t>(n);
        continue;
      }
      const int error = SSL_get_error(ssl_, n);
      if (error == SSL_ERROR_WANT_READ) {
        want = POLLIN;
      } else if (error != SSL_ERROR_WANT_WRITE) {
        tls_ended_ = true;
        return -1;
      }
    } else {
      const ssize_t n = ::send(fd_, ptr + sent, size - sent, MSG_NOSIGNAL);
      if (n > 0) {
        sent += static_cast<std::size_t>(n);
        continue;
      }
      if (n < 0 && errno == EINTR) continue;
      if (n == 0 || (errno != EAGAIN && errno != EWOULDBLOCK)) return -1;
    }
    if (!wait(want, Clock::now() + kWriteStall, false)) return -1;
  }
  if (request_) request_->written += size;
  return static_cast<ssize_t>(size);
}

void Connection::answer(int status, const char* reason, const std::string& message) {
  const std::string body = message + "\n";
  const std::string text = "HTTP/1.1 " + std::to_string(status) + " " + reason +
                           "\r\nContent-Type: text/plain; charset=utf-8\r\nContent-Length: " +
                           std::to_string(body.size()) +
                           "\r\nConnection: close\r\nX-Content-Type-Options: nosniff\r\n"
                           "Content-Security-Policy: " +
                           kContentSecurityPolicy + "\r\n\r\n" + body;
  write(text.data(), text.size());
}

void Connection::linger(Clock::duration time) {
  end_tls();
  ::shutdown(fd_, SHUT_WR);
  const auto until = Clock::now() + time;
  std::size_t dropped = 0;
  char scrap[16 << 10];
  while (dropped < kLingerBytes && wait(POLLIN, until, true)) {
    const ssize_t n = ::recv(fd_, scrap, sizeof scrap, 0);
    if (n > 0) {
      dropped += static_cast<std::size_t>(n);
    } else if (n == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
      return;
    }
  }
}

// Connections open at once, overall and per client address.
class ConnectionCaps {
 public:
  ConnectionCaps(std::size_t overall, std::size_t per_peer)
      : overall_(overall), per_peer_(per_peer) {}
  /// Empty when `peer` may open one more (leave() it later), else why not.
  std::string enter(const std::string& peer) {
    std::lock_guard lock(mutex_);
    if (open_ >= overall_) {
      return "too many HTTP connections: " + std::to_string(overall_) +
             " are open (--http-max-connections); retry later";
    }
    std::size_t& mine = open_by_peer_[peer];
    if (mine >= per_peer_) {
      return "too many HTTP connections from " + peer + ": " + std::to_string(per_peer_) +
             " are open (--http-max-connections-per-peer); retry later";
    }
    ++mine;
    ++open_;
    return "";
  }
  void leave(const std::string& peer) {
    std::lock_guard lock(mutex_);
    --open_;
    if (--open_by_peer_[peer] == 0) open_by_peer_.erase(peer);
  }

 private:
  std::mutex mutex_;
  const std::size_t overall_, per_peer_;
  std::size_t open_ = 0;
  std::map<std::string, std::size_t> open_by_peer_;
};

// httplib's task queue: each connection on a thread of its own (threads are kept for the next
// connections), so that slow clients hold only their own. At most `max_threads`; connections
// beyond wait for a thread (and are refused by the caps when it comes).
class ConnectionThreads final : public httplib::TaskQueue {
 public:
  explicit ConnectionThreads(std::size_t max_threads) : max_threads_(max_threads) {}
  void enqueue(std::function<void()> fn) override {
    std::lock_guard lock(mutex_);
    jobs_.push_back(std::move(fn));
    if (jobs_.size() > idle_ && threads_.size() < max_threads_) {
      threads_.emplace_back([this] { work(); });
    } else {
      changed_.notify_one();
    }
  }
  void shutdown() override {
    {
      std::lock_guard lock(mutex_);
      stopping_ = true;
    }
    changed_.notify_all();
    for (std::thread& thread : threads_) thread.join();
  }

 private:
  void work() {
    std::unique_lock lock(mutex_);
    for (;;) {
      ++idle_;
      changed_.wait(lock, [this] { return stopping_ || !jobs_.empty(); });
      --idle_;
      if (jobs_.empty()) return;  // stopping, every job done
      std::function<void()> job = std::move(jobs_.front());
      jobs_.pop_front();
      lock.unlock();
      job();
      lock.lock();
    }
  }

  const std::size_t max_threads_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::list<std::function<void()>> jobs_;
  std::vector<std::thread> threads_;
  std::size_t idle_ = 0;
  bool stopping_ = false;
};

struct ConnectionBounds {
  std::size_t body_limit;
  Clock::duration request_time;
  std::size_t max_connections;
  std::size_t max_connections_per_peer;
};

// httplib's server (plain or TLS) with its own loop per connection: the caps, the handshake and
// every request by its deadline and within its bounds, keep-alive bounded, a refusal in the
// middle of a request closing the connection.
// What HttpServer needs of a BoundedServer of either kind.
class ListeningSocket {
 public:
  virtual ~ListeningSocket() = default;
  /// httplib listens with a backlog of 5: connections beyond wait for the kernel's retries
  /// (a second and more), as if the server were slow. After binding: the system's largest.
  virtual void widen_backlog() = 0;
};

template <typename Base>
class BoundedServer final : public Base, public ListeningSocket {
 public:
  template <typename... Args>
  explicit BoundedServer(const ConnectionBounds& bounds, Args&&... args)
      : Base(std::forward<Args>(args)...),
        bounds_(bounds),
        caps_(bounds.max_connections, bounds.max_connections_per_peer) {}

  void widen_backlog() override { ::listen(this->svr_sock_, SOMAXCONN); }

 private:
  bool process_and_close_socket(socket_t sock) override {
    serve(sock);
    ::shutdown(sock, SHUT_RDWR);
    ::close(sock);
    return true;
  }

  void serve(socket_t sock) {
    Connection connection(sock, this->svr_sock_, bounds_.body_limit);
    const std::string refusal = caps_.enter(connection.remote_ip());
    if (!refusal.empty()) {
      if constexpr (!kTls) connection.answer(503, "Service Unavailable", refusal);
      connection.linger(kRefusalLingerTime);
      return;
    }
    serve_requests(connection);
    connection.end_tls();
    caps_.leave(connection.remote_ip());
  }

  void serve_requests(Connection& connection) {
    if constexpr (kTls) {
      if (!connection.start_tls(this->ssl_context(), Clock::now() + bounds_.request_time)) return;
    }
    for (int served = 0; served < kKeepAliveRequests; ++served) {
      if (!connection.wait_for_request(served == 0 ? bounds_.request_time : kKeepAliveIdle)) return;
      RequestState request;
      request.deadline = Clock::now() + bounds_.request_time;
      connection.begin(&request);
      current_request = &request;
      bool closed = false;
      const bool answered =
          this->process_request(connection, served + 1 == kKeepAliveRequests, closed, nullptr);
      current_request = nullptr;
      connection.begin(nullptr);
      const bool cut = request.timed_out || request.head_too_large || request.body_too_large;
      if (cut && request.started && request.written == 0) {  // httplib gave up without answering
        if (request.timed_out) {
          connection.answer(408, "Request Timeout", timeout_message(bounds_.request_time));
        } else {
          connection.answer(431, "Request Header Fields Too Large", head_message());
        }
      }
      if (cut || request.close_after) {
        connection.linger(kLingerTime);
        return;
      }
      if (!answered || closed) return;
    }
  }

  static constexpr bool kTls = std::is_base_of_v<httplib::SSLServer, Base>;
  const ConnectionBounds bounds_;
  ConnectionCaps caps_;
};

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
  const ConnectionBounds bounds{static_cast<std::size_t>(config.request_limit()),
                                std::chrono::duration_cast<Clock::duration>(
                                    std::chrono::duration<double>(config.http_request_s)),
                                static_cast<std::size_t>(config.http_max_connections),
                                static_cast<std::size_t>(config.http_max_connections_per_peer)};
  if (config.tls_cert.empty()) return std::make_unique<BoundedServer<httplib::Server>>(bounds);
  auto server = std::make_unique<BoundedServer<httplib::SSLServer>>(
      bounds, config.tls_cert.c_str(), config.tls_key.c_str(),
      config.tls_client_ca.empty() ? nullptr : config.tls_client_ca.c_str());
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
  if (current_request) current_request->in_head = false;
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
    if (current_request) current_request->body_too_large = true;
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
      if (current_request) current_request->body_too_large = true;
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
  const std::size_t threads = static_cast<std::size_t>(config.http_max_connections) + kSpareThreads;
  server.new_task_queue = [threads] { return new ConnectionThreads(threads); };
  // The port is this server's alone (httplib would also set SO_REUSEPORT).
  server.set_socket_options([](socket_t sock) {
    const int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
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
        if (const RequestState* request = current_request) {
          if (request->timed_out) res.status = 408;
          if (request->head_too_large) res.status = 431;
          if (request->body_too_large) res.status = 413;
          if (request->timed_out || request->head_too_large || request->body_too_large)
            close_after_answer(res);
        }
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
  dynamic_cast<ListeningSocket&>(*server_).widen_backlog();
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
