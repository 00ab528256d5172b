// The HTTP endpoint (--http-listen) under its bounds, against the real safetymapd: bodies over
// the request limit (chunked, without a length, gzip and br) refused with 413 as they arrive,
// headers bounded with 431, a whole-request deadline against slow clients (408), connection caps
// overall and per peer (503), an exclusive port, the Origin and Host checks (403), JSON
// ExportSamples inside the memory budget, and the same loop's bounds on the Prometheus
// endpoint. Each reads the server's VmHWM against its base.
#include <arpa/inet.h>
#include <brotli/encode.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <atomic>
#include <functional>
#include <future>
#include <regex>

#include <gmock/gmock.h>
#include <google/protobuf/util/json_util.h>

#include "core/common/json.hpp"
#include "metrics_scrape.hpp"
#include "proc_memory.hpp"
#include "server_harness.hpp"
#include "test_certificates.hpp"
#include "tests/support/sanitized_build.hpp"

// Last: it includes <resolv.h>, whose _res macro is a parameter name in Eigen's headers.
#include <httplib.h>

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

constexpr std::size_t kMiB = std::size_t{1} << 20;
// What a refused request may leave in the server's peak memory: a body up to the request limit
// (8 MiB here), the decoder's window, glibc's free lists; under AddressSanitizer its quarantine.
constexpr std::size_t kSlack = (kAddressSanitizedBuild ? 512 : 96) * kMiB;

// A TCP connection to 127.0.0.1:port, from `source` (another loopback address) when given.
class RawConnection {
 public:
  explicit RawConnection(int port, const char* source = nullptr)
      : fd_(::socket(AF_INET, SOCK_STREAM, 0)) {
    if (source) {
      sockaddr_in from{};
      from.sin_family = AF_INET;
      ::inet_pton(AF_INET, source, &from.sin_addr);
      EXPECT_EQ(::bind(fd_, reinterpret_cast<sockaddr*>(&from), sizeof from), 0) << source;
    }
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(static_cast<std::uint16_t>(port));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&address), sizeof address) == 0;
    EXPECT_TRUE(connected_) << "connect to port " << port;
  }
  ~RawConnection() { close(); }
  RawConnection(const RawConnection&) = delete;
  RawConnection& operator=(const RawConnection&) = delete;

  void close() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }
  /// Sends all of `text` unless the server answers or closes first (then false).
  bool send(const std::string& text) {
    std::size_t sent = 0;
    while (sent < text.size()) {
      pollfd p{fd_, POLLIN | POLLOUT, 0};
      if (::poll(&p, 1, 10'000) <= 0) return false;
      if (p.revents & (POLLIN | POLLERR | POLLHUP)) {
        read_available();
        return false;
      }
      const ssize_t n =
          ::send(fd_, text.data() + sent, text.size() - sent, MSG_NOSIGNAL | MSG_DONTWAIT);
      if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
      if (n <= 0) return false;
      sent += static_cast<std::size_t>(n);
    }
    return true;
  }
  /// Reads until the server closes or `seconds` pass; what arrived so far.
  const std::string& read_reply(double seconds = 20) {
    const auto until = Clock::now() + std::chrono::milliseconds(static_cast<int>(seconds * 1000));
    while (!closed_ && Clock::now() < until) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 100) > 0) read_available();
    }
    return reply_;
  }
  /// Reads until `reply()` holds a whole answer head, the server closes or `seconds` pass.
  const std::string& read_head(double seconds = 20) {
    const auto until = Clock::now() + std::chrono::milliseconds(static_cast<int>(seconds * 1000));
    while (!closed_ && reply_.find("\r\n\r\n") == std::string::npos && Clock::now() < until) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 100) > 0) read_available();
    }
    return reply_;
  }
  const std::string& reply() const { return reply_; }
  bool closed() const { return closed_; }
  bool connected() const { return connected_; }

 private:
  void read_available() {
    char buffer[16384];
    for (;;) {
      const ssize_t n = ::recv(fd_, buffer, sizeof buffer, MSG_DONTWAIT);
      if (n > 0) {
        reply_.append(buffer, static_cast<std::size_t>(n));
        continue;
      }
      if (n == 0 || (errno != EAGAIN && errno != EINTR)) closed_ = true;
      return;
    }
  }

  int fd_;
  bool connected_ = false;
  bool closed_ = false;
  std::string reply_;
};

// `total` bytes of JSON whitespace compressed with gzip (Content-Encoding: gzip).
std::string gzip_of_spaces(std::size_t total) {
  z_stream stream{};
  EXPECT_EQ(deflateInit2(&stream, 9, Z_DEFLATED, 15 + 16, 9, Z_DEFAULT_STRATEGY), Z_OK);
  const std::string piece(kMiB, ' ');
  std::string out;
  std::vector<char> buffer(kMiB);
  for (std::size_t done = 0; done < total; done += piece.size()) {
    stream.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(piece.data()));
    stream.avail_in = static_cast<uInt>(piece.size());
    const int flush = done + piece.size() >= total ? Z_FINISH : Z_NO_FLUSH;
    do {
      stream.next_out = reinterpret_cast<Bytef*>(buffer.data());
      stream.avail_out = static_cast<uInt>(buffer.size());
      deflate(&stream, flush);
      out.append(buffer.data(), buffer.size() - stream.avail_out);
    } while (stream.avail_out == 0);
  }
  deflateEnd(&stream);
  return out;
}

// The same with Brotli (Content-Encoding: br).
std::string brotli_of_spaces(std::size_t total) {
  BrotliEncoderState* state = BrotliEncoderCreateInstance(nullptr, nullptr, nullptr);
  BrotliEncoderSetParameter(state, BROTLI_PARAM_QUALITY, 5);
  BrotliEncoderSetParameter(state, BROTLI_PARAM_LGWIN, 24);
  const std::string piece(kMiB, ' ');
  std::string out;
  std::vector<std::uint8_t> buffer(kMiB);
  for (std::size_t done = 0; done < total; done += piece.size()) {
    const bool last = done + piece.size() >= total;
    std::size_t in_left = piece.size();
    const auto* in = reinterpret_cast<const std::uint8_t*>(piece.data());
    do {
      std::size_t out_left = buffer.size();
      std::uint8_t* next_out = buffer.data();
      BrotliEncoderCompressStream(state, last ? BROTLI_OPERATION_FINISH : BROTLI_OPERATION_PROCESS,
                                  &in_left, &in, &out_left, &next_out, nullptr);
      out.append(reinterpret_cast<const char*>(buffer.data()), buffer.size() - out_left);
    } while (in_left > 0 || BrotliEncoderHasMoreOutput(state) ||
             (last && !BrotliEncoderIsFinished(state)));
  }
  BrotliEncoderDestroyInstance(state);
  return out;
}

enum class Body { kChunked, kWithoutLength, kGzip, kBrotli };

const char* name_of(Body body) {
  switch (body) {
    case Body::kChunked:
      return "chunked";
    case Body::kWithoutLength:
      return "without a length";
    case Body::kGzip:
      return "gzip";
    case Body::kBrotli:
      return "br";
  }
  return "?";
}

// A POST of a body far over the request limit (512 MiB as httplib would hold it), sent until
// the server answers or closes: its answer.
std::string post_too_large(int port, const std::string& path, Body body, const std::string& token,
                           const std::string& gzip, const std::string& brotli) {
  RawConnection connection(port);
  std::string head = "POST " + path + " HTTP/1.1\r\nHost: " + host_of(port) +
                     "\r\nContent-Type: application/json\r\n";
  if (!token.empty()) head += "Authorization: Bearer " + token + "\r\n";
  const std::string mib(kMiB, ' ');
  bool open = true;
  switch (body) {
    case Body::kChunked: {
      open = connection.send(head + "Transfer-Encoding: chunked\r\n\r\n");
      char size[32];
      std::snprintf(size, sizeof size, "%zx\r\n", mib.size());
      for (int i = 0; open && i < 512; ++i) open = connection.send(size + mib + "\r\n");
      if (open) connection.send("0\r\n\r\n");
      break;
    }
    case Body::kWithoutLength:
      open = connection.send(head + "Connection: close\r\n\r\n");
      for (int i = 0; open && i < 512; ++i) open = connection.send(mib);
      break;
    case Body::kGzip:
    case Body::kBrotli: {
      const std::string& packed = body == Body::kGzip ? gzip : brotli;
      connection.send(head + "Content-Encoding: " + (body == Body::kGzip ? "gzip" : "br") +
                      "\r\nContent-Length: " + std::to_string(packed.size()) + "\r\n\r\n" + packed);
      break;
    }
  }
  return connection.read_reply();
}

std::string write_tokens(const TempDir& dir, const std::string& text) {
  const std::string path = dir.file("tokens");
  std::ofstream(path) << text;
  ::chmod(path.c_str(), 0600);
  return path;
}

std::string post_json(int port, const std::string& method, const std::string& body,
                      const std::string& extra_headers = "") {
  RawConnection connection(port);
  connection.send(
      "POST /v1/" + method + " HTTP/1.1\r\nHost: " + host_of(port) +
      "\r\nContent-Type: application/json\r\nContent-Length: " + std::to_string(body.size()) +
      "\r\nConnection: close\r\n" + extra_headers + "\r\n" + body);
  return connection.read_reply();
}

void expect_413(const std::string& reply, const std::string& what) {
  EXPECT_THAT(reply, StartsWith("HTTP/1.1 413")) << what << ":\n" << reply.substr(0, 400);
  EXPECT_THAT(reply, HasSubstr("--max-request-bytes")) << what;
}

// Every kind of body over the limit, to a method and to no method, with and without tokens:
// 413 as the limit is passed, before authentication, and the server's memory stays flat.
TEST(HttpBounds, BodiesOverTheLimitAreRefusedAsTheyArrive) {
  const std::string gzip = gzip_of_spaces(512 * kMiB);
  const std::string brotli = brotli_of_spaces(512 * kMiB);
  ASSERT_LT(gzip.size(), 2 * kMiB);
  ASSERT_LT(brotli.size(), 64u << 10);
  const std::string reader = "reader-token-0123456789abcdef";
  for (const bool tokens : {false, true}) {
    TempDir dir;
    std::vector<std::string> flags = {"--http-listen", "127.0.0.1:0"};
    if (tokens) {
      flags.insert(flags.end(), {"--tokens-file", write_tokens(dir, "reader " + reader + "\n")});
    }
    ServerProcess server(dir, dir.file("bodies.db"), flags);
    const int port = http_port(server.log());
    const std::size_t base = proc_bytes(server.pid(), "VmHWM");
    for (const Body body : {Body::kChunked, Body::kWithoutLength, Body::kGzip, Body::kBrotli}) {
      for (const std::string path : {"/v1/QueryPoint", "/v1/NoSuchMethod"}) {
        for (const std::string& token :
             tokens ? std::vector<std::string>{"", reader} : std::vector<std::string>{""}) {
          const std::string what = std::string(name_of(body)) + " to " + path +
                                   (tokens ? token.empty() ? ", no token" : ", a token" : "");
          const std::string reply = post_too_large(port, path, body, token, gzip, brotli);
          if (path == "/v1/NoSuchMethod") {
            // No method: refused before its body is read.
            EXPECT_THAT(reply, StartsWith("HTTP/1.1 501")) << what << ":\n" << reply;
          } else {
            expect_413(reply, what);
            EXPECT_THAT(reply, HasSubstr("\"status\":\"RESOURCE_EXHAUSTED\"")) << what;
          }
        }
      }
    }
    const std::size_t peak = proc_bytes(server.pid(), "VmHWM");
    EXPECT_LT(peak, base + kSlack) << "peak " << peak / kMiB << " MiB, base " << base / kMiB;
    // The server still answers.
    const std::string after =
        post_json(port, "ListRobots", "{}",
                  tokens ? "Authorization: Bearer " + reader + "\r\n" : std::string());
    EXPECT_THAT(after, StartsWith("HTTP/1.1 200")) << after.substr(0, 400);
  }
}

// A body within the request limit counts on the memory budget as it arrives, against the
// connection's share before the token is known: over the caller's share, RESOURCE_EXHAUSTED.
TEST(HttpBounds, BodiesCountOnTheMemoryBudgetAsTheyArrive) {
  TempDir dir;
  ServerProcess server(
      dir, dir.file("budget.db"),
      {"--http-listen", "127.0.0.1:0", "--max-caller-memory", std::to_string(2 * kMiB)});
  const int port = http_port(server.log());
  const std::string body = "{" + std::string(6 * kMiB, ' ') + "}";
  const std::string refused = post_json(port, "ListRobots", body);
  EXPECT_THAT(refused, StartsWith("HTTP/1.1 429")) << refused.substr(0, 400);
  EXPECT_THAT(refused, HasSubstr("\"status\":\"RESOURCE_EXHAUSTED\""));
  EXPECT_THAT(refused, HasSubstr("the request body as it arrives"));
  EXPECT_THAT(refused, HasSubstr("--max-caller-memory"));
  // A body within the share is taken, and the refused one left nothing reserved.
  const std::string answered =
      post_json(port, "ListRobots", "{" + std::string(256 << 10, ' ') + "}");
  EXPECT_THAT(answered, StartsWith("HTTP/1.1 200")) << answered.substr(0, 400);
}

// A Content-Length over the limit is refused at once, without reading the body.
TEST(HttpBounds, ADeclaredLengthOverTheLimitIsRefusedAtOnce) {
  TempDir dir;
  ServerProcess server(dir, dir.file("length.db"), {"--http-listen", "127.0.0.1:0"});
  const int port = http_port(server.log());
  RawConnection connection(port);
  connection.send("POST /v1/GetRobot HTTP/1.1\r\nHost: " + host_of(port) +
                  "\r\nContent-Type: application/json\r\nContent-Length: 10000000000\r\n\r\n{");
  expect_413(connection.read_reply(), "Content-Length: 10000000000");
}

// Over HTTPS the same loop reads the requests: a gzip body over the limit is refused with 413.
TEST(HttpBounds, HttpsBodiesAreBoundedToo) {
  TempDir dir;
  ASSERT_TRUE(make_certificates(dir));
  const std::string d = dir.path();
  ServerProcess server(dir, dir.file("tls.db"),
                       {"--http-listen", "127.0.0.1:0", "--tls-cert", d + "/server.pem",
                        "--tls-key", d + "/server.key"},
                       WaitFor::kPort);
  std::string log;
  for (int i = 0; i < 1000 && (log = server.log()).find("http_listening") == std::string::npos;
       ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const std::size_t base = proc_bytes(server.pid(), "VmHWM");
  httplib::SSLClient client("localhost", http_port(log));
  client.set_ca_cert_path((d + "/ca.pem").c_str());
  client.enable_server_certificate_verification(true);
  client.set_read_timeout(30, 0);
  const auto res = client.Post("/v1/QueryPoint", {{"Content-Encoding", "gzip"}},
                               gzip_of_spaces(512 * kMiB), "application/json");
  ASSERT_TRUE(res) << httplib::to_string(res.error());
  EXPECT_EQ(res->status, 413) << res->body;
  EXPECT_THAT(res->body, HasSubstr("--max-request-bytes"));
  const std::size_t peak = proc_bytes(server.pid(), "VmHWM");
  EXPECT_LT(peak, base + kSlack) << "peak " << peak / kMiB << " MiB, base " << base / kMiB;
  const auto after = client.Post("/v1/ListRobots", "{}", "application/json");
  ASSERT_TRUE(after) << httplib::to_string(after.error());
  EXPECT_EQ(after->status, 200);
}

// A head of 100 000 lines of 1 KB, or one line of 16 MB: 431 after the first few, memory flat.
TEST(HttpBounds, HeadersAreBounded) {
  TempDir dir;
  ServerProcess server(dir, dir.file("headers.db"), {"--http-listen", "127.0.0.1:0"});
  const int port = http_port(server.log());
  const std::size_t base = proc_bytes(server.pid(), "VmHWM");
  const std::string line = "X-Padding: " + std::string(1000, 'p') + "\r\n";
  for (const std::string start : {"GET / HTTP/1.1", "POST /v1/ListRobots HTTP/1.1"}) {
    RawConnection connection(port);
    bool open = connection.send(start + "\r\nHost: " + host_of(port) + "\r\n");
    for (int i = 0; open && i < 100'000; i += 64) {
      std::string lines;
      for (int k = 0; k < 64; ++k) lines += line;
      open = connection.send(lines);
    }
    const std::string& reply = connection.read_reply();
    EXPECT_THAT(reply, StartsWith("HTTP/1.1 431")) << start << ":\n" << reply.substr(0, 400);
    EXPECT_THAT(reply, HasSubstr("100 header lines")) << start;
    if (start.rfind("POST", 0) == 0) {
      EXPECT_THAT(reply, HasSubstr("\"status\":\"RESOURCE_EXHAUSTED\"")) << reply;
    }
  }
  {
    RawConnection connection(port);
    bool open = connection.send("GET / HTTP/1.1\r\nHost: " + host_of(port) + "\r\nX-Long: ");
    const std::string mib(kMiB, 'l');
    for (int i = 0; open && i < 16; ++i) open = connection.send(mib);
    const std::string& reply = connection.read_reply();
    EXPECT_THAT(reply, StartsWith("HTTP/1.1 431")) << reply.substr(0, 400);
  }
  const std::size_t peak = proc_bytes(server.pid(), "VmHWM");
  EXPECT_LT(peak, base + kSlack) << "peak " << peak / kMiB << " MiB, base " << base / kMiB;
}

// 40 clients sending a byte a second hold only their own threads: the dashboard and the JSON
// API answer meanwhile, and each slow client is cut at the whole-request deadline (408).
TEST(HttpBounds, SlowClientsDoNotTakeTheEndpointDown) {
  TempDir dir;
  ServerProcess server(dir, dir.file("slow.db"),
                       {"--http-listen", "127.0.0.1:0", "--http-request-seconds", "2"});
  const int port = http_port(server.log());
  constexpr int kSlowClients = 40;
  std::vector<std::unique_ptr<RawConnection>> slow;
  for (int i = 0; i < kSlowClients; ++i) slow.push_back(std::make_unique<RawConnection>(port));
  const std::string head = "GET / HTTP/1.1\r\nHost: " + host_of(port) + "\r\nX-Slow: ";
  std::atomic<bool> done{false};
  // One byte a second to each, for at most 30 s (the deadline cuts them after 2 s).
  std::thread trickle([&] {
    for (int second = 0; second < 30 && !done; ++second) {
      bool any_open = false;
      for (auto& connection : slow) {
        if (connection->closed() || !connection->reply().empty()) continue;
        any_open = true;
        const std::size_t at = static_cast<std::size_t>(second);
        connection->send(at < head.size() ? head.substr(at, 1) : std::string("s"));
      }
      if (!any_open) break;
      std::this_thread::sleep_for(std::chrono::seconds(1));
    }
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // every slow client has begun
  httplib::Client client("127.0.0.1", port);
  client.set_read_timeout(30, 0);
  const auto page = client.Get("/");
  ASSERT_TRUE(page) << httplib::to_string(page.error());
  EXPECT_EQ(page->status, 200);
  const auto robots = client.Post("/v1/ListRobots", "{}", "application/json");
  ASSERT_TRUE(robots) << httplib::to_string(robots.error());
  EXPECT_EQ(robots->status, 200);
  done = true;
  trickle.join();
  int cut = 0;
  for (auto& connection : slow) {
    const std::string& reply = connection->read_reply(5);
    EXPECT_TRUE(connection->closed()) << reply;
    if (reply.rfind("HTTP/1.1 408", 0) == 0)
      ++cut;
    else
      ADD_FAILURE() << "not cut: '" << reply << "' closed " << connection->closed();
    if (!reply.empty()) {
      EXPECT_THAT(reply, HasSubstr("--http-request-seconds"));
    }
  }
  EXPECT_EQ(cut, kSlowClients);
}

// One request answered on a new connection (it then stays open, idle, counted by the caps).
std::unique_ptr<RawConnection> open_connection(int port, const char* source) {
  auto connection = std::make_unique<RawConnection>(port, source);
  connection->send("GET /index.html HTTP/1.1\r\nHost: " + host_of(port) + "\r\n\r\n");
  EXPECT_THAT(connection->read_head(), StartsWith("HTTP/1.1 200")) << source;
  return connection;
}

TEST(HttpBounds, ConnectionsAreCappedOverallAndPerPeer) {
  TempDir dir;
  ServerProcess server(dir, dir.file("caps.db"),
                       {"--http-listen", "127.0.0.1:0", "--http-max-connections", "6",
                        "--http-max-connections-per-peer", "4"});
  const int port = http_port(server.log());
  std::vector<std::unique_ptr<RawConnection>> open;
  for (int i = 0; i < 4; ++i) open.push_back(open_connection(port, "127.0.0.1"));
  {
    RawConnection over(port, "127.0.0.1");
    const std::string& reply = over.read_reply();
    EXPECT_THAT(reply, StartsWith("HTTP/1.1 503")) << reply;
    EXPECT_THAT(reply, HasSubstr("--http-max-connections-per-peer")) << reply;
  }
  for (int i = 0; i < 2; ++i) open.push_back(open_connection(port, "127.0.0.2"));
  {
    RawConnection over(port, "127.0.0.2");
    const std::string& reply = over.read_reply();
    EXPECT_THAT(reply, StartsWith("HTTP/1.1 503")) << reply;
    EXPECT_THAT(reply, HasSubstr("(--http-max-connections)")) << reply;
  }
  // A connection that ends frees its place.
  open.front()->close();
  bool admitted = false;
  for (int attempt = 0; attempt < 50 && !admitted; ++attempt) {
    RawConnection again(port, "127.0.0.1");
    again.send("GET /index.html HTTP/1.1\r\nHost: " + host_of(port) + "\r\n\r\n");
    admitted = again.read_head().rfind("HTTP/1.1 200", 0) == 0;
    if (!admitted) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(admitted);
}

TEST(HttpBounds, ThePortIsExclusive) {
  TempDir dir;
  ServerProcess first(dir, dir.file("first.db"), {"--http-listen", "127.0.0.1:0"});
  const int port = http_port(first.log());
  TempDir other;
  ServerProcess second(other, other.file("second.db"),
                       {"--http-listen", "127.0.0.1:" + std::to_string(port)}, WaitFor::kNothing);
  EXPECT_NE(second.wait(30), 0);
  EXPECT_THAT(
      second.log(),
      HasSubstr("http-listen: cannot listen on 127.0.0.1:" + std::to_string(port) + " (in use"));
}

TEST(HttpBounds, BadFlagsAreRefusedNamingThem) {
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--http-allow-origin", "evil.example"},
       "http-allow-origin: 'evil.example' must be an origin, http://host[:port] or "
       "https://host[:port] (no path)"},
      {{"--http-allow-origin", "https://ops.example/path"},
       "http-allow-origin: 'https://ops.example/path' must be an origin"},
      {{"--http-allow-host", "http://ops.example"},
       "http-allow-host: 'http://ops.example' must be a Host value, host[:port]"},
      {{"--http-request-seconds", "0"}, "http-request-seconds: '0' must be at least 0.1"},
      {{"--http-max-connections", "0"},
       "http-max-connections: '0' is out of range; it must be an integer from 1 to 100000"},
      {{"--http-max-connections-per-peer", "x"},
       "http-max-connections-per-peer: 'x' must be an integer from 1 to 100000"},
  };
  for (const auto& [flags, message] : cases) {
    TempDir dir;
    std::vector<std::string> all = {"--http-listen", "127.0.0.1:0"};
    all.insert(all.end(), flags.begin(), flags.end());
    ServerProcess server(dir, dir.file("flags.db"), all, WaitFor::kNothing);
    EXPECT_EQ(server.wait(20), 2) << flags[0];
    EXPECT_THAT(server.log(), HasSubstr(message));
  }
}

TEST(HttpBounds, ForeignOriginsAndHostsAreRefused) {
  TempDir dir;
  // Listed origins and hosts: by flag, repeated, and as a list in the config file.
  const std::string config = dir.file("http.json");
  std::ofstream(config) << R"({"http-allow-host": ["other.internal", "safetymap.internal:8443"]})";
  ServerProcess server(dir, dir.file("origin.db"),
                       {"--http-listen", "127.0.0.1:0", "--config", config, "--http-allow-origin",
                        "https://ops.example", "--http-allow-origin", "https://Dash.example"});
  const int port = http_port(server.log());
  const std::string own = "http://" + host_of(port);
  pb::RegisterRobotRequest reg;
  reg.set_name("planar_rebound");
  reg.set_urdf(kPlanarUrdf);
  std::string body;
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(reg, &body).ok());

  // A page of another site, and a rebinding name for the loopback: refused, nothing registered.
  std::string reply = post_json(port, "RegisterRobot", body, "Origin: http://evil.example\r\n");
  EXPECT_THAT(reply, StartsWith("HTTP/1.1 403")) << reply;
  EXPECT_THAT(reply, HasSubstr("\"status\":\"PERMISSION_DENIED\""));
  EXPECT_THAT(reply, HasSubstr("Origin: 'http://evil.example' is not this server's origin (" + own +
                               "); list it with --http-allow-origin"));
  {
    RawConnection rebound(port);
    rebound.send("POST /v1/RegisterRobot HTTP/1.1\r\nHost: evil.example:" + std::to_string(port) +
                 "\r\nOrigin: http://evil.example:" + std::to_string(port) +
                 "\r\nContent-Type: application/json\r\nContent-Length: " +
                 std::to_string(body.size()) + "\r\nConnection: close\r\n\r\n" + body);
    reply = rebound.read_reply();
    EXPECT_THAT(reply, StartsWith("HTTP/1.1 403")) << reply;
    EXPECT_THAT(reply, HasSubstr("Host: 'evil.example:" + std::to_string(port) +
                                 "' is not this server's address; list it with --http-allow-host"));
  }
  {
    RawConnection page(port);
    page.send("GET / HTTP/1.1\r\nHost: evil.example\r\nConnection: close\r\n\r\n");
    EXPECT_THAT(page.read_reply(), StartsWith("HTTP/1.1 403"));
  }
  pb::ListRobotsResponse robots;
  ASSERT_TRUE(server.stub()->ListRobots(context().get(), pb::ListRobotsRequest(), &robots).ok());
  for (const auto& robot : robots.robots()) EXPECT_NE(robot.name(), "planar_rebound");

  // The server's own origin, a listed one, localhost and a listed Host pass.
  EXPECT_THAT(post_json(port, "ListRobots", "{}", "Origin: " + own + "\r\n"),
              StartsWith("HTTP/1.1 200"));
  for (const std::string origin : {"https://dash.example", "https://ops.example"}) {
    EXPECT_THAT(post_json(port, "ListRobots", "{}", "Origin: " + origin + "\r\n"),
                StartsWith("HTTP/1.1 200"))
        << origin;
  }
  for (const std::string& host :
       {"localhost:" + std::to_string(port), std::string("safetymap.internal:8443"),
        std::string("other.internal")}) {
    RawConnection connection(port);
    connection.send("POST /v1/ListRobots HTTP/1.1\r\nHost: " + host + "\r\nOrigin: http://" + host +
                    "\r\nContent-Type: application/json\r\nContent-Length: 2\r\nConnection: "
                    "close\r\n\r\n{}");
    EXPECT_THAT(connection.read_reply(), StartsWith("HTTP/1.1 200")) << host;
  }
  EXPECT_THAT(post_json(port, "RegisterRobot", body, "Origin: " + own + "\r\n"),
              StartsWith("HTTP/1.1 200"));
}

// JSON ExportSamples reserves its blocks' text besides their arrays: a block whose text does
// not fit the caller's share is refused as over gRPC a block that does not fit is, and
// concurrent exports stay inside the budget.
TEST(HttpBounds, JsonExportReservesItsText) {
  TempDir dir;
  ServerProcess server(dir, dir.file("export.db"),
                       {"--http-listen", "127.0.0.1:0", "--max-memory", std::to_string(512 * kMiB),
                        "--map-cache-bytes", std::to_string(256 * kMiB), "--max-caller-memory",
                        std::to_string(32 * kMiB)});
  const int port = http_port(server.log());
  auto stub = server.stub();
  const BuildRun built = build(*stub, "puma560", small_map(20000, 5), 600);
  ASSERT_TRUE(built.status.ok()) << built.status.error_message();
  pb::ExportSamplesRequest request;
  request.mutable_map()->set_map_id(built.result.map().map_id());
  request.set_samples_per_block(20000);
  // Over gRPC the block's arrays fit the caller's 32 MiB (once the build's call, on the same
  // connection, has given its reservation back).
  grpc::Status status;
  int messages = 0;
  for (int attempt = 0; attempt < 50; ++attempt) {
    grpc::ClientContext c;
    auto reader = stub->ExportSamples(&c, request);
    messages = 0;
    for (pb::ExportSamplesResponse m; reader->Read(&m);) ++messages;
    status = reader->Finish();
    if (status.error_code() != grpc::StatusCode::RESOURCE_EXHAUSTED) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(messages, 2);
  const std::size_t base = proc_bytes(server.pid(), "VmHWM");
  std::string body;
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(request, &body).ok());
  const std::string refused = post_json(port, "ExportSamples", body);
  EXPECT_THAT(refused, StartsWith("HTTP/1.1 429")) << refused.substr(0, 400);
  EXPECT_THAT(refused, HasSubstr("\"status\":\"RESOURCE_EXHAUSTED\""));
  EXPECT_THAT(refused, HasSubstr("ExportSamples' JSON text (20000 samples per block"));

  // Blocks whose text fits: eight exports at once, each answered whole or refused; the server
  // grows by less than their reservations (16.5 MiB each).
  request.set_samples_per_block(4000);
  body.clear();
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(request, &body).ok());
  std::vector<std::future<std::string>> exports;
  for (int i = 0; i < 8; ++i)
    exports.push_back(
        std::async(std::launch::async, [&] { return post_json(port, "ExportSamples", body); }));
  int whole = 0;
  for (auto& e : exports) {
    const std::string reply = e.get();
    if (reply.rfind("HTTP/1.1 200", 0) == 0)
      ++whole;
    else
      EXPECT_THAT(reply, StartsWith("HTTP/1.1 429")) << reply.substr(0, 400);
  }
  EXPECT_GT(whole, 0);
  const std::size_t peak = proc_bytes(server.pid(), "VmHWM");
  EXPECT_LT(peak, base + kSlack) << "peak " << peak / kMiB << " MiB, base " << base / kMiB;
}

// The Prometheus endpoint (--metrics-listen) on the same bounded loop: 40 idle connections from
// one address hold 4 places (the others are refused with 503 at once) while a scrape from
// another address is answered; each idle one is dropped after 5 s. Heads over 8 KiB or 100
// lines are refused with 431 as they arrive; the server's memory stays flat.
TEST(HttpBounds, TheMetricsListenerIsBoundedToo) {
  TempDir dir;
  ServerProcess server(dir, dir.file("metrics.db"), {"--metrics-listen", "127.0.0.1:0"});
  const int port = metrics_port(server.log());
  const std::size_t base = proc_bytes(server.pid(), "VmHWM");
  constexpr int kIdle = 40, kPerPeer = 4;
  std::vector<std::unique_ptr<RawConnection>> idle;
  for (int i = 0; i < kIdle; ++i) idle.push_back(std::make_unique<RawConnection>(port));
  {
    RawConnection other(port, "127.0.0.2");
    other.send("GET /metrics HTTP/1.1\r\n\r\n");
    const std::string& reply = other.read_reply();
    EXPECT_THAT(reply, StartsWith("HTTP/1.1 200 OK\r\n")) << reply.substr(0, 400);
    EXPECT_THAT(reply, HasSubstr("# TYPE safetymap_calls_total counter"));
  }
  int refused = 0, dropped = 0;
  for (auto& connection : idle) {
    const std::string& reply = connection->read_reply();
    EXPECT_TRUE(connection->closed()) << reply;
    if (reply.empty()) {
      ++dropped;
    } else {
      EXPECT_THAT(reply, StartsWith("HTTP/1.1 503 Service Unavailable\r\n")) << reply;
      EXPECT_THAT(reply, HasSubstr("too many metrics connections from 127.0.0.1: 4 are open; "
                                   "retry later"));
      ++refused;
    }
  }
  EXPECT_EQ(dropped, kPerPeer);
  EXPECT_EQ(refused, kIdle - kPerPeer);

  const auto expect_431 = [](const std::string& reply, const std::string& what) {
    EXPECT_THAT(reply, StartsWith("HTTP/1.1 431 Request Header Fields Too Large\r\n"))
        << what << ":\n"
        << reply.substr(0, 400);
    EXPECT_EQ(reply.substr(reply.find("\r\n\r\n") + 4), "request too large\n") << what;
  };
  {
    RawConnection connection(port);
    bool open = connection.send("GET /metrics HTTP/1.1\r\nX-Long: ");
    const std::string mib(kMiB, 'l');
    for (int i = 0; open && i < 16; ++i) open = connection.send(mib);
    expect_431(connection.read_reply(), "a header line of 16 MiB");
  }
  {
    RawConnection connection(port);
    bool open = connection.send("GET /metrics HTTP/1.1\r\n");
    const std::string lines = [] {
      std::string text;
      for (int k = 0; k < 64; ++k) text += "X-Padding: " + std::string(1000, 'p') + "\r\n";
      return text;
    }();
    for (int i = 0; open && i < 100'000; i += 64) open = connection.send(lines);
    expect_431(connection.read_reply(), "100 000 header lines of 1 KB");
  }
  {
    RawConnection connection(port);
    std::string head = "GET /metrics HTTP/1.1\r\n";
    for (int i = 0; i < 101; ++i) head += "X-" + std::to_string(i) + ": x\r\n";
    connection.send(head + "\r\n");
    expect_431(connection.read_reply(), "101 short header lines");
  }
  EXPECT_THAT(get(port, "/metrics"), StartsWith("HTTP/1.1 200 OK\r\n"));
  const std::size_t peak = proc_bytes(server.pid(), "VmHWM");
  EXPECT_LT(peak, base + kSlack) << "peak " << peak / kMiB << " MiB, base " << base / kMiB;
}

}  // namespace
}  // namespace safetymap::testing
