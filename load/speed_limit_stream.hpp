#pragma once
// The speed-limit workload: one StreamSpeedLimit stream, sending a cell controller's states
// (q, qd) along a smooth joint trajectory, one message at a time: at a fixed rate (a pacing
// thread sends message k at start + k / rate once the reply to message k-1 has come) or each as
// soon as the reply to the one before it has come (saturation). Every reply's round trip is
// handed to the runner; so is the stream's status when it ends with an error.
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "safetymap/v1/safetymap.grpc.pb.h"

namespace safetymap::load {

namespace pb = ::safetymap::v1;
using Clock = std::chrono::steady_clock;

/// A smooth periodic joint trajectory within the joint limits: joint i follows
/// c_i + a_i sin(w t + 2 pi i / n) with a period of 4 s, c_i the middle of its range (0 for a
/// continuous joint) and a_i at most 40 % of half its range (pi for a continuous joint) and
/// small enough that |qd_i| stays at or below half its velocity limit.
class JointTrajectory {
 public:
  static constexpr double kPeriodS = 4.0;

  explicit JointTrajectory(const google::protobuf::RepeatedPtrField<pb::Joint>& joints);
  /// Sets q(t) and qd(t) in `out`, reusing its storage.
  void state_at(double t_s, pb::SpeedLimitRequest& out) const;

 private:
  std::vector<double> centre_, amplitude_, phase_;
};

/// What a stream reports to the runner.
struct StreamHooks {
  /// Whether a message intended at `intended` is sent (false: the run is over for this stream).
  std::function<bool(Clock::time_point intended)> admit;
  /// A message's end: its reply (OK) or the stream's error status. `intended` is empty for an
  /// error while no message was outstanding.
  std::function<void(std::optional<Clock::time_point> intended, Clock::time_point now,
                     grpc::StatusCode code, const std::string& message)>
      record;
  /// Fixed rate, at each reply: the message was sent at `sent`, later than `intended` by the
  /// pacing thread's wake-up and its wait for the reply before it; its reply came at `replied`.
  std::function<void(Clock::time_point intended, Clock::time_point sent, Clock::time_point replied)>
      timing;
};

class SpeedLimitStream final
    : public grpc::ClientBidiReactor<pb::SpeedLimitRequest, pb::SpeedLimitResponse> {
 public:
  /// rate_hz empty: saturation. t_offset_s: where on the trajectory this stream starts.
  SpeedLimitStream(pb::SafetyMap::Stub& stub, const pb::SpeedLimitSetup& setup,
                   const JointTrajectory& trajectory, std::optional<double> rate_hz,
                   double t_offset_s, const std::string& request_id, StreamHooks hooks);
  ~SpeedLimitStream() override;

  /// Opens the stream and sends the first message (with the setup).
  void start();
  bool done() const { return done_; }
  /// Cancels the stream when a reply has been outstanding longer than `deadline` (the stream
  /// then ends DEADLINE_EXCEEDED).
  void cancel_if_waiting_longer(Clock::duration deadline, Clock::time_point now);

  void OnWriteDone(bool ok) override;
  void OnReadDone(bool ok) override;
  void OnDone(const grpc::Status& status) override;

 private:
  void send(std::uint64_t index, Clock::time_point intended);
  // Both ends of a message (its write and its reply) are in: the next one may be sent.
  void message_complete();
  void pace();
  // A write or read failed (or a reply was wrong): no more messages; the status follows.
  void end_of_call();
  void stop_issuing();
  // A failure of our own (deadline, wrong reply): the stream is cancelled and ends with it.
  void fail(grpc::StatusCode code, const std::string& message);

  pb::SafetyMap::Stub& stub_;
  const JointTrajectory& trajectory_;
  const std::optional<double> rate_hz_;
  const double t_offset_s_;
  const StreamHooks hooks_;
  grpc::ClientContext context_;
  pb::SpeedLimitRequest request_;
  pb::SpeedLimitResponse reply_;

  std::uint64_t index_ = 0;                        // of the message outstanding (or last sent)
  Clock::time_point intended_;                     // its intended send time
  Clock::time_point sent_;                         // when it was handed to gRPC
  std::atomic<int> pending_{0};                    // its write and its reply, until both are in
  std::atomic<std::int64_t> waiting_since_ns_{0};  // its intended time; 0: no reply awaited
  std::atomic<bool> ended_{false};                 // a write or read failed: the call is over
  std::atomic<bool> released_{false};              // no more operations will be started
  std::atomic<bool> done_{false};

  std::mutex failure_mutex_;
  std::optional<std::pair<grpc::StatusCode, std::string>> failure_;

  // Fixed rate: the pacing thread waits for each message's completion.
  std::mutex pace_mutex_;
  std::condition_variable pace_cv_;
  std::uint64_t completed_ = 0;  // messages whose write and reply are both in
  std::thread pacer_;
};

}  // namespace safetymap::load
