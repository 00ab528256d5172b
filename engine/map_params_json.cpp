#include "engine/map_params_json.hpp"

#include <limits>

#include "core/common/error.hpp"
#include "core/common/json.hpp"

namespace safetymap::engine {
namespace {

Json vec3_json(const Vec3& v) {
  return Json::array({v.x(), v.y(), v.z()});
}

[[noreturn]] void malformed(const std::string& member, const std::string& why) {
  throw InvalidInput("params_json: " + member + " " + why);
}

const Json& member(const Json& object, const std::string& name) {
  const auto it = object.find(name);
  if (it == object.end()) malformed(name, "is missing");
  return *it;
}

double number(const Json& value, const std::string& name) {
  if (!value.is_number()) malformed(name, "must be a number, not " + value.dump());
  return value.get<double>();
}

// Integers only (never through double: a 64-bit seed does not fit one).
template <typename Integer>
Integer integer(const Json& value, const std::string& name) {
  if (value.is_number_unsigned()) {
    const auto v = value.get<std::uint64_t>();
    if (v <= static_cast<std::uint64_t>(std::numeric_limits<Integer>::max())) {
      return static_cast<Integer>(v);
    }
  } else if (value.is_number_integer()) {
    const auto v = value.get<std::int64_t>();
    if (v >= 0 && static_cast<std::uint64_t>(v) <=
                      static_cast<std::uint64_t>(std::numeric_limits<Integer>::max())) {
      return static_cast<Integer>(v);
    }
  }
  malformed(name, "must be a non-negative integer that fits, not " + value.dump());
}

Vec3 vec3(const Json& value, const std::string& name) {
  if (!value.is_array() || value.size() != 3)
    malformed(name, "must be [x, y, z], not " + value.dump());
  return {number(value[0], name + "[0]"), number(value[1], name + "[1]"),
          number(value[2], name + "[2]")};
}

}  // namespace

std::string map_params_json(const MapParams& params, const BuildRefinement& refine) {
  Json out = Json::object();
  out["cuboid_side_m"] = params.cuboid_side_m;
  out["samples"] = params.samples;
  out["seed"] = params.seed;
  out["reference_point_m"] = vec3_json(params.p_ER);
  out["directions"] = Json::array();
  for (const Vec3& d : params.directions) out["directions"].push_back(vec3_json(d));
  if (params.bounds) {
    out["bounds_min_m"] = vec3_json(params.bounds->min());
    out["bounds_max_m"] = vec3_json(params.bounds->max());
  }
  if (refine.enabled) {
    Json& r = out["refine"] = Json::object();
    r["starts"] = refine.starts;
    r["cuboids"] = refine.cuboids.empty() ? Json("all") : Json(refine.cuboids);
  }
  return json_text(out);
}

StoredMapParams map_params_from_json(const std::string& text) {
  const Json doc = parse_json(text, "params_json");
  if (!doc.is_object()) malformed("document", "must be an object, not " + doc.dump());
  StoredMapParams out;
  MapParams& p = out.params;
  p.cuboid_side_m = number(member(doc, "cuboid_side_m"), "cuboid_side_m");
  p.samples = integer<std::int64_t>(member(doc, "samples"), "samples");
  p.seed = integer<std::uint64_t>(member(doc, "seed"), "seed");
  p.p_ER = vec3(member(doc, "reference_point_m"), "reference_point_m");
  const Json& directions = member(doc, "directions");
  if (!directions.is_array()) malformed("directions", "must be an array, not " + directions.dump());
  p.directions.clear();
  for (std::size_t d = 0; d < directions.size(); ++d) {
    p.directions.push_back(vec3(directions[d], "directions[" + std::to_string(d) + "]"));
  }
  if (doc.contains("bounds_min_m") || doc.contains("bounds_max_m")) {
    p.bounds = Eigen::AlignedBox3d(vec3(member(doc, "bounds_min_m"), "bounds_min_m"),
                                   vec3(member(doc, "bounds_max_m"), "bounds_max_m"));
  }
  if (const auto refine = doc.find("refine"); refine != doc.end()) {
    if (!refine->is_object()) malformed("refine", "must be an object, not " + refine->dump());
    out.refine.enabled = true;
    out.refine.starts = integer<int>(member(*refine, "starts"), "refine.starts");
    const Json& cuboids = member(*refine, "cuboids");
    if (cuboids.is_array()) {
      for (std::size_t i = 0; i < cuboids.size(); ++i) {
        out.refine.cuboids.push_back(
            integer<int>(cuboids[i], "refine.cuboids[" + std::to_string(i) + "]"));
      }
    } else if (cuboids != "all") {
      malformed("refine.cuboids", "must be \"all\" or an array of ids, not " + cuboids.dump());
    }
  }
  return out;
}

}  // namespace safetymap::engine
