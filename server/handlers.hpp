#pragma once
// The RPC handlers without gRPC: each converts its request to core types, calls the engine and
// converts the answer back. They throw (InvalidInput, NotFound, LimitExceeded, ...); the gRPC
// layer (server/grpc_service.cpp) maps exceptions to status codes in one place.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>

#include "engine/service.hpp"
#include "engine/trajectory.hpp"
#include "safetymap/v1/safetymap.pb.h"
#include "server/admission.hpp"
#include "server/field_check.hpp"
#include "server/reply_size.hpp"

namespace safetymap::server {

namespace pb = ::safetymap::v1;

/// Per-request limits enforced here (map and URDF limits live in engine::ServiceLimits).
/// Over a limit: LimitExceeded (RESOURCE_EXHAUSTED) naming the limit and its flag.
struct RequestLimits {
  std::size_t max_batch = 1000;              // configurations per QueryPoint (--max-batch)
  std::size_t max_points = 64;               // points of interest per request (--max-points)
  std::size_t max_regions = 64;              // body regions per request (--max-regions)
  std::size_t max_name_bytes = 256;          // every string field but the URDF (--max-name-bytes)
  std::size_t max_message_bytes = 64 << 20;  // a reply (--max-message-bytes)
  int build_threads = 0;       // threads per map build; 0: every core (--build-threads)
  int payload_threads = 0;     // threads per UpdatePayload; 0: every core
  int trajectory_threads = 0;  // threads per TIME_OPTIMAL CheckTrajectory; 0: every core
  std::int64_t max_series_limit = 2'000'000;  // largest series_limit a request may ask for

  // TIME_OPTIMAL CheckTrajectory (--max-trajectory-grid, --max-trajectory-output-samples).
  int max_trajectory_grid = 20'000;
  std::size_t max_trajectory_output_samples = 100'000;
};

class Handlers {
 public:
  Handlers(engine::Service& service, RequestLimits limits);

  // Calls that may need much memory reserve it on their ticket before computing (LimitExceeded
  // when it does not fit; server/admission.hpp).
  void register_robot(const pb::RegisterRobotRequest& request, pb::RegisterRobotResponse& response,
                      Admission::Ticket& ticket);
  void list_robots(const pb::ListRobotsRequest& request, pb::ListRobotsResponse& response);
  void get_robot(const pb::GetRobotRequest& request, pb::GetRobotResponse& response);
  void delete_robot(const pb::DeleteRobotRequest& request, pb::DeleteRobotResponse& response);

  /// Builds or fetches a map; `progress(phase, fraction)` is called from this thread. Throws
  /// Cancelled (nothing stored) once `cancel` is set.
  void build_map(const pb::BuildMapRequest& request,
                 const std::function<void(BuildPhase, double)>& progress,
                 const std::atomic<bool>& cancel, pb::BuildResult& result,
                 Admission::Ticket& ticket);
  void get_map(const pb::GetMapRequest& request, pb::GetMapResponse& response,
               const std::atomic<bool>& cancel, Admission::Ticket& ticket);
  void list_maps(const pb::ListMapsRequest& request, pb::ListMapsResponse& response);
  void list_body_regions(const pb::ListBodyRegionsRequest& request,
                         pb::ListBodyRegionsResponse& response);
  void update_payload(const pb::UpdatePayloadRequest& request, pb::UpdatePayloadResponse& response,
                      const std::atomic<bool>& cancel, Admission::Ticket& ticket);
  void check_trajectory(const pb::CheckTrajectoryRequest& request,
                        pb::CheckTrajectoryResponse& response, const std::atomic<bool>& cancel,
                        Admission::Ticket& ticket);
  /// A trajectory's or speed-limit stream's points and regions checked against the limits, the
  /// regions and contact set on `request` (converted by rpc::from_proto), its payload's warnings
  /// added to `warnings`.
  engine::TrajectoryRequest trajectory_setup(
      const google::protobuf::RepeatedPtrField<pb::TrajectoryPoint>& points,
      const google::protobuf::RepeatedPtrField<std::string>& regions, pb::ContactType contact,
      engine::TrajectoryRequest request, google::protobuf::RepeatedPtrField<std::string>* warnings);
  /// A robot's model by name or id (required); throws NotFound.
  engine::Service::ModelRef robot_model(const std::string& name_or_id);
  /// The field checks of every request, on a speed-limit message with a setup.
  void check_speed_limit_request(const pb::SpeedLimitRequest& request) const {
    check_request(request);
  }
  void query_point(const pb::QueryPointRequest& request, pb::QueryPointResponse& response,
                   const std::atomic<bool>& cancel, Admission::Ticket& ticket);
  /// Whether the robot is cached, so that its QueryPoint needs no database.
  bool robot_cached(const std::string& name_or_id) const {
    return service_.robot_cached(name_or_id);
  }

  /// ExportSamples: the selected map, its header and the block size; the stream's blocks are cut
  /// from `export.handle.map` with rpc::to_proto(map, first, count, block). Reserves two blocks
  /// (the one being written and the next) on the ticket.
  struct SampleExport {
    engine::MapHandle handle;
    int samples_per_block = 0;
  };
  SampleExport open_sample_export(const pb::ExportSamplesRequest& request, pb::SampleHeader& header,
                                  Admission::Ticket& ticket);
  static constexpr int kDefaultSamplesPerBlock = 4096;
  static constexpr int kMaxSamplesPerBlock = 65536;

  const RequestLimits& limits() const { return limits_; }

 private:
  // With a view: what the view reads (Service::get_map_figures).
  engine::MapHandle select_map(const pb::MapSelector& selector,
                               const engine::MapViewRequest* view = nullptr);
  void get_map_view(const pb::GetMapRequest& request, engine::MapHandle handle,
                    pb::GetMapResponse& response, const std::atomic<bool>& cancel,
                    Admission::Ticket& ticket);
  void check_map_limits(const MapParams& params) const;
  void check_count(std::size_t count, std::size_t limit, const char* what, const char* flag) const;
  void check_series(std::int64_t series_limit, std::int64_t samples) const;
  void check_request(const google::protobuf::Message& request) const;
  void check_reply(const google::protobuf::Message& reply) const;
  [[noreturn]] void reply_too_large(std::size_t bytes, const std::string& what) const;

  engine::Service& service_;
  RequestLimits limits_;
  FieldCheck field_check_;  // finite numbers and short strings in every request
};

}  // namespace safetymap::server
