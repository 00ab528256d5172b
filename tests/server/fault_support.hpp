#pragma once
// Helpers of the fault tests (crash, writers, disk full, read-only): the stored state as a
// client sees it, and checks of the database file itself.
#include <map>
#include <set>
#include <string>

#include "server_harness.hpp"
#include "storage/sqlite/database.hpp"
#include "storage/sqlite/sqlite_store.hpp"
#include "storage/store_url.hpp"

namespace safetymap::testing {

/// A stored map as ListMaps shows it.
struct ListedMap {
  std::int64_t map_id = 0;
  std::int64_t robot_id = 0;
  std::int64_t sample_count = 0;
  std::string checksum;
};

/// "robot/samples/seed": what identifies a map in these tests (directions etc. are defaults).
inline std::string map_key(const std::string& robot, std::int64_t samples, std::uint64_t seed) {
  return robot + "/" + std::to_string(samples) + "/" + std::to_string(seed);
}

/// Robot names by id, through ListRobots.
inline std::map<std::int64_t, std::string> listed_robots(pb::SafetyMap::Stub& stub) {
  pb::ListRobotsResponse response;
  const grpc::Status status = stub.ListRobots(context().get(), {}, &response);
  EXPECT_TRUE(status.ok()) << status.error_message();
  std::map<std::int64_t, std::string> robots;
  for (const pb::Robot& robot : response.robots()) robots[robot.id()] = robot.name();
  return robots;
}

/// Every stored map by map_key(), through ListRobots and ListMaps. A map whose robot is not
/// listed is recorded under "?".
inline std::map<std::string, ListedMap> listed_maps(pb::SafetyMap::Stub& stub) {
  const auto robots = listed_robots(stub);
  pb::ListMapsResponse response;
  const grpc::Status status = stub.ListMaps(context().get(), {}, &response);
  EXPECT_TRUE(status.ok()) << status.error_message();
  std::map<std::string, ListedMap> maps;
  for (const pb::MapInfo& map : response.maps()) {
    const auto robot = robots.find(map.robot_id());
    const std::string key = map_key(robot == robots.end() ? "?" : robot->second,
                                    map.params().samples(), map.params().seed());
    EXPECT_TRUE(maps.emplace(key, ListedMap{map.map_id(), map.robot_id(), map.sample_count(),
                                            map.checksum()})
                    .second)
        << "two maps listed for " << key;
  }
  return maps;
}

/// PRAGMA integrity_check of a database file, through a connection of its own.
inline std::string integrity_check(const std::string& path) {
  storage::Database db(path, SQLITE_OPEN_READONLY);
  return db.query_text("PRAGMA integrity_check", "integrity check");
}

/// Re-verifies every blob digest and the checksum of each map, reading the database (an SQLite
/// file or a PostgreSQL DSN: a --db value) through a store of its own. Returns the failures,
/// empty when all verify.
inline std::string verify_maps(const std::string& db,
                               const std::map<std::string, ListedMap>& maps) {
  storage::StoreOptions options;
  options.read_only = true;
  const std::unique_ptr<storage::Store> opened = storage::open_store(db, options).store;
  const storage::Store& store = *opened;
  std::string failures;
  for (const auto& [key, map] : maps) {
    try {
      store.verify_map(map.map_id);
      const auto record = store.get_map(map.map_id);
      if (!record || record->checksum != map.checksum || record->sample_count != map.sample_count) {
        failures += key + ": the stored record differs from the listed one; ";
      }
    } catch (const std::exception& e) {
      failures += key + ": " + e.what() + "; ";
    }
  }
  return failures;
}

/// GetMap of every listed map: each must decode completely (the server checks the sample count).
inline std::string read_maps(pb::SafetyMap::Stub& stub,
                             const std::map<std::string, ListedMap>& maps) {
  std::string failures;
  for (const auto& [key, map] : maps) {
    pb::GetMapRequest request;
    request.mutable_map()->set_map_id(map.map_id);
    request.add_cuboids(0);
    pb::GetMapResponse response;
    const grpc::Status status = stub.GetMap(context().get(), request, &response);
    if (!status.ok())
      failures += key + ": GetMap " + status.error_message() + "; ";
    else if (response.map().checksum() != map.checksum)
      failures += key + ": GetMap checksum; ";
  }
  return failures;
}

/// Registers `urdf` as `name`; returns the status.
inline grpc::Status register_robot(pb::SafetyMap::Stub& stub, const std::string& name,
                                   const std::string& urdf, double deadline_s = 30) {
  pb::RegisterRobotRequest request;
  request.set_name(name);
  request.set_urdf(urdf);
  pb::RegisterRobotResponse response;
  return stub.RegisterRobot(context(deadline_s).get(), request, &response);
}

inline grpc::Status delete_robot(pb::SafetyMap::Stub& stub, const std::string& name,
                                 double deadline_s = 30) {
  pb::DeleteRobotRequest request;
  request.set_robot(name);
  pb::DeleteRobotResponse response;
  return stub.DeleteRobot(context(deadline_s).get(), request, &response);
}

/// The planar test robot with its first link's mass changed: a different robot each variant.
inline std::string planar_urdf(int variant) {
  std::string urdf = kPlanarUrdf;
  const std::string from = "<mass value='1'/>";
  urdf.replace(urdf.find(from), from.size(),
               "<mass value='" + std::to_string(1.0 + 0.125 * variant) + "'/>");
  return urdf;
}

}  // namespace safetymap::testing
