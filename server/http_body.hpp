#pragma once
// An HTTP answer's body, gzip-compressed (fast level) when the client accepts gzip and the body
// is worth it. cpp-httplib would otherwise compress JSON and JavaScript itself with Brotli at
// its highest quality, which takes seconds for a map's summary or the chart library; the
// content types used here ("...; charset=utf-8") are ones it leaves alone.
#include <string>

namespace httplib {
struct Request;
struct Response;
}  // namespace httplib

namespace safetymap::server {

inline constexpr const char* kJsonType = "application/json; charset=utf-8";
inline constexpr const char* kJavaScriptType = "application/javascript; charset=utf-8";

void set_body(const httplib::Request& req, httplib::Response& res, std::string body,
              const char* content_type);

}  // namespace safetymap::server
