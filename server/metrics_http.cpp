#include "server/metrics_http.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <stdexcept>

namespace safetymap::server {
namespace {

using Clock = std::chrono::steady_clock;
constexpr auto kClientTimeout = std::chrono::seconds(5);  // a slow client cannot hold the thread
constexpr std::size_t kMaxRequestBytes = 8192;

int parse_port(const std::string& text) {
  if (text.empty() || text.size() > 5 ||
      text.find_first_not_of("0123456789") != std::string::npos) {
    throw std::invalid_argument("port '" + text + "' must be a number from 0 to 65535");
  }
  const int port = std::stoi(text);
  if (port > 65535)
    throw std::invalid_argument("port '" + text + "' must be a number from 0 to 65535");
  return port;
}

std::string format_address(const sockaddr_storage& address) {
  char host[INET6_ADDRSTRLEN] = {};
  if (address.ss_family == AF_INET6) {
    const auto& a = reinterpret_cast<const sockaddr_in6&>(address);
    inet_ntop(AF_INET6, &a.sin6_addr, host, sizeof(host));
    return "[" + std::string(host) + "]:" + std::to_string(ntohs(a.sin6_port));
  }
  const auto& a = reinterpret_cast<const sockaddr_in&>(address);
  inet_ntop(AF_INET, &a.sin_addr, host, sizeof(host));
  return std::string(host) + ":" + std::to_string(ntohs(a.sin_port));
}

// Waits until fd is ready for `events` or the deadline passes or stop() wakes us.
bool wait_ready(int fd, short events, int wake_fd, Clock::time_point deadline) {
  while (true) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
    if (left <= 0) return false;
    pollfd fds[2] = {{fd, events, 0}, {wake_fd, POLLIN, 0}};
    const int n = ::poll(fds, 2, static_cast<int>(left));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0 || fds[1].revents) return false;
    return true;
  }
}

std::string response(int code, const char* reason, const std::string& content_type,
                     const std::string& body, bool head, const char* extra_header = "") {
  std::string out = "HTTP/1.1 " + std::to_string(code) + " " + reason +
                    "\r\nContent-Type: " + content_type +
                    "\r\nContent-Length: " + std::to_string(body.size()) + "\r\n" + extra_header +
                    "Connection: close\r\n\r\n";
  if (!head) out += body;
  return out;
}

}  // namespace

HttpAddress parse_http_address(const std::string& text) {
  HttpAddress address;
  if (text.empty()) throw std::invalid_argument("empty address; give PORT or HOST:PORT");
  if (text[0] == '[') {
    const auto close = text.find(']');
    if (close == std::string::npos || close + 1 >= text.size() || text[close + 1] != ':') {
      throw std::invalid_argument("an IPv6 address must be written [ADDRESS]:PORT");
    }
    address.host = text.substr(1, close - 1);
    address.port = parse_port(text.substr(close + 2));
    return address;
  }
  const auto colon = text.rfind(':');
  if (colon == std::string::npos) {
    address.port = parse_port(text);
    return address;
  }
  address.host = text.substr(0, colon);
  if (address.host.find(':') != std::string::npos) {
    throw std::invalid_argument("an IPv6 address must be written [ADDRESS]:PORT");
  }
  address.port = parse_port(text.substr(colon + 1));
  return address;
}

bool is_loopback_host(const std::string& host) {
  if (host.empty() || host == "localhost") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  if (inet_pton(AF_INET6, host.c_str(), &v6) == 1) {
    if (IN6_IS_ADDR_LOOPBACK(&v6)) return true;
    return IN6_IS_ADDR_V4MAPPED(&v6) && v6.s6_addr[12] == 127;
  }
  return false;  // any other name: it may resolve to a public interface
}

MetricsHttpServer::MetricsHttpServer(const HttpAddress& address,
                                     std::function<std::string()> render)
    : render_(std::move(render)) {
  const std::string host = address.host.empty() ? "127.0.0.1" : address.host;
  const std::string shown = (host.find(':') != std::string::npos ? "[" + host + "]" : host) + ":" +
                            std::to_string(address.port);
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  const std::string port = std::to_string(address.port);
  if (const int rc = getaddrinfo(host.c_str(), port.c_str(), &hints, &found); rc != 0) {
    throw std::runtime_error("metrics-listen: cannot resolve '" + shown + "': " + gai_strerror(rc));
  }
  std::string error = "no address";
  for (addrinfo* a = found; a && listen_fd_ < 0; a = a->ai_next) {
    const int fd =
        ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, a->ai_protocol);
    if (fd < 0) continue;
    const int one = 1;
    setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
    if (::bind(fd, a->ai_addr, a->ai_addrlen) == 0 && ::listen(fd, 16) == 0) {
      listen_fd_ = fd;
    } else {
      error = std::strerror(errno);
      ::close(fd);
    }
  }
  freeaddrinfo(found);
  if (listen_fd_ < 0)
    throw std::runtime_error("metrics-listen: cannot listen on " + shown + ": " + error);
  sockaddr_storage bound{};
  socklen_t length = sizeof(bound);
  getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&bound), &length);
  address_ = format_address(bound);
  int pipe_fds[2];
  if (::pipe2(pipe_fds, O_CLOEXEC | O_NONBLOCK) != 0) {
    ::close(listen_fd_);
    throw std::runtime_error(std::string("metrics-listen: pipe: ") + std::strerror(errno));
  }
  wake_read_ = pipe_fds[0];
  wake_write_ = pipe_fds[1];
  thread_ = std::thread([this] { serve(); });
}

MetricsHttpServer::~MetricsHttpServer() {
  stop();
}

void MetricsHttpServer::stop() {
  if (!thread_.joinable()) return;
  const char byte = 1;
  [[maybe_unused]] const ssize_t n = ::write(wake_write_, &byte, 1);
  thread_.join();
  ::close(listen_fd_);
  ::close(wake_read_);
  ::close(wake_write_);
}

void MetricsHttpServer::serve() {
  while (true) {
    pollfd fds[2] = {{listen_fd_, POLLIN, 0}, {wake_read_, POLLIN, 0}};
    if (::poll(fds, 2, -1) < 0) {
      if (errno == EINTR) continue;
      return;
    }
    if (fds[1].revents) return;
    const int client = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
    if (client < 0) continue;  // the peer left, or EAGAIN
    answer(client);
    ::close(client);
  }
}

void MetricsHttpServer::answer(int client) {
  const auto deadline = Clock::now() + kClientTimeout;
  std::string request;
  while (request.find("\r\n\r\n") == std::string::npos) {
    if (request.size() > kMaxRequestBytes) break;
    if (!wait_ready(client, POLLIN, wake_read_, deadline)) return;
    char buffer[2048];
    const ssize_t n = ::recv(client, buffer, sizeof(buffer), 0);
    if (n == 0) return;
    if (n < 0) {
      if (errno == EAGAIN || errno == EINTR) continue;
      return;
    }
    request.append(buffer, static_cast<std::size_t>(n));
  }

  // Request line: METHOD SP TARGET SP HTTP/x.y
  const std::string line = request.substr(0, request.find("\r\n"));
  const auto sp1 = line.find(' ');
  const auto sp2 = sp1 == std::string::npos ? sp1 : line.find(' ', sp1 + 1);
  std::string reply;
  if (request.find("\r\n\r\n") == std::string::npos) {
    reply = response(431, "Request Header Fields Too Large", "text/plain", "request too large\n",
                     false);
  } else if (sp2 == std::string::npos || line.compare(sp2 + 1, 5, "HTTP/") != 0) {
    reply = response(400, "Bad Request", "text/plain", "malformed request line\n", false);
  } else {
    const std::string method = line.substr(0, sp1);
    std::string target = line.substr(sp1 + 1, sp2 - sp1 - 1);
    target = target.substr(0, target.find('?'));
    const bool head = method == "HEAD";
    if (method != "GET" && !head) {
      reply = response(405, "Method Not Allowed", "text/plain", "only GET and HEAD\n", false,
                       "Allow: GET, HEAD\r\n");
    } else if (target != "/metrics") {
      reply =
          response(404, "Not Found", "text/plain", "not found; metrics are at /metrics\n", head);
    } else {
      try {
        reply = response(200, "OK", "text/plain; version=0.0.4; charset=utf-8", render_(), head);
      } catch (const std::exception& e) {
        reply = response(500, "Internal Server Error", "text/plain", std::string(e.what()) + "\n",
                         head);
      }
    }
  }

  std::size_t sent = 0;
  while (sent < reply.size()) {
    if (!wait_ready(client, POLLOUT, wake_read_, deadline)) return;
    const ssize_t n = ::send(client, reply.data() + sent, reply.size() - sent, MSG_NOSIGNAL);
    if (n < 0) {
      if (errno == EAGAIN || errno == EINTR) continue;
      return;
    }
    sent += static_cast<std::size_t>(n);
  }
  ::shutdown(client, SHUT_WR);
}

}  // namespace safetymap::server
