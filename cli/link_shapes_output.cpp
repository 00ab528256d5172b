#include "cli/link_shapes_output.hpp"

#include <ostream>

#include "cli/text_table.hpp"
#include "rpc/convert.hpp"

namespace safetymap::client {

namespace pb = ::safetymap::v1;

namespace {

std::string numbers_cell(const std::vector<double>& values) {
  std::string out;
  for (const double v : values) out += (out.empty() ? "" : ",") + table_number(v, false);
  return out;
}

std::vector<double> size_of(const pb::LinkShape& s) {
  if (s.kind() == "box") return {s.box_size_m().x(), s.box_size_m().y(), s.box_size_m().z()};
  if (s.kind() == "cylinder") return {s.radius_m(), s.length_m()};
  if (s.kind() == "hull") return {};
  return {s.radius_m()};
}

google::protobuf::RepeatedPtrField<pb::LinkShape> as_proto(const std::vector<LinkShape>& shapes) {
  google::protobuf::RepeatedPtrField<pb::LinkShape> out;
  for (const LinkShape& shape : shapes) rpc::to_proto(shape, out.Add());
  return out;
}

}  // namespace

void print_link_shapes(const google::protobuf::RepeatedPtrField<pb::LinkShape>& shapes,
                       std::ostream& out) {
  if (shapes.empty()) return;
  bool hulls = false;
  for (const pb::LinkShape& s : shapes) hulls = hulls || s.kind() == "hull";
  std::vector<std::string> columns = {"link",   "shape",  "kind",
                                      "source", "size_m", "origin_or_segment_m"};
  if (hulls) columns.push_back("mesh");
  TextTable table(columns);
  for (const pb::LinkShape& s : shapes) {
    const std::vector<double> where =
        s.kind() == "capsule"
            ? std::vector<double>(s.segment_m().begin(), s.segment_m().end())
            : std::vector<double>{s.origin_m().x(), s.origin_m().y(), s.origin_m().z()};
    std::vector<std::string> row = {
        s.link(), s.name(), s.kind(), s.source(), numbers_cell(size_of(s)), numbers_cell(where)};
    if (hulls) {
      row.push_back(s.kind() != "hull"
                        ? ""
                        : s.path() + ": " + std::to_string(s.vertices_m_size() / 3) + " of " +
                              std::to_string(s.mesh_hull_vertices()) + " hull vertices, grows " +
                              table_number(s.growth_m(), false) + " m, volume x" +
                              table_number(s.volume_ratio(), false));
    }
    table.row(row);
  }
  out << "\n";
  table.print(out, false);
}

void print_unread_meshes(const google::protobuf::RepeatedPtrField<pb::UnreadMesh>& meshes,
                         std::ostream& out) {
  if (meshes.empty()) return;
  out << "\n";
  for (const pb::UnreadMesh& m : meshes) {
    out << "unread mesh: " << unread_mesh_message({m.link(), m.collision(), m.path(), m.reason()})
        << "\n";
  }
}

void print_unread_meshes(const std::vector<UnreadMesh>& meshes, std::ostream& out) {
  google::protobuf::RepeatedPtrField<pb::UnreadMesh> proto;
  rpc::to_proto(meshes, &proto);
  print_unread_meshes(proto, out);
}

void print_link_shapes(const std::vector<LinkShape>& shapes, std::ostream& out) {
  print_link_shapes(as_proto(shapes), out);
}

void link_shapes_json(const std::vector<LinkShape>& shapes, JsonWriter& json) {
  json.begin_array();
  for (const pb::LinkShape& s : as_proto(shapes)) {
    json.begin_object();
    json.key("link").value(s.link());
    json.key("name").value(s.name());
    json.key("kind").value(s.kind());
    json.key("source").value(s.source());
    if (s.kind() == "capsule") {
      json.key("segment_m").begin_array();
      for (const double v : s.segment_m()) json.value(v);
      json.end_array();
    } else {
      json.key("origin_m").vector(Vec3(s.origin_m().x(), s.origin_m().y(), s.origin_m().z()));
      json.key("origin_rpy_rad")
          .vector(Vec3(s.origin_rpy_rad().x(), s.origin_rpy_rad().y(), s.origin_rpy_rad().z()));
    }
    if (s.kind() == "box") {
      json.key("box_size_m")
          .vector(Vec3(s.box_size_m().x(), s.box_size_m().y(), s.box_size_m().z()));
    } else if (s.kind() == "hull") {
      json.key("path").value(s.path());
      json.key("vertices_m").begin_array();
      for (const double v : s.vertices_m()) json.value(v);
      json.end_array();
      json.key("mesh_hull_vertices").value(s.mesh_hull_vertices());
      json.key("growth_m").value(s.growth_m());
      json.key("volume_ratio").value(s.volume_ratio());
    } else {
      json.key("radius_m").value(s.radius_m());
    }
    if (s.kind() == "cylinder") json.key("length_m").value(s.length_m());
    json.end_object();
  }
  json.end_array();
}

}  // namespace safetymap::client
