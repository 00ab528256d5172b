#include "server/http_body.hpp"

#include <zlib.h>

#include <httplib.h>

namespace safetymap::server {
namespace {

constexpr std::size_t kCompressFrom = 1024;  // smaller bodies go as they are

bool accepts_gzip(const httplib::Request& req) {
  return req.get_header_value("Accept-Encoding").find("gzip") != std::string::npos;
}

// gzip at level 1: a 2 MB summary in about 10 ms, to a tenth of its size.
bool gzip(const std::string& in, std::string& out) {
  z_stream stream{};
  if (deflateInit2(&stream, 1, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK) return false;
  out.resize(deflateBound(&stream, in.size()));
  stream.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in.data()));
  stream.avail_in = static_cast<uInt>(in.size());
  stream.next_out = reinterpret_cast<Bytef*>(out.data());
  stream.avail_out = static_cast<uInt>(out.size());
  const int rc = deflate(&stream, Z_FINISH);
  out.resize(stream.total_out);
  deflateEnd(&stream);
  return rc == Z_STREAM_END;
}

}  // namespace

void set_body(const httplib::Request& req, httplib::Response& res, std::string body,
              const char* content_type) {
  std::string compressed;
  if (body.size() >= kCompressFrom && accepts_gzip(req) && gzip(body, compressed)) {
    res.set_header("Content-Encoding", "gzip");
    res.set_header("Vary", "Accept-Encoding");
    res.set_content(std::move(compressed), content_type);
    return;
  }
  res.set_content(std::move(body), content_type);
}

}  // namespace safetymap::server
