#include "storage/store_copy.hpp"

#include <utility>

namespace safetymap::storage {
namespace {

std::string map_label(const RobotRecord& robot, const MapRecord& map) {
  return "map " + std::to_string(map.id) + " of robot '" + robot.name + "' (" +
         std::to_string(map.sample_count) + " samples)";
}

}  // namespace

StoreCopyReport copy_store(const Store& from, Store& to,
                           const std::function<void(const std::string&)>& log) {
  StoreCopyReport report;
  for (const RobotRecord& robot : from.list_robots()) {
    const bool present = to.find_robot_by_hash(robot.content_hash).has_value();
    RobotRecord copied = to.put_robot(
        {robot.name, robot.urdf, robot.base_link, robot.tip_link, robot.overrides_json});
    std::string other_names;
    for (const std::string& other : robot.other_names) {
      copied = to.put_robot({other, robot.urdf, robot.base_link, robot.tip_link,
                             robot.overrides_json});  // the same content: adds the name
      other_names += (other_names.empty() ? "" : ", ") + ("'" + other + "'");
    }
    (present ? report.robots_present : report.robots_copied) += 1;
    log("robot '" + robot.name + "': " + (present ? "present as '" + copied.name + "'" : "copied") +
        " (id " + std::to_string(copied.id) + ")" +
        (other_names.empty() ? "" : ", also named " + other_names));
    for (const MapRecord& map : from.list_maps(robot.id)) {
      from.verify_map(map.id);
      const std::string label = map_label(robot, map);
      std::optional<MapRecord> there = to.find_map(copied.id, map.params_hash);
      const bool map_present = there.has_value();
      if (!map_present) {
        NewMap row;
        row.robot_id = copied.id;
        row.params_json = map.params_json;
        row.params_hash = map.params_hash;
        row.sample_count = map.sample_count;
        for (const char* kind : {kParamsBlob, kSamplesBlob}) {
          for (Blob& blob : from.read_blobs(map.id, kind)) {
            row.blobs.push_back(std::move(blob));
          }
        }
        row.refined = from.read_refined(map.id);
        row.figures = from.read_figures(map.id).value_or("");
        row.figure_columns = from.read_figure_columns(map.id, {});
        there = to.put_map(row);
      }
      if (there->checksum != map.checksum) {
        throw StorageError(ErrorKind::kCorrupt,
                           label + ": the target's map of the same parameters has checksum " +
                               there->checksum + ", the source's " + map.checksum +
                               "; nothing of this map was changed");
      }
      to.verify_map(there->id);
      (map_present ? report.maps_present : report.maps_copied) += 1;
      log(label + ": " + (map_present ? "present" : "copied") + " as map " +
          std::to_string(there->id) + ", checksum verified");
    }
  }
  return report;
}

}  // namespace safetymap::storage
