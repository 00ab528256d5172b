#include "server/grpc_service.hpp"

#include <malloc.h>

#include <chrono>
#include <optional>

#include "core/safety_map/safety_map.hpp"
#include "rpc/convert.hpp"
#include "rpc/methods.hpp"
#include "server/build_map_session.hpp"
#include "server/call_gate.hpp"
#include "server/export_samples_session.hpp"
#include "server/logging.hpp"
#include "server/speed_limit_session.hpp"
#include "server/status.hpp"
#include "storage/deadline.hpp"

namespace safetymap::server {

namespace {

using Clock = std::chrono::steady_clock;

// After a call that held this much, the memory it freed goes back to the system at once:
// glibc's arenas otherwise keep the freed small blocks of large replies and scratch, per thread.
constexpr std::size_t kTrimAfterBytes = 16 << 20;

void release_after(std::size_t reserved_bytes) {
  if (reserved_bytes >= kTrimAfterBytes) malloc_trim(0);
}

// How ServerState ends a gRPC call early (a stalled reply, shutdown).
CallCanceller canceller_of(grpc::CallbackServerContext* context) {
  return {[](void* call) { static_cast<grpc::CallbackServerContext*>(call)->TryCancel(); },
          context};
}

// The per-call log line: method, peer, status, latency (and the client's x-request-id), and
// the method's metrics. Every call ends in write().
class CallLog {
 public:
  CallLog(ServerState& state, const google::protobuf::MethodDescriptor& method,
          grpc::CallbackServerContext* context)
      : method_(method.name()),
        metrics_(state.metrics.method(method)),
        peer_(context->peer()),
        start_(Clock::now()) {
    const auto& metadata = context->client_metadata();
    if (const auto it = metadata.find("x-request-id"); it != metadata.end()) {
      request_id_.assign(it->second.data(), std::min<std::size_t>(it->second.size(), 128));
    }
  }

  void write(const grpc::Status& status) const {
    const Clock::duration latency = Clock::now() - start_;
    const double ms = std::chrono::duration<double, std::milli>(latency).count();
    const grpc::StatusCode code = status.error_code();
    metrics_.record(code, latency);
    const bool fault = code == grpc::StatusCode::INTERNAL || code == grpc::StatusCode::DATA_LOSS ||
                       code == grpc::StatusCode::UNKNOWN;
    // A failed call's line is written before its status is sent; successful calls' lines are
    // batched (server/logging.hpp).
    log_event(fault ? spdlog::level::err : spdlog::level::info, "call",
              {LogField::text("method", method_), LogField::text("peer", peer_),
               LogField::text("status", rpc::status_code_name(code)),
               LogField::number("latency_ms", ms), LogField::text("request_id", request_id_),
               LogField::text("role", identity_.role), LogField::text("token", identity_.token_id),
               LogField::text("message", status.error_message())},
              status.ok() ? LogWrite::kBatched : LogWrite::kNow);
  }

  /// The caller, once its token is known ("-" until then, and with authentication off).
  void identify(CallIdentity identity) { identity_ = std::move(identity); }

 private:
  const std::string& method_;  // the descriptor's, which lives as long as the process
  MethodMetrics& metrics_;
  std::string peer_;
  std::string request_id_;
  CallIdentity identity_{"-", "-"};
  Clock::time_point start_;
};

// Why a call stopped early: shutdown, its deadline, or the client.
grpc::Status cancelled_status(const ServerState& state, grpc::CallbackServerContext* context) {
  if (state.shutting_down) {
    return {
        grpc::StatusCode::UNAVAILABLE,
        "safetymapd is shutting down; the call was cancelled (a map build stores nothing); retry"};
  }
  // A client whose deadline passes cancels the call itself, and its cancellation can arrive just
  // before the server's own copy of the deadline (sent as a timeout, so a little later) fires:
  // a cancellation this close to the deadline is the deadline's.
  constexpr auto kDeadlineSlack = std::chrono::milliseconds(100);
  if (context->deadline() <= std::chrono::system_clock::now() + kDeadlineSlack) {
    return {grpc::StatusCode::DEADLINE_EXCEEDED, "deadline exceeded; the call was cancelled"};
  }
  return {grpc::StatusCode::CANCELLED, "cancelled by the client"};
}

// The checks that need no worker, run before a call is queued so that calls refused for
// shutdown or their token never take a queue slot: admission, then the caller's token and role.
// Then the call's ticket is bound to its caller (the token, or the connection when tokens are
// off) and holds the request's memory until the call is done.
grpc::Status admit(ServerState& state, const std::string& method, const InFlight& in_flight,
                   grpc::CallbackServerContext* context, const google::protobuf::Message& request,
                   CallLog& log, Admission::Ticket& ticket) {
  if (!in_flight.admitted()) {
    return shutting_down_status();
  }
  CallIdentity identity;
  const grpc::Status status = state.tokens.authorize(context->client_metadata(), method, &identity);
  if (!status.ok()) {
    if (!identity.role.empty()) log.identify(std::move(identity));
    return status;
  }
  state.admission.open(ticket, state.tokens.enabled() ? identity.token_id : context->peer());
  if (!identity.role.empty()) log.identify(std::move(identity));
  try {
    ticket.reserve(request_reservation(request), [&method] { return method + "'s request"; });
  } catch (...) {
    return status_from_current_exception();
  }
  return grpc::Status::OK;
}

// Runs one admitted handler; every exception becomes a status here.
template <typename Work>
grpc::Status run_guarded(ServerState& state, grpc::CallbackServerContext* context,
                         const std::atomic<bool>& cancel, Admission::Ticket& ticket,
                         const Work& work) {
  try {
    const storage::DatabaseDeadline database_bound(database_deadline(context->deadline()));
    Handlers* handlers = state.handlers.load();
    if (!handlers) throw Unavailable("safetymapd is starting (opening the database); retry");
    if (cancel) throw Cancelled();
    work(*handlers, cancel, ticket);
    return grpc::Status::OK;
  } catch (...) {
    const grpc::Status status = status_from_current_exception();
    if (status.error_code() == grpc::StatusCode::CANCELLED) return cancelled_status(state, context);
    return status;
  }
}

// A unary call.
class UnaryCall final : public grpc::ServerUnaryReactor {
 public:
  UnaryCall(ServerState& state, const google::protobuf::MethodDescriptor& method,
            grpc::CallbackServerContext* context)
      : state_(state),
        method_(method.name()),
        in_flight_(state),
        context_(context),
        log_(state, method, context) {}

  // Runs `work` where the method's row says (server/method_registry.hpp).
  template <typename Request, typename Work>
  void run(const Request& request, Work work) {
    const RunOn where = run_on_of(request, state_.handlers.load());
    request_bytes_ = request_reservation(request);
    if (grpc::Status refused = admit(state_, method_, in_flight_, context_, request, log_, ticket_);
        !refused.ok()) {
      finish(refused);
      return;
    }
    if (where == RunOn::kInline) {
      finish(run_guarded(state_, context_, cancel_, ticket_, work));
      return;
    }
    WorkerPool& pool = pool_for(state_, where);
    const WorkerPool::Submitted submitted = pool.submit(ticket_.caller(), [this, work] {
      finish(run_guarded(state_, context_, cancel_, ticket_, work));
    });
    if (submitted != WorkerPool::Submitted::kQueued) finish(refused_status(pool, submitted));
  }

  void OnCancel() override { cancel_ = true; }
  void OnDone() override {
    state_.unsent.remove(unsent_);
    const std::size_t reserved = ticket_.bytes();
    delete this;  // frees the reply
    release_after(reserved);
  }
  // Both reactions above are short and never wait on another call (only OnDone after a call
  // of 16 MiB or more trims the heap, a millisecond or so), so gRPC may run them on the thread
  // that completes the call instead of handing them to its executor thread (a thread switch per
  // call otherwise). gRPC marks this hook as meant for such trivial reactors.
  bool InternalInlineable() override { return true; }

 private:
  // The last thing a call does: after Finish the reactor may be deleted at any time. Until
  // OnDone the reply waits for the client to take it, and counts as unsent.
  void finish(const grpc::Status& unbounded) {
    // A call that outlived its deadline, or that its client cancelled, is logged with the
    // status its client saw, whatever the handler ended with.
    const bool gone = cancel_ || context_->deadline() <= std::chrono::system_clock::now();
    const grpc::Status status = gone ? cancelled_status(state_, context_) : bounded(unbounded);
    // Before the log line, so that whoever sees the call ended sees its memory given back.
    if (!status.ok()) ticket_.shrink_to(request_bytes_);
    log_.write(status);
    state_.unsent.add(unsent_, canceller_of(context_));
    Finish(status);
  }

  ServerState& state_;
  const std::string& method_;  // the descriptor's
  InFlight in_flight_;
  grpc::CallbackServerContext* context_;
  CallLog log_;
  Admission::Ticket ticket_;  // released when the reactor is deleted, after the reply is sent
  std::size_t request_bytes_ = 0;
  UnsentReplies::Entry unsent_;
  std::atomic<bool> cancel_{false};
};

// BuildMap: a stream of progress messages, then the result. The build runs on the pool and
// reports progress from its thread; at most one write is in flight, and only the latest
// progress is kept while a write is pending.
class BuildMapCall final : public grpc::ServerWriteReactor<pb::BuildMapResponse> {
 public:
  BuildMapCall(ServerState& state, grpc::CallbackServerContext* context,
               const pb::BuildMapRequest* request)
      : state_(state),
        in_flight_(state),
        context_(context),
        request_(request),
        log_(state, rpc::method_of<pb::BuildMapRequest>(), context) {}

  void start() {
    if (grpc::Status refused = admit(state_, rpc::method_of<pb::BuildMapRequest>().name(),
                                     in_flight_, context_, *request_, log_, ticket_);
        !refused.ok()) {
      complete(refused, std::nullopt);
      return;
    }
    ticket_.use_large_share();  // a stream
    WorkerPool& pool = pool_for(state_, method_row_of<pb::BuildMapRequest>().run_on);
    const WorkerPool::Submitted submitted = pool.submit(ticket_.caller(), [this] { build(); });
    if (submitted != WorkerPool::Submitted::kQueued) {
      complete(refused_status(pool, submitted), std::nullopt);
    }
  }

  void OnWriteDone(bool ok) override {
    {
      std::lock_guard lock(mutex_);
      writing_ = false;
      if (!ok) cancel_ = true;  // the client is gone
    }
    pump();
  }
  void OnCancel() override { cancel_ = true; }
  void OnDone() override {
    state_.unsent.remove(unsent_);
    const std::size_t reserved = ticket_.bytes();
    delete this;  // frees the reply
    release_after(reserved);
  }

 private:
  void build() {
    pb::BuildResult result;
    grpc::Status status;
    {
      BuildMapSession session(state_, *request_, cancel_);
      status = run_guarded(
          state_, context_, cancel_, ticket_,
          [&](Handlers& handlers, const std::atomic<bool>& cancel, Admission::Ticket& ticket) {
            handlers.build_map(
                *request_,
                [&](BuildPhase phase, double fraction) {
                  std::optional<pb::BuildProgress> progress = session.progress(phase, fraction);
                  if (!progress) return;
                  {
                    std::lock_guard lock(mutex_);
                    pending_progress_ = std::move(progress);
                  }
                  pump();
                },
                cancel, result, ticket);
          });
    }
    complete(status, status.ok() ? std::optional(result) : std::nullopt);
  }

  void complete(const grpc::Status& status, std::optional<pb::BuildResult> result) {
    {
      std::lock_guard lock(mutex_);
      if (result) {
        pending_progress_.reset();
        pending_result_ = std::move(result);
      }
      final_status_ = status;
    }
    pump();
  }

  // Starts the next write or the Finish; never holds the mutex while calling into gRPC.
  void pump() {
    enum { kNothing, kWrite, kFinish } action = kNothing;
    grpc::Status status;
    {
      std::lock_guard lock(mutex_);
      if (writing_ || finished_) return;
      if (!cancel_ && pending_progress_) {
        out_.Clear();
        *out_.mutable_progress() = std::move(*pending_progress_);
        pending_progress_.reset();
        action = kWrite;
      } else if (!cancel_ && pending_result_) {
        out_.Clear();
        *out_.mutable_result() = std::move(*pending_result_);
        pending_result_.reset();
        action = kWrite;
      } else if (final_status_) {
        status = bounded(*final_status_);
        if (status.ok() && pending_result_) status = cancelled_status(state_, context_);
        finished_ = true;
        action = kFinish;
      }
      writing_ = action == kWrite;
    }
    if (action == kWrite) {
      StartWrite(&out_);
    } else if (action == kFinish) {
      if (!status.ok()) ticket_.shrink_to(request_reservation(*request_));
      log_.write(status);
      state_.unsent.add(unsent_, canceller_of(context_));
      Finish(status);  // the last use of this object
    }
  }

  ServerState& state_;
  InFlight in_flight_;
  grpc::CallbackServerContext* context_;
  const pb::BuildMapRequest* request_;
  CallLog log_;
  Admission::Ticket ticket_;
  UnsentReplies::Entry unsent_;
  std::atomic<bool> cancel_{false};

  std::mutex mutex_;
  bool writing_ = false;
  bool finished_ = false;
  std::optional<pb::BuildProgress> pending_progress_;
  std::optional<pb::BuildResult> pending_result_;
  std::optional<grpc::Status> final_status_;
  pb::BuildMapResponse out_;  // the message being written
};

// ExportSamples: the header, then blocks of samples cut from the map one at a time, each when
// the client has taken the one before, so that a stream of any length holds two blocks. The map
// is opened on the pool (it may be decoded from the store); blocks are cut on gRPC's thread
// (copies of contiguous arrays, a few milliseconds for the largest block). A write that waits
// for the client longer than --stalled-reply-seconds counts as unsent and is cancelled.
class ExportSamplesCall final : public grpc::ServerWriteReactor<pb::ExportSamplesResponse> {
 public:
  ExportSamplesCall(ServerState& state, grpc::CallbackServerContext* context,
                    const pb::ExportSamplesRequest* request)
      : state_(state),
        in_flight_(state),
        context_(context),
        request_(request),
        log_(state, rpc::method_of<pb::ExportSamplesRequest>(), context) {}

  void start() {
    if (grpc::Status refused = admit(state_, rpc::method_of<pb::ExportSamplesRequest>().name(),
                                     in_flight_, context_, *request_, log_, ticket_);
        !refused.ok()) {
      finish(refused);
      return;
    }
    ticket_.use_large_share();  // a stream
    WorkerPool& pool = pool_for(state_, method_row_of<pb::ExportSamplesRequest>().run_on);
    const WorkerPool::Submitted submitted = pool.submit(ticket_.caller(), [this] {
      const grpc::Status status =
          run_guarded(state_, context_, cancel_, ticket_,
                      [&](Handlers& handlers, const std::atomic<bool>&, Admission::Ticket& ticket) {
                        blocks_.emplace(handlers, *request_, *out_.mutable_header(), ticket);
                      });
      if (!status.ok()) {
        finish(status);
        return;
      }
      write(&out_);
    });
    if (submitted != WorkerPool::Submitted::kQueued) finish(refused_status(pool, submitted));
  }

  void OnWriteDone(bool ok) override {
    state_.unsent.remove(unsent_);
    if (!ok || cancel_) {
      finish(cancelled_status(state_, context_));
      return;
    }
    if (blocks_->done()) {
      finish(grpc::Status::OK);
      return;
    }
    blocks_->next_block(out_.mutable_block());
    write(&out_);
  }
  void OnCancel() override { cancel_ = true; }
  void OnDone() override {
    state_.unsent.remove(unsent_);
    const std::size_t reserved = ticket_.bytes();
    delete this;  // frees the blocks and lets the map go
    release_after(reserved);
  }

 private:
  void write(const pb::ExportSamplesResponse* message) {
    state_.unsent.add(unsent_, canceller_of(context_));  // until the client takes it (OnWriteDone)
    StartWrite(message);
  }
  // The last thing the call does.
  void finish(const grpc::Status& unbounded) {
    const grpc::Status status = bounded(unbounded);
    if (!status.ok()) ticket_.shrink_to(request_reservation(*request_));
    log_.write(status);
    state_.unsent.add(unsent_, canceller_of(context_));
    Finish(status);
  }

  ServerState& state_;
  InFlight in_flight_;
  grpc::CallbackServerContext* context_;
  const pb::ExportSamplesRequest* request_;
  CallLog log_;
  Admission::Ticket ticket_;
  UnsentReplies::Entry unsent_;
  std::atomic<bool> cancel_{false};
  std::optional<ExportSamplesSession> blocks_;  // once the map is open
  pb::ExportSamplesResponse out_;               // the message being written
};

// StreamSpeedLimit: one reply per message, in order. One read or write is outstanding at a time:
// the next message is read once its reply is sent, so a client that stops reading stops the
// stream (its write counts as unsent, and is cancelled after --stalled-reply-seconds). Messages
// are answered on gRPC's thread (tens of microseconds), a setup on the pool (it may read the
// store). The stream ends with OK when the client closes its side.
// A stream counts against its caller's and its connection's caps from its start; it reserves
// memory (its session and its largest message, from the large calls' share) once its first
// message arrives, and is ended if that does not come within --stream-idle-seconds.
class SpeedLimitCall final
    : public grpc::ServerBidiReactor<pb::SpeedLimitRequest, pb::SpeedLimitResponse>,
      public TrackedStream {
 public:
  SpeedLimitCall(ServerState& state, grpc::CallbackServerContext* context)
      : state_(state),
        in_flight_(state),
        context_(context),
        log_(state, rpc::method_of<pb::SpeedLimitRequest>(), context) {}

  void start() {
    const pb::SpeedLimitRequest none;
    if (grpc::Status refused = admit(state_, rpc::method_of<pb::SpeedLimitRequest>().name(),
                                     in_flight_, context_, none, log_, ticket_);
        !refused.ok()) {
      finish(refused);
      return;
    }
    ticket_.use_large_share();
    if (const std::string refusal =
            state_.open_stream(*this, canceller_of(context_), context_->peer(), ticket_.caller());
        !refusal.empty()) {
      finish({grpc::StatusCode::RESOURCE_EXHAUSTED, "StreamSpeedLimit: " + refusal});
      return;
    }
    StartRead(&in_);
  }

  void OnReadDone(bool ok) override {
    if (awaiting_first_message_) {
      awaiting_first_message_ = false;
      if (!state_.first_message(*this)) return;  // ended for idleness meanwhile
    }
    if (!ok) {  // the client closed its side, or the call ended
      finish(cancel_ ? cancelled_status(state_, context_) : grpc::Status::OK);
      return;
    }
    if (grpc::Status refused = reserve_for_message(); !refused.ok()) {
      finish(refused);
      return;
    }
    if (!SpeedLimitSession::blocks(in_)) {
      answer();
      return;
    }
    WorkerPool& pool = pool_for(state_, method_row_of<pb::SpeedLimitRequest>().run_on);
    const WorkerPool::Submitted submitted = pool.submit(ticket_.caller(), [this] { answer(); });
    if (submitted != WorkerPool::Submitted::kQueued) finish(refused_status(pool, submitted));
  }
  void OnWriteDone(bool ok) override {
    state_.unsent.remove(unsent_);
    if (!ok || cancel_) {
      finish(cancelled_status(state_, context_));
      return;
    }
    StartRead(&in_);
  }
  void OnCancel() override { cancel_ = true; }
  void OnDone() override {
    // A cancellation (by the client, its deadline, the watchdog or shutdown) ends the read with
    // !ok too, and its OnCancel may come after that OnReadDone: only here is it known.
    grpc::Status status = finished_;
    if (status.ok() && (cancel_ || context_->IsCancelled()))
      status = cancelled_status(state_, context_);
    // Before the log line, so that whoever sees the stream ended sees its place free.
    state_.close_stream(*this);
    log_.write(status);
    state_.unsent.remove(unsent_);
    delete this;
  }
  void end_idle() override {
    std::string idle = std::to_string(state_.stream_limits.idle_s);
    idle.erase(idle.find_last_not_of('0') + 1);
    if (idle.back() == '.') idle.pop_back();
    finish({grpc::StatusCode::DEADLINE_EXCEEDED,
            "StreamSpeedLimit: no first message within " + idle +
                " s of the stream's start (--stream-idle-seconds); send the setup as soon as the "
                "stream is open"});
  }

 private:
  // A session's plan, workspace and reply: a few kilobytes for the largest robots and requests.
  static constexpr std::size_t kSessionBytes = 256 << 10;

  // The session and the largest message so far: reserved with the first message, grown with a
  // larger one.
  grpc::Status reserve_for_message() {
    const std::size_t needed = kSessionBytes + request_reservation(in_);
    if (needed <= ticket_.bytes()) return grpc::Status::OK;
    try {
      ticket_.reserve(needed - ticket_.bytes(),
                      [] { return std::string("StreamSpeedLimit's session and message"); });
    } catch (...) {
      return status_from_current_exception();
    }
    return grpc::Status::OK;
  }

  void answer() {
    const grpc::Status status =
        run_guarded(state_, context_, cancel_, ticket_,
                    [&](Handlers& handlers, const std::atomic<bool>&, Admission::Ticket&) {
                      session_.answer(handlers, in_, out_);
                    });
    if (!status.ok()) {
      finish(status);
      return;
    }
    state_.unsent.add(unsent_, canceller_of(context_));  // until the client takes it (OnWriteDone)
    StartWrite(&out_);
  }
  // The last thing the call does; its log line is written in OnDone.
  void finish(const grpc::Status& unbounded) {
    finished_ = bounded(unbounded);
    Finish(finished_);
  }

  ServerState& state_;
  InFlight in_flight_;
  grpc::CallbackServerContext* context_;
  CallLog log_;
  Admission::Ticket ticket_;
  UnsentReplies::Entry unsent_;
  std::atomic<bool> cancel_{false};
  bool awaiting_first_message_ = true;  // read and written by reactions only
  SpeedLimitSession session_;
  pb::SpeedLimitRequest in_;
  pb::SpeedLimitResponse out_;
  grpc::Status finished_;
};

}  // namespace

// One call's messages. The request and reply of one configuration (tip and one point, every
// velocity mode, a body region) take about 4.5 KiB, so the first block holds them; larger
// batches make the arena take more blocks from the heap (given back when it is reset).
class QueryPointArenas::Holder final
    : public grpc::MessageHolder<pb::QueryPointRequest, pb::QueryPointResponse> {
 public:
  explicit Holder(QueryPointArenas& owner)
      : owner_(owner), arena_(options(first_block_, sizeof(first_block_))) {}

  void create_messages() {
    set_request(google::protobuf::Arena::CreateMessage<pb::QueryPointRequest>(&arena_));
    set_response(google::protobuf::Arena::CreateMessage<pb::QueryPointResponse>(&arena_));
  }
  void reset() { arena_.Reset(); }  // destroys the messages
  void Release() override { owner_.recycle(this); }

 private:
  static google::protobuf::ArenaOptions options(char* block, std::size_t size) {
    google::protobuf::ArenaOptions o;
    o.initial_block = block;
    o.initial_block_size = size;
    return o;
  }

  QueryPointArenas& owner_;
  alignas(std::max_align_t) char first_block_[8 << 10];  // before arena_, which uses it
  google::protobuf::Arena arena_;
};

QueryPointArenas::~QueryPointArenas() {
  for (Holder* holder : spare_) delete holder;
}

grpc::MessageHolder<pb::QueryPointRequest, pb::QueryPointResponse>*
QueryPointArenas::AllocateMessages() {
  Holder* holder = nullptr;
  {
    std::lock_guard lock(mutex_);
    if (!spare_.empty()) {
      holder = spare_.back();
      spare_.pop_back();
    }
  }
  if (!holder) holder = new Holder(*this);
  holder->create_messages();
  return holder;
}

void QueryPointArenas::recycle(Holder* holder) {
  holder->reset();
  {
    std::lock_guard lock(mutex_);
    if (spare_.size() < kSpare) {
      spare_.push_back(holder);
      return;
    }
  }
  delete holder;
}

grpc::ServerUnaryReactor* GrpcService::RegisterRobot(grpc::CallbackServerContext* context,
                                                     const pb::RegisterRobotRequest* request,
                                                     pb::RegisterRobotResponse* response) {
  auto* call = new UnaryCall(state_, rpc::method_of<pb::RegisterRobotRequest>(), context);
  call->run(*request, [=](Handlers& h, const std::atomic<bool>&, Admission::Ticket& t) {
    h.register_robot(*request, *response, t);
  });
  return call;
}

grpc::ServerUnaryReactor* GrpcService::ListRobots(grpc::CallbackServerContext* context,
                                                  const pb::ListRobotsRequest* request,
                                                  pb::ListRobotsResponse* response) {
  auto* call = new UnaryCall(state_, rpc::method_of<pb::ListRobotsRequest>(), context);
  call->run(*request, [=](Handlers& h, const std::atomic<bool>&, Admission::Ticket&) {
    h.list_robots(*request, *response);
  });
  return call;
}

grpc::ServerUnaryReactor* GrpcService::GetRobot(grpc::CallbackServerContext* context,
                                                const pb::GetRobotRequest* request,
                                                pb::GetRobotResponse* response) {
  auto* call = new UnaryCall(state_, rpc::method_of<pb::GetRobotRequest>(), context);
  call->run(*request, [=](Handlers& h, const std::atomic<bool>&, Admission::Ticket&) {
    h.get_robot(*request, *response);
  });
  return call;
}

grpc::ServerUnaryReactor* GrpcService::DeleteRobot(grpc::CallbackServerContext* context,
                                                   const pb::DeleteRobotRequest* request,
                                                   pb::DeleteRobotResponse* response) {
  auto* call = new UnaryCall(state_, rpc::method_of<pb::DeleteRobotRequest>(), context);
  call->run(*request, [=](Handlers& h, const std::atomic<bool>&, Admission::Ticket&) {
    h.delete_robot(*request, *response);
  });
  return call;
}

grpc::ServerWriteReactor<pb::BuildMapResponse>* GrpcService::BuildMap(
    grpc::CallbackServerContext* context, const pb::BuildMapRequest* request) {
  auto* call = new BuildMapCall(state_, context, request);
  call->start();
  return call;
}

grpc::ServerWriteReactor<pb::ExportSamplesResponse>* GrpcService::ExportSamples(
    grpc::CallbackServerContext* context, const pb::ExportSamplesRequest* request) {
  auto* call = new ExportSamplesCall(state_, context, request);
  call->start();
  return call;
}

grpc::ServerUnaryReactor* GrpcService::GetMap(grpc::CallbackServerContext* context,
                                              const pb::GetMapRequest* request,
                                              pb::GetMapResponse* response) {
  auto* call = new UnaryCall(state_, rpc::method_of<pb::GetMapRequest>(), context);
  call->run(*request, [=](Handlers& h, const std::atomic<bool>& cancel, Admission::Ticket& t) {
    h.get_map(*request, *response, cancel, t);
  });
  return call;
}

grpc::ServerUnaryReactor* GrpcService::ListMaps(grpc::CallbackServerContext* context,
                                                const pb::ListMapsRequest* request,
                                                pb::ListMapsResponse* response) {
  auto* call = new UnaryCall(state_, rpc::method_of<pb::ListMapsRequest>(), context);
  call->run(*request, [=](Handlers& h, const std::atomic<bool>&, Admission::Ticket&) {
    h.list_maps(*request, *response);
  });
  return call;
}

grpc::ServerUnaryReactor* GrpcService::ListBodyRegions(grpc::CallbackServerContext* context,
                                                       const pb::ListBodyRegionsRequest* request,
                                                       pb::ListBodyRegionsResponse* response) {
  auto* call = new UnaryCall(state_, rpc::method_of<pb::ListBodyRegionsRequest>(), context);
  call->run(*request, [=](Handlers& h, const std::atomic<bool>&, Admission::Ticket&) {
    h.list_body_regions(*request, *response);
  });
  return call;
}

grpc::ServerUnaryReactor* GrpcService::UpdatePayload(grpc::CallbackServerContext* context,
                                                     const pb::UpdatePayloadRequest* request,
                                                     pb::UpdatePayloadResponse* response) {
  auto* call = new UnaryCall(state_, rpc::method_of<pb::UpdatePayloadRequest>(), context);
  call->run(*request, [=](Handlers& h, const std::atomic<bool>& cancel, Admission::Ticket& t) {
    h.update_payload(*request, *response, cancel, t);
  });
  return call;
}

grpc::ServerUnaryReactor* GrpcService::QueryPoint(grpc::CallbackServerContext* context,
                                                  const pb::QueryPointRequest* request,
                                                  pb::QueryPointResponse* response) {
  auto* call = new UnaryCall(state_, rpc::method_of<pb::QueryPointRequest>(), context);
  call->run(*request, [=](Handlers& h, const std::atomic<bool>& cancel, Admission::Ticket& t) {
    h.query_point(*request, *response, cancel, t);
  });
  return call;
}

grpc::ServerUnaryReactor* GrpcService::CheckTrajectory(grpc::CallbackServerContext* context,
                                                       const pb::CheckTrajectoryRequest* request,
                                                       pb::CheckTrajectoryResponse* response) {
  auto* call = new UnaryCall(state_, rpc::method_of<pb::CheckTrajectoryRequest>(), context);
  call->run(*request, [=](Handlers& h, const std::atomic<bool>& cancel, Admission::Ticket& t) {
    h.check_trajectory(*request, *response, cancel, t);
  });
  return call;
}

grpc::ServerBidiReactor<pb::SpeedLimitRequest, pb::SpeedLimitResponse>*
GrpcService::StreamSpeedLimit(grpc::CallbackServerContext* context) {
  auto* call = new SpeedLimitCall(state_, context);
  call->start();
  return call;
}

}  // namespace safetymap::server
