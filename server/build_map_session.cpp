#include "server/build_map_session.hpp"

#include "rpc/convert.hpp"

namespace safetymap::server {

BuildMapSession::BuildMapSession(ServerState& state, const pb::BuildMapRequest& request,
                                 std::atomic<bool>& cancel)
    : state_(state),
      cancel_(cancel),
      start_(std::chrono::steady_clock::now()),
      tracked_((state.add_build(&cancel), state.metrics.builds().start(request.robot()))) {}

BuildMapSession::~BuildMapSession() {
  state_.metrics.builds().finish(tracked_);
  state_.remove_build(&cancel_);
}

std::optional<pb::BuildProgress> BuildMapSession::progress(BuildPhase phase, double fraction) {
  std::lock_guard lock(mutex_);
  if (phase != last_phase_) last_fraction_ = -1.0;  // each phase runs from 0 to 1
  if (fraction < 1.0 && fraction - last_fraction_ < 0.01) return std::nullopt;  // 1 % steps
  last_phase_ = phase;
  last_fraction_ = fraction;
  state_.metrics.builds().progress(tracked_, fraction);  // of the current phase
  pb::BuildProgress out;
  out.set_fraction(fraction);
  out.set_elapsed_s(
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count());
  out.set_phase(rpc::to_proto(phase));
  return out;
}

}  // namespace safetymap::server
