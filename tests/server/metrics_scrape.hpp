#pragma once
// Reading safetymapd's Prometheus endpoint in tests: a raw HTTP/1.1 exchange, the exposition
// parsed into samples, the endpoint's port from the server's log.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <map>
#include <regex>
#include <sstream>
#include <string>

#include <gmock/gmock.h>

namespace safetymap::testing {

using ::testing::HasSubstr;
using ::testing::StartsWith;

// A raw HTTP/1.1 exchange with 127.0.0.1:port; the whole reply.
inline std::string http(int port, const std::string& request) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(static_cast<std::uint16_t>(port));
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string reply;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0) {
    ::send(fd, request.data(), request.size(), MSG_NOSIGNAL);
    char buffer[8192];
    while (true) {
      const ssize_t n = ::recv(fd, buffer, sizeof(buffer), 0);
      if (n <= 0) break;
      reply.append(buffer, static_cast<std::size_t>(n));
    }
  }
  ::close(fd);
  return reply;
}

inline std::string get(int port, const std::string& path) {
  return http(port, "GET " + path + " HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n");
}

// Every sample of an exposition: "name{labels}" -> value. Checks the line syntax on the way.
inline std::map<std::string, double> parse_exposition(const std::string& text) {
  std::map<std::string, double> samples;
  std::istringstream lines(text);
  std::string line;
  const std::regex sample(R"(^([a-zA-Z_:][a-zA-Z0-9_:]*(\{[^}]*\})?) (\S+)$)");
  while (std::getline(lines, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::smatch m;
    EXPECT_TRUE(std::regex_match(line, m, sample)) << "bad sample line: " << line;
    if (m.size() == 4) samples[m[1]] = m[3] == "+Inf" ? INFINITY : std::stod(m[3]);
  }
  return samples;
}

// The port of the metrics endpoint from the server's "metrics_listening" log line.
inline int metrics_port(const std::string& log) {
  std::smatch m;
  const std::regex line(R"(metrics_listening address=127\.0\.0\.1:(\d+))");
  if (!std::regex_search(log, m, line)) {
    ADD_FAILURE() << "no metrics_listening line in:\n" << log;
    return 0;
  }
  return std::stoi(m[1]);
}

inline std::map<std::string, double> scrape(int port) {
  const std::string reply = get(port, "/metrics");
  EXPECT_THAT(reply, StartsWith("HTTP/1.1 200 OK\r\n"));
  EXPECT_THAT(reply, HasSubstr("Content-Type: text/plain; version=0.0.4"));
  return parse_exposition(reply.substr(reply.find("\r\n\r\n") + 4));
}

inline double value(const std::map<std::string, double>& s, const std::string& key) {
  const auto it = s.find(key);
  return it == s.end() ? 0.0 : it->second;
}

}  // namespace safetymap::testing
