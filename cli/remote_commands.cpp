#include "cli/remote_commands.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <sstream>

#include <google/protobuf/util/json_util.h>

#include "cli/flags/shared_flags.hpp"
#include "cli/grpc_channel.hpp"
#include "cli/link_shapes_output.hpp"
#include "cli/map_view_output.hpp"
#include "cli/model_warnings.hpp"
#include "cli/payload_output.hpp"
#include "cli/progress_bar.hpp"
#include "cli/query_output.hpp"
#include "cli/regions_output.hpp"
#include "cli/result_json.hpp"
#include "cli/robot_output.hpp"
#include "cli/table_output.hpp"
#include "cli/text_table.hpp"
#include "cli/trajectory_command.hpp"
#include "core/common/error.hpp"
#include "core/common/json.hpp"
#include "core/model/urdf_loader.hpp"
#include "engine/robot_source.hpp"
#include "export/svg.hpp"
#include "grpc/health/v1/health.grpc.pb.h"
#include "rpc/convert.hpp"
#include "rpc/convert_trajectory.hpp"
#include "rpc/status_name.hpp"
#include "safetymap/v1/safetymap.grpc.pb.h"

namespace safetymap::client {
namespace {

namespace pb = ::safetymap::v1;
namespace health = ::grpc::health::v1;

// A failed call: printed as "<CODE>: <server message> (request id <id>)"; the id is the
// x-request-id of the call, which the server's log line shows too.
// A hint where the failure is the connection's rather than the call's, e.g. "; hint: ...".
class RpcError : public std::runtime_error {
 public:
  RpcError(const grpc::Status& status, const std::string& request_id, const Connection& c)
      : std::runtime_error(std::string(rpc::status_code_name(status.error_code())) + ": " +
                           status.error_message() + " (request id " + request_id + ")" +
                           connection_hint(c, status)) {}
};

void check(const grpc::Status& status, const std::string& request_id, const Connection& c) {
  if (!status.ok()) throw RpcError(status, request_id, c);
}

constexpr double kDefaultDeadlineS = 30.0;  // every command but build-map

// ---- output ------------------------------------------------------------------------------

using Table = TextTable;

// ---- flags -------------------------------------------------------------------------------

std::vector<FlagSpec> flags(std::vector<FlagSpec> own, bool tabular) {
  own.push_back({"json", false, false, "print JSON (one object per line)"});
  if (tabular) own.push_back({"csv", false, false, "print CSV with a header row"});
  for (FlagSpec& f : connection_flags()) own.push_back(std::move(f));
  return own;
}

constexpr std::int64_t kMaxInt64 = std::numeric_limits<std::int64_t>::max();
constexpr std::int64_t kMaxInt32 = std::numeric_limits<std::int32_t>::max();

std::int64_t integer(const Args& args, const std::string& name, std::int64_t fallback,
                     std::int64_t min, std::int64_t max) {
  return args.integer<std::int64_t>(name, min, max).value_or(fallback);
}

void set_vec3(const std::string& text, const std::string& flag, pb::Vec3* out) {
  const Eigen::VectorXd v = parse_numbers(text, "--" + flag, 3);
  out->set_x(v[0]);
  out->set_y(v[1]);
  out->set_z(v[2]);
}

pb::MapParameters map_params(const Args& args) {
  pb::MapParameters p;
  if (args.has("samples")) p.set_samples(integer(args, "samples", 0, 1, kMaxInt64));
  if (const auto side = args.number("cuboid-side")) p.set_cuboid_side_m(*side);
  if (const auto seed = args.integer<std::uint64_t>("seed", 0, UINT64_MAX)) p.set_seed(*seed);
  for (const std::string& d : args.all("direction")) set_vec3(d, "direction", p.add_directions());
  if (const auto r = args.get("reference-point"))
    set_vec3(*r, "reference-point", p.mutable_reference_point_m());
  if (args.has("bounds-min") != args.has("bounds-max"))
    throw UsageError("give --bounds-min and --bounds-max together");
  if (args.has("bounds-min")) {
    set_vec3(args.required("bounds-min"), "bounds-min", p.mutable_bounds_m()->mutable_min_m());
    set_vec3(args.required("bounds-max"), "bounds-max", p.mutable_bounds_m()->mutable_max_m());
  }
  const BuildRefinement refine = refinement_from(args);
  if (refine.enabled) rpc::to_proto(refine, p.mutable_refine());
  return p;
}

void map_selector(const Args& args, pb::MapSelector* out) {
  if (args.has("map") == args.has("robot"))
    throw UsageError("give exactly one of --map ID and --robot NAME_OR_ID");
  if (args.has("map")) {
    out->set_map_id(integer(args, "map", 0, 1, kMaxInt64));
  } else {
    out->mutable_lookup()->set_robot(args.required("robot"));
    *out->mutable_lookup()->mutable_params() = map_params(args);
  }
}

pb::ContactType contact(const Args& args) {
  return contact_from(args) == ContactType::kQuasiStatic ? pb::CONTACT_TYPE_QUASI_STATIC
                                                         : pb::CONTACT_TYPE_TRANSIENT;
}

void print_warnings(const google::protobuf::RepeatedPtrField<std::string>& warnings,
                    std::ostream& err) {
  print_model_warnings(warnings, err);
}

std::unique_ptr<pb::SafetyMap::Stub> stub(const Connection& c) {
  return pb::SafetyMap::NewStub(make_channel(c));
}

// ---- robots, register, delete ------------------------------------------------------------

void robot_row(Table& t, const pb::Robot& r) {
  std::string other_names;
  for (const std::string& other : r.other_names()) {
    other_names += (other_names.empty() ? "" : ", ") + other;
  }
  t.row({std::to_string(r.id()), r.name(), std::to_string(r.dof()), r.base_link(), r.tip_link(),
         std::to_string(r.map_count()), other_names});
}

int robots(const Args& args, std::ostream& out) {
  const OutputFormat o = output_format_from(args);
  const Connection c = connection_from(args, kDefaultDeadlineS);
  auto s = stub(c);
  grpc::ClientContext context;
  const std::string request_id = prepare_call(c, context);
  if (const auto name = args.get("robot")) {
    pb::GetRobotRequest request;
    request.set_robot(*name);
    pb::GetRobotResponse response;
    check(s->GetRobot(&context, request, &response), request_id, c);
    if (o.json) {
      out << proto_json(response) << "\n";
      return 0;
    }
    const pb::Robot& r = response.robot();
    if (!o.csv) {
      out << "robot " << r.id() << " '" << r.name() << "': " << r.dof() << " joints, "
          << r.base_link() << " -> " << r.tip_link() << ", " << r.map_count() << " maps\n";
      for (const std::string& other : r.other_names()) out << "also named '" << other << "'\n";
    }
    print_joints(r.joints(), out, o.csv);
    if (o.csv) return 0;
    print_link_shapes(r.link_shapes(), out);
    print_unread_meshes(r.unread_meshes(), out);
    Table maps({"map", "samples", "drawn", "cuboid_side_m", "seed", "directions"});
    for (const pb::MapInfo& m : response.maps()) {
      maps.row({std::to_string(m.map_id()), std::to_string(m.sample_count()),
                std::to_string(m.drawn()), table_number(m.params().cuboid_side_m(), false),
                std::to_string(m.params().seed()), std::to_string(m.params().directions_size())});
    }
    if (!maps.empty()) {
      out << "\n";
      maps.print(out, false);
    }
    return 0;
  }
  pb::ListRobotsResponse response;
  check(s->ListRobots(&context, pb::ListRobotsRequest(), &response), request_id, c);
  if (o.json) {
    for (const pb::Robot& r : response.robots()) out << proto_json(r) << "\n";
    return 0;
  }
  Table t({"id", "name", "dof", "base", "tip", "maps", "other_names"});
  for (const pb::Robot& r : response.robots()) robot_row(t, r);
  t.print(out, o.csv);
  return 0;
}

std::pair<std::string, double> joint_value(const std::string& text, const std::string& flag) {
  const auto eq = text.find('=');
  if (eq == std::string::npos || eq == 0)
    throw UsageError("--" + flag + ": '" + text + "' must be JOINT=VALUE");
  return {text.substr(0, eq), parse_number(text.substr(eq + 1), "--" + flag)};
}

int register_robot(const Args& args, std::ostream& out, std::ostream& err) {
  const OutputFormat o = output_format_from(args);
  const Connection c = connection_from(args, kDefaultDeadlineS);
  pb::RegisterRobotRequest request;
  const std::string path = args.required("urdf");
  request.set_urdf(read_flag_file(path, "--urdf"));
  check_urdf_text(request.urdf());  // gRPC cannot carry other text
  request.set_name(args.required("name"));
  request.set_base_link(args.get("base").value_or(""));
  request.set_tip_link(args.get("tip").value_or(""));
  std::map<std::string, pb::JointOverride> overrides;
  if (const auto f = args.get("armature-file")) {
    const std::string json = read_flag_file(*f, "--armature-file");
    for (const auto& [joint, value] : engine::parse_joint_values_json(json, "'" + *f + "'"))
      overrides[joint].set_armature_kgm2(value);
  }
  for (const std::string& item : args.all("armature")) {
    const auto [joint, value] = joint_value(item, "armature");
    overrides[joint].set_armature_kgm2(value);
  }
  for (const std::string& item : args.all("velocity-limit")) {
    const auto [joint, value] = joint_value(item, "velocity-limit");
    overrides[joint].set_velocity_limit_radps(value);
  }
  for (const std::string& item : args.all("acceleration-limit")) {
    const auto [joint, value] = joint_value(item, "acceleration-limit");
    overrides[joint].set_acceleration_limit_radps2(value);
  }
  for (const std::string& item : args.all("hold")) {
    const auto [joint, value] = joint_value(item, "hold");
    overrides[joint].set_held_position_rad(value);
  }
  for (auto& [joint, o2] : overrides) {
    o2.set_joint(joint);
    *request.add_overrides() = o2;
  }
  LinkOptions links = link_options_from(args);
  UrdfOptions options;
  options.base_link = request.base_link();
  options.tip_link = request.tip_link();
  options.overrides = rpc::from_proto(request.overrides());
  read_collision_meshes_into(args, request.urdf(), path, options, links);
  rpc::to_proto(links, request.mutable_link_capsules(), request.mutable_link_regions());
  rpc::to_proto(links, request.mutable_link_hulls(), request.mutable_unread_meshes());
  grpc::ClientContext context;
  const std::string request_id = prepare_call(c, context);
  pb::RegisterRobotResponse response;
  check(stub(c)->RegisterRobot(&context, request, &response), request_id, c);
  const pb::Robot& r = response.robot();
  print_warnings(r.warnings(), err);
  if (o.json) {
    out << proto_json(r) << "\n";
  } else {
    out << "robot " << r.id() << " '" << r.name() << "': " << r.dof() << " joints, "
        << r.base_link() << " -> " << r.tip_link() << "\n"
        << added_name_note(request.name(), r.id(), r.name());
  }
  return 0;
}

int delete_robot(const Args& args, std::ostream& out) {
  const OutputFormat o = output_format_from(args);
  const Connection c = connection_from(args, kDefaultDeadlineS);
  pb::DeleteRobotRequest request;
  request.set_robot(args.required("robot"));
  grpc::ClientContext context;
  const std::string request_id = prepare_call(c, context);
  pb::DeleteRobotResponse response;
  check(stub(c)->DeleteRobot(&context, request, &response), request_id, c);
  if (o.json) {
    out << proto_json(response) << "\n";
  } else {
    out << "deleted robot " << response.robot_id() << " and its " << response.maps_deleted()
        << " maps\n";
  }
  return 0;
}

// ---- build-map, map, payload -------------------------------------------------------------

int build_map(const Args& args, std::ostream& out, std::ostream& err) {
  const OutputFormat o = output_format_from(args);
  const Connection c = connection_from(args, std::nullopt);
  pb::BuildMapRequest request;
  request.set_robot(args.required("robot"));
  *request.mutable_params() = map_params(args);
  request.set_threads(static_cast<std::int32_t>(integer(args, "threads", 0, 0, kMaxInt32)));
  ProgressBar bar(err, !args.has("no-progress"));
  grpc::ClientContext context;
  const std::string request_id = prepare_call(c, context);
  auto reader = stub(c)->BuildMap(&context, request);
  pb::BuildMapResponse message;
  std::optional<pb::BuildResult> result;
  while (reader->Read(&message)) {
    if (message.has_progress()) {
      bar.draw(message.progress().phase() == pb::BUILD_PHASE_REFINING ? "refining" : "building",
               message.progress().fraction());
    }
    if (message.has_result()) result = message.result();
  }
  bar.end_line();
  check(reader->Finish(), request_id, c);
  if (!result) throw std::runtime_error("the server ended the stream without a result");
  if (o.json) {
    out << proto_json(*result) << "\n";
    return 0;
  }
  const pb::MapInfo& m = result->map();
  out << "map " << m.map_id() << ": " << m.sample_count() << " samples in " << m.cuboid_count()
      << " cuboids of " << table_number(m.params().cuboid_side_m(), false) << " m, "
      << m.params().directions_size() << " directions"
      << (m.params().has_refine() ? std::string(", refined") : std::string()) << " ("
      << (result->from_cache() ? "from the store"
                               : "built in " + table_number(result->build_time_s(), false) + " s")
      << ")\n";
  return 0;
}

const std::vector<FlagSpec>& selection_flags() {
  static const std::vector<FlagSpec> list = {
      {"map", true, false, "map id (or --robot with the map's parameters)"},
      {"robot", true, false, "robot name or id, with the map parameter flags"},
      {"cuboid", true, true, "cuboid id to show (default all)"},
      {"direction-index", true, true, "direction index to show (default all)"},
      {"region", true, true, "ISO/TS 15066 body region, e.g. hand_fingers"},
      {"contact", true, false, "transient (default) or quasi_static"},
  };
  return list;
}

template <typename Request>
void add_selection(const Args& args, Request& request) {
  map_selector(args, request.mutable_map());
  for (const std::string& c : args.all("cuboid")) {
    request.add_cuboids(parse_integer<std::int32_t>(c, "--cuboid", 0, kMaxInt32));
  }
  for (const std::string& d : args.all("direction-index")) {
    request.add_directions(parse_integer<std::int32_t>(d, "--direction-index", 0, kMaxInt32));
  }
  for (const std::string& r : args.all("region")) request.add_regions(r);
  request.set_contact(contact(args));
}

int map(const Args& args, std::ostream& out) {
  const OutputFormat o = output_format_from(args);
  const Connection c = connection_from(args, kDefaultDeadlineS);
  pb::GetMapRequest request;
  add_selection(args, request);
  add_view(args, request);
  grpc::ClientContext context;
  const std::string request_id = prepare_call(c, context);
  pb::GetMapResponse response;
  check(stub(c)->GetMap(&context, request, &response), request_id, c);
  if (o.json) {
    out << proto_json(response) << "\n";
    return 0;
  }
  if (request.has_view()) {
    print_view_csv(request, response, out);
    return 0;
  }
  const bool full = o.csv;
  std::vector<std::string> header = {"cuboid",
                                     "index",
                                     "direction",
                                     "samples",
                                     "mass_min_kg",
                                     "mass_median_kg",
                                     "mass_max_kg",
                                     "omega_zero_median_mps",
                                     "omega_free_median_mps"};
  const bool refined = response.map().params().has_refine();
  if (refined) {
    for (const char* h : {"refined", "refined_mass_min_kg", "refined_mass_max_kg",
                          "refined_omega_zero_max_mps", "refined_omega_free_max_mps"}) {
      header.push_back(h);
    }
  }
  const std::vector<std::string> regions(request.regions().begin(), request.regions().end());
  for (std::string& h : region_header(regions)) header.push_back(std::move(h));
  if (refined) {
    for (const std::string& r : request.regions()) header.push_back(r + "_safe_min_mps");
  }
  Table t(header);
  const auto& directions = response.map().params().directions();
  for (const pb::Cuboid& cuboid : response.cuboids()) {
    const std::string index = std::to_string(cuboid.index_x()) + "," +
                              std::to_string(cuboid.index_y()) + "," +
                              std::to_string(cuboid.index_z());
    for (const pb::DirectionCell& cell : cuboid.directions()) {
      std::vector<std::string> row = {std::to_string(cuboid.cuboid_id()),
                                      index,
                                      direction_label(directions.Get(cell.direction()), full),
                                      std::to_string(cell.count()),
                                      table_number(cell.reflected_mass_kg().min(), full),
                                      table_number(cell.reflected_mass_kg().median(), full),
                                      table_number(cell.reflected_mass_kg().max(), full),
                                      table_number(cell.omega_zero_mps().median(), full),
                                      table_number(cell.omega_free_mps().median(), full)};
      if (refined) {
        const pb::RefinedRanges& r = cell.refined();
        const bool has = cell.has_refined();
        row.push_back(has ? "yes" : "no");
        for (const pb::RefinedExtreme* e : {&r.reflected_mass_min_kg(), &r.reflected_mass_max_kg(),
                                            &r.omega_zero_max_mps(), &r.omega_free_max_mps()}) {
          row.push_back(has ? table_number(e->refined(), full) : "");
        }
      }
      region_cells(row, regions, cell.regions(), full);
      if (refined) {
        for (const pb::RegionFigures& r : cell.regions()) {
          row.push_back(r.permitted() ? table_number(r.safe_velocity_mps().min(), full)
                                      : "refused");
        }
      }
      t.row(std::move(row));
    }
  }
  if (!o.csv) {
    const pb::MapInfo& m = response.map();
    out << "map " << m.map_id() << " of robot " << m.robot_id() << ": " << m.sample_count()
        << " samples, " << m.cuboid_count() << " cuboids of "
        << table_number(m.params().cuboid_side_m(), false) << " m\n";
  }
  t.print(out, o.csv);
  return 0;
}

int payload(const Args& args, std::ostream& out, std::ostream& err) {
  const OutputFormat o = output_format_from(args);
  const Connection c = connection_from(args, kDefaultDeadlineS);
  pb::UpdatePayloadRequest request;
  add_selection(args, request);
  const auto p = payload_from(args);
  if (!p) throw UsageError("--payload-mass is required");
  rpc::to_proto(*p, request.mutable_payload());
  rpc::to_proto(points_from(args), request.mutable_points());
  request.set_velocities(args.has("velocities"));
  grpc::ClientContext context;
  const std::string request_id = prepare_call(c, context);
  pb::UpdatePayloadResponse response;
  check(stub(c)->UpdatePayload(&context, request, &response), request_id, c);
  print_warnings(response.warnings(), err);
  print_payload_table(response, request.velocities(), o, out);
  return 0;
}

int regions(const Args& args, std::ostream& out) {
  const OutputFormat o = output_format_from(args);
  const Connection c = connection_from(args, kDefaultDeadlineS);
  grpc::ClientContext context;
  const std::string request_id = prepare_call(c, context);
  pb::ListBodyRegionsResponse response;
  check(stub(c)->ListBodyRegions(&context, pb::ListBodyRegionsRequest(), &response), request_id, c);
  print_body_regions(response, o, out);
  return 0;
}

// ---- plot --------------------------------------------------------------------------------

// The most samples a plot asks the server for (its cell times the points).
constexpr std::int64_t kPlotSeriesLimit = 2'000'000;

std::vector<double> values(const google::protobuf::RepeatedField<double>& field) {
  return {field.begin(), field.end()};
}

// The Safety Map picture of one cuboid and direction from server data: the same figure (and
// bytes) as `safetymap local plot` on the server's database.
int plot(const Args& args, std::ostream& err) {
  const Connection c = connection_from(args, kDefaultDeadlineS);
  if (!args.has("cuboid")) throw UsageError("flag --cuboid is required");
  if (args.all("cuboid").size() > 1) throw UsageError("flag --cuboid: give one cuboid to plot");
  if (args.all("direction-index").size() > 1)
    throw UsageError("flag --direction-index: give one direction to plot");
  const std::string path = args.required("out");
  const int cuboid = static_cast<int>(integer(args, "cuboid", 0, 0, kMaxInt32));
  const int direction = static_cast<int>(integer(args, "direction-index", 0, 0, kMaxInt32));
  const std::optional<Payload> payload = payload_from(args);
  const auto service = stub(c);

  pb::GetMapRequest get;
  map_selector(args, get.mutable_map());
  get.add_cuboids(cuboid);
  get.add_directions(direction);
  get.set_series_limit(kPlotSeriesLimit);
  pb::GetMapResponse map;
  {
    grpc::ClientContext context;
    const std::string request_id = prepare_call(c, context);
    check(service->GetMap(&context, get, &map), request_id, c);
  }
  const pb::MapInfo& info = map.map();
  const pb::DirectionCell& cell = map.cuboids(0).directions(0);

  pb::GetRobotRequest robot_request;
  robot_request.set_robot(std::to_string(info.robot_id()));
  pb::GetRobotResponse robot;
  {
    grpc::ClientContext context;
    const std::string request_id = prepare_call(c, context);
    check(service->GetRobot(&context, robot_request, &robot), request_id, c);
  }

  exporting::CuboidFigure figure;
  figure.robot_name = robot.robot().name();
  figure.cuboid = cuboid;
  figure.direction_label =
      exporting::direction_label(rpc::from_proto(info.params().directions(direction)));
  figure.payload_free = {"payload-free tip", values(cell.sample_reflected_mass_kg()),
                         values(cell.sample_omega_free_mps())};
  if (payload) {
    pb::UpdatePayloadRequest update;
    update.mutable_map()->set_map_id(info.map_id());
    rpc::to_proto(*payload, update.mutable_payload());
    rpc::to_proto(points_from(args), update.mutable_points());
    update.add_cuboids(cuboid);
    update.add_directions(direction);
    update.set_velocities(args.has("velocities"));
    update.set_series_limit(kPlotSeriesLimit);
    pb::UpdatePayloadResponse response;
    grpc::ClientContext context;
    const std::string request_id = prepare_call(c, context);
    check(service->UpdatePayload(&context, update, &response), request_id, c);
    print_warnings(response.warnings(), err);
    for (const pb::PointFigures& point : response.cells(0).points()) {
      figure.payload_points.push_back(
          {point.name(), values(point.sample_mass_kg()), values(point.sample_velocity_mps())});
    }
    figure.payload_mass_kg = payload->mass_kg;
  }
  figure.velocities_at_points = args.has("velocities");
  figure.iso_regions = args.all("region");
  figure.contacts = pressure_contacts_from(args);
  figure.contact = rpc::from_proto(contact(args));
  const std::string svg = exporting::safety_map_svg(exporting::cuboid_plot(figure));
  std::ofstream file(path, std::ios::binary);
  if (!file) throw UsageError("--out: cannot write '" + path + "'");
  file << svg;
  err << "wrote " << path << " (" << svg.size() << " bytes)\n";
  return 0;
}

// ---- samples -----------------------------------------------------------------------------

// Every sample of a stored map, streamed from ExportSamples into the same table as `local
// samples` writes (the server names the columns); the rows are written as the blocks arrive.
int samples(const Args& args, std::ostream& out, std::ostream& err) {
  const OutputFormat o = output_format_from(args);
  const Connection c = connection_from(args, std::nullopt);  // a long stream: no default deadline
  pb::ExportSamplesRequest request;
  map_selector(args, request.mutable_map());
  request.set_samples_per_block(
      static_cast<std::int32_t>(integer(args, "samples-per-block", 0, 0, 65536)));
  grpc::ClientContext context;
  const std::string request_id = prepare_call(c, context);
  auto reader = stub(c)->ExportSamples(&context, request);
  pb::ExportSamplesResponse message;
  // A stream that ends early: the server's status, or the stream's own fault.
  const auto ended = [&](const std::string& where) {
    check(reader->Finish(), request_id, c);
    throw std::runtime_error("the server ended the ExportSamples stream " + where);
  };
  if (!reader->Read(&message) || !message.has_header()) ended("without its header");
  const pb::SampleHeader header = message.header();
  const pb::MapInfo& map = header.map();
  const std::int64_t D = map.params().directions_size();
  const std::int64_t dof = header.columns_size() - 12;  // sample, cuboid_id, q.., 10 more
  if (D < 1 || dof < 1)
    ended("with a header of " + std::to_string(header.columns_size()) + " columns");
  exporting::Table table;
  table.name = "samples";
  table.columns.assign(header.columns().begin(), header.columns().end());
  table.rows = map.sample_count() * D;
  pb::SampleBlock block;
  std::int64_t next_sample = 0;  // first sample of the next block
  table.row = [&](std::int64_t i, std::vector<exporting::Value>& row) {
    const std::int64_t k = i / D, d = i % D;
    while (k >= next_sample) {
      if (!reader->Read(&message) || !message.has_block()) {
        ended("at sample " + std::to_string(next_sample) + " of " +
              std::to_string(map.sample_count()));
      }
      block = std::move(*message.mutable_block());
      const std::int64_t n = block.count();
      if (block.first_sample() != next_sample || n < 1 || block.cuboid_id_size() != n ||
          block.joint_positions_rad_size() != n * dof || block.tip_position_m_size() != n * 3 ||
          block.reflected_mass_kg_size() != n * D || block.omega_zero_mps_size() != n * D ||
          block.omega_free_mps_size() != n * D) {
        context.TryCancel();
        ended("with a malformed block at sample " + std::to_string(next_sample));
      }
      next_sample += n;
    }
    const int s = static_cast<int>(k - block.first_sample());
    const int at = static_cast<int>(s * D + d);
    const pb::Vec3& u = map.params().directions(static_cast<int>(d));
    exporting::append_sample_row(
        {k, block.cuboid_id(s), block.joint_positions_rad().data() + s * dof, static_cast<int>(dof),
         Eigen::Map<const Vec3>(block.tip_position_m().data() + 3 * s), static_cast<int>(d),
         Vec3(u.x(), u.y(), u.z()), block.reflected_mass_kg(at), block.omega_zero_mps(at),
         block.omega_free_mps(at)},
        row);
  };
  const std::optional<std::string> path = args.get("out");
  write_table_output(out, table, o.json ? exporting::Format::kJson : exporting::Format::kCsv, path);
  if (reader->Read(&message)) {
    context.TryCancel();
    ended("with more samples than its map has");
  }
  check(reader->Finish(), request_id, c);
  if (path) {
    err << "wrote " << table.rows << " rows (" << map.sample_count() << " samples x " << D
        << " directions) to " << *path << "\n";
  }
  return 0;
}

// ---- query -------------------------------------------------------------------------------

std::vector<std::vector<double>> configurations(const Args& args) {
  std::vector<std::vector<double>> qs;
  for (const VecX& q : configurations_from(args)) qs.emplace_back(q.data(), q.data() + q.size());
  return qs;
}

constexpr std::size_t kQueryBatch = 256;  // configurations per QueryPoint call

int query(const Args& args, std::ostream& out, std::ostream& err) {
  if (!args.has("u")) throw UsageError("flag --u is required");
  const Connection c = connection_from(args, kDefaultDeadlineS);
  // The same request as `local query` builds, then its message.
  engine::QueryRequest local;
  local.u = Vec3(*args.numbers("u", 3));
  if (const auto axis = args.numbers("axis", 3)) local.axis = Vec3(*axis);
  local.method = query_method_from(args);
  local.payload = payload_from(args);
  local.points = points_from(args);
  local.iso = IsoOptions{args.all("region"), contact_from(args)};
  pb::QueryPointRequest request;
  request.set_robot(args.required("robot"));
  rpc::to_proto(local.u, request.mutable_direction());
  if (local.axis) rpc::to_proto(*local.axis, request.mutable_axis());
  if (local.payload) rpc::to_proto(*local.payload, request.mutable_payload());
  rpc::to_proto(local.points, request.mutable_points());
  request.set_method(rpc::to_proto(local.method));
  for (const std::string& r : local.iso.regions) request.add_regions(r);
  request.set_contact(contact(args));
  local.qd = joint_velocities_from(args);
  if (local.qd) request.mutable_joint_velocities_radps()->Add(local.qd->begin(), local.qd->end());
  local.link_regions = link_options_from(args).regions;
  rpc::to_proto(local.link_regions, request.mutable_link_regions());

  auto s = stub(c);
  const std::vector<std::vector<double>> qs = configurations(args);
  const OutputFormat format = output_format_from(args);
  QueryOutput output(out, format, local, qs.size());
  bool warned = false;
  for (std::size_t begin = 0; begin < qs.size(); begin += kQueryBatch) {
    request.clear_configurations();
    for (std::size_t i = begin; i < std::min(qs.size(), begin + kQueryBatch); ++i) {
      request.add_configurations()->mutable_joint_positions_rad()->Add(qs[i].begin(), qs[i].end());
    }
    grpc::ClientContext context;
    const std::string request_id = prepare_call(c, context);
    pb::QueryPointResponse response;
    check(s->QueryPoint(&context, request, &response), request_id, c);
    if (!warned) print_warnings(response.warnings(), err);
    warned = true;
    for (int k = 0; k < response.results_size(); ++k) {
      const pb::ConfigurationResult& r = response.results(k);
      const auto& positions = r.joint_positions_rad();
      const VecX q = Eigen::Map<const VecX>(positions.data(), positions.size());
      output.add(begin + static_cast<std::size_t>(k), q, rpc::from_proto(r));
    }
  }
  output.finish();
  return 0;
}

const std::vector<FlagSpec>& query_flags() {
  static const std::vector<FlagSpec> list = flags(
      concat({{"robot", true, false, "robot name or id (required)"},
              {"q", true, false, "one configuration: comma-separated joint positions (rad, m)"},
              {"q-file", true, false, "file with one comma-separated configuration per line"},
              {"u", true, false, "motion direction x,y,z (base axes), required"},
              {"axis", true, false, "x,y,z: unit axis for omega_axis (base axes)"},
              {"method", true, false, "exact (default), schur, rotation_locked or point_mass"},
              {"region", true, true,
               "ISO/TS 15066 body region for a safe velocity (adds key safe_velocity)"},
              {"contact", true, false, "transient (default) or quasi_static"},
              {"qd", true, false,
               "joint velocities v1,...,vn (rad/s, m/s): also every checked point of the links' "
               "shapes (adds keys links and limiting)"},
              {"link-region", true, true,
               "LINK=REGION[,REGION]: this query's regions of a link's shapes (replacing the "
               "robot's)"}},
             payload_flags()),
      true);
  return list;
}

// ---- check-trajectory --------------------------------------------------------------------

int check_trajectory(const Args& args, std::ostream& out, std::ostream& err) {
  const Connection c = connection_from(args, kDefaultDeadlineS);
  // The same request as `local check-trajectory` builds, then its message.
  const engine::TrajectoryRequest local = trajectory_request_from(args, 0);
  pb::CheckTrajectoryRequest request;
  rpc::to_proto(local, &request);
  const std::string robot = args.required("robot");
  request.set_robot(robot);
  request.set_detail(trajectory_detail_from(args));
  set_timing_from(args, &request);
  grpc::ClientContext context;
  const std::string request_id = prepare_call(c, context);
  pb::CheckTrajectoryResponse reply;
  check(stub(c)->CheckTrajectory(&context, request, &reply), request_id, c);
  print_trajectory(args, robot, reply, out, err);
  return 0;
}

// ---- health ------------------------------------------------------------------------------

int health_check(const Args& args, std::ostream& out) {
  const Connection c = connection_from(args, 5.0);
  auto s = health::Health::NewStub(make_channel(c));
  health::HealthCheckRequest request;
  request.set_service(args.get("service").value_or(""));
  grpc::ClientContext context;
  const std::string request_id = prepare_call(c, context);
  health::HealthCheckResponse response;
  check(s->Check(&context, request, &response), request_id, c);
  const std::string status = health::HealthCheckResponse::ServingStatus_Name(response.status());
  if (args.has("json")) {
    out << JsonWriter().begin_object().key("status").value(status).end_object().str() << "\n";
  } else {
    out << status << "\n";
  }
  return response.status() == health::HealthCheckResponse::SERVING ? 0 : 1;
}

}  // namespace

int run_remote(const Command& c, int argc, char** argv, int first, std::ostream& out,
               std::ostream& err) {
  const std::string command = c.name;
  try {
    return c.body.run(Args(c.body.flags, argc, argv, first), out, err);
  } catch (const UsageError& e) {
    err << "safetymap " << command << ": " << e.what() << "\n";
    return 2;
  } catch (const RpcError& e) {
    err << "safetymap " << command << ": " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    err << "safetymap " << command << ": " << e.what() << "\n";
    return 1;
  }
}

namespace remote {

CommandBody robots() {
  return {flags({{"robot", true, false, "show this robot (name or id): joints and maps"}}, true),
          [](const Args& a, std::ostream& o, std::ostream&) { return client::robots(a, o); }};
}

CommandBody register_robot() {
  return {
      flags(concat({{"urdf", true, false, "URDF file (required)"},
                    {"name", true, false, "robot name (required)"},
                    {"base", true, false, "base link (default: the URDF root)"},
                    {"tip", true, false,
                     "tip link (default: the single leaf link that a joint moves)"},
                    {"velocity-limit", true, true,
                     "JOINT=VALUE: override a joint velocity limit (rad/s, m/s)"},
                    {"acceleration-limit", true, true,
                     "JOINT=VALUE: a joint's acceleration limit (rad/s^2, m/s^2), used by "
                     "check-trajectory --time-optimal when it gives none for the joint"},
                    {"armature", true, true, "JOINT=VALUE: rotor inertia added to M_ii (kg m^2)"},
                    {"armature-file", true, false, "JSON object of joint name to rotor inertia"},
                    {"hold", true, true,
                     "JOINT=VALUE: hold a joint off the base-to-tip path (finger, head, "
                     "linkage) at VALUE (rad, m) instead of 0; its links are merged into the "
                     "chain"}},
                   concat(link_flags(), mesh_flags())),
            false),
      client::register_robot};
}

CommandBody delete_robot() {
  return {flags({{"robot", true, false, "robot name or id (required)"}}, false),
          [](const Args& a, std::ostream& o, std::ostream&) { return client::delete_robot(a, o); }};
}

CommandBody build_map() {
  return {flags(concat({{"robot", true, false, "robot name or id (required)"},
                        {"threads", true, false, "threads for this build (default: the server's)"},
                        {"no-progress", false, false,
                         "no progress bar (one is drawn on stderr only on a terminal)"}},
                       map_param_flags()),
                false),
          client::build_map};
}

CommandBody map() {
  return {flags(concat(concat(selection_flags(), map_param_flags()), view_flags()), true),
          [](const Args& a, std::ostream& o, std::ostream&) { return client::map(a, o); }};
}

CommandBody samples() {
  return {flags(concat({{"map", true, false, "map id (or --robot with the map's parameters)"},
                        {"robot", true, false, "robot name or id, with the map parameter flags"},
                        {"out", true, false, "file to write (default: stdout)"},
                        {"samples-per-block", true, false,
                         "samples per streamed message (default 4096, at most 65536)"}},
                       map_param_flags()),
                true),
          [](const Args& a, std::ostream& o, std::ostream& e) { return client::samples(a, o, e); }};
}

CommandBody payload() {
  return {flags(concat(concat(selection_flags(), map_param_flags()),
                       concat(payload_flags(), {{"velocities", false, false,
                                                 "also omega_zero, omega_free and lever arm"}})),
                true),
          client::payload};
}

CommandBody regions() {
  return {flags({}, true),
          [](const Args& a, std::ostream& o, std::ostream&) { return client::regions(a, o); }};
}

CommandBody query() {
  return {query_flags(), client::query};
}

CommandBody check_trajectory() {
  return {flags(concat({{"robot", true, false, "robot name or id (required)"}}, trajectory_flags()),
                true),
          client::check_trajectory};
}

CommandBody health() {
  return {flags({{"service", true, false, "service name (default: the whole server)"}}, false),
          [](const Args& a, std::ostream& o, std::ostream&) { return health_check(a, o); }};
}

CommandBody plot() {
  return {
      concat(
          concat(concat(selection_flags(), map_param_flags()),
                 concat(payload_flags(),
                        {{"velocities", false, false, "payload series: omega_free at each point"},
                         {"out", true, false, "SVG file to write (required)"}})),
          connection_flags()),
      [](const Args& a, std::ostream&, std::ostream& e) { return client::plot(a, e); }};
}

}  // namespace remote

}  // namespace safetymap::client
