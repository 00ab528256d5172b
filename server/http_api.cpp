#include "server/http_api.hpp"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <span>
#include <stdexcept>

#include <google/protobuf/util/json_util.h>

#include "core/common/json.hpp"
#include "core/safety_map/safety_map.hpp"
#include "rpc/convert.hpp"
#include "rpc/methods.hpp"
#include "server/build_map_session.hpp"
#include "server/call_gate.hpp"
#include "server/export_samples_session.hpp"
#include "server/http_body.hpp"
#include "server/logging.hpp"
#include "server/method_registry.hpp"
#include "server/speed_limit_session.hpp"
#include "server/status.hpp"

// Last: it includes <resolv.h>, whose _res macro is a parameter name in Eigen's headers.
#include <httplib.h>

namespace safetymap::server {
namespace {

using Clock = std::chrono::steady_clock;
using google::protobuf::Message;
using google::protobuf::MethodDescriptor;

google::protobuf::util::JsonPrintOptions print_options() {
  google::protobuf::util::JsonPrintOptions options;
  // Every field, zeros included: -0.0 (which proto3 JSON would leave out as a default) stays
  // -0.0, and pages need no defaults of their own.
  options.always_print_primitive_fields = true;
  options.preserve_proto_field_names = false;  // lowerCamelCase keys
  return options;
}

std::string to_json(const Message& message) {
  std::string out;
  const auto status = google::protobuf::util::MessageToJsonString(message, &out, print_options());
  if (!status.ok()) {
    throw std::runtime_error("cannot write " + message.GetDescriptor()->full_name() +
                             " as JSON: " + std::string(status.message()));
  }
  return out;
}

void reply_error(httplib::Response& res, const grpc::Status& status) {
  res.set_header("Cache-Control", "no-store");
  res.status = http_status_of(status.error_code());
  res.set_content(json_error_body(status), kJsonType);
}

// The cancel flags of the JSON API's calls that run on a pool, for cancel_json_api_calls().
class RunningCalls {
 public:
  void add(std::atomic<bool>* cancel) {
    std::lock_guard lock(mutex_);
    calls_.insert(cancel);
  }
  void remove(std::atomic<bool>* cancel) {
    std::lock_guard lock(mutex_);
    calls_.erase(cancel);
  }
  std::size_t cancel_all() {
    std::lock_guard lock(mutex_);
    for (std::atomic<bool>* cancel : calls_) *cancel = true;
    return calls_.size();
  }

 private:
  std::mutex mutex_;
  std::set<std::atomic<bool>*> calls_;
};

RunningCalls& running_calls() {
  static RunningCalls calls;
  return calls;
}

// One HTTP call of the JSON API: its gate (shutdown, token and role, memory), its log line and
// its metrics, as server/grpc_service.cpp's reactors have them.
// The caller a connection is without a token: "http:ADDRESS:PORT".
std::string connection_caller(const httplib::Request& req) {
  return "http:" + req.remote_addr + ":" + std::to_string(req.remote_port);
}

class HttpCall {
 public:
  HttpCall(ServerState& state, const MethodDescriptor& method, const httplib::Request& req)
      : state_(state),
        method_(method),
        in_flight_(state),
        metrics_(state.metrics.method(method)),
        peer_(connection_caller(req)),
        start_(Clock::now()) {
    request_id_ = req.get_header_value("X-Request-Id").substr(0, 128);
  }

  /// Shutdown gate and token, then `request` from the body, then the request's reservation.
  grpc::Status admit(const httplib::Request& req, Message& request) {
    if (grpc::Status status = authorize(req); !status.ok()) return status;
    if (const grpc::Status parsed = parse(req, request); !parsed.ok()) return parsed;
    return reserve(request_reservation(request));
  }

  /// The same for a body of newline-delimited JSON messages (application/x-ndjson), each line
  /// one `Request`, at most `max_lines` of them.
  template <typename Request>
  grpc::Status admit_lines(const httplib::Request& req, std::vector<Request>& requests,
                           std::size_t max_lines) {
    if (grpc::Status status = authorize(req); !status.ok()) return status;
    const std::string type = req.get_header_value("Content-Type");
    if (type.rfind("application/x-ndjson", 0) != 0) {
      return {grpc::StatusCode::INVALID_ARGUMENT,
              "Content-Type: '" + type + "' must be application/x-ndjson (one " +
                  Request::descriptor()->full_name() + " per line)"};
    }
    std::size_t bytes = 0;
    std::size_t start = 0;
    while (start < req.body.size()) {
      std::size_t end = req.body.find('\n', start);
      if (end == std::string::npos) end = req.body.size();
      const std::string line = req.body.substr(start, end - start);
      start = end + 1;
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      if (requests.size() == max_lines) {
        return {grpc::StatusCode::RESOURCE_EXHAUSTED,
                "request body: more than " + std::to_string(max_lines) + " lines"};
      }
      Request& request = requests.emplace_back();
      const auto status = google::protobuf::util::JsonStringToMessage(line, &request);
      if (!status.ok()) {
        return {grpc::StatusCode::INVALID_ARGUMENT,
                "request body, line " + std::to_string(requests.size()) + ": not a " +
                    Request::descriptor()->full_name() +
                    " in proto3 JSON: " + std::string(status.message())};
      }
      bytes += request_reservation(request);
    }
    return reserve(bytes);
  }

  /// Runs `work` where asked (kInline: on this thread; else on that pool, waiting for it);
  /// every exception becomes a status.
  template <typename Work>
  grpc::Status run(RunOn where, Work work) {
    const auto guarded = [this, &work] {
      try {
        Handlers* handlers = state_.handlers.load();
        if (!handlers) throw Unavailable("safetymapd is starting (opening the database); retry");
        if (cancel) throw Cancelled();
        work(*handlers);
        return grpc::Status::OK;
      } catch (...) {
        const grpc::Status status = status_from_current_exception();
        if (status.error_code() == grpc::StatusCode::CANCELLED) return cancelled_status();
        return status;
      }
    };
    if (where == RunOn::kInline) return guarded();
    WorkerPool& pool = pool_for(state_, where);
    std::promise<grpc::Status> done;
    std::future<grpc::Status> result = done.get_future();
    running_calls().add(&cancel);
    const WorkerPool::Submitted submitted =
        pool.submit(ticket.caller(), [&done, &guarded] { done.set_value(guarded()); });
    if (submitted != WorkerPool::Submitted::kQueued) {
      running_calls().remove(&cancel);
      return refused_status(pool, submitted);
    }
    const grpc::Status status = result.get();  // a stopping pool still runs every queued job
    running_calls().remove(&cancel);
    return status;
  }

  grpc::Status cancelled_status() const {
    if (state_.shutting_down) {
      return {grpc::StatusCode::UNAVAILABLE,
              "safetymapd is shutting down; the call was cancelled (a map build stores nothing); "
              "retry"};
    }
    return {grpc::StatusCode::CANCELLED, "cancelled by the client"};
  }

  /// The call's end: its memory back but the request's share on failure, log line, metrics.
  grpc::Status finish(const grpc::Status& unbounded) {
    const grpc::Status status = bounded(unbounded);
    if (!status.ok()) ticket.shrink_to(request_bytes_);
    const Clock::duration latency = Clock::now() - start_;
    metrics_.record(status.error_code(), latency);
    const grpc::StatusCode code = status.error_code();
    const bool fault = code == grpc::StatusCode::INTERNAL || code == grpc::StatusCode::DATA_LOSS ||
                       code == grpc::StatusCode::UNKNOWN;
    log_event(
        fault ? spdlog::level::err : spdlog::level::info, "call",
        {LogField::text("method", method_.name()), LogField::text("peer", peer_),
         LogField::text("status", rpc::status_code_name(code)),
         LogField::number("latency_ms", std::chrono::duration<double, std::milli>(latency).count()),
         LogField::text("request_id", request_id_), LogField::text("role", identity_.role),
         LogField::text("token", identity_.token_id),
         LogField::text("message", status.error_message())},
        status.ok() ? LogWrite::kBatched : LogWrite::kNow);
    return status;
  }

  ServerState& state() { return state_; }

  Admission::Ticket ticket;
  std::atomic<bool> cancel{false};

 private:
  grpc::Status authorize(const httplib::Request& req) {
    if (!in_flight_.admitted()) return shutting_down_status();
    std::vector<std::string> values;
    for (std::size_t i = 0; i < req.get_header_value_count("Authorization"); ++i)
      values.push_back(req.get_header_value("Authorization", i));
    std::multimap<grpc::string_ref, grpc::string_ref> metadata;
    for (const std::string& value : values) metadata.emplace("authorization", value);
    CallIdentity identity;
    const grpc::Status status = state_.tokens.authorize(metadata, method_.name(), &identity);
    if (!identity.role.empty()) identity_ = identity;
    if (!status.ok()) return status;
    state_.admission.open(ticket, state_.tokens.enabled() ? identity.token_id : peer_);
    return grpc::Status::OK;
  }

  grpc::Status reserve(std::size_t request_bytes) {
    request_bytes_ = request_bytes;
    try {
      ticket.reserve(request_bytes_, [this] { return method_.name() + "'s request"; });
    } catch (...) {
      return status_from_current_exception();
    }
    return grpc::Status::OK;
  }

  grpc::Status parse(const httplib::Request& req, Message& request) const {
    const std::string type = req.get_header_value("Content-Type");
    if (!req.body.empty() && type.rfind("application/json", 0) != 0) {
      return {grpc::StatusCode::INVALID_ARGUMENT,
              "Content-Type: '" + type + "' must be application/json"};
    }
    google::protobuf::util::JsonParseOptions options;
    options.ignore_unknown_fields = false;
    const auto status = google::protobuf::util::JsonStringToMessage(
        req.body.empty() ? std::string("{}") : req.body, &request, options);
    if (!status.ok()) {
      return {grpc::StatusCode::INVALID_ARGUMENT,
              "request body: not a " + request.GetDescriptor()->full_name() +
                  " in proto3 JSON: " + std::string(status.message())};
    }
    return grpc::Status::OK;
  }

  ServerState& state_;
  const MethodDescriptor& method_;
  InFlight in_flight_;
  MethodMetrics& metrics_;
  std::string peer_;
  std::string request_id_;
  CallIdentity identity_{"-", "-"};
  std::size_t request_bytes_ = 0;
  Clock::time_point start_;
};

// What protobuf holds while it prints a message with every field (always_print_primitive_fields:
// a tree of every value, measured 108 to 110 times the message's binary size), and the text
// (3.3 times) with its growing and final copies.
constexpr std::size_t kJsonTreeFactor = 112;
constexpr std::size_t kJsonTextFactor = 8;

using Serve = std::function<void(ServerState&, const httplib::Request&, httplib::Response&)>;

// A unary method: `work` calls its handler, where the method's row says
// (server/method_registry.hpp).
template <typename Request, typename Response>
Serve unary(std::function<void(Handlers&, const Request&, Response&, HttpCall&)> work) {
  return [work](ServerState& state, const httplib::Request& req, httplib::Response& res) {
    HttpCall call(state, rpc::method_of<Request>(), req);
    Request request;
    Response response;
    grpc::Status status = call.admit(req, request);
    if (status.ok()) {
      status = call.run(run_on_of(request, state.handlers.load()),
                        [&](Handlers& h) { work(h, request, response, call); });
    }
    std::string body;
    if (status.ok()) {
      try {
        body = reply_to_json(response, [&call](std::size_t bytes) {
          call.ticket.reserve(bytes, "the reply's JSON text");
        });
      } catch (...) {
        status = status_from_current_exception();
      }
    }
    status = call.finish(status);
    if (!status.ok()) {
      reply_error(res, status);
      return;
    }
    res.status = 200;
    res.set_header("Cache-Control", "no-store");  // answers are data, never kept by a cache
    set_body(req, res, std::move(body), kJsonType);
  };
}

// The events of one BuildMap call, from the build's thread to the HTTP stream: only the latest
// progress is kept while the client reads, then the result, then the final status.
struct BuildEvents {
  std::mutex mutex;
  std::condition_variable changed;
  std::optional<pb::BuildProgress> progress;
  std::optional<pb::BuildResult> result;
  std::optional<grpc::Status> final_status;
  bool closed = false;  // the stream ended before the build did (the client left)
  bool logged = false;

  // The call's end, once: from the stream, or from the build when the stream is gone.
  grpc::Status finish_once(HttpCall& call, const grpc::Status& status) {
    if (logged) return bounded(status);
    logged = true;
    return call.finish(status);
  }
};

std::string sse_event(const char* name, const std::string& data) {
  return std::string("event: ") + name + "\ndata: " + data + "\n\n";
}

// BuildMap as Server-Sent Events: "progress" events (BuildMapResponse with progress), one
// "result" event (BuildMapResponse with result), or an "error" event with the error body. A
// build refused before it starts (token, request, limits) answers a plain JSON error instead.
void serve_build_map(ServerState& state, const httplib::Request& req, httplib::Response& res) {
  auto call = std::make_shared<HttpCall>(state, rpc::method_of<pb::BuildMapRequest>(), req);
  auto request = std::make_shared<pb::BuildMapRequest>();
  auto events = std::make_shared<BuildEvents>();
  if (grpc::Status status = call->admit(req, *request); !status.ok()) {
    reply_error(res, call->finish(status));
    return;
  }
  const auto build = [call, request, events] {
    pb::BuildResult result;
    grpc::Status status;
    {
      BuildMapSession session(call->state(), *request, call->cancel);
      status = call->run(RunOn::kInline, [&](Handlers& handlers) {
        handlers.build_map(
            *request,
            [&](BuildPhase phase, double fraction) {
              std::optional<pb::BuildProgress> progress = session.progress(phase, fraction);
              if (!progress) return;
              std::lock_guard lock(events->mutex);
              events->progress = std::move(progress);
              events->changed.notify_all();
            },
            call->cancel, result, call->ticket);
      });
    }
    std::lock_guard lock(events->mutex);
    if (status.ok()) events->result = std::move(result);
    events->final_status = status;
    if (events->closed) events->finish_once(*call, call->cancelled_status());
    events->changed.notify_all();
  };
  WorkerPool& pool = pool_for(state, method_row_of<pb::BuildMapRequest>().run_on);
  const WorkerPool::Submitted submitted = pool.submit(call->ticket.caller(), build);
  if (submitted != WorkerPool::Submitted::kQueued) {
    reply_error(res, call->finish(refused_status(pool, submitted)));
    return;
  }
  {
    // The first event decides: an error before any progress is a plain JSON error.
    std::unique_lock lock(events->mutex);
    events->changed.wait(lock, [&] { return events->progress || events->final_status; });
    if (!events->progress && events->final_status && !events->final_status->ok()) {
      const grpc::Status status = *events->final_status;
      events->logged = true;
      lock.unlock();
      reply_error(res, call->finish(status));
      return;
    }
  }
  res.set_header("Cache-Control", "no-store");
  res.set_chunked_content_provider(
      "text/event-stream",
      [call, events](std::size_t, httplib::DataSink& sink) {
        std::string out;
        bool done = false;
        {
          std::unique_lock lock(events->mutex);
          const bool ready = events->changed.wait_for(lock, std::chrono::seconds(10), [&] {
            return events->progress || events->result || events->final_status;
          });
          if (!ready) {
            out = ": the build goes on\n\n";  // a comment keeps the stream alive
          } else if (events->progress) {
            pb::BuildMapResponse message;
            *message.mutable_progress() = *events->progress;
            events->progress.reset();
            out = sse_event("progress", to_json(message));
          } else if (events->result) {
            pb::BuildMapResponse message;
            *message.mutable_result() = std::move(*events->result);
            events->result.reset();
            out = sse_event("result", to_json(message));
          } else {
            const grpc::Status status = events->finish_once(*call, *events->final_status);
            if (!status.ok()) out = sse_event("error", json_error_body(status));
            done = true;
          }
        }
        if (!out.empty() && !sink.write(out.data(), out.size())) {
          call->cancel = true;  // the client is gone
          return false;
        }
        if (done) sink.done();
        return true;
      },
      [call, events](bool success) {
        if (success) return;
        call->cancel = true;  // the build's job sees it and stops
        std::lock_guard lock(events->mutex);
        events->closed = true;
        if (events->final_status) events->finish_once(*call, call->cancelled_status());
      });
}

// A sample block as to_json prints it, without the tree of every value that protobuf builds
// to print fields with default values (about 270 bytes a number): the block's repeated fields
// are printed one at a time without defaults (a repeated field's every element is printed
// anyway), then put in place of their empty arrays in the block printed with every field.
std::string block_to_json(pb::ExportSamplesResponse& message) {
  pb::SampleBlock& block = *message.mutable_block();
  const google::protobuf::Descriptor& descriptor = *block.GetDescriptor();
  const google::protobuf::Reflection& reflection = *block.GetReflection();
  google::protobuf::util::JsonPrintOptions options = print_options();
  options.always_print_primitive_fields = false;
  std::vector<std::pair<std::string, std::string>> arrays;  // "\"name\":[]" and "\"name\":[...]"
  for (int i = 0; i < descriptor.field_count(); ++i) {
    const google::protobuf::FieldDescriptor* field = descriptor.field(i);
    if (!field->is_repeated()) continue;
    pb::SampleBlock values;
    reflection.SwapFields(&block, &values, {field});
    if (reflection.FieldSize(values, field) == 0) continue;
    std::string text;
    const auto status = google::protobuf::util::MessageToJsonString(values, &text, options);
    if (!status.ok() || text.size() < 2) {
      throw std::runtime_error("cannot write a sample block's " + field->name() +
                               " as JSON: " + std::string(status.message()));
    }
    text.pop_back();  // {"name":[...]} to "name":[...]
    text.erase(0, 1);
    arrays.emplace_back("\"" + field->json_name() + "\":[]", std::move(text));
  }
  std::string line = to_json(message);
  std::size_t bytes = line.size();
  for (const auto& [empty, array] : arrays) bytes += array.size() - empty.size();
  std::string out;
  out.reserve(bytes);
  std::size_t at = 0;
  for (const auto& [empty, array] : arrays) {
    const std::size_t found = line.find(empty, at);
    if (found == std::string::npos) throw std::logic_error("a sample block's JSON lacks " + empty);
    out.append(line, at, found - at);
    out += array;
    at = found + empty.size();
  }
  out.append(line, at, std::string::npos);
  return out;
}

// The most a block of `samples` samples of `map` takes as proto3 JSON while it is written
// (block_to_json): each number at most kJsonNumberBytes with its separator, four times over
// (a field's text while it grows, old and new buffer, and the line put together), and its
// field's copy and serialized form.
constexpr std::size_t kJsonNumberBytes = 25;  // "-1.2345678901234567e-308,"
std::size_t json_block_text_bytes(const SafetyMap& map, std::int64_t samples) {
  const auto values = static_cast<std::size_t>(1 + map.dof + 3 + 3 * map.num_directions());
  return (4 * kJsonNumberBytes + 2 * sizeof(double)) * values * static_cast<std::size_t>(samples);
}

// ExportSamples as newline-delimited JSON (application/x-ndjson): one ExportSamplesResponse per
// line, the header first, then the blocks. The map is opened first, so a refused export
// answers a plain JSON error.
void serve_export_samples(ServerState& state, const httplib::Request& req, httplib::Response& res) {
  struct Export {
    std::shared_ptr<HttpCall> call;
    pb::ExportSamplesRequest request;
    std::optional<ExportSamplesSession> blocks;  // once the map is open
    pb::ExportSamplesResponse header;
    bool header_sent = false;
  };
  auto out = std::make_shared<Export>();
  out->call = std::make_shared<HttpCall>(state, rpc::method_of<pb::ExportSamplesRequest>(), req);
  HttpCall& call = *out->call;
  grpc::Status status = call.admit(req, out->request);
  if (status.ok()) {
    status = call.run(method_row_of<pb::ExportSamplesRequest>().run_on, [&](Handlers& h) {
      out->blocks.emplace(h, out->request, *out->header.mutable_header(), call.ticket);
      // The handler reserved a block's arrays and their serialized copy; a block's text is
      // reserved on top of them (json_block_text_bytes).
      const SafetyMap& map = out->blocks->map();
      const std::int64_t block_samples = std::min<std::int64_t>(
          out->blocks->samples_per_block(), std::max<std::int64_t>(map.size(), 1));
      const std::size_t text_bytes = json_block_text_bytes(map, block_samples);
      call.ticket.reserve(text_bytes, [&] {
        return "ExportSamples' JSON text (" + std::to_string(block_samples) +
               " samples per block, " + std::to_string(text_bytes) + " bytes)";
      });
    });
  }
  if (!status.ok()) {
    reply_error(res, call.finish(status));
    return;
  }
  res.set_header("Cache-Control", "no-store");
  res.set_chunked_content_provider(
      "application/x-ndjson",
      [out](std::size_t, httplib::DataSink& sink) {
        std::string line;
        if (!out->header_sent) {
          line = to_json(out->header);
          out->header_sent = true;
        } else if (out->blocks->done()) {
          out->call->finish(grpc::Status::OK);
          sink.done();
          return true;
        } else {
          pb::ExportSamplesResponse block;
          out->blocks->next_block(block.mutable_block());
          line = block_to_json(block);
        }
        // The newline apart: appending it could copy the whole text once more.
        return sink.write(line.data(), line.size()) && sink.write("\n", 1);
      },
      [out](bool success) {
        if (!success) out->call->finish(out->call->cancelled_status());
      });
}

// StreamSpeedLimit as a batch: the request body is newline-delimited JSON, one
// SpeedLimitRequest per line (the first with a setup), and the reply one SpeedLimitResponse per
// line, in order; a bad message fails the whole call with its error, which names the message.
constexpr std::size_t kMaxSpeedLimitLines = 100'000;
constexpr std::size_t kSpeedLimitLineBytes = 1024;

void serve_speed_limits(ServerState& state, const httplib::Request& req, httplib::Response& res) {
  HttpCall call(state, rpc::method_of<pb::SpeedLimitRequest>(), req);
  std::vector<pb::SpeedLimitRequest> requests;
  grpc::Status status = call.admit_lines(req, requests, kMaxSpeedLimitLines);
  std::string body;
  if (status.ok()) {
    status = call.run(method_row_of<pb::SpeedLimitRequest>().run_on, [&](Handlers& h) {
      // Each reply line: a few hundred bytes of JSON, the first after a setup more (its points'
      // names and regions and its notes, bounded by the request's own size); twice, for the
      // text's gzip copy (set_body).
      call.ticket.reserve(2 * (requests.size() * kSpeedLimitLineBytes + req.body.size()), [&] {
        return "StreamSpeedLimit's replies (" + std::to_string(requests.size()) + " lines)";
      });
      SpeedLimitSession session;
      pb::SpeedLimitResponse reply;
      for (const pb::SpeedLimitRequest& request : requests) {
        if (call.cancel) throw Cancelled();
        session.answer(h, request, reply);
        body += to_json(reply);
        body += '\n';
      }
    });
  }
  status = call.finish(status);
  if (!status.ok()) {
    reply_error(res, status);
    return;
  }
  res.status = 200;
  res.set_header("Cache-Control", "no-store");
  set_body(req, res, std::move(body), "application/x-ndjson");
}

// Every method of the service (a row of server/method_registry.hpp) and how the JSON API
// serves it.
const std::map<std::string, Serve>& method_table() {
  static const std::map<std::string, Serve> table = {
      {"RegisterRobot", unary<pb::RegisterRobotRequest, pb::RegisterRobotResponse>(
                            [](Handlers& h, const auto& q, auto& r, HttpCall& c) {
                              h.register_robot(q, r, c.ticket);
                            })},
      {"ListRobots",
       unary<pb::ListRobotsRequest, pb::ListRobotsResponse>(
           [](Handlers& h, const auto& q, auto& r, HttpCall&) { h.list_robots(q, r); })},
      {"GetRobot", unary<pb::GetRobotRequest, pb::GetRobotResponse>(
                       [](Handlers& h, const auto& q, auto& r, HttpCall&) { h.get_robot(q, r); })},
      {"DeleteRobot",
       unary<pb::DeleteRobotRequest, pb::DeleteRobotResponse>(
           [](Handlers& h, const auto& q, auto& r, HttpCall&) { h.delete_robot(q, r); })},
      {"BuildMap", serve_build_map},
      {"GetMap", unary<pb::GetMapRequest, pb::GetMapResponse>(
                     [](Handlers& h, const auto& q, auto& r, HttpCall& c) {
                       h.get_map(q, r, c.cancel, c.ticket);
                     })},
      {"ListMaps", unary<pb::ListMapsRequest, pb::ListMapsResponse>(
                       [](Handlers& h, const auto& q, auto& r, HttpCall&) { h.list_maps(q, r); })},
      {"ExportSamples", serve_export_samples},
      {"ListBodyRegions",
       unary<pb::ListBodyRegionsRequest, pb::ListBodyRegionsResponse>(
           [](Handlers& h, const auto& q, auto& r, HttpCall&) { h.list_body_regions(q, r); })},
      {"UpdatePayload", unary<pb::UpdatePayloadRequest, pb::UpdatePayloadResponse>(
                            [](Handlers& h, const auto& q, auto& r, HttpCall& c) {
                              h.update_payload(q, r, c.cancel, c.ticket);
                            })},
      {"QueryPoint", unary<pb::QueryPointRequest, pb::QueryPointResponse>(
                         [](Handlers& h, const auto& q, auto& r, HttpCall& c) {
                           h.query_point(q, r, c.cancel, c.ticket);
                         })},
      {"CheckTrajectory", unary<pb::CheckTrajectoryRequest, pb::CheckTrajectoryResponse>(
                              [](Handlers& h, const auto& q, auto& r, HttpCall& c) {
                                h.check_trajectory(q, r, c.cancel, c.ticket);
                              })},
      {"StreamSpeedLimit", serve_speed_limits},
  };
  return table;
}

}  // namespace

int http_status_of(grpc::StatusCode code) {
  using C = grpc::StatusCode;
  switch (code) {
    case C::OK:
      return 200;
    case C::CANCELLED:
      return 499;
    case C::INVALID_ARGUMENT:
    case C::FAILED_PRECONDITION:
    case C::OUT_OF_RANGE:
      return 400;
    case C::DEADLINE_EXCEEDED:
      return 504;
    case C::NOT_FOUND:
      return 404;
    case C::ALREADY_EXISTS:
    case C::ABORTED:
      return 409;
    case C::PERMISSION_DENIED:
      return 403;
    case C::UNAUTHENTICATED:
      return 401;
    case C::RESOURCE_EXHAUSTED:
      return 429;
    case C::UNIMPLEMENTED:
      return 501;
    case C::UNAVAILABLE:
      return 503;
    case C::UNKNOWN:
    case C::INTERNAL:
    case C::DATA_LOSS:
    default:
      return 500;
  }
}

std::string json_error_body(const grpc::Status& status) {
  Json body;
  body["code"] = http_status_of(status.error_code());
  body["status"] = rpc::status_code_name(status.error_code());
  body["message"] = status.error_message();
  return body.dump(-1, ' ', false, nlohmann::ordered_json::error_handler_t::replace);
}

std::vector<std::string> json_api_methods() {
  std::vector<std::string> names;
  for (const auto& [name, serve] : method_table()) names.push_back(name);
  return names;
}

void check_json_api_table(std::span<const MethodRow> rows) {
  std::string problems;
  const auto add = [&problems](const std::string& problem) {
    problems += (problems.empty() ? "" : "; ") + problem;
  };
  const auto has_row = [rows](const std::string& name) {
    return std::any_of(rows.begin(), rows.end(),
                       [&](const MethodRow& row) { return row.name == name; });
  };
  for (const MethodRow& row : rows) {
    if (!method_table().count(std::string(row.name))) {
      add(std::string(row.name) + " is not served by the JSON API (server/http_api.cpp)");
    }
  }
  for (const auto& [name, serve] : method_table()) {
    if (!has_row(name)) {
      add("the JSON API (server/http_api.cpp) serves " + name +
          ", which has no row in the method registry (server/method_registry.cpp)");
    }
  }
  if (!problems.empty()) throw std::logic_error(problems);
}

std::size_t cancel_json_api_calls() {
  return running_calls().cancel_all();
}

namespace {
constexpr std::string_view kApiPrefix = "/v1/";

const Serve* method_of_path(const std::string& path) {
  if (path.compare(0, kApiPrefix.size(), kApiPrefix) != 0) return nullptr;
  const auto method = method_table().find(path.substr(kApiPrefix.size()));
  return method == method_table().end() ? nullptr : &method->second;
}
}  // namespace

bool json_api_serves(const std::string& path) {
  return method_of_path(path) != nullptr;
}

namespace {

bool occurs_once(const std::string& text, const std::string& needle) {
  const std::size_t first = text.find(needle);
  return first != std::string::npos && text.find(needle, first + 1) == std::string::npos;
}

}  // namespace

std::string reply_to_json(google::protobuf::Message& message,
                          const std::function<void(std::size_t)>& reserve) {
  const google::protobuf::Descriptor& descriptor = *message.GetDescriptor();
  const google::protobuf::Reflection& reflection = *message.GetReflection();
  std::vector<const google::protobuf::FieldDescriptor*> fields;
  for (int i = 0; i < descriptor.field_count(); ++i) {
    const google::protobuf::FieldDescriptor* field = descriptor.field(i);
    if (field->is_repeated() &&
        field->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_MESSAGE &&
        !field->is_map() && reflection.FieldSize(message, field) > 0) {
      fields.push_back(field);
    }
  }
  const std::size_t total = message.ByteSizeLong();
  reserve(kJsonTextFactor * total);
  const auto whole = [&] {
    reserve(kJsonTreeFactor * total);
    return to_json(message);
  };
  if (fields.empty()) return whole();
  std::unique_ptr<google::protobuf::Message> elements(message.New());
  reflection.SwapFields(&message, elements.get(), fields);
  reserve(kJsonTreeFactor * message.ByteSizeLong());
  const std::string rest = to_json(message);
  reflection.SwapFields(&message, elements.get(), fields);  // the message as it was
  std::size_t largest = 0;
  for (const google::protobuf::FieldDescriptor* field : fields) {
    if (!occurs_once(rest, "\"" + field->json_name() + "\":[]")) return whole();
    for (int k = 0; k < reflection.FieldSize(message, field); ++k)
      largest = std::max(largest, reflection.GetRepeatedMessage(message, field, k).ByteSizeLong());
  }
  reserve(kJsonTreeFactor * largest);
  // Fields are printed in the order of their numbers, as the empty arrays stand in `rest`.
  std::sort(fields.begin(), fields.end(),
            [](const auto* a, const auto* b) { return a->number() < b->number(); });
  std::string out;
  out.reserve(rest.size() + 4 * message.ByteSizeLong());
  std::size_t at = 0;
  for (const google::protobuf::FieldDescriptor* field : fields) {
    const std::string empty = "\"" + field->json_name() + "\":[]";
    const std::size_t found = rest.find(empty, at);
    if (found == std::string::npos) return whole();
    out.append(rest, at, found - at);
    out += "\"" + field->json_name() + "\":[";
    const int count = reflection.FieldSize(message, field);
    for (int k = 0; k < count; ++k) {
      if (k > 0) out += ',';
      out += to_json(reflection.GetRepeatedMessage(message, field, k));
    }
    out += ']';
    at = found + empty.size();
  }
  out.append(rest, at, std::string::npos);
  return out;
}

void open_body_ticket(ServerState& state, const httplib::Request& req, Admission::Ticket& ticket) {
  state.admission.open(ticket, connection_caller(req));
}

bool serve_json_api(ServerState& state, const httplib::Request& req, httplib::Response& res) {
  const Serve* serve = method_of_path(req.path);
  if (!serve) return false;
  (*serve)(state, req, res);
  return true;
}

}  // namespace safetymap::server
