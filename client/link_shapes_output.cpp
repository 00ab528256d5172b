#include "client/link_shapes_output.hpp"

#include <ostream>

#include "client/text_table.hpp"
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
  TextTable table({"link", "shape", "kind", "source", "size_m", "origin_or_segment_m"});
  for (const pb::LinkShape& s : shapes) {
    const std::vector<double> where =
        s.kind() == "capsule"
            ? std::vector<double>(s.segment_m().begin(), s.segment_m().end())
            : std::vector<double>{s.origin_m().x(), s.origin_m().y(), s.origin_m().z()};
    table.row(
        {s.link(), s.name(), s.kind(), s.source(), numbers_cell(size_of(s)), numbers_cell(where)});
  }
  out << "\n";
  table.print(out, false);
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
    } else {
      json.key("radius_m").value(s.radius_m());
    }
    if (s.kind() == "cylinder") json.key("length_m").value(s.length_m());
    json.end_object();
  }
  json.end_array();
}

}  // namespace safetymap::client
