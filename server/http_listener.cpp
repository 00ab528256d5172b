#include "server/http_listener.hpp"

#include <fcntl.h>
#include <httplib.h>
#include <netdb.h>
#include <openssl/err.h>
#include <openssl/ssl.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <condition_variable>
#include <cstdlib>
#include <cstring>
#include <list>
#include <map>
#include <mutex>
#include <stdexcept>
#include <type_traits>
#include <vector>

#include "server/config.hpp"
#include "server/http_server.hpp"

namespace safetymap::server {
namespace {

using Clock = std::chrono::steady_clock;

// The loop's own bounds (docs/security.md, "HTTP"); a listener's are in its ListenerBounds.
constexpr std::size_t kBodyFramingBytes = 64 << 10;  // chunk sizes and trailers beyond the limit
constexpr auto kKeepAliveIdle = std::chrono::seconds(5);
constexpr auto kWriteStall = std::chrono::seconds(10);  // the client took no byte for this long
constexpr auto kLingerTime = std::chrono::seconds(1);
constexpr auto kRefusalLingerTime = std::chrono::milliseconds(100);
constexpr std::size_t kLingerBytes = 16 << 20;
constexpr auto kPollSlice = std::chrono::milliseconds(100);  // how soon a stopping server is seen
constexpr std::size_t kSpareThreads = 16;  // answer connections over the caps while all are busy
constexpr std::size_t kReadBufferBytes = 16 << 10;

// The request this thread (a connection's) reads or answers.
thread_local RequestState* this_request = nullptr;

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
  Connection(socket_t fd, const std::atomic<socket_t>& listening, const ListenerBounds& bounds)
      : fd_(fd), listening_(listening), bounds_(bounds), buffer_(kReadBufferBytes) {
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
  const ListenerBounds& bounds_;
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
    if (request.head_bytes > bounds_.max_head_bytes ||
        request.head_lines > bounds_.max_header_lines + 2) {
      request.head_too_large = true;
      return -1;
    }
  } else {
    request.body_bytes += n;
    if (request.body_bytes > bounds_.body_limit + kBodyFramingBytes) {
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
  explicit ConnectionCaps(const ListenerBounds& bounds) : bounds_(bounds) {}
  /// Empty when `peer` may open one more (leave() it later), else why not.
  std::string enter(const std::string& peer) {
    std::lock_guard lock(mutex_);
    if (open_ >= bounds_.max_connections) {
      return "too many " + bounds_.connections + ": " + std::to_string(bounds_.max_connections) +
             " are open" + bounds_.max_connections_flag + "; retry later";
    }
    std::size_t& mine = open_by_peer_[peer];
    if (mine >= bounds_.max_connections_per_peer) {
      return "too many " + bounds_.connections + " from " + peer + ": " +
             std::to_string(bounds_.max_connections_per_peer) + " are open" +
             bounds_.per_peer_flag + "; retry later";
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
  const ListenerBounds& bounds_;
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

// What bind_bounded_server needs of a BoundedServer of either kind.
class ListeningSocket {
 public:
  virtual ~ListeningSocket() = default;
  /// httplib listens with a backlog of 5: connections beyond wait for the kernel's retries
  /// (a second and more), as if the server were slow. After binding: the system's largest.
  virtual void widen_backlog() = 0;
};

// httplib's server (plain or TLS) with its own loop per connection: the caps, the handshake and
// every request by its deadline and within its bounds, keep-alive bounded, a refusal in the
// middle of a request closing the connection.
template <typename Base>
class BoundedServer final : public Base, public ListeningSocket {
 public:
  template <typename... Args>
  explicit BoundedServer(const ListenerBounds& bounds, Args&&... args)
      : Base(std::forward<Args>(args)...), bounds_(bounds), caps_(bounds_) {}

  void widen_backlog() override { ::listen(this->svr_sock_, SOMAXCONN); }

 private:
  bool process_and_close_socket(socket_t sock) override {
    serve(sock);
    ::shutdown(sock, SHUT_RDWR);
    ::close(sock);
    return true;
  }

  void serve(socket_t sock) {
    Connection connection(sock, this->svr_sock_, bounds_);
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
    for (int served = 0; served < bounds_.keep_alive_requests; ++served) {
      if (!connection.wait_for_request(served == 0 ? bounds_.request_time : kKeepAliveIdle)) return;
      RequestState request;
      request.deadline = Clock::now() + bounds_.request_time;
      connection.begin(&request);
      this_request = &request;
      bool closed = false;
      const bool answered = this->process_request(
          connection, served + 1 == bounds_.keep_alive_requests, closed, nullptr);
      this_request = nullptr;
      connection.begin(nullptr);
      const bool cut = request.timed_out || request.head_too_large || request.body_too_large;
      if (cut && request.started && request.written == 0) {  // httplib gave up without answering
        if (request.timed_out) {
          connection.answer(408, "Request Timeout", bounds_.timeout_message);
        } else {
          connection.answer(431, "Request Header Fields Too Large", bounds_.head_message);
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
  const ListenerBounds bounds_;
  ConnectionCaps caps_;
};

std::string shown_address(const std::string& host, int port) {
  return (host.find(':') != std::string::npos ? "[" + host + "]" : host) + ":" +
         std::to_string(port);
}

}  // namespace

RequestState* current_request() {
  return this_request;
}

void close_after_answer(httplib::Response& res) {
  if (this_request) this_request->close_after = true;
  if (!res.has_header("Connection")) res.set_header("Connection", "close");
}

int cut_request_status(httplib::Response& res) {
  const RequestState* request = this_request;
  if (!request) return 0;
  const int status = request->body_too_large   ? 413
                     : request->head_too_large ? 431
                     : request->timed_out      ? 408
                                               : 0;
  if (status != 0) close_after_answer(res);
  return status;
}

std::unique_ptr<httplib::Server> make_bounded_server(const ListenerBounds& bounds,
                                                     const ListenerTls* tls) {
  std::unique_ptr<httplib::Server> server;
  if (!tls) {
    server = std::make_unique<BoundedServer<httplib::Server>>(bounds);
  } else {
    server = std::make_unique<BoundedServer<httplib::SSLServer>>(
        bounds, tls->cert.c_str(), tls->key.c_str(),
        tls->client_ca.empty() ? nullptr : tls->client_ca.c_str());
  }
  const std::size_t threads = bounds.max_connections + kSpareThreads;
  server->new_task_queue = [threads] { return new ConnectionThreads(threads); };
  // The port is this server's alone (httplib would also set SO_REUSEPORT).
  server->set_socket_options([](socket_t sock) {
    const int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof yes);
  });
  return server;
}

std::string bind_bounded_server(httplib::Server& server, const HttpAddress& address,
                                const std::string& flag) {
  const std::string host = address.host.empty() ? "127.0.0.1" : address.host;
  int port = address.port;
  if (port == 0) {
    port = server.bind_to_any_port(host);
  } else if (!server.bind_to_port(host, port)) {
    port = -1;
  }
  if (port <= 0) {
    throw std::runtime_error(flag + ": cannot listen on " + shown_address(host, address.port) +
                             " (in use, or not an address of this machine)");
  }
  dynamic_cast<ListeningSocket&>(server).widen_backlog();
  return shown_address(host, port);
}

void start_bounded_server(httplib::Server& server, std::thread& thread) {
  thread = std::thread([&server] { server.listen_after_bind(); });
  // stop() must not come before the server runs: it would then never end.
  for (int i = 0; i < 5000 && !server.is_running(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
}

}  // namespace safetymap::server
