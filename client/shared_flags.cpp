#include "client/shared_flags.hpp"

#include <fstream>

#include "core/common/error.hpp"
#include "engine/query.hpp"

namespace safetymap::client {

const std::vector<FlagSpec>& payload_flags() {
  static const std::vector<FlagSpec> flags = {
      {"payload-mass", true, false, "payload mass (kg)"},
      {"payload-com", true, false, "payload centre of mass x,y,z (m, tip axes)"},
      {"payload-inertia", true, false, "ixx,iyy,izz,ixy,ixz,iyz about the centre of mass (kg m^2)"},
      {"poi", true, true, "[NAME=]x,y,z: point of interest on the payload (m, tip axes)"},
  };
  return flags;
}

std::optional<Payload> payload_from(const Args& args) {
  const bool any =
      args.has("payload-mass") || args.has("payload-com") || args.has("payload-inertia");
  if (!any) return std::nullopt;
  if (!args.has("payload-mass")) throw UsageError("--payload-mass is required with a payload");
  Payload payload;
  payload.mass_kg = *args.number("payload-mass");
  if (const auto c = args.numbers("payload-com", 3)) payload.p_ECm = *c;
  if (const auto I = args.numbers("payload-inertia", 6)) {
    payload.I_Cm_E = inertia_from_components((*I)[0], (*I)[1], (*I)[2], (*I)[3], (*I)[4], (*I)[5]);
  }
  return payload;
}

std::vector<PointOfInterest> points_from(const Args& args) {
  std::vector<PointOfInterest> points;
  for (const std::string& text : args.all("poi")) {
    const auto eq = text.find('=');
    const std::string name =
        eq == std::string::npos ? "poi" + std::to_string(points.size()) : text.substr(0, eq);
    const std::string xyz = eq == std::string::npos ? text : text.substr(eq + 1);
    points.push_back({name, parse_numbers(xyz, "--poi", 3)});
  }
  return points;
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
  std::ifstream file(path);
  if (!file) throw UsageError("--q-file: cannot read '" + path + "'");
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

}  // namespace safetymap::client
