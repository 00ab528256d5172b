#include "cli/flags/shared_flags.hpp"

#include <array>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "core/common/error.hpp"
#include "core/model/mesh_hull.hpp"
#include "engine/query.hpp"

namespace safetymap::client {

const std::vector<FlagSpec>& payload_flags() {
  static const std::vector<FlagSpec> flags = {
      {"payload-mass", true, false, "payload mass (kg)"},
      {"payload-com", true, false, "payload centre of mass x,y,z (m, tip axes)"},
      {"payload-inertia", true, false, "ixx,iyy,izz,ixy,ixz,iyz about the centre of mass (kg m^2)"},
      {"poi", true, true,
       "[NAME=]x,y,z[@LOCATION:AREA_CM2]: point of interest on the payload (m, tip axes), with "
       "the body location it may strike and the contact area (ISO/TS 15066 Table A.2)"},
      {"payload-box", true, false,
       "cx,cy,cz,hx,hy,hz[,roll,pitch,yaw]: the payload's shape, a box by centre and "
       "half-extents (m, tip axes), rotated by URDF rpy (rad)"},
      {"payload-cylinder", true, false,
       "cx,cy,cz,ax,ay,az,radius,half_length: the payload's shape, a cylinder (m, tip axes)"},
      {"payload-sphere", true, false,
       "cx,cy,cz,radius: the payload's shape, a sphere (m, tip axes)"},
      {"payload-hull", true, false,
       "x1,y1,z1,x2,y2,z2,...: the payload's shape, the convex hull of points (m, tip axes)"},
      {"payload-contact", true, false,
       "LOCATION:AREA_CM2: the contact of the shape's leading point (needs a shape)"},
  };
  return flags;
}

namespace {

constexpr std::array<const char*, 4> kShapeFlags = {"payload-box", "payload-cylinder",
                                                    "payload-sphere", "payload-hull"};

// LOCATION:AREA_CM2, e.g. sternum:2.5.
PressureContact contact_from_text(const std::string& text, const std::string& flag) {
  const auto colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == text.size()) {
    throw UsageError(flag + ": expected LOCATION:AREA_CM2 (e.g. sternum:2.5), got '" + text + "'");
  }
  // The location and the area are checked where every caller's are (validate_point).
  return {text.substr(0, colon), parse_numbers(text.substr(colon + 1), flag, 1)[0]};
}

std::optional<PayloadShape> shape_from(const Args& args) {
  std::vector<std::string> given;
  for (const char* flag : kShapeFlags) {
    if (args.has(flag)) given.push_back(std::string("--") + flag);
  }
  if (given.empty()) return std::nullopt;
  if (given.size() > 1) {
    throw UsageError("give one payload shape; got " + given[0] + " and " + given[1]);
  }
  PayloadShape shape;
  if (const auto box = args.get("payload-box")) {
    const VecX v = parse_numbers(*box, "--payload-box");
    if (v.size() != 6 && v.size() != 9) {
      throw UsageError(
          "--payload-box: expected 6 numbers cx,cy,cz,hx,hy,hz or 9 with roll,pitch,"
          "yaw; got " +
          std::to_string(v.size()));
    }
    const Mat3 R_EB = v.size() == 9 ? rotation_from_rpy(v.tail<3>()) : Mat3::Identity();
    shape.geometry = BoxShape{v.head<3>(), v.segment<3>(3), R_EB};
  } else if (const auto cylinder = args.get("payload-cylinder")) {
    const VecX v = parse_numbers(*cylinder, "--payload-cylinder", 8);
    shape.geometry = CylinderShape{v.head<3>(), v.segment<3>(3), v[6], v[7]};
  } else if (const auto sphere = args.get("payload-sphere")) {
    const VecX v = parse_numbers(*sphere, "--payload-sphere", 4);
    shape.geometry = SphereShape{v.head<3>(), v[3]};
  } else {
    const VecX v = parse_numbers(*args.get("payload-hull"), "--payload-hull");
    if (v.size() == 0 || v.size() % 3 != 0) {
      throw UsageError("--payload-hull: expected x,y,z triples; got " + std::to_string(v.size()) +
                       " numbers");
    }
    HullShape hull;
    for (Eigen::Index i = 0; i < v.size(); i += 3) hull.points_m.push_back(v.segment<3>(i));
    shape.geometry = std::move(hull);
  }
  return shape;
}

}  // namespace

std::optional<Payload> payload_from(const Args& args) {
  bool any = args.has("payload-mass") || args.has("payload-com") || args.has("payload-inertia") ||
             args.has("payload-contact");
  for (const char* flag : kShapeFlags) any = any || args.has(flag);
  if (!any) return std::nullopt;
  if (!args.has("payload-mass")) throw UsageError("--payload-mass is required with a payload");
  Payload payload;
  payload.mass_kg = *args.number("payload-mass");
  if (const auto c = args.numbers("payload-com", 3)) payload.p_ECm = *c;
  if (const auto I = args.numbers("payload-inertia", 6)) {
    payload.I_Cm_E = inertia_from_components((*I)[0], (*I)[1], (*I)[2], (*I)[3], (*I)[4], (*I)[5]);
  }
  payload.shape = shape_from(args);
  if (const auto contact = args.get("payload-contact")) {
    if (!payload.shape) {
      throw UsageError(
          "--payload-contact is the contact of the payload shape's leading point; "
          "give a shape too (--payload-box, --payload-cylinder, --payload-sphere or "
          "--payload-hull)");
    }
    payload.leading_contact = contact_from_text(*contact, "--payload-contact");
  }
  return payload;
}

std::vector<PointOfInterest> points_from(const Args& args) {
  std::vector<PointOfInterest> points;
  for (const std::string& text : args.all("poi")) {
    const auto eq = text.find('=');
    const std::string name =
        eq == std::string::npos ? "poi" + std::to_string(points.size()) : text.substr(0, eq);
    std::string xyz = eq == std::string::npos ? text : text.substr(eq + 1);
    std::optional<PressureContact> contact;
    if (const auto at = xyz.find('@'); at != std::string::npos) {
      contact = contact_from_text(xyz.substr(at + 1), "--poi " + name);
      xyz.resize(at);
    }
    points.push_back({name, parse_numbers(xyz, "--poi", 3), contact});
  }
  return points;
}

std::vector<PressureContact> pressure_contacts_from(const Args& args) {
  std::vector<PressureContact> contacts;
  for (const PointOfInterest& p : points_from(args)) {
    if (p.contact) contacts.push_back(*p.contact);
  }
  if (const auto payload = payload_from(args); payload && payload->leading_contact) {
    contacts.push_back(*payload->leading_contact);
  }
  return contacts;
}

std::vector<VecX> configurations_from(const Args& args, int dof) {
  if (args.has("q") == args.has("q-file"))
    throw UsageError("give exactly one of --q v1,v2,... and --q-file FILE");
  std::vector<VecX> qs;
  if (const auto q = args.get("q")) {
    qs.push_back(parse_numbers(*q, "--q", dof));
    return qs;
  }
  const std::string path = args.required("q-file");
  std::istringstream file(read_flag_file(path, "--q-file"));
  std::string line;
  int number = 0;
  while (std::getline(file, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos || line[0] == '#') continue;
    qs.push_back(parse_numbers(line, path + " line " + std::to_string(number), dof));
  }
  if (qs.empty()) throw UsageError("--q-file: '" + path + "' holds no configuration");
  return qs;
}

OutputFormat output_format_from(const Args& args) {
  const OutputFormat format{args.has("json"), args.has("csv")};
  if (format.json && format.csv) throw UsageError("give at most one of --json and --csv");
  return format;
}

ContactType contact_from(const Args& args) {
  const std::string contact = args.get("contact").value_or("transient");
  if (contact == "transient") return ContactType::kTransient;
  if (contact == "quasi_static") return ContactType::kQuasiStatic;
  throw UsageError("--contact: '" + contact + "' must be transient or quasi_static");
}

UpdateMethod query_method_from(const Args& args) {
  const std::optional<std::string> method = args.get("method");
  if (!method) return UpdateMethod::kExact;
  try {
    return engine::parse_query_method(*method);
  } catch (const InvalidInput& e) {
    throw UsageError(std::string("--") + e.what());
  }
}

const std::vector<FlagSpec>& map_param_flags() {
  static const std::vector<FlagSpec> flags = concat(
      {
          {"samples", true, false, "configurations drawn (default 10000)"},
          {"seed", true, false, "random seed (default 1)"},
          {"cuboid-side", true, false, "cuboid edge (m, default 0.25)"},
          {"direction", true, true, "x,y,z: a motion direction (base axes; default +-x, +-y, +-z)"},
          {"reference-point", true, false,
           "x,y,z: the binned point (m, tip axes; default the tip origin)"},
          {"bounds-min", true, false,
           "x,y,z: drop samples below (m, base axes; with --bounds-max)"},
          {"bounds-max", true, false, "x,y,z: drop samples above (m, base axes)"},
      },
      refine_flags());
  return flags;
}

std::vector<FlagSpec> concat(std::vector<FlagSpec> flags, const std::vector<FlagSpec>& more) {
  flags.insert(flags.end(), more.begin(), more.end());
  return flags;
}

std::string added_name_note(const std::string& requested, std::int64_t stored_id,
                            const std::string& stored_name) {
  if (requested == stored_name) return "";
  return "robot " + std::to_string(stored_id) + " '" + stored_name + "' now also answers to '" +
         requested +
         "': the same URDF, chain and overrides are one robot, and its maps are shared\n";
}

const std::vector<FlagSpec>& link_flags() {
  static const std::vector<FlagSpec> flags = {
      {"link-capsule", true, true,
       "LINK=RADIUS[,x1,y1,z1,x2,y2,z2]: a capsule on a link (m, link frame); default segment: "
       "the link's origin to its one child joint's origin"},
      {"link-region", true, true,
       "LINK=REGION[,REGION]: the ISO/TS 15066 body regions of a link's shapes (default: the "
       "request's regions)"},
  };
  return flags;
}

LinkOptions link_options_from(const Args& args) {
  LinkOptions out;
  for (const std::string& item : args.all("link-capsule")) {
    const auto eq = item.find('=');
    if (eq == std::string::npos || eq == 0) {
      throw UsageError("--link-capsule: '" + item + "' must be LINK=RADIUS[,x1,y1,z1,x2,y2,z2]");
    }
    const Eigen::VectorXd v = parse_numbers(item.substr(eq + 1), "--link-capsule");
    if (v.size() != 1 && v.size() != 7) {
      throw UsageError("--link-capsule: '" + item + "' has " + std::to_string(v.size()) +
                       " numbers; give RADIUS or RADIUS,x1,y1,z1,x2,y2,z2");
    }
    LinkCapsuleSpec spec{item.substr(0, eq), v[0], std::nullopt};
    if (v.size() == 7)
      spec.segment = std::array<Vec3, 2>{Vec3(v.segment<3>(1)), Vec3(v.segment<3>(4))};
    out.capsules.push_back(std::move(spec));
  }
  for (const std::string& item : args.all("link-region")) {
    const auto eq = item.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == item.size()) {
      throw UsageError("--link-region: '" + item + "' must be LINK=REGION[,REGION]");
    }
    const std::string link = item.substr(0, eq);
    if (out.regions.count(link)) {
      throw UsageError("--link-region: link '" + link + "' is given twice; list its regions once");
    }
    std::vector<std::string>& regions = out.regions[link];
    std::size_t begin = eq + 1;
    while (begin <= item.size()) {
      const std::size_t comma = std::min(item.find(',', begin), item.size());
      regions.push_back(item.substr(begin, comma - begin));
      begin = comma + 1;
    }
  }
  return out;
}

const std::vector<FlagSpec>& mesh_flags() {
  static const std::vector<FlagSpec> flags = {
      {"package-path", true, true,
       "NAME=DIR: where package://NAME/... mesh paths of the URDF point (the ROS convention)"},
      {"max-hull-vertices", true, false,
       "vertices kept of each collision mesh's convex hull (default 64, from 4 to 256); the "
       "kept hull contains the mesh and the warnings say by how much it grows"},
      {"require-shapes", false, false,
       "make a collision mesh that cannot be read an error (default: a warning, and whole-arm "
       "requests are refused until it is read or the link has a capsule)"},
  };
  return flags;
}

void read_collision_meshes_into(const Args& args, const std::string& urdf_text,
                                const std::string& urdf_path, UrdfOptions options,
                                LinkOptions& links) {
  MeshPaths paths;
  for (const std::string& item : args.all("package-path")) {
    const auto eq = item.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == item.size()) {
      throw UsageError("--package-path: '" + item + "' must be NAME=DIR");
    }
    const std::string name = item.substr(0, eq);
    const std::string dir = item.substr(eq + 1);
    std::error_code error;
    if (!std::filesystem::is_directory(dir, error)) {
      throw UsageError("--package-path: '" + item + "': '" + dir + "' is not a directory");
    }
    if (!paths.packages.emplace(name, dir).second) {
      throw UsageError("--package-path: package '" + name + "' is given twice");
    }
  }
  const int max_vertices =
      args.integer<int>("max-hull-vertices", kMinHullVertices, kMaxHullVertices)
          .value_or(kDefaultMaxHullVertices);
  if (urdf_text.find("<mesh") == std::string::npos) return;
  paths.urdf_dir = std::filesystem::path(urdf_path).parent_path().string();
  options.links = links;
  options.links.hulls.clear();
  options.links.unread_meshes.clear();
  options.limits.max_links = options.limits.max_joints = options.limits.max_xml_depth =
      options.limits.max_dof =
          std::numeric_limits<int>::max();  // the limits are the server's to check
  std::vector<MeshCollision> meshes;
  try {
    meshes = load_urdf_string(urdf_text, options).links().meshes;
  } catch (const InvalidInput&) {
    if (args.has("require-shapes")) throw;
    return;  // the same error comes where the robot is loaded
  }
  MeshReading reading = read_collision_meshes(meshes, paths, max_vertices);
  if (args.has("require-shapes") && !reading.unread.empty()) {
    std::string message = "--require-shapes: " + std::to_string(reading.unread.size()) +
                          (reading.unread.size() == 1 ? " mesh is" : " meshes are") + " not read";
    for (const UnreadMesh& mesh : reading.unread) message += "\n  " + unread_mesh_message(mesh);
    throw UsageError(message);
  }
  links.hulls = std::move(reading.hulls);
  links.unread_meshes = std::move(reading.unread);
}

std::optional<VecX> joint_velocities_from(const Args& args) {
  if (const auto qd = args.numbers("qd")) return VecX(*qd);
  return std::nullopt;
}

}  // namespace safetymap::client
