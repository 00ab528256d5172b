#include "cli/result_json.hpp"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/util/json_util.h>

#include <cctype>
#include <map>
#include <set>
#include <stdexcept>

#include "cli/link_shapes_output.hpp"
#include "core/common/json.hpp"

namespace safetymap::client {
namespace {

void mass_value(JsonWriter& json, const ReflectedMass& mass) {
  if (mass.reachable) {
    json.value(mass.mass_kg);
  } else {
    json.null();
  }
}

// A velocity figure: its value, or null when the LP says the direction is unreachable.
void velocity_value(JsonWriter& json, const VelocityResult& result) {
  json.value(result.velocity_mps);
}

void velocity_object(JsonWriter& json, const engine::PointVelocities& v) {
  json.begin_object();
  json.key("omega_zero");
  velocity_value(json, v.modes.omega_zero);
  json.key("omega_free");
  velocity_value(json, v.modes.omega_free);
  if (v.modes.omega_axis) {
    json.key("omega_axis");
    velocity_value(json, *v.modes.omega_axis);
  }
  json.key("lever_arm");
  velocity_value(json, v.lever_arm);
  json.key("lever_arm_off_axis");
  json.value(v.lever_arm.off_axis_mps);
  json.key("pseudo_inverse");
  velocity_value(json, v.modes.pseudo_inverse);
  json.key("worst_case_component");
  velocity_value(json, v.modes.worst_case_component);
  json.end_object();
}

}  // namespace

std::string inspect_json(const std::vector<std::string>& joint_names,
                         const engine::InspectResult& result,
                         const std::vector<LinkShape>& shapes) {
  JsonWriter json;
  json.begin_object();
  json.key("dof").value(result.dof);
  json.key("joint_names").begin_array();
  for (const std::string& name : joint_names) json.value(name);
  json.end_array();
  json.key("tip_position_m").vector(result.X_WE.p);
  json.key("tip_rotation").matrix(result.X_WE.R);
  json.key("jacobian").matrix(result.J_WE);
  json.key("mass_matrix").matrix(result.M);
  if (!result.dynamics_not_applicable.empty()) {
    json.key("not_applicable").value(result.dynamics_not_applicable);
  } else {
    json.key("pseudo_kinetic_energy").matrix(result.K_pseudo);
    if (result.reflected) {
      json.key("reflected_mass_kg");
      mass_value(json, *result.reflected);
      json.key("direction_reachable").value(result.reflected->reachable);
    }
  }
  if (!shapes.empty()) link_shapes_json(shapes, json.key("link_shapes"));
  json.end_object();
  return json.str();
}

std::string query_json(const Eigen::Ref<const VecX>& q, const engine::QueryRequest& request,
                       const engine::QueryResult& result) {
  JsonWriter json;
  json.begin_object();
  json.key("q").vector(q);
  json.key("payload").value(request.payload.has_value());
  json.key("reflected_mass_kg");
  mass_value(json, result.tip_mass);
  json.key("direction_reachable").value(result.tip_mass.reachable);
  json.key("poi_reflected_mass_kg").begin_array();
  for (const ReflectedMass& m : result.point_mass) mass_value(json, m);
  json.end_array();
  json.key("method").value(std::string(to_string(result.method.method)));
  json.key("method_reflected_mass_kg");
  mass_value(json, result.method.method_mass);
  json.key("method_relative_error").value(result.method.relative_error);
  json.key("max_velocity_mps");
  velocity_object(json, result.tip);
  json.key("poi_max_velocity_mps").begin_array();
  for (const engine::PointVelocities& v : result.points) velocity_object(json, v);
  json.end_array();
  if (result.leading) {
    json.key("leading").begin_object();
    json.key("position_m").vector(result.leading->p_EP);
    json.key("reflected_mass_kg");
    mass_value(json, result.leading->mass);
    json.key("max_velocity_mps");
    velocity_object(json, result.leading->velocities);
    json.end_object();
  }
  json.key("joint_velocity_radps").begin_object();
  json.key("omega_zero").vector(result.tip.modes.omega_zero.joint_velocity);
  json.key("omega_free").vector(result.tip.modes.omega_free.joint_velocity);
  json.end_object();
  json.key("saturated_joints").begin_object();
  for (const auto& [name, r] : {std::pair{"omega_zero", &result.tip.modes.omega_zero},
                                std::pair{"omega_free", &result.tip.modes.omega_free}}) {
    json.key(name).begin_array();
    for (int index : r->saturated()) json.value(index);
    json.end_array();
  }
  json.end_object();
  bool any_region = !result.tip.regions.empty() ||
                    (result.leading && !result.leading->velocities.regions.empty());
  for (const engine::PointVelocities& v : result.points)
    any_region = any_region || !v.regions.empty();
  if (any_region) {
    json.key("safe_velocity").begin_array();
    const auto point = [&](const std::string& name, const engine::PointVelocities& v) {
      for (const engine::RegionVelocity& r : v.regions) {
        json.begin_object();
        json.key("point").value(name);
        json.key("region").value(r.region);
        json.key("permitted").value(r.limit.permitted);
        json.key("v_max_mps").value(r.limit.v_max_m_per_s);
        json.key("binding").value(std::string(to_string(r.limit.binding)));
        json.key("force_limit_n").value(r.limit.force_limit_n);
        if (r.limit.pressure_force_n) json.key("pressure_force_n").value(*r.limit.pressure_force_n);
        json.key("allowed_velocity_mps").value(r.allowed_velocity_mps);
        json.key("robot_faster").value(r.robot_faster);
        if (!r.limit.note.empty()) json.key("note").value(r.limit.note);
        json.end_object();
      }
    };
    point("tip", result.tip);
    for (std::size_t p = 0; p < result.points.size(); ++p) {
      point(request.points[p].name, result.points[p]);
    }
    if (result.leading) point(std::string(kLeadingPointName), result.leading->velocities);
    json.end_array();
  }
  if (request.qd) {
    json.key("links").begin_array();
    for (const engine::LinkPointFigures& point : result.links) {
      const engine::LinkPointSpeed& f = point.figures;
      json.begin_object();
      json.key("link").value(point.link);
      json.key("point").value(point.point);
      json.key("position_m").vector(f.position_m);
      json.key("speed_mps").value(f.speed_mps);
      json.key("direction");
      f.u ? json.vector(*f.u) : json.null();
      json.key("reflected_mass_kg");
      f.mass ? mass_value(json, *f.mass) : void(json.null());
      json.key("permitted_mps");
      f.permitted_mps ? json.value(*f.permitted_mps) : json.null();
      json.key("region").value(point.region);
      json.key("binding").value(f.permitted_mps ? std::string(to_string(f.binding)) : "");
      json.key("ratio").value(f.ratio);
      if (f.centre_still) json.key("centre_still").value(true);
      json.end_object();
    }
    json.end_array();
    json.key("limiting");
    if (result.limiting) {
      const engine::LinkPointFigures& point = result.links[*result.limiting];
      json.begin_object();
      json.key("link").value(point.link);
      json.key("point").value(point.point);
      json.key("region").value(point.region);
      json.key("binding").value(std::string(to_string(point.figures.binding)));
      json.key("ratio").value(point.figures.ratio);
      json.end_object();
    } else {
      json.null();
    }
  }
  json.end_object();
  return json.str();
}

std::string proto_json(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  if (!google::protobuf::util::MessageToJsonString(message, &out, options).ok()) {
    throw std::runtime_error("cannot print the reply as JSON");
  }
  return out;
}

namespace {

// "BindingLimit" -> "BINDING_LIMIT_".
std::string enum_prefix(const std::string& camel) {
  std::string out;
  for (std::size_t i = 0; i < camel.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(camel[i]);
    if (i > 0 && std::isupper(c)) out += '_';
    out += static_cast<char>(std::toupper(c));
  }
  return out + "_";
}

// Every enum value reachable from the message type: "\"BINDING_LIMIT_FORCE\"" -> "\"force\"".
void collect_enum_spellings(const google::protobuf::Descriptor* type,
                            std::set<const google::protobuf::Descriptor*>& seen,
                            std::map<std::string, std::string>& spellings) {
  if (!seen.insert(type).second) return;
  for (int f = 0; f < type->field_count(); ++f) {
    const google::protobuf::FieldDescriptor* field = type->field(f);
    if (const google::protobuf::EnumDescriptor* e = field->enum_type()) {
      const std::string prefix = enum_prefix(e->name());
      for (int v = 0; v < e->value_count(); ++v) {
        std::string name = e->value(v)->name();
        if (name.starts_with(prefix)) name = name.substr(prefix.size());
        for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
        spellings["\"" + e->value(v)->name() + "\""] = "\"" + name + "\"";
      }
    }
    if (const google::protobuf::Descriptor* m = field->message_type()) {
      collect_enum_spellings(m, seen, spellings);
    }
  }
}

}  // namespace

std::string proto_json_plain_enums(const google::protobuf::Message& message) {
  std::set<const google::protobuf::Descriptor*> seen;
  std::map<std::string, std::string> spellings;
  collect_enum_spellings(message.GetDescriptor(), seen, spellings);
  const std::string json = proto_json(message);
  // An enum value is a whole JSON string; inside another string its quotes would be escaped.
  std::string out;
  out.reserve(json.size());
  for (std::size_t i = 0; i < json.size();) {
    if (json[i] == '"' && (i == 0 || json[i - 1] != '\\')) {
      const std::size_t end = json.find('"', i + 1);
      if (end != std::string::npos) {
        const std::string quoted = json.substr(i, end - i + 1);
        if (const auto it = spellings.find(quoted); it != spellings.end()) {
          out += it->second;
          i = end + 1;
          continue;
        }
      }
    }
    out += json[i++];
  }
  return out;
}

}  // namespace safetymap::client
