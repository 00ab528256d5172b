#pragma once
// check-trajectory, local and remote alike: the request from a CSV trajectory and the shared
// flags, and the reply printed (table, --json or --csv), the retimed trajectory (--out) and the
// speed plot (--plot). Both print from the CheckTrajectoryResponse message, the local command
// converting its engine result with the server's conversion, so the two print the same.
#include <iosfwd>
#include <vector>

#include "cli/flags/cli_args.hpp"
#include "engine/time_optimal.hpp"
#include "engine/trajectory.hpp"
#include "safetymap/v1/safetymap.pb.h"

namespace safetymap::client {

namespace pb = ::safetymap::v1;

/// --trajectory, --resolution, --every-sample, --region, --contact and the payload flags.
const std::vector<FlagSpec>& trajectory_flags();

/// The request of the flags: --trajectory FILE.csv with the header t,q1,...,qn (and optionally
/// qd1,...,qdn: joint velocities at every waypoint). `dof` > 0 checks the number of q columns.
/// Throws UsageError naming the flag, or the file, line and column.
engine::TrajectoryRequest trajectory_request_from(const Args& args, int dof);

/// Waypoints only, or every sample with --every-sample (or --plot, which draws every sample).
pb::TrajectoryDetail trajectory_detail_from(const Args& args);

/// --time-optimal and its flags (--grid, --period, --acceleration-limit JOINT=VALUE,
/// --acceleration-limits a1,...,an) into the request. Throws UsageError naming the flag, or for
/// one of them without --time-optimal.
void set_timing_from(const Args& args, pb::CheckTrajectoryRequest* request);

/// `local check-trajectory --time-optimal`: the server's conversion of `timing` (as
/// set_timing_from fills it) with `trajectory`, the engine's timing and the server's conversion
/// of its result, appended to `reply`.
void time_optimal_reply(const Model& model, Workspace& ws, const pb::CheckTrajectoryRequest& timing,
                        const engine::TrajectoryRequest& trajectory,
                        pb::CheckTrajectoryResponse* reply);

/// Prints `reply` as the flags ask, and writes --out (the retimed trajectory, CSV) and --plot.
void print_trajectory(const Args& args, const std::string& robot_name,
                      const pb::CheckTrajectoryResponse& reply, std::ostream& out,
                      std::ostream& err);

}  // namespace safetymap::client
