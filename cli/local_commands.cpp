#include "cli/local_commands.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>

#include "cli/flags/cli_args.hpp"
#include "cli/flags/shared_flags.hpp"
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
#include "core/refine/redundancy.hpp"
#include "engine/robot_source.hpp"
#include "engine/service.hpp"
#include "engine/whole_arm.hpp"
#include "export/csv_json.hpp"
#include "export/svg.hpp"
#include "rpc/convert.hpp"
#include "rpc/convert_trajectory.hpp"
#include "rpc/convert_view.hpp"
#include "storage/store_copy.hpp"
#include "storage/store_url.hpp"

namespace safetymap::client {
namespace {

// The robot: which URDF, which chain, and the per-joint overrides (every local command that
// loads a model).
const std::vector<FlagSpec>& model_flags() {
  static const std::vector<FlagSpec> flags = {
      {"urdf", true, false, "URDF file of the robot"},
      {"robot", true, false, "a shipped robot by name (puma560, panda, ur5e) instead of --urdf"},
      {"base", true, false, "base link (default: the URDF root)"},
      {"tip", true, false, "tip link (default: the single leaf link that a joint moves)"},
      {"strict", false, false,
       "treat physically impossible inertias (triangle inequality, mass 0 with a rotational "
       "inertia) as errors"},
      {"velocity-limit", true, true,
       "JOINT=VALUE: override a joint velocity limit (rad/s, m/s); needed by query and maps "
       "for joints without one"},
      {"acceleration-limit", true, true,
       "JOINT=VALUE: a joint's acceleration limit (rad/s^2, m/s^2), stored with the robot; "
       "check-trajectory --time-optimal uses it when it gives none for the joint"},
      {"hold", true, true,
       "JOINT=VALUE: hold a joint off the base-to-tip path (finger, head, linkage) at VALUE "
       "(rad, m) instead of 0; its links are merged into the chain"},
      {"armature", true, true, "JOINT=VALUE: rotor inertia added to M_ii (kg m^2)"},
      {"armature-file", true, false, "JSON object of joint name to rotor inertia"},
  };
  static const std::vector<FlagSpec> with_links = concat(concat(flags, link_flags()), mesh_flags());
  return with_links;
}

// The configurations a command evaluates one by one (inspect, query, minimize-mass).
const std::vector<FlagSpec>& configuration_flags() {
  static const std::vector<FlagSpec> flags = {
      {"q", true, false, "one configuration: comma-separated joint positions (rad, m)"},
      {"q-file", true, false, "file with one comma-separated configuration per line"},
      {"json", false, false, "print one JSON object per configuration"},
  };
  return flags;
}

// The model flags, then `extra`.
std::vector<FlagSpec> with_model(std::vector<FlagSpec> extra) {
  return concat(model_flags(), std::move(extra));
}

// check-trajectory's: its --acceleration-limit is the request's (trajectory_flags), not the
// model's.
std::vector<FlagSpec> with_trajectory_model(std::vector<FlagSpec> extra) {
  std::vector<FlagSpec> flags;
  for (const FlagSpec& f : model_flags()) {
    if (f.name != "acceleration-limit") flags.push_back(f);
  }
  return concat(std::move(flags), std::move(extra));
}

// The model and configuration flags, then `extra`.
std::vector<FlagSpec> with(std::vector<FlagSpec> extra) {
  return with_model(concat(configuration_flags(), std::move(extra)));
}

std::pair<std::string, double> joint_value(const std::string& text, const std::string& flag) {
  const auto eq = text.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw UsageError("--" + flag + ": '" + text + "' must be JOINT=VALUE");
  }
  return {text.substr(0, eq), parse_number(text.substr(eq + 1), "--" + flag)};
}

// `model_acceleration_limits`: --acceleration-limit is the robot's (false: check-trajectory's
// request flag).
engine::RobotSpec robot_spec(const Args& args, bool model_acceleration_limits = true) {
  engine::RobotSpec spec;
  spec.base_link = args.get("base").value_or("");
  spec.tip_link = args.get("tip").value_or("");
  if (const auto file = args.get("armature-file")) {
    const std::string text = read_flag_file(*file, "--armature-file");
    for (const auto& [joint, value] : engine::parse_joint_values_json(text, "'" + *file + "'")) {
      spec.overrides[joint].armature = value;
    }
  }
  for (const std::string& item : args.all("armature")) {
    const auto [joint, value] = joint_value(item, "armature");
    spec.overrides[joint].armature = value;
  }
  for (const std::string& item : args.all("velocity-limit")) {
    const auto [joint, value] = joint_value(item, "velocity-limit");
    spec.overrides[joint].velocity_limit = value;
  }
  if (model_acceleration_limits) {
    for (const std::string& item : args.all("acceleration-limit")) {
      const auto [joint, value] = joint_value(item, "acceleration-limit");
      spec.overrides[joint].acceleration_limit = value;
    }
  }
  for (const std::string& item : args.all("hold")) {
    const auto [joint, value] = joint_value(item, "hold");
    spec.overrides[joint].held = value;
  }
  spec.links = link_options_from(args);
  if (args.has("urdf") == args.has("robot")) {
    throw UsageError("give exactly one of --urdf PATH and --robot NAME");
  }
  const std::string path =
      args.has("urdf") ? args.required("urdf") : engine::shipped_robot_path(args.required("robot"));
  spec.urdf = read_flag_file(path, args.has("urdf") ? "--urdf" : "--robot");
  UrdfOptions options;
  options.base_link = spec.base_link;
  options.tip_link = spec.tip_link;
  options.overrides = spec.overrides;
  read_collision_meshes_into(args, spec.urdf, path, options, spec.links);
  spec.name = args.get("name").value_or(
      args.get("robot").value_or(std::filesystem::path(path).stem().string()));
  return spec;
}

Model load_robot(const Args& args, bool model_acceleration_limits = true) {
  const engine::RobotSpec spec = robot_spec(args, model_acceleration_limits);
  UrdfOptions options;
  options.base_link = spec.base_link;
  options.tip_link = spec.tip_link;
  options.overrides = spec.overrides;
  options.links = spec.links;
  options.strict = args.has("strict");
  options.source = args.get("urdf").value_or("");
  Model model = load_urdf_string(spec.urdf, options);
  engine::check_link_regions(model);
  return model;
}

Vec3 vec3(const Args& args, const std::string& name, const Vec3& fallback) {
  const auto v = args.numbers(name, 3);
  return v ? Vec3(*v) : fallback;
}

void print_warnings(const Model& model, std::ostream& err) {
  print_model_warnings(model.warnings(), err);
}

int inspect(const Args& args, std::ostream& out, std::ostream& err) {
  const Model model = load_robot(args);
  print_warnings(model, err);
  if (args.has("joints")) {
    for (const char* flag : {"q", "q-file", "point", "u", "json"}) {
      if (args.has(flag)) throw UsageError(std::string("--joints takes no --") + flag);
    }
    google::protobuf::RepeatedPtrField<pb::Joint> joints;
    for (const Dof& d : model.dofs()) rpc::to_proto(d, joints.Add());
    print_joints(joints, out, false);
    return 0;
  }
  const Vec3 point = vec3(args, "point", Vec3::Zero());
  std::optional<Vec3> u;
  if (args.has("u")) u = vec3(args, "u", Vec3::UnitX());
  Workspace ws(model);
  const std::vector<std::string> names = model.joint_names();
  if (!args.has("json")) {
    print_link_shapes(model.links().shapes, out);
    print_unread_meshes(model.links().unread_meshes, out);
  }
  for (const VecX& q : configurations_from(args, model.dof())) {
    const engine::InspectResult result = engine::inspect(model, ws, q, point, u);
    if (args.has("json")) {
      out << inspect_json(names, result, model.links().shapes) << "\n";
    } else {
      out << "tip position (m): " << result.X_WE.p.transpose() << "\n";
      if (!result.dynamics_not_applicable.empty()) {
        out << "jacobian:\n" << result.J_WE << "\n";
        out << "reflected mass: not applicable: " << result.dynamics_not_applicable << "\n";
      } else if (result.reflected) {
        out << "reflected mass (kg): "
            << (result.reflected->reachable ? std::to_string(result.reflected->mass_kg)
                                            : std::string(kUnreachableWord))
            << "\n";
      }
    }
  }
  return 0;
}

engine::QueryRequest query_request(const Args& args) {
  engine::QueryRequest request;
  request.u = vec3(args, "u", Vec3::UnitX());
  if (args.has("axis")) request.axis = vec3(args, "axis", Vec3::UnitZ());
  request.method = query_method_from(args);
  request.payload = payload_from(args);
  request.points = points_from(args);
  request.iso = IsoOptions{args.all("region"), contact_from(args)};
  request.qd = joint_velocities_from(args);
  return request;
}

int query(const Args& args, std::ostream& out, std::ostream& err) {
  const Model model = load_robot(args);
  print_warnings(model, err);
  if (!args.has("u")) throw UsageError("flag --u is required");
  const engine::QueryRequest request = query_request(args);
  for (const std::string& w : engine::validate_query(model, request)) {
    err << "warning: " << w << "\n";  // the payload's, validated once
  }
  Workspace ws(model);
  VelocitySolver solver;
  const std::vector<VecX> qs = configurations_from(args, model.dof());
  QueryOutput output(out, output_format_from(args), request, qs.size());
  std::vector<std::string> link_warnings;
  for (std::size_t i = 0; i < qs.size(); ++i) {
    const engine::QueryResult result = engine::query(model, ws, solver, qs[i], request);
    for (const std::string& w : result.link_warnings) {
      if (std::find(link_warnings.begin(), link_warnings.end(), w) == link_warnings.end()) {
        link_warnings.push_back(w);
      }
    }
    output.add(i, qs[i], result);
  }
  output.finish();
  for (const std::string& w : link_warnings) err << "warning: " << w << "\n";
  return 0;
}

const std::vector<FlagSpec>& query_flags() {
  static const std::vector<FlagSpec> flags = with(concat(
      {
          {"u", true, false, "motion direction x,y,z (base axes), required"},
          {"axis", true, false, "x,y,z: unit axis for omega_axis (base axes)"},
          {"method", true, false, "exact (default), schur, rotation_locked or point_mass"},
          {"csv", false, false,
           "CSV: a record per configuration and point (index, point, figures)"},
          {"region", true, true,
           "ISO/TS 15066 body region for a safe velocity (adds key safe_velocity)"},
          {"contact", true, false, "transient (default) or quasi_static"},
          {"qd", true, false,
           "joint velocities v1,...,vn (rad/s, m/s): also every checked point of the links' "
           "shapes (adds keys links and limiting)"},
      },
      payload_flags()));
  return flags;
}

int check_trajectory_command(const Args& args, std::ostream& out, std::ostream& err) {
  const Model model = load_robot(args, false);
  print_warnings(model, err);
  const engine::TrajectoryRequest request = trajectory_request_from(args, model.dof());
  engine::validate_trajectory(model, request);
  // As the server answers: payload warnings first, then the check's notes.
  pb::CheckTrajectoryResponse reply;
  if (request.payload) {
    for (const std::string& w : validate_payload(*request.payload)) reply.add_warnings(w);
  }
  Workspace ws(model);
  pb::CheckTrajectoryRequest timing;  // the timing flags as the remote command sends them
  set_timing_from(args, &timing);
  if (timing.timing() == pb::TRAJECTORY_TIMING_TIME_OPTIMAL) {
    time_optimal_reply(model, ws, timing, request, &reply);
    print_trajectory(args, model.name(), reply, out, err);
    return 0;
  }
  const engine::TrajectoryCheck check = engine::check_trajectory(model, ws, request);
  const std::optional<engine::RetimedTrajectory> retimed =
      engine::retime_trajectory(model, ws, request, check);
  rpc::to_proto(check, retimed, trajectory_detail_from(args), model.joint_names(), &reply);
  print_trajectory(args, model.name(), reply, out, err);
  return 0;
}

// ---- Safety Maps in a local database (an SQLite file or PostgreSQL) ----

constexpr const char* kDbHelp =
    "database holding robots and maps: an SQLite FILE (created if missing), or PostgreSQL as "
    "postgresql://... or 'host=... dbname=...'";
constexpr const char* kDbPasswordHelp =
    "file whose first line is the PostgreSQL password, mode 0600 (else PGPASSFILE, PGPASSWORD)";

// The store --db names, with the password of --db-password-file passed apart from the DSN.
std::unique_ptr<storage::Store> open_db(const Args& args) {
  storage::StoreOptions options;
  if (const auto file = args.get("db-password-file")) {
    options.password = storage::read_password_file(*file);
  }
  return storage::open_store(args.required("db"), std::move(options)).store;
}

const std::vector<FlagSpec>& output_flags() {
  static const std::vector<FlagSpec> flags = {
      {"db", true, false, kDbHelp},
      {"db-password-file", true, false, kDbPasswordHelp},
      {"csv", false, false, "print CSV instead of a table"},
      {"threads", true, false, "worker threads (default: every core)"},
      {"region", true, true, "ISO/TS 15066 body region for the comparison (e.g. chest)"},
      {"contact", true, false, "transient (default) or quasi_static"},
  };
  return flags;
}

std::vector<FlagSpec> map_build_flags() {
  return concat(with_model(concat(
                    map_param_flags(),
                    {
                        {"name", true, false,
                         "the robot's name in --db (default: --robot, else the URDF file's stem)"},
                        {"side", true, false, "alias of --cuboid-side"},
                        {"bounds", true, false,
                         "xmin,ymin,zmin,xmax,ymax,zmax: alias of --bounds-min with --bounds-max"},
                        {"no-progress", false, false,
                         "no progress bar (one is drawn on stderr only on a terminal)"},
                        {"json", false, false, "print JSON instead of a table"},
                    })),
                output_flags());
}

std::vector<FlagSpec> payload_map_flags() {
  return concat(
      concat({{"map", true, false, "map id (see build-map)"}}, payload_flags()),
      concat(
          {
              {"velocities", false, false, "also optimise omega_zero / omega_free at every point"},
              {"cuboid", true, true, "restrict to this cuboid id"},
              {"direction-index", true, true, "restrict to this direction index of the map"},
              {"json", false, false, "print JSON instead of a table"},
          },
          output_flags()));
}

// Counts, ids and thread numbers: non-negative ints.
int int_flag(const std::string& text, const std::string& flag) {
  return parse_integer<int>(text, "--" + flag, 0, std::numeric_limits<int>::max());
}

std::int64_t map_id_flag(const Args& args) {
  return parse_integer<std::int64_t>(args.required("map"), "--map", 1,
                                     std::numeric_limits<std::int64_t>::max());
}

exporting::Format format_of(const Args& args) {
  return output_format_from(args).json ? exporting::Format::kJson : exporting::Format::kCsv;
}

// Human output: a few columns of a table, aligned (TextTable: headers in full).
void print_columns(std::ostream& out, const exporting::Table& table,
                   const std::vector<std::string>& wanted) {
  std::vector<std::size_t> index;
  std::vector<std::string> header;
  for (const std::string& name : wanted) {
    for (std::size_t c = 0; c < table.columns.size(); ++c) {
      if (table.columns[c] == name) {
        index.push_back(c);
        header.push_back(name);
      }
    }
  }
  TextTable text(header);
  std::vector<exporting::Value> row;
  for (std::int64_t r = 0; r < table.rows; ++r) {
    row.clear();
    table.row(r, row);
    std::vector<std::string> cells;
    for (std::size_t c : index) {
      const exporting::Value& v = row[c];
      if (const double* d = std::get_if<double>(&v)) {
        cells.push_back(table_number(*d, false));
      } else if (const std::int64_t* i = std::get_if<std::int64_t>(&v)) {
        cells.push_back(std::to_string(*i));
      } else if (const std::string* t = std::get_if<std::string>(&v)) {
        cells.push_back(*t);
      } else if (const bool* b = std::get_if<bool>(&v)) {
        cells.push_back(*b ? "yes" : "no");
      } else {
        cells.push_back("-");
      }
    }
    text.row(std::move(cells));
  }
  text.print(out, false);
}

void emit(std::ostream& out, const Args& args, const exporting::Table& table,
          const std::vector<std::string>& human_columns) {
  if (args.has("csv") || args.has("json")) {
    exporting::write(out, table, format_of(args));
  } else {
    print_columns(out, table, human_columns);
  }
}

int build_map_command(const Args& args, std::ostream& out, std::ostream& err) {
  const std::unique_ptr<storage::Store> store = open_db(args);
  engine::Service service(*store);
  const engine::RobotSpec spec = robot_spec(args);
  const engine::Robot robot = service.register_robot(spec);
  err << added_name_note(spec.name, robot.record.id, robot.record.name);
  print_warnings(*robot.model, err);
  MapParams params;
  if (args.has("samples")) params.samples = int_flag(*args.get("samples"), "samples");
  if (const auto seed = args.integer<std::uint64_t>("seed", 0, UINT64_MAX)) params.seed = *seed;
  if (args.has("cuboid-side") && args.has("side"))
    throw UsageError("give one of --cuboid-side and its alias --side");
  if (const auto side = args.number(args.has("side") ? "side" : "cuboid-side"))
    params.cuboid_side_m = *side;
  if (args.has("direction")) {
    params.directions.clear();
    for (const std::string& d : args.all("direction"))
      params.directions.push_back(parse_numbers(d, "--direction", 3));
  }
  params.p_ER = vec3(args, "reference-point", Vec3::Zero());
  if (args.has("bounds") && (args.has("bounds-min") || args.has("bounds-max"))) {
    throw UsageError("give --bounds-min with --bounds-max, or their alias --bounds, not both");
  }
  if (args.has("bounds-min") != args.has("bounds-max"))
    throw UsageError("give --bounds-min and --bounds-max together");
  if (const auto b = args.numbers("bounds", 6)) {
    params.bounds = Eigen::AlignedBox3d(Vec3(b->head<3>()), Vec3(b->tail<3>()));
  } else if (args.has("bounds-min")) {
    params.bounds = Eigen::AlignedBox3d(vec3(args, "bounds-min", Vec3::Zero()),
                                        vec3(args, "bounds-max", Vec3::Zero()));
  }
  const BuildRefinement refine = refinement_from(args);
  BuildControl control;
  if (args.has("threads")) control.threads = int_flag(*args.get("threads"), "threads");
  ProgressBar bar(err, !args.has("no-progress"));
  if (bar.drawing()) {
    control.progress = [&bar](BuildPhase phase, double f) {
      bar.draw(phase == BuildPhase::kSampling ? "building" : "refining", f);
    };
  }
  const engine::MapHandle handle = service.build_map(robot.record.id, params, control, refine);
  bar.end_line();
  err << "map " << handle.record.id << " of robot '" << robot.record.name
      << "': " << handle.map->size() << " samples in " << handle.map->cuboids.size() << " cuboids"
      << (handle.refinement
              ? ", " + std::to_string(handle.refinement->cells.size()) + " cells refined"
              : "")
      << (handle.existed ? " (already stored)" : " (built and stored)") << "\n";
  IsoOptions iso{args.all("region"), contact_from(args)};
  std::vector<std::string> columns = {"cuboid_id",
                                      "ix",
                                      "iy",
                                      "iz",
                                      "direction_index",
                                      "count",
                                      "reflected_mass_kg_median",
                                      "omega_zero_mps_median",
                                      "omega_free_mps_median"};
  if (handle.refinement) {
    columns.insert(columns.end(), {"reflected_mass_kg_max", "reflected_mass_kg_refined_max",
                                   "omega_free_mps_refined_max"});
  }
  emit(out, args, exporting::cuboid_summary_table(*handle.map, iso, handle.refinement.get()),
       columns);
  return 0;
}

PayloadMapOptions payload_map_options(const Args& args) {
  PayloadMapOptions options;
  options.velocities = args.has("velocities");
  for (const std::string& c : args.all("cuboid")) options.cuboids.push_back(int_flag(c, "cuboid"));
  for (const std::string& d : args.all("direction-index"))
    options.directions.push_back(int_flag(d, "direction-index"));
  options.iso = IsoOptions{args.all("region"), contact_from(args)};
  if (args.has("threads")) options.threads = int_flag(*args.get("threads"), "threads");
  return options;
}

Payload required_payload(const Args& args) {
  std::optional<Payload> payload = payload_from(args);
  if (!payload) throw UsageError("flag --payload-mass is required");
  payload->points = points_from(args);
  return *payload;
}

int payload_map_command(const Args& args, std::ostream& out, std::ostream& err) {
  const std::unique_ptr<storage::Store> store = open_db(args);
  engine::Service service(*store);
  const std::int64_t map_id = map_id_flag(args);
  const ValidatedPayload payload(required_payload(args));
  print_model_warnings(payload.warnings, err);
  const engine::MapHandle handle = service.get_map(map_id);
  const PayloadMapOptions options = payload_map_options(args);
  const PayloadMapResult result = service.payload_on_map(handle, payload, options);
  // The reply the server would give, printed by the same writer as `payload`.
  pb::UpdatePayloadResponse reply;
  for (const std::string& w : payload.warnings) reply.add_warnings(w);
  rpc::to_proto(handle.record, handle.map.get(), reply.mutable_map());
  reply.set_mass_matrix_evaluations(result.mass_matrix_evaluations);
  for (const PayloadCell& cell : result.cells) rpc::to_proto(cell, reply.add_cells());
  print_payload_table(reply, options.velocities, output_format_from(args), out);
  return 0;
}

int regions_command(const Args& args, std::ostream& out, std::ostream&) {
  pb::ListBodyRegionsResponse reply;
  rpc::to_proto(body_regions(), &reply);
  print_body_regions(reply, output_format_from(args), out);
  return 0;
}

// Every sample of a stored map, streamed row by row (millions of rows are never held as text).
std::vector<FlagSpec> samples_flags() {
  return {
      {"db", true, false, kDbHelp},
      {"db-password-file", true, false, kDbPasswordHelp},
      {"map", true, false, "map id (see build-map)"},
      {"csv", false, false, "CSV (the default)"},
      {"json", false, false, "one JSON document: {\"table\", \"columns\", \"rows\"}"},
      {"out", true, false, "file to write (default: stdout)"},
  };
}

int samples_command(const Args& args, std::ostream& out, std::ostream& err) {
  const std::unique_ptr<storage::Store> store = open_db(args);
  engine::Service service(*store);
  const engine::MapHandle handle = service.get_map(map_id_flag(args));
  const engine::Robot robot = service.robot(handle.record.robot_id);
  const exporting::Table table = exporting::sample_table(*handle.map, robot.model.get());
  const std::optional<std::string> path = args.get("out");
  write_table_output(out, table, format_of(args), path);
  if (path) {
    err << "wrote " << table.rows << " rows (" << handle.map->size() << " samples x "
        << handle.map->num_directions() << " directions) to " << *path << "\n";
  }
  return 0;
}

std::vector<FlagSpec> plot_flags() {
  std::vector<FlagSpec> flags = payload_map_flags();
  std::erase_if(flags, [](const FlagSpec& f) { return f.name == "csv" || f.name == "json"; });
  flags.push_back({"out", true, false, "SVG file to write"});
  flags.push_back({"grid", false, false, "draw the cuboid grid projections instead"});
  flags.push_back({"figure", true, false,
                   "grid colour: allowed_velocity (needs --region and a payload), "
                   "reflected_mass, omega_free or omega_zero (default reflected_mass)"});
  return flags;
}

int plot_command(const Args& args, std::ostream& /*out*/, std::ostream& err) {
  const std::unique_ptr<storage::Store> store = open_db(args);
  engine::Service service(*store);
  const std::int64_t map_id = map_id_flag(args);
  const engine::MapHandle handle = service.get_map(map_id);
  const SafetyMap& map = *handle.map;
  const std::string robot_name = service.robot(handle.record.robot_id).record.name;
  const int direction = args.has("direction-index")
                            ? int_flag(args.all("direction-index").front(), "direction-index")
                            : 0;
  if (direction >= map.num_directions()) {
    throw InvalidInput("direction-index " + std::to_string(direction) +
                       " does not exist; the map has " + std::to_string(map.num_directions()) +
                       " directions");
  }
  const std::string u_label =
      exporting::direction_label(map.params.directions[static_cast<std::size_t>(direction)]);
  std::optional<Payload> payload = payload_from(args);
  std::string svg;
  if (args.has("grid")) {
    exporting::GridPlot plot;
    const std::string figure = args.get("figure").value_or("reflected_mass");
    if (figure == "allowed_velocity") {
      if (!payload || args.all("region").empty()) {
        throw UsageError("--figure allowed_velocity needs a payload and --region");
      }
      payload->points = points_from(args);
      PayloadMapOptions options = payload_map_options(args);
      options.cuboids.clear();
      options.directions = {direction};
      const PayloadMapResult result = service.payload_on_map(map_id, *payload, options);
      plot.values = exporting::allowed_velocity_values(
          map, result, direction, "tip", args.all("region").front(), exporting::Statistic::kMedian);
      plot.reduce = exporting::Reduce::kMin;
    } else {
      const exporting::MapFigure f =
          figure == "reflected_mass" ? exporting::MapFigure::kReflectedMass
          : figure == "omega_free"   ? exporting::MapFigure::kOmegaFree
          : figure == "omega_zero"   ? exporting::MapFigure::kOmegaZero
                                     : throw UsageError("--figure: '" + figure + "' is unknown");
      plot.values = exporting::map_cuboid_values(map, direction, f, exporting::Statistic::kMedian);
      plot.reduce = f == exporting::MapFigure::kReflectedMass ? exporting::Reduce::kMax
                                                              : exporting::Reduce::kMin;
    }
    plot.title = plot.values.label;
    if (plot.title.find("u = ") == std::string::npos) plot.title += ", u = " + u_label;
    plot.subtitle = robot_name + ", map " + std::to_string(map_id);
    svg = exporting::grid_projections_svg(map, plot);
  } else {
    if (!args.has("cuboid")) throw UsageError("flag --cuboid is required (or use --grid)");
    const int cuboid = int_flag(args.all("cuboid").front(), "cuboid");
    exporting::CuboidFigure figure;
    figure.robot_name = robot_name;
    figure.cuboid = cuboid;
    figure.direction_label = u_label;
    figure.payload_free = exporting::map_series(map, cuboid, direction);
    if (payload) {
      payload->points = points_from(args);
      PayloadMapOptions options = payload_map_options(args);
      options.cuboids = {cuboid};
      options.directions = {direction};
      options.keep_samples = true;
      const PayloadMapResult result = service.payload_on_map(map_id, *payload, options);
      for (const PointSummary& p : result.cells.front().points) {
        figure.payload_points.push_back({p.name, p.sample_mass_kg, p.sample_velocity_mps});
      }
      figure.payload_mass_kg = payload->mass_kg;
    }
    figure.velocities_at_points = args.has("velocities");
    figure.iso_regions = args.all("region");
    figure.contacts = pressure_contacts_from(args);
    figure.contact = contact_from(args);
    const exporting::SafetyMapPlot plot = exporting::cuboid_plot(figure);
    svg = exporting::safety_map_svg(plot);
  }
  const std::string path = args.required("out");
  std::ofstream file(path, std::ios::binary);
  if (!file) throw InvalidInput("--out: cannot write '" + path + "'");
  file << svg;
  err << "wrote " << path << " (" << svg.size() << " bytes)\n";
  return 0;
}

std::vector<FlagSpec> minimize_mass_flags() {
  return with({
      {"u", true, false, "x,y,z: direction of the reflected mass (base axes), required"},
      {"point", true, false, "x,y,z: point on the tip body (tip axes; default the tip origin)"},
      {"region", true, false, "ISO/TS 15066 body region for the safe velocity (default chest)"},
      {"contact", true, false, "transient (default) or quasi_static"},
      {"position-tol", true, false, "tool position tolerance in m (default 1e-6)"},
      {"orientation-tol", true, false, "tool orientation tolerance in rad (default 1e-6)"},
  });
}

// Lowest reflected mass over the self-motion of a redundant arm, tool pose held.
// Every robot and map of one database copied into another (e.g. an SQLite file into
// PostgreSQL), each map's checksum verified; a second run copies nothing and verifies again.
int migrate_command(const Args& args, std::ostream& out, std::ostream& err) {
  const auto open = [&](const char* flag, const char* password_flag, bool read_only) {
    storage::StoreOptions options;
    options.read_only = read_only;
    if (const auto file = args.get(password_flag)) {
      options.password = storage::read_password_file(*file);
    }
    return storage::open_store(args.required(flag), std::move(options));
  };
  const storage::OpenedStore from = open("from", "from-password-file", true);
  const storage::OpenedStore to = open("to", "to-password-file", false);
  err << "copying " << from.location.display << " into " << to.location.display << "\n";
  const storage::StoreCopyReport report = storage::copy_store(
      *from.store, *to.store, [&](const std::string& line) { err << line << "\n"; });
  out << "robots: " << report.robots_copied << " copied, " << report.robots_present
      << " present; maps: " << report.maps_copied << " copied, " << report.maps_present
      << " present; every map's checksum verified\n";
  return 0;
}

int minimize_mass_command(const Args& args, std::ostream& out, std::ostream& err) {
  const Model model = load_robot(args);
  print_warnings(model, err);
  if (!args.has("u")) throw UsageError("flag --u is required");
  MassReductionRequest request;
  request.u = unit_direction(vec3(args, "u", Vec3::UnitX()), "u");
  request.p_EP = vec3(args, "point", Vec3::Zero());
  request.region = args.get("region").value_or("chest");
  request.contact = contact_from(args);
  MassReductionOptions options;
  if (const auto tol = args.number("position-tol")) options.position_tolerance_m = *tol;
  if (const auto tol = args.number("orientation-tol")) options.orientation_tolerance_rad = *tol;
  for (const VecX& q : configurations_from(args, model.dof())) {
    request.q0 = q;
    const MassReduction r = minimize_reflected_mass(model, request, options);
    JsonWriter json;
    json.begin_object();
    json.key("q_before").vector(q);
    json.key("q_after").vector(r.q);
    json.key("reflected_mass_before_kg").value(r.mass_before_kg);
    json.key("reflected_mass_after_kg").value(r.mass_after_kg);
    json.key("position_error_m").value(r.position_error_m);
    json.key("orientation_error_rad").value(r.orientation_error_rad);
    json.key("region").value(request.region);
    json.key("safe_velocity_before_mps").value(r.safe_before.v_max_m_per_s);
    json.key("safe_velocity_after_mps").value(r.safe_after.v_max_m_per_s);
    json.key("safe_velocity_gain_mps").value(r.safe_velocity_gain_mps);
    json.end_object();
    if (args.has("json")) {
      out << json.str() << "\n";
    } else {
      out << "reflected mass " << r.mass_before_kg << " kg -> " << r.mass_after_kg
          << " kg; safe velocity (" << request.region << ") " << r.safe_before.v_max_m_per_s
          << " -> " << r.safe_after.v_max_m_per_s << " m/s; pose error " << r.position_error_m
          << " m, " << r.orientation_error_rad << " rad\n";
    }
  }
  return 0;
}

// One view of a stored map: the same request, reply and CSV as `safetymap map --view`.
std::vector<FlagSpec> map_flags() {
  return concat(
      {
          {"db", true, false, kDbHelp},
          {"db-password-file", true, false, kDbPasswordHelp},
          {"map", true, false, "map id (see build-map)"},
          {"direction-index", true, true, "a direction index the view covers (default all)"},
          {"region", true, true, "ISO/TS 15066 body region, e.g. hand_fingers"},
          {"contact", true, false, "transient (default) or quasi_static"},
          {"json", false, false, "print the reply as JSON (as `safetymap map --json` does)"},
      },
      view_flags());
}

int map_command(const Args& args, std::ostream& out, std::ostream& /*err*/) {
  if (!args.has("view"))
    throw UsageError("--view: required (local map prints one view; the cuboids: build-map)");
  namespace pb = ::safetymap::v1;
  pb::GetMapRequest request;
  const std::int64_t map_id = map_id_flag(args);
  request.mutable_map()->set_map_id(map_id);
  for (const std::string& d : args.all("direction-index")) {
    request.add_directions(parse_integer<std::int32_t>(d, "--direction-index", 0,
                                                       std::numeric_limits<std::int32_t>::max()));
  }
  for (const std::string& r : args.all("region")) request.add_regions(r);
  request.set_contact(rpc::to_proto(contact_from(args)));
  add_view(args, request);
  const engine::MapViewRequest view = rpc::view_from_proto(request);
  const std::unique_ptr<storage::Store> store = open_db(args);
  engine::Service service(*store);
  const engine::MapHandle handle = service.get_map_figures(map_id, view);
  pb::GetMapResponse response;
  rpc::to_proto(handle.record, handle.map.get(), response.mutable_map());
  rpc::to_proto(engine::map_view(*handle.map, handle.refinement.get(), view, nullptr,
                                 handle.figure_columns.get()),
                response.mutable_view());
  if (args.has("json")) {
    out << proto_json(response) << "\n";
  } else {
    print_view_csv(request, response, out);
  }
  return 0;
}

std::vector<FlagSpec> inspect_flags() {
  return with({
      {"point", true, false, "x,y,z: point on the tip body for the reflected mass (tip axes)"},
      {"u", true, false, "x,y,z: direction of the reflected mass (base axes)"},
      {"joints", false, false,
       "print the chain's joints instead (limits after overrides, as `robots --robot` "
       "prints them)"},
  });
}

std::vector<FlagSpec> check_trajectory_flags() {
  return with_trajectory_model(
      concat(trajectory_flags(), {{"json", false, false, "print the reply as JSON"},
                                  {"csv", false, false, "print the samples as CSV"}}));
}

std::vector<FlagSpec> regions_flags() {
  return {{"json", false, false, "print the reply as JSON"},
          {"csv", false, false, "print CSV instead of a table"}};
}

std::vector<FlagSpec> migrate_flags() {
  return {{"from", true, false, "the source database (opened read-only): " + std::string(kDbHelp)},
          {"to", true, false, "the target database: " + std::string(kDbHelp)},
          {"from-password-file", true, false, kDbPasswordHelp},
          {"to-password-file", true, false, kDbPasswordHelp}};
}

// The SQLite files that --db or --to name and that do not exist before the command runs: a
// command that fails removes them (with their journal files), so it leaves no new database.
class NewDatabaseFiles {
 public:
  explicit NewDatabaseFiles(const Args& args) {
    for (const char* flag : {"db", "to"}) {
      const auto spec = args.get(flag);
      if (!spec || spec->empty()) continue;
      const storage::StoreLocation location = storage::parse_store_location(*spec);
      std::error_code error;
      if (location.backend == storage::Backend::kSqlite && location.target != ":memory:" &&
          !std::filesystem::exists(std::filesystem::symlink_status(location.target, error))) {
        paths_.push_back(location.target);
      }
    }
  }
  NewDatabaseFiles(const NewDatabaseFiles&) = delete;
  NewDatabaseFiles& operator=(const NewDatabaseFiles&) = delete;
  ~NewDatabaseFiles() {
    for (const std::string& path : paths_) {
      for (const char* suffix : {"", "-wal", "-shm", "-journal"}) {
        std::error_code error;
        std::filesystem::remove(path + suffix, error);
      }
    }
  }
  void keep() { paths_.clear(); }

 private:
  std::vector<std::string> paths_;
};

}  // namespace

int run_local(const Command& c, int argc, char** argv, int first, std::ostream& out,
              std::ostream& err) {
  const std::string command = c.name;
  try {
    const Args args(c.body.flags, argc, argv, first);
    NewDatabaseFiles new_databases(args);
    const int status = c.body.run(args, out, err);
    if (status == 0) new_databases.keep();
    return status;
  } catch (const UsageError& e) {
    err << "safetymap local " << command << ": " << e.what() << "\n";
    return 2;
  } catch (const InvalidInput& e) {
    err << "safetymap local " << command << ": invalid input: " << e.what() << "\n";
    return 1;
  } catch (const NotApplicable& e) {
    err << "safetymap local " << command << ": not applicable: " << e.what() << "\n";
    return 1;
  } catch (const engine::NotFound& e) {
    err << "safetymap local " << command << ": not found: " << e.what() << "\n";
    return 1;
  } catch (const storage::StorageError& e) {
    err << "safetymap local " << command << ": storage: " << e.what() << "\n";
    return 1;
  }
}

namespace local {
CommandBody inspect() {
  return {inspect_flags(), client::inspect};
}
CommandBody query() {
  return {query_flags(), client::query};
}
CommandBody check_trajectory() {
  return {check_trajectory_flags(), check_trajectory_command};
}
CommandBody build_map() {
  return {map_build_flags(), build_map_command};
}
CommandBody payload_map() {
  return {payload_map_flags(), payload_map_command};
}
CommandBody regions() {
  return {regions_flags(), regions_command};
}
CommandBody map() {
  return {map_flags(), map_command};
}
CommandBody samples() {
  return {samples_flags(), samples_command};
}
CommandBody plot() {
  return {plot_flags(), plot_command};
}
CommandBody minimize_mass() {
  return {minimize_mass_flags(), minimize_mass_command};
}
CommandBody migrate() {
  return {migrate_flags(), migrate_command};
}
}  // namespace local

}  // namespace safetymap::client
