#pragma once
// Upper bounds of a reply's size, from the request alone, so that a call whose reply would be
// too large is refused before anything is computed, and so that the memory budget can hold the
// reply's worst case from admission until gRPC has sent it. Each bound adds up the wire and
// in-memory sizes of the reply's parts, measured on parts filled with worst-case values (every
// number set, varints at their longest) so that a proto change is followed automatically.
#include <cstddef>
#include <string>
#include <vector>

namespace safetymap::server {

struct ReplySize {
  std::size_t wire = 0;    // serialized bytes
  std::size_t memory = 0;  // the parsed message's heap and object bytes

  ReplySize& operator+=(const ReplySize& other) {
    wire += other.wire;
    memory += other.memory;
    return *this;
  }
  /// What a reply takes from admission until it is sent: the message and its serialized copy.
  std::size_t held_bytes() const { return wire + memory; }
};

/// GetMap: `samples_per_cuboid` of the selected cuboids; `series` when the request asks for the
/// per-sample series; `refined_dof` > 0 when the map is refined (joint positions per extreme).
ReplySize get_map_reply_size(const std::vector<std::size_t>& samples_per_cuboid,
                             std::size_t directions, const std::vector<std::string>& regions,
                             bool series, int refined_dof);

/// GetMap with a view: `cells` of the grid of a map of `cuboids`; `directions` > 1 when it
/// reduces over several of them (the reply's map info is added by the caller).
ReplySize map_view_reply_size(std::size_t cells, std::size_t cuboids, std::size_t directions);

/// UpdatePayload: `names` are the points' labels (the tip's too); `regions` the most any point
/// is compared with; `region_note_bytes` the longest note of a region (0: none has one).
ReplySize update_payload_reply_size(const std::vector<std::size_t>& samples_per_cuboid,
                                    std::size_t directions, const std::vector<std::string>& names,
                                    const std::vector<std::string>& regions, bool series,
                                    std::size_t region_note_bytes = 0);

/// QueryPoint: `points` besides the tip, `dof` joints; `region_text_bytes` adds up, over the
/// requested regions, each name and its longest note (set where a contact is not permitted).
ReplySize query_point_reply_size(std::size_t configurations, std::size_t points,
                                 std::size_t point_name_bytes, std::size_t regions,
                                 std::size_t region_text_bytes, int dof);

/// QueryPoint's link points (joint velocities given): `points` per configuration, each with a
/// link name, a point name and a region name of at most the given lengths, and the limiting one.
ReplySize link_points_reply_size(std::size_t configurations, std::size_t points,
                                 std::size_t link_name_bytes, std::size_t point_name_bytes,
                                 std::size_t region_name_bytes);

/// CheckTrajectory: `listed_samples` in the reply, `waypoints` retimed, `points` per sample (the
/// tip's too); `region_name_bytes` the longest region name; `header_bytes` the points' names and
/// regions, the limiting locations and the warnings, added up.
ReplySize check_trajectory_reply_size(std::size_t listed_samples, std::size_t waypoints,
                                      std::size_t points, std::size_t region_name_bytes,
                                      std::size_t header_bytes, int dof);

/// CheckTrajectory in TIME_OPTIMAL mode: `grid_points` (N + 1), `samples` of the timed
/// trajectory, `stretches` limiting stretches (at most N), `header_bytes` as above, and
/// `bounded_points` checked points per grid point (grid_bounds; 0 without).
ReplySize time_optimal_reply_size(std::size_t grid_points, std::size_t samples,
                                  std::size_t stretches, std::size_t name_bytes,
                                  std::size_t header_bytes, int dof,
                                  std::size_t bounded_points = 0);

}  // namespace safetymap::server
