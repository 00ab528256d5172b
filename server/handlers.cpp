#include "server/handlers.hpp"

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <optional>
#include <thread>
#include <utility>

#include "core/common/error.hpp"
#include "core/dynamics/dynamics.hpp"
#include "export/csv_json.hpp"
#include "rpc/convert.hpp"
#include "rpc/convert_trajectory.hpp"
#include "rpc/convert_view.hpp"
#include "server/field_check.hpp"
#include "server/reply_size.hpp"
#include "server/status.hpp"

namespace safetymap::server {
namespace {

using rpc::from_proto;
using rpc::to_proto;

void check_cancel(const std::atomic<bool>& cancel) {
  if (cancel.load()) throw Cancelled();
}

std::vector<int> indices(const google::protobuf::RepeatedField<std::int32_t>& field) {
  return {field.begin(), field.end()};
}

// Validates requested cuboid ids or direction indices against a map (empty: all of them).
// A repeated id would repeat its part of the reply: refused, naming both places.
std::vector<int> select_indices(const google::protobuf::RepeatedField<std::int32_t>& field,
                                int available, const char* what) {
  std::vector<int> out = indices(field);
  if (out.empty()) {
    for (int i = 0; i < available; ++i) out.push_back(i);
    return out;
  }
  std::vector<int> first_at(static_cast<std::size_t>(available), -1);
  for (std::size_t i = 0; i < out.size(); ++i) {
    if (out[i] < 0 || out[i] >= available) {
      throw InvalidInput(std::string(what) + "[" + std::to_string(i) +
                         "] = " + std::to_string(out[i]) + " does not exist; the map has " +
                         std::to_string(available) + " " + what);
    }
    int& first = first_at[static_cast<std::size_t>(out[i])];
    if (first >= 0) {
      throw InvalidInput(std::string(what) + "[" + std::to_string(i) +
                         "] = " + std::to_string(out[i]) + " repeats " + what + "[" +
                         std::to_string(first) + "]; give each once");
    }
    first = static_cast<int>(i);
  }
  return out;
}

// What a reply-size bound needs of the points' region comparisons (a point's contact may add
// its region, and a note where the contact lies on another region).
struct ComparedRegionsBound {
  std::vector<std::string> regions;    // the longest compared_regions list of any point
  std::size_t text_bytes = 0;          // the most, over one point's regions, of names and notes
  std::size_t contact_note_bytes = 0;  // the longest note of a contact that lies elsewhere
};

ComparedRegionsBound compared_regions_bound(
    const IsoOptions& iso, const std::vector<std::optional<PressureContact>>& contacts) {
  ComparedRegionsBound out;
  out.regions = iso.regions;
  for (const std::optional<PressureContact>& contact : contacts) {
    std::vector<std::string> compared = compared_regions(iso.regions, contact);
    std::size_t text = 0;
    for (const std::string& r : compared) {
      const std::size_t note = point_safe_velocity(1.0, r, iso.contact, contact).note.size();
      text += r.size() + note;
      if (contact) out.contact_note_bytes = std::max(out.contact_note_bytes, note);
    }
    out.text_bytes = std::max(out.text_bytes, text);
    if (compared.size() > out.regions.size()) out.regions = std::move(compared);
  }
  return out;
}

IsoOptions iso_options(const google::protobuf::RepeatedPtrField<std::string>& regions,
                       pb::ContactType contact) {
  IsoOptions iso{{regions.begin(), regions.end()}, from_proto(contact)};
  engine::check_regions(iso);  // each a body region, each once
  return iso;
}

// Samples of each selected cuboid, for the reply's size.
std::vector<std::size_t> samples_per_cuboid(const SafetyMap& map, const std::vector<int>& cuboids) {
  std::vector<std::size_t> out;
  out.reserve(cuboids.size());
  for (int c : cuboids) out.push_back(map.cuboids[static_cast<std::size_t>(c)].samples.size());
  return out;
}

const std::string& required_robot(const std::string& name_or_id) {
  if (name_or_id.empty()) throw InvalidInput("robot: required (a robot name or decimal id)");
  return name_or_id;
}

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// A direction or axis of a request, by its proto field name.
void check_direction(const pb::Vec3& v, const char* field) {
  unit_direction(from_proto(v), field);
}

}  // namespace

Handlers::Handlers(engine::Service& service, RequestLimits limits)
    : service_(service),
      limits_(limits),
      field_check_(limits.max_name_bytes, {pb::QueryPointRequest::descriptor()->file()}) {}

void Handlers::check_count(std::size_t count, std::size_t limit, const char* what,
                           const char* flag) const {
  if (count > limit) {
    throw LimitExceeded(std::string(what) + ": " + std::to_string(count) +
                        " given, more than the limit " + std::to_string(limit) + " (" + flag + ")");
  }
}

// series_limit bounds the samples of the selected cells (0: no series).
void Handlers::check_series(std::int64_t series_limit, std::int64_t samples) const {
  if (series_limit < 0) {
    throw InvalidInput("series_limit = " + std::to_string(series_limit) + " must be >= 0");
  }
  if (series_limit > limits_.max_series_limit) {
    throw LimitExceeded("series_limit = " + std::to_string(series_limit) +
                        " is more than the server's limit " +
                        std::to_string(limits_.max_series_limit));
  }
  if (series_limit > 0 && samples > series_limit) {
    throw LimitExceeded("series: the selected cells hold " + std::to_string(samples) +
                        " samples, more than series_limit = " + std::to_string(series_limit) +
                        "; choose fewer cuboids or directions");
  }
}

void Handlers::check_request(const google::protobuf::Message& request) const {
  field_check_.check(request);
}

void Handlers::reply_too_large(std::size_t bytes, const std::string& what) const {
  throw LimitExceeded("reply: " + what + " take up to " + std::to_string(bytes) +
                      " bytes, more than the limit " + std::to_string(limits_.max_message_bytes) +
                      " (--max-message-bytes); ask for fewer cuboids, directions, points, regions "
                      "or configurations");
}

void Handlers::check_reply(const google::protobuf::Message& reply) const {
  const std::size_t bytes = reply.ByteSizeLong();
  if (bytes > limits_.max_message_bytes) {
    throw LimitExceeded(
        "reply: " + std::to_string(bytes) + " bytes, more than the limit " +
        std::to_string(limits_.max_message_bytes) +
        " (--max-message-bytes); ask for fewer cuboids, directions, points or configurations");
  }
}

void Handlers::check_map_limits(const MapParams& params) const {
  const MapLimits& map = service_.limits().map;
  if (params.samples > map.max_samples) {
    throw LimitExceeded("samples = " + std::to_string(params.samples) +
                        " is more than the limit max_samples = " + std::to_string(map.max_samples) +
                        " (--max-samples)");
  }
  check_count(params.directions.size(), static_cast<std::size_t>(map.max_directions), "directions",
              "--max-directions");
}

void Handlers::register_robot(const pb::RegisterRobotRequest& request,
                              pb::RegisterRobotResponse& response, Admission::Ticket& ticket) {
  check_count(request.urdf().size(), service_.limits().max_urdf_bytes, "urdf bytes",
              "--max-urdf-bytes");
  check_request(request);
  // The parsed XML and the model take a few tens of times the text.
  constexpr std::size_t kParsedUrdfFactor = 32;
  ticket.reserve(request.urdf().size() * kParsedUrdfFactor, "RegisterRobot (parsing the URDF)");
  const engine::RobotSpec spec = from_proto(request);
  engine::Robot robot;
  try {
    robot = service_.register_robot(spec);
  } catch (const UrdfLimitExceeded& e) {
    std::string flag = "--" + e.limit();
    std::replace(flag.begin(), flag.end(), '_', '-');
    throw LimitExceeded(std::string(e.what()) + " (" + flag + ")");
  }
  const int maps = static_cast<int>(service_.list_maps(robot.record.id).size());
  to_proto(robot, maps, response.mutable_robot());
}

void Handlers::list_robots(const pb::ListRobotsRequest&, pb::ListRobotsResponse& response) {
  for (const storage::RobotRecord& record : service_.list_robots()) {
    std::optional<engine::Robot> robot;
    try {
      robot = service_.robot(record.id);
    } catch (const engine::NotFound&) {
      continue;  // deleted since the listing: not part of the answer
    }
    const int maps = static_cast<int>(service_.list_maps(record.id).size());
    to_proto(*robot, maps, response.add_robots());
  }
}

void Handlers::get_robot(const pb::GetRobotRequest& request, pb::GetRobotResponse& response) {
  check_request(request);
  const engine::Robot robot = service_.robot(required_robot(request.robot()));
  const auto maps = service_.list_maps(robot.record.id);
  to_proto(robot, static_cast<int>(maps.size()), response.mutable_robot());
  for (const storage::MapRecord& m : maps) to_proto(m, nullptr, response.add_maps());
  if (request.include_urdf()) response.set_urdf(robot.record.urdf);
  check_reply(response);
}

void Handlers::delete_robot(const pb::DeleteRobotRequest& request,
                            pb::DeleteRobotResponse& response) {
  check_request(request);
  const engine::Robot robot = service_.robot(required_robot(request.robot()));
  response.set_robot_id(robot.record.id);
  response.set_maps_deleted(static_cast<int>(service_.list_maps(robot.record.id).size()));
  service_.delete_robot(robot.record.id);
}

void Handlers::build_map(const pb::BuildMapRequest& request,
                         const std::function<void(BuildPhase, double)>& progress,
                         const std::atomic<bool>& cancel, pb::BuildResult& result,
                         Admission::Ticket& ticket) {
  const auto start = std::chrono::steady_clock::now();
  check_request(request);
  if (request.threads() < 0)
    throw InvalidInput("threads = " + std::to_string(request.threads()) + " must be >= 0");
  const engine::Robot robot = service_.robot(required_robot(request.robot()));
  const MapParams params = from_proto(request.params());
  const BuildRefinement refine = rpc::refinement_from_proto(request.params());
  check_map_limits(params);
  // The map being built and its stored encoding (about as large again).
  const std::size_t per_sample = engine::map_memory_bytes_per_sample(
      robot.model->dof(), static_cast<int>(params.directions.size()));
  ticket.reserve(
      2 * per_sample * static_cast<std::size_t>(std::max<std::int64_t>(params.samples, 0)),
      [&] { return "BuildMap (" + std::to_string(params.samples) + " samples)"; });
  BuildControl control;
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  control.threads =
      request.threads() > 0 ? std::min(request.threads(), cores) : limits_.build_threads;
  control.progress = progress;
  control.cancel = &cancel;
  check_cancel(cancel);
  const engine::MapHandle handle = service_.build_map(robot.record.id, params, control, refine);
  result.set_from_cache(handle.existed);
  to_proto(handle.record, handle.map.get(), result.mutable_map());
  result.set_build_time_s(seconds_since(start));
}

engine::MapHandle Handlers::select_map(const pb::MapSelector& selector,
                                       const engine::MapViewRequest* view) {
  switch (selector.selector_case()) {
    case pb::MapSelector::kMapId:
      return view ? service_.get_map_figures(selector.map_id(), *view)
                  : service_.get_map(selector.map_id());
    case pb::MapSelector::kLookup: {
      const engine::Robot robot = service_.robot(required_robot(selector.lookup().robot()));
      const MapParams params = from_proto(selector.lookup().params());
      const BuildRefinement refine = rpc::refinement_from_proto(selector.lookup().params());
      check_map_limits(params);
      return view ? service_.require_map_figures(robot.record.id, params, refine, *view)
                  : service_.require_map(robot.record.id, params, refine);
    }
    case pb::MapSelector::SELECTOR_NOT_SET:
      break;
  }
  throw InvalidInput("map: give a map_id or a lookup (robot and parameters)");
}

Handlers::SampleExport Handlers::open_sample_export(const pb::ExportSamplesRequest& request,
                                                    pb::SampleHeader& header,
                                                    Admission::Ticket& ticket) {
  check_request(request);
  const int per_block = request.samples_per_block();
  if (per_block < 0 || per_block > kMaxSamplesPerBlock) {
    throw InvalidInput("samples_per_block = " + std::to_string(per_block) +
                       " must be 0 (the default, " + std::to_string(kDefaultSamplesPerBlock) +
                       ") to " + std::to_string(kMaxSamplesPerBlock));
  }
  SampleExport out{select_map(request.map()), per_block ? per_block : kDefaultSamplesPerBlock};
  const SafetyMap& map = *out.handle.map;
  const engine::Robot robot = service_.robot(out.handle.record.robot_id);
  to_proto(out.handle.record, &map, header.mutable_map());
  for (std::string& column : exporting::sample_table(map, robot.model.get()).columns) {
    header.add_columns(std::move(column));
  }
  // A block's arrays (and as much again for the message being serialized), twice.
  const std::size_t per_sample =
      sizeof(std::int32_t) +
      sizeof(double) * static_cast<std::size_t>(map.dof + 3 + 3 * map.num_directions());
  // A block must fit in one message: the default shrinks to fit, an explicit size is refused.
  const std::size_t fitting =
      std::max<std::size_t>(limits_.max_message_bytes / (per_sample + 16), 1);
  if (static_cast<std::size_t>(out.samples_per_block) > fitting) {
    if (per_block) {
      throw InvalidInput("samples_per_block = " + std::to_string(per_block) + " makes blocks of " +
                         format_bytes(per_block * (per_sample + 16)) + ", over the " +
                         format_bytes(limits_.max_message_bytes) +
                         " of --max-message-bytes; at most " + std::to_string(fitting) +
                         " samples of this map fit in a block");
    }
    out.samples_per_block = static_cast<int>(fitting);
  }
  const std::size_t block_samples =
      std::min<std::size_t>(static_cast<std::size_t>(out.samples_per_block),
                            static_cast<std::size_t>(std::max<std::int64_t>(map.size(), 1)));
  ticket.reserve(2 * 2 * per_sample * block_samples + 2 * header.ByteSizeLong(), [&] {
    return "ExportSamples (" + std::to_string(block_samples) + " samples per block)";
  });
  return out;
}

void Handlers::get_map(const pb::GetMapRequest& request, pb::GetMapResponse& response,
                       const std::atomic<bool>& cancel, Admission::Ticket& ticket) {
  check_request(request);
  check_count(static_cast<std::size_t>(request.regions_size()), limits_.max_regions, "regions",
              "--max-regions");
  const IsoOptions iso = iso_options(request.regions(), request.contact());
  if (request.has_view()) {
    const engine::MapViewRequest view = rpc::view_from_proto(request);
    get_map_view(request, select_map(request.map(), &view), response, cancel, ticket);
    return;
  }
  const engine::MapHandle handle = select_map(request.map());
  const SafetyMap& map = *handle.map;
  to_proto(handle.record, &map, response.mutable_map());
  const int D = map.num_directions();
  const std::vector<int> cuboids =
      select_indices(request.cuboids(), static_cast<int>(map.cuboids.size()), "cuboids");
  const std::vector<int> directions = select_indices(request.directions(), D, "directions");
  std::int64_t series_samples = 0;
  for (int c : cuboids) {
    series_samples += static_cast<std::int64_t>(
        map.cuboids[static_cast<std::size_t>(c)].samples.size() * directions.size());
  }
  check_series(request.series_limit(), series_samples);
  ReplySize size =
      get_map_reply_size(samples_per_cuboid(map, cuboids), directions.size(), iso.regions,
                         request.series_limit() > 0, handle.refinement ? map.dof : 0);
  size.wire += response.ByteSizeLong();
  const auto what = [&] {
    return std::to_string(cuboids.size()) + " cuboids x " + std::to_string(directions.size()) +
           " directions x " + std::to_string(iso.regions.size()) + " regions" +
           (request.series_limit() > 0 ? " with series" : "");
  };
  if (size.wire > limits_.max_message_bytes) reply_too_large(size.wire, what());
  ticket.reserve(size.held_bytes(), [&] { return "GetMap's reply (" + what() + ")"; });
  for (int c : cuboids) {
    check_cancel(cancel);
    const Cuboid& cuboid = map.cuboids[static_cast<std::size_t>(c)];
    pb::Cuboid* out = response.add_cuboids();
    to_proto(cuboid, c, out);
    for (int d : directions) {
      check_cancel(cancel);
      pb::DirectionCell* cell = out->add_directions();
      to_proto(map.summaries[static_cast<std::size_t>(c * D + d)], d, cell);
      const CuboidRefinement* refined =
          handle.refinement ? find_cell(*handle.refinement, c, d) : nullptr;
      if (refined) to_proto(*refined, cell->mutable_refined());
      if (!iso.regions.empty()) {
        for (const RegionSummary& r : map_iso_summaries(map, c, d, iso, refined))
          to_proto(r, cell->add_regions());
      }
      if (request.series_limit() > 0) rpc::add_sample_series(map, cuboid, d, cell);
    }
  }
  check_reply(response);
}

void Handlers::get_map_view(const pb::GetMapRequest& request, engine::MapHandle handle,
                            pb::GetMapResponse& response, const std::atomic<bool>& cancel,
                            Admission::Ticket& ticket) {
  const engine::MapViewRequest view = rpc::view_from_proto(request);
  const engine::ViewGrid grid = engine::view_grid(*handle.map, view.axis);
  // The map holds what the view reads (the columns of its figures, or its samples).
  const std::vector<int> directions = engine::check_view(view, *handle.map, grid);
  const SafetyMap& map = *handle.map;
  to_proto(handle.record, &map, response.mutable_map());
  const auto what = [&] {
    return "a view of " + std::to_string(grid.columns) + " x " + std::to_string(grid.rows) +
           " cells";
  };
  // Each cell takes more than a byte: a grid of more cells than the limit's bytes is refused
  // before its size is added up.
  if (grid.cells() > limits_.max_message_bytes) reply_too_large(grid.cells(), what());
  ReplySize size = map_view_reply_size(grid.cells(), map.cuboids.size(), directions.size());
  size.wire += response.ByteSizeLong();
  if (size.wire > limits_.max_message_bytes) reply_too_large(size.wire, what());
  ticket.reserve(size.held_bytes(), [&] { return "GetMap's reply (" + what() + ")"; });
  rpc::to_proto(
      engine::map_view(map, handle.refinement.get(), view, &cancel, handle.figure_columns.get()),
      response.mutable_view());
  check_reply(response);
}

void Handlers::list_maps(const pb::ListMapsRequest& request, pb::ListMapsResponse& response) {
  check_request(request);
  std::optional<std::int64_t> robot_id;
  if (!request.robot().empty())
    robot_id = service_.robot(required_robot(request.robot())).record.id;
  for (const storage::MapRecord& m : service_.list_maps(robot_id))
    to_proto(m, nullptr, response.add_maps());
}

void Handlers::list_body_regions(const pb::ListBodyRegionsRequest& request,
                                 pb::ListBodyRegionsResponse& response) {
  check_request(request);
  to_proto(body_regions(), &response);
}

void Handlers::update_payload(const pb::UpdatePayloadRequest& request,
                              pb::UpdatePayloadResponse& response, const std::atomic<bool>& cancel,
                              Admission::Ticket& ticket) {
  check_request(request);
  check_count(static_cast<std::size_t>(request.points_size()), limits_.max_points, "points",
              "--max-points");
  check_count(static_cast<std::size_t>(request.regions_size()), limits_.max_regions, "regions",
              "--max-regions");
  if (!request.has_payload()) throw InvalidInput("payload: required");
  Payload unchecked = from_proto(request.payload());
  unchecked.points = from_proto(request.points());
  const ValidatedPayload validated(std::move(unchecked));  // the only validation of the call
  const Payload& payload = validated.payload;
  for (const std::string& w : validated.warnings) response.add_warnings(w);
  PayloadMapOptions options;
  options.cuboids = indices(request.cuboids());
  options.directions = indices(request.directions());
  options.velocities = request.velocities();
  options.iso = iso_options(request.regions(), request.contact());
  options.threads = limits_.payload_threads;
  options.cancel = &cancel;
  options.keep_samples = request.series_limit() > 0;
  const engine::MapHandle handle = select_map(request.map());
  const SafetyMap& map = *handle.map;
  const std::vector<int> cuboids =
      select_indices(request.cuboids(), static_cast<int>(map.cuboids.size()), "cuboids");
  const std::vector<int> directions =
      select_indices(request.directions(), map.num_directions(), "directions");
  const std::vector<std::size_t> per_cuboid = samples_per_cuboid(map, cuboids);
  std::size_t samples = 0;
  for (std::size_t n : per_cuboid) samples += n;
  if (request.series_limit() != 0) {
    check_series(request.series_limit(), static_cast<std::int64_t>(samples * directions.size()) *
                                             (1 + request.points_size() + (payload.shape ? 1 : 0)));
  }
  to_proto(handle.record, handle.map.get(), response.mutable_map());
  // The reply's points as the engine evaluates them; the tip has no contact.
  std::vector<std::string> names;
  std::vector<std::optional<PressureContact>> contacts;
  for (const PointOfInterest& p : payload_points(payload)) {
    if (!names.empty()) contacts.push_back(p.contact);
    names.push_back(p.name.empty() ? "poi00000" : p.name);
  }
  const ComparedRegionsBound bound = compared_regions_bound(options.iso, contacts);
  const std::vector<std::string>& regions = bound.regions;
  ReplySize size = update_payload_reply_size(per_cuboid, directions.size(), names, regions,
                                             options.keep_samples, bound.contact_note_bytes);
  size.wire += response.ByteSizeLong();
  const auto what = [&] {
    return std::to_string(cuboids.size()) + " cuboids x " + std::to_string(directions.size()) +
           " directions x " + std::to_string(names.size()) + " points x " +
           std::to_string(regions.size()) + " regions" +
           (options.keep_samples ? " with series" : "");
  };
  if (size.wire > limits_.max_message_bytes) reply_too_large(size.wire, what());
  // Scratch: a figure per selected sample, direction and point (four with velocities), the
  // order of the map's samples, and the summaries as large as the reply.
  const std::size_t figures = options.velocities ? 4 : 1;
  const std::size_t scratch =
      samples * directions.size() * names.size() * figures * sizeof(double) +
      static_cast<std::size_t>(map.size()) * 2 * sizeof(std::int32_t) + size.memory;
  ticket.reserve(size.held_bytes() + scratch, [&] { return "UpdatePayload (" + what() + ")"; });
  const PayloadMapResult result = service_.payload_on_map(handle, validated, options);
  response.set_mass_matrix_evaluations(result.mass_matrix_evaluations);
  for (const PayloadCell& cell : result.cells) {
    check_cancel(cancel);
    to_proto(cell, response.add_cells());
  }
  check_reply(response);
}

namespace {

// QueryPoint's share of the reply for the links' checked points (joint velocities given).
ReplySize link_points_size(const Model& model, const engine::QueryRequest& query,
                           int configurations) {
  const engine::LinkPointPlan plan =
      engine::plan_link_points(model, query.iso.regions, query.link_regions);
  std::size_t link = 0, point = 0, region = 0;
  for (std::size_t k = 0; k < plan.points.size(); ++k) {
    link = std::max(link, plan.point_links[k].size());
    point = std::max(point, plan.points[k].name.size());
  }
  for (const std::vector<std::string>& set : plan.region_sets) {
    for (const std::string& r : set) region = std::max(region, r.size());
  }
  return link_points_reply_size(static_cast<std::size_t>(configurations), plan.points.size(), link,
                                point, region);
}

}  // namespace

void Handlers::query_point(const pb::QueryPointRequest& request, pb::QueryPointResponse& response,
                           const std::atomic<bool>& cancel, Admission::Ticket& ticket) {
  check_count(static_cast<std::size_t>(request.configurations_size()), limits_.max_batch,
              "configurations", "--max-batch");
  check_request(request);
  check_count(static_cast<std::size_t>(request.points_size()), limits_.max_points, "points",
              "--max-points");
  check_count(static_cast<std::size_t>(request.regions_size()), limits_.max_regions, "regions",
              "--max-regions");
  if (request.configurations_size() == 0)
    throw InvalidInput("configurations: at least one is needed");
  if (!request.has_direction()) throw InvalidInput("direction: required (the motion direction u)");
  check_direction(request.direction(), "direction");
  if (request.has_axis()) check_direction(request.axis(), "axis");
  engine::QueryRequest query = from_proto(request);
  const IsoOptions iso = iso_options(request.regions(), request.contact());
  query.iso = iso;
  const engine::Service::ModelRef robot = service_.robot_model(required_robot(request.robot()));
  if (query.qd) robot.model->check_configuration(*query.qd, "joint_velocities_radps");
  // Once (the payload too, whose warnings come back), so that errors below are about q.
  for (const std::string& w : engine::validate_query(*robot.model, query)) response.add_warnings(w);
  // Every point is bounded by the point compared with the most regions and region text (a
  // point's contact may add its region, and a note where the contact lies elsewhere).
  std::vector<std::optional<PressureContact>> contacts = {std::nullopt};  // the tip
  std::size_t name_bytes = 0;
  for (const PointOfInterest& p : query.points) {
    name_bytes += std::max<std::size_t>(p.name.size(), 8);
    contacts.push_back(p.contact);
  }
  const bool leading = query.payload && query.payload->shape;
  if (leading) {
    name_bytes += kLeadingPointName.size();
    contacts.push_back(query.payload->leading_contact);
  }
  const ComparedRegionsBound bound = compared_regions_bound(iso, contacts);
  const std::size_t regions = bound.regions.size();
  const std::size_t points = query.points.size() + (leading ? 1 : 0);
  const ReplySize query_size =
      query_point_reply_size(static_cast<std::size_t>(request.configurations_size()), points,
                             name_bytes, regions, bound.text_bytes, robot.model->dof());
  const auto what = [&] {
    return std::to_string(request.configurations_size()) + " configurations x " +
           std::to_string(points + 1) + " points x " + std::to_string(regions) + " regions";
  };
  ReplySize size = query_size;
  if (query.qd) size += link_points_size(*robot.model, query, request.configurations_size());
  if (size.wire > limits_.max_message_bytes) reply_too_large(size.wire, what());
  ticket.reserve(size.held_bytes(), [&] { return "QueryPoint's reply (" + what() + ")"; });
  std::vector<std::string> link_warnings;
  for (int i = 0; i < request.configurations_size(); ++i) {
    check_cancel(cancel);
    const auto& positions = request.configurations(i).joint_positions_rad();
    const VecX q = Eigen::Map<const VecX>(positions.data(), positions.size());
    engine::QueryResult result;
    try {
      result = engine::Service::query(robot.model, q, query);
    } catch (const InvalidInput& e) {
      throw InvalidInput("configurations[" + std::to_string(i) + "]: " + e.what());
    }
    pb::ConfigurationResult* out = response.add_results();
    out->mutable_joint_positions_rad()->CopyFrom(positions);
    to_proto(result, query, out);
    for (const std::string& w : result.link_warnings) {
      if (std::find(link_warnings.begin(), link_warnings.end(), w) == link_warnings.end()) {
        link_warnings.push_back(w);
      }
    }
  }
  for (const std::string& w : link_warnings) response.add_warnings(w);
  check_reply(response);
}

engine::TrajectoryRequest Handlers::trajectory_setup(
    const google::protobuf::RepeatedPtrField<pb::TrajectoryPoint>& points,
    const google::protobuf::RepeatedPtrField<std::string>& regions, pb::ContactType contact,
    engine::TrajectoryRequest request, google::protobuf::RepeatedPtrField<std::string>* warnings) {
  check_count(static_cast<std::size_t>(points.size()), limits_.max_points, "points",
              "--max-points");
  check_count(static_cast<std::size_t>(regions.size()), limits_.max_regions, "regions",
              "--max-regions");
  for (int i = 0; i < points.size(); ++i) {
    const std::string what = "points[" + std::to_string(i) + "].regions";
    check_count(static_cast<std::size_t>(points[i].regions_size()), limits_.max_regions,
                what.c_str(), "--max-regions");
  }
  request.iso = iso_options(regions, contact);
  if (request.payload) {
    for (const std::string& w : validate_payload(*request.payload)) *warnings->Add() = w;
  }
  return request;
}

namespace {

// The bytes of a plan's point names and regions (the reply's header lists them).
std::size_t plan_text_bytes(const engine::SpeedLimitPlan& plan, std::size_t& longest_region) {
  std::size_t bytes = 0;
  for (std::size_t p = 0; p < plan.points.size(); ++p) {
    bytes += plan.point_names[p].size() + 16;
    for (const std::string& r : plan.points[p].regions) {
      bytes += r.size() + 8;
      longest_region = std::max(longest_region, r.size());
    }
  }
  for (const std::string& note : plan.notes) bytes += note.size() + 8;
  return bytes;
}

// One thread that evaluates a TIME_OPTIMAL timing's states: its workspace (M, its factor and the
// Jacobians), one state's points and the part of its stack it touches.
constexpr std::size_t state_thread_bytes(std::size_t dof, std::size_t points) {
  return 2 * (dof * dof + 30 * dof) * sizeof(double) + dof * sizeof(Pose) +
         2 * points * sizeof(engine::PointSpeed) + (64 << 10);
}

// What glibc takes for a block of `bytes`: its header, rounded up to 16, at least 32.
constexpr std::size_t heap_block(std::size_t bytes) {
  return std::max<std::size_t>(32, (bytes + sizeof(std::size_t) + 15) / 16 * 16);
}

// CheckTrajectory's memory besides its request and reply: the samples of two checks at once (the
// input's, and the retimed trajectory's checked again), each with its q and qd and its points
// (a vector grown one point at a time, so up to twice their size), three copies of the
// waypoints (the converted request, the retimed request and the stretched waypoints), and an
// eighth more for the heap between those blocks. Measured: 200 000 samples x 6 points grew the
// server by 390 MiB for 397 MiB of this estimate without the eighth.
std::size_t trajectory_scratch_bytes(const engine::TrajectoryRequest& trajectory,
                                     std::size_t samples, std::size_t points, int dof) {
  const std::size_t joints = heap_block(static_cast<std::size_t>(dof) * sizeof(double));
  const std::size_t per_sample = sizeof(engine::TrajectorySample) + 2 * joints +
                                 heap_block(std::bit_ceil(points) * sizeof(engine::PointSpeed));
  const bool given = !trajectory.waypoints.empty() && trajectory.waypoints.front().qd;
  const std::size_t per_waypoint = sizeof(engine::TrajectoryWaypoint) + (given ? 2 : 1) * joints;
  const std::size_t blocks =
      2 * samples * per_sample + 3 * trajectory.waypoints.size() * per_waypoint;
  return blocks + blocks / 8;
}

}  // namespace

engine::Service::ModelRef Handlers::robot_model(const std::string& name_or_id) {
  return service_.robot_model(required_robot(name_or_id));
}

void Handlers::check_trajectory(const pb::CheckTrajectoryRequest& request,
                                pb::CheckTrajectoryResponse& response,
                                const std::atomic<bool>& cancel, Admission::Ticket& ticket) {
  check_request(request);
  const engine::TrajectoryRequest trajectory =
      trajectory_setup(request.points(), request.regions(), request.contact(), from_proto(request),
                       response.mutable_warnings());
  const engine::Service::ModelRef robot = service_.robot_model(required_robot(request.robot()));
  const Model& model = *robot.model;
  engine::validate_trajectory(model, trajectory);
  const engine::SpeedLimitPlan plan = engine::plan_speed_limit(model, trajectory);
  if (request.timing() == pb::TRAJECTORY_TIMING_TIME_OPTIMAL) {
    const std::vector<std::string> joint_names = model.joint_names();
    const VecX robot_limits = model.acceleration_limits();
    engine::TimeOptimalRequest timing =
        rpc::time_optimal_from_proto(request, trajectory, joint_names, &robot_limits);
    timing.max_output_samples = limits_.max_trajectory_output_samples;
    timing.threads = limits_.trajectory_threads;
    engine::validate_time_optimal(model, timing);
    const auto intervals = static_cast<std::size_t>(timing.grid_points);
    check_count(intervals, static_cast<std::size_t>(limits_.max_trajectory_grid), "grid_points",
                "--max-trajectory-grid");
    std::size_t longest_name = 0;
    const std::size_t header = plan_text_bytes(plan, longest_name) + 4096;
    for (const std::string& name : joint_names) longest_name = std::max(longest_name, name.size());
    for (const std::string& name : plan.point_names) {
      longest_name = std::max(longest_name, name.size());
    }
    // The samples' count is known only once solved: reserve the rest then.
    const std::size_t bounded = request.grid_bounds() ? plan.point_names.size() : 0;
    const ReplySize before = time_optimal_reply_size(intervals + 1, 0, intervals, longest_name,
                                                     header, model.dof(), bounded);
    const auto what = [&] { return std::to_string(intervals) + " grid intervals"; };
    if (before.wire > limits_.max_message_bytes) reply_too_large(before.wire, what());
    const std::size_t joints = static_cast<std::size_t>(model.dof()) * sizeof(double);
    const std::size_t scratch =
        (intervals + 1) * (2 * joints + 10 * sizeof(double) + sizeof(engine::LimitingStretch) +
                           (2 * plan.point_names.size() + 1) * sizeof(double)) +
        intervals * engine::kVerificationFactor * sizeof(double) +
        3 * joints * limits_.max_trajectory_output_samples +
        static_cast<std::size_t>(engine::state_threads(
            timing.threads, engine::time_optimal_states(timing.grid_points))) *
            state_thread_bytes(static_cast<std::size_t>(model.dof()), plan.point_names.size());
    ticket.reserve(before.held_bytes() + scratch,
                   [&] { return "CheckTrajectory (TIME_OPTIMAL, " + what() + ")"; });
    Workspace& ws = engine::Service::thread_workspace(robot.model);
    const engine::TimeOptimalTrajectory result =
        engine::time_optimal_trajectory(model, ws, timing, &cancel);
    check_cancel(cancel);
    const std::size_t samples = result.sample_t_s.size();
    const ReplySize full = time_optimal_reply_size(intervals + 1, samples, result.limiting.size(),
                                                   longest_name, header, model.dof(), bounded);
    const auto sampled = [&] {
      return what() + " and " + std::to_string(samples) + " samples (raise output_period_s)";
    };
    if (full.wire > limits_.max_message_bytes) reply_too_large(full.wire, sampled());
    ticket.reserve(full.held_bytes() - std::min(full.held_bytes(), before.held_bytes()),
                   [&] { return "CheckTrajectory (TIME_OPTIMAL, " + sampled() + ")"; });
    to_proto(result, joint_names, &response, request.grid_bounds());
    check_reply(response);
    return;
  }

  const std::size_t segments = trajectory.waypoints.size() - 1;
  const std::size_t per_segment = static_cast<std::size_t>(trajectory.resolution) + 2;
  const std::size_t samples = segments * per_segment;
  const std::size_t listed = rpc::listed_samples(request.detail(), segments, per_segment);
  std::size_t longest_region = 0;
  const std::size_t header = plan_text_bytes(plan, longest_region) + 4096;
  const std::size_t points = plan.points.size();
  const ReplySize size = check_trajectory_reply_size(listed, trajectory.waypoints.size(), points,
                                                     longest_region, header, model.dof());
  const auto what = [&] {
    return std::to_string(samples) + " samples x " + std::to_string(points) + " points";
  };
  if (size.wire > limits_.max_message_bytes) reply_too_large(size.wire, what());
  const std::size_t scratch = trajectory_scratch_bytes(trajectory, samples, points, model.dof());
  ticket.reserve(size.held_bytes() + scratch, [&] { return "CheckTrajectory (" + what() + ")"; });

  Workspace& ws = engine::Service::thread_workspace(robot.model);
  const engine::TrajectoryCheck check = engine::check_trajectory(model, ws, trajectory, &cancel);
  check_cancel(cancel);
  const std::optional<engine::RetimedTrajectory> retimed =
      engine::retime_trajectory(model, ws, trajectory, check, &cancel);
  check_cancel(cancel);
  to_proto(check, retimed, request.detail(), model.joint_names(), &response);
  check_reply(response);
}

}  // namespace safetymap::server
