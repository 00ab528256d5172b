#include "load/speed_limit_stream.hpp"

#include <sys/prctl.h>

#include <cmath>
#include <numbers>

#include "core/common/number_text.hpp"

namespace safetymap::load {
namespace {

constexpr double kSaturationStepS = 1e-3;  // saturation: states 1 ms apart on the trajectory

std::int64_t steady_ns(Clock::time_point t) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count();
}

}  // namespace

JointTrajectory::JointTrajectory(const google::protobuf::RepeatedPtrField<pb::Joint>& joints) {
  const double omega = 2 * std::numbers::pi / kPeriodS;
  const auto n = static_cast<double>(joints.size());
  for (const pb::Joint& j : joints) {
    const bool bounded = std::isfinite(j.lower_limit_rad()) && std::isfinite(j.upper_limit_rad());
    const double half =
        bounded ? 0.5 * (j.upper_limit_rad() - j.lower_limit_rad()) : std::numbers::pi;
    double amplitude = 0.4 * half;
    if (j.velocity_limit_radps() > 0)
      amplitude = std::min(amplitude, 0.5 * j.velocity_limit_radps() / omega);
    centre_.push_back(bounded ? 0.5 * (j.upper_limit_rad() + j.lower_limit_rad()) : 0.0);
    amplitude_.push_back(amplitude);
    phase_.push_back(2 * std::numbers::pi * static_cast<double>(phase_.size()) / n);
  }
}

void JointTrajectory::state_at(double t_s, pb::SpeedLimitRequest& out) const {
  const double omega = 2 * std::numbers::pi / kPeriodS;
  const int n = static_cast<int>(centre_.size());
  auto* q = out.mutable_joint_positions_rad();
  auto* qd = out.mutable_joint_velocities_radps();
  q->Resize(n, 0.0);
  qd->Resize(n, 0.0);
  for (int i = 0; i < n; ++i) {
    const auto k = static_cast<std::size_t>(i);
    const double angle = omega * t_s + phase_[k];
    q->Set(i, centre_[k] + amplitude_[k] * std::sin(angle));
    qd->Set(i, amplitude_[k] * omega * std::cos(angle));
  }
}

SpeedLimitStream::SpeedLimitStream(pb::SafetyMap::Stub& stub, const pb::SpeedLimitSetup& setup,
                                   const JointTrajectory& trajectory, std::optional<double> rate_hz,
                                   double t_offset_s, const std::string& request_id,
                                   StreamHooks hooks)
    : stub_(stub),
      trajectory_(trajectory),
      rate_hz_(rate_hz),
      t_offset_s_(t_offset_s),
      hooks_(std::move(hooks)) {
  context_.AddMetadata("x-request-id", request_id);
  *request_.mutable_setup() = setup;
}

SpeedLimitStream::~SpeedLimitStream() {
  if (pacer_.joinable()) pacer_.join();
}

void SpeedLimitStream::start() {
  stub_.async()->StreamSpeedLimit(&context_, this);
  AddHold();  // released by stop_issuing(): writes are started outside reactions
  StartRead(&reply_);
  if (!rate_hz_) {
    const Clock::time_point now = Clock::now();
    if (hooks_.admit(now)) {
      send(0, now);
    } else {
      stop_issuing();
    }
  }
  StartCall();
  if (rate_hz_) pacer_ = std::thread([this] { pace(); });
}

void SpeedLimitStream::send(std::uint64_t index, Clock::time_point intended) {
  if (index == 1) request_.clear_setup();
  const double step_s = rate_hz_ ? 1.0 / *rate_hz_ : kSaturationStepS;
  trajectory_.state_at(t_offset_s_ + static_cast<double>(index) * step_s, request_);
  request_.set_sequence(index);
  index_ = index;
  intended_ = intended;
  pending_ = 2;
  waiting_since_ns_ = steady_ns(intended);
  sent_ = Clock::now();
  StartWrite(&request_);
}

void SpeedLimitStream::end_of_call() {
  {
    std::lock_guard lock(pace_mutex_);
    ended_ = true;
  }
  pace_cv_.notify_all();
  if (!rate_hz_) stop_issuing();  // at a fixed rate, the pacer does once it wakes
}

void SpeedLimitStream::OnWriteDone(bool ok) {
  if (!ok) {
    end_of_call();
    return;
  }
  if (pending_.fetch_sub(1) == 1) message_complete();
}

void SpeedLimitStream::OnReadDone(bool ok) {
  if (!ok) {  // the stream is over: its status follows in OnDone
    end_of_call();
    return;
  }
  const Clock::time_point now = Clock::now();
  if (reply_.sequence() != index_) {
    fail(grpc::StatusCode::DATA_LOSS, "the reply to message " + std::to_string(index_) +
                                          " has sequence " + std::to_string(reply_.sequence()));
    end_of_call();
    return;
  }
  waiting_since_ns_ = 0;
  hooks_.record(intended_, now, grpc::StatusCode::OK, "");
  if (rate_hz_) hooks_.timing(intended_, sent_, now);
  StartRead(&reply_);
  if (pending_.fetch_sub(1) == 1) message_complete();
}

void SpeedLimitStream::message_complete() {
  if (rate_hz_) {
    {
      std::lock_guard lock(pace_mutex_);
      ++completed_;
    }
    pace_cv_.notify_all();
    return;
  }
  const Clock::time_point now = Clock::now();
  if (!ended_ && hooks_.admit(now)) {
    send(index_ + 1, now);
  } else {
    stop_issuing();
  }
}

void SpeedLimitStream::pace() {
  // The kernel's default timer slack (50 us) would make every wake-up that much late.
  prctl(PR_SET_TIMERSLACK, 1UL);
  const Clock::time_point start = Clock::now();
  std::uint64_t sent = 0;
  for (;; ++sent) {
    const Clock::time_point intended =
        start + std::chrono::duration_cast<Clock::duration>(
                    std::chrono::duration<double>(static_cast<double>(sent) / *rate_hz_));
    if (!hooks_.admit(intended)) break;
    std::this_thread::sleep_until(intended);
    std::unique_lock lock(pace_mutex_);
    pace_cv_.wait(lock, [&] { return completed_ == sent || ended_; });
    if (ended_) break;
    lock.unlock();
    send(sent, intended);
  }
  {
    std::unique_lock lock(pace_mutex_);
    pace_cv_.wait(lock, [&] { return completed_ == sent || ended_; });
  }
  stop_issuing();
}

void SpeedLimitStream::stop_issuing() {
  if (released_.exchange(true)) return;
  if (!ended_) StartWritesDone();
  RemoveHold();
}

void SpeedLimitStream::fail(grpc::StatusCode code, const std::string& message) {
  {
    std::lock_guard lock(failure_mutex_);
    if (failure_) return;
    failure_.emplace(code, message);
  }
  context_.TryCancel();
}

void SpeedLimitStream::cancel_if_waiting_longer(Clock::duration deadline, Clock::time_point now) {
  const std::int64_t since = waiting_since_ns_.load();
  if (since == 0 || steady_ns(now) - since <= std::chrono::nanoseconds(deadline).count()) return;
  fail(grpc::StatusCode::DEADLINE_EXCEEDED,
       "no reply within " + fixed_text(std::chrono::duration<double>(deadline).count(), 3) +
           " s (--deadline)");
}

void SpeedLimitStream::OnDone(const grpc::Status& status) {
  grpc::StatusCode code = status.error_code();
  std::string message = status.error_message();
  {
    std::lock_guard lock(failure_mutex_);
    if (failure_) std::tie(code, message) = *failure_;
  }
  if (code != grpc::StatusCode::OK) {
    const std::int64_t since = waiting_since_ns_.load();
    std::optional<Clock::time_point> intended;
    if (since != 0) intended = Clock::time_point(std::chrono::nanoseconds(since));
    hooks_.record(intended, Clock::now(), code, message);
  }
  {
    std::lock_guard lock(pace_mutex_);
    ended_ = true;
  }
  pace_cv_.notify_all();
  done_ = true;
}

}  // namespace safetymap::load
