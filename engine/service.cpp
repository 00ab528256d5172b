#include "engine/service.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include <spdlog/spdlog.h>

#include "core/common/error.hpp"
#include "core/common/json.hpp"
#include "core/common/number_text.hpp"
#include "core/safety_map/codec.hpp"
#include "engine/map_params_json.hpp"
#include "engine/names.hpp"
#include "engine/robot_source.hpp"
#include "engine/stored_refinement.hpp"
#include "engine/whole_arm.hpp"
#include "storage/store_copy.hpp"
#include "util/sha256.hpp"

namespace safetymap::engine {
namespace {

bool all_digits(const std::string& s) {
  return !s.empty() &&
         std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c); });
}

// A robot id given as decimal digits; nullopt beyond the 64-bit range.
std::optional<std::int64_t> parse_id(const std::string& digits) {
  std::int64_t id = 0;
  const char* end = digits.data() + digits.size();
  const auto [ptr, error] = std::from_chars(digits.data(), end, id);
  if (error != std::errc() || ptr != end) return std::nullopt;
  return id;
}

constexpr std::size_t kSuggestedNames = 3;

}  // namespace

std::size_t map_memory_bytes_per_sample(int dof, int directions) {
  return static_cast<std::size_t>(dof) * sizeof(double) + sizeof(Mat6) + sizeof(Pose) +
         2 * sizeof(std::int32_t) + 3 * static_cast<std::size_t>(directions) * sizeof(double);
}

namespace {

// A map's figures as the store's columns.
std::vector<storage::FigureColumn> figure_columns_of(const SafetyMap& map) {
  std::vector<storage::FigureColumn> columns;
  for (auto& [name, data] : encode_figure_columns(map))
    columns.push_back({std::move(name), std::move(data)});
  return columns;
}

}  // namespace

std::size_t map_memory_bytes(const SafetyMap& map) {
  return map.q.size() * sizeof(double) + map.K_pseudo.size() * sizeof(Mat6) +
         map.X_WE.size() * sizeof(Pose) + map.cuboid.size() * sizeof(std::int32_t) +
         3 * map.reflected_mass_kg.size() * sizeof(double) + map.cuboids.size() * sizeof(Cuboid) +
         map.cuboid.size() * sizeof(std::int32_t) + map.summaries.size() * sizeof(DirectionSummary);
}

Service::Service(storage::Store& store, ServiceLimits limits) : store_(store), limits_(limits) {}

std::string Service::overrides_json(const std::map<std::string, JointOverride>& overrides) {
  Json out = Json::object();
  for (const auto& [joint, o] : overrides) {
    if (!o.velocity_limit && !o.armature && !o.held && !o.acceleration_limit) continue;
    Json& entry = out[joint] = Json::object();
    if (o.acceleration_limit) entry["acceleration_limit"] = *o.acceleration_limit;
    if (o.armature) entry["armature"] = *o.armature;
    if (o.held) entry["held"] = *o.held;
    if (o.velocity_limit) entry["velocity_limit"] = *o.velocity_limit;
  }
  return json_text(out);
}

std::map<std::string, JointOverride> Service::parse_overrides_json(const std::string& json) {
  std::map<std::string, JointOverride> out;
  const Json doc = parse_json(json.empty() ? "{}" : json, "overrides");
  if (!doc.is_object()) throw InvalidInput("overrides: expected an object");
  for (const auto& [joint, value] : doc.items()) {
    if (joint == kLinkOptionsKey) continue;  // parse_link_options_json
    if (!value.is_object()) throw InvalidInput("overrides['" + joint + "']: expected an object");
    for (const auto& [key, v] : value.items()) {
      if (!v.is_number())
        throw InvalidInput("overrides['" + joint + "']." + key + ": expected a number");
      if (key == "armature") {
        out[joint].armature = v.get<double>();
      } else if (key == "velocity_limit") {
        out[joint].velocity_limit = v.get<double>();
      } else if (key == "acceleration_limit") {
        out[joint].acceleration_limit = v.get<double>();
      } else if (key == "held") {
        out[joint].held = v.get<double>();
      } else {
        throw InvalidInput("overrides['" + joint + "']: unknown key '" + key + "'");
      }
    }
  }
  return out;
}

std::string Service::robot_options_json(const std::map<std::string, JointOverride>& overrides,
                                        const LinkOptions& links) {
  std::string text = overrides_json(overrides);
  if (links.empty()) return text;
  if (overrides.count(std::string(kLinkOptionsKey))) {
    throw InvalidInput("joint '" + std::string(kLinkOptionsKey) +
                       "': the name is reserved for the link options; rename the joint");
  }
  Json doc = parse_json(text, "overrides");
  Json& out = doc[std::string(kLinkOptionsKey)] = Json::object();
  if (!links.capsules.empty()) {
    Json& capsules = out["capsules"] = Json::array();
    for (const LinkCapsuleSpec& c : links.capsules) {
      Json entry = Json::object();
      entry["link"] = c.link;
      entry["radius"] = c.radius_m;
      if (c.segment) {
        Json segment = Json::array();
        for (const Vec3& end : *c.segment) {
          for (int k = 0; k < 3; ++k) segment.push_back(end[k]);
        }
        entry["segment"] = std::move(segment);
      }
      capsules.push_back(std::move(entry));
    }
  }
  if (!links.regions.empty()) {
    Json& regions = out["regions"] = Json::object();
    for (const auto& [link, names] : links.regions) regions[link] = names;
  }
  if (!links.hulls.empty()) {
    Json& hulls = out["hulls"] = Json::array();
    for (const LinkHullSpec& h : links.hulls) {
      Json entry = Json::object();
      entry["link"] = h.link;
      entry["collision"] = h.collision;
      entry["path"] = h.path;
      Json vertices = Json::array();
      for (const Vec3& v : h.vertices) {
        for (int k = 0; k < 3; ++k) vertices.push_back(v[k]);
      }
      entry["vertices"] = std::move(vertices);
      entry["mesh_hull_vertices"] = h.mesh_hull_vertices;
      entry["growth_m"] = h.growth_m;
      entry["volume_ratio"] = h.volume_ratio;
      hulls.push_back(std::move(entry));
    }
  }
  if (!links.unread_meshes.empty()) {
    Json& unread = out["unread_meshes"] = Json::array();
    for (const UnreadMesh& u : links.unread_meshes) {
      unread.push_back(Json{
          {"link", u.link}, {"collision", u.collision}, {"path", u.path}, {"reason", u.reason}});
    }
  }
  return json_text(doc);
}

LinkOptions Service::parse_link_options_json(const std::string& json) {
  LinkOptions out;
  const Json doc = parse_json(json.empty() ? "{}" : json, "overrides");
  if (!doc.is_object() || !doc.contains(kLinkOptionsKey)) return out;
  const std::string where = "overrides['" + std::string(kLinkOptionsKey) + "']";
  const Json& links = doc.at(std::string(kLinkOptionsKey));
  if (!links.is_object()) throw InvalidInput(where + ": expected an object");
  for (const auto& [key, value] : links.items()) {
    if (key == "capsules" && value.is_array()) {
      for (const Json& c : value) {
        if (!c.is_object() || !c.contains("link") || !c["link"].is_string() ||
            !c.contains("radius") || !c["radius"].is_number()) {
          throw InvalidInput(where + ".capsules: expected {\"link\": text, \"radius\": number}");
        }
        LinkCapsuleSpec spec{c["link"].get<std::string>(), c["radius"].get<double>(), std::nullopt};
        if (c.contains("segment")) {
          const Json& segment = c["segment"];
          if (!segment.is_array() || segment.size() != 6) {
            throw InvalidInput(where + ".capsules: segment must have 6 numbers");
          }
          std::array<Vec3, 2> ends;
          for (std::size_t k = 0; k < 6; ++k) {
            if (!segment[k].is_number()) {
              throw InvalidInput(where + ".capsules: segment must have 6 numbers");
            }
            ends[k / 3][static_cast<Eigen::Index>(k % 3)] = segment[k].get<double>();
          }
          spec.segment = ends;
        }
        out.capsules.push_back(std::move(spec));
      }
    } else if (key == "regions" && value.is_object()) {
      for (const auto& [link, names] : value.items()) {
        if (!names.is_array()) throw InvalidInput(where + ".regions: expected arrays of names");
        for (const Json& name : names) {
          if (!name.is_string()) throw InvalidInput(where + ".regions: expected names");
          out.regions[link].push_back(name.get<std::string>());
        }
      }
    } else if (key == "hulls" && value.is_array()) {
      for (const Json& h : value) {
        const auto number = [&](const char* name) {
          if (!h.contains(name) || !h[name].is_number()) {
            throw InvalidInput(where + ".hulls: expected a number '" + name + "'");
          }
          return h[name].get<double>();
        };
        if (!h.is_object() || !h.contains("link") || !h["link"].is_string() ||
            !h.contains("path") || !h["path"].is_string() || !h.contains("vertices") ||
            !h["vertices"].is_array() || h["vertices"].size() % 3 != 0) {
          throw InvalidInput(where +
                             ".hulls: expected {\"link\": text, \"path\": text, \"vertices\": "
                             "x y z numbers, ...}");
        }
        LinkHullSpec spec;
        spec.link = h["link"].get<std::string>();
        spec.path = h["path"].get<std::string>();
        spec.collision = static_cast<int>(number("collision"));
        spec.mesh_hull_vertices = static_cast<int>(number("mesh_hull_vertices"));
        spec.growth_m = number("growth_m");
        spec.volume_ratio = number("volume_ratio");
        const Json& v = h["vertices"];
        for (std::size_t k = 0; k < v.size(); k += 3) {
          if (!v[k].is_number() || !v[k + 1].is_number() || !v[k + 2].is_number()) {
            throw InvalidInput(where + ".hulls: vertices must be numbers");
          }
          spec.vertices.emplace_back(v[k].get<double>(), v[k + 1].get<double>(),
                                     v[k + 2].get<double>());
        }
        out.hulls.push_back(std::move(spec));
      }
    } else if (key == "unread_meshes" && value.is_array()) {
      for (const Json& u : value) {
        if (!u.is_object() || !u.contains("link") || !u["link"].is_string() ||
            !u.contains("collision") || !u["collision"].is_number_integer() ||
            !u.contains("path") || !u["path"].is_string() || !u.contains("reason") ||
            !u["reason"].is_string()) {
          throw InvalidInput(where +
                             ".unread_meshes: expected {\"link\": text, \"collision\": integer, "
                             "\"path\": text, \"reason\": text}");
        }
        out.unread_meshes.push_back({u["link"].get<std::string>(), u["collision"].get<int>(),
                                     u["path"].get<std::string>(), u["reason"].get<std::string>()});
      }
    } else {
      throw InvalidInput(where + ": unknown or malformed key '" + key + "'");
    }
  }
  return out;
}

std::string Service::params_hash(const MapParams& params, int dof, const BuildRefinement& refine) {
  return sha256_hex(encode_params(params, dof) + refinement_identity(refine));
}

// Robots already stored or shipped were accepted once: their URDF size limits (links,
// joints, XML depth) may have been higher then, so only the chain limit applies to them.
ModelLimits Service::trusted_limits() const {
  ModelLimits limits = limits_.model;
  limits.max_links = limits.max_joints = limits.max_xml_depth = std::numeric_limits<int>::max();
  return limits;
}

Robot Service::register_robot(const RobotSpec& spec) {
  return register_robot(spec, limits_.model);
}

Robot Service::register_robot(const RobotSpec& spec, const ModelLimits& model_limits) {
  check_robot_name(spec.name, limits_.max_name_bytes);
  if (spec.urdf.size() > limits_.max_urdf_bytes) {
    throw InvalidInput(
        "urdf: " + std::to_string(spec.urdf.size()) +
        " bytes, more than the limit max_urdf_bytes = " + std::to_string(limits_.max_urdf_bytes));
  }
  UrdfOptions options;
  options.base_link = spec.base_link;
  options.tip_link = spec.tip_link;
  options.overrides = spec.overrides;
  options.links = spec.links;
  options.limits = model_limits;
  auto model = std::make_shared<const Model>(load_urdf_string(spec.urdf, options));
  check_link_regions(*model);
  storage::NewRobot row;
  row.name = spec.name;
  row.urdf = spec.urdf;
  row.base_link = model->base_link();  // resolved defaults: same chain -> same content
  row.tip_link = model->tip_link();
  row.overrides_json = robot_options_json(spec.overrides, spec.links);
  const storage::RobotRecord record = store_.put_robot(row);
  std::lock_guard lock(mutex_);
  models_.emplace(record.id, model);
  // A new name of stored content changes the robot's other_names: the cached record follows.
  if (const auto cached = records_.find(record.id); cached != records_.end()) {
    cached->second = record;
  }
  return {record, model};
}

std::vector<std::string> Service::register_shipped_robots() {
  std::vector<std::string> names;
  for (const char* name : {"puma560", "panda", "ur5e"}) {
    std::ifstream file(shipped_robot_path(name));
    std::stringstream text;
    text << file.rdbuf();
    RobotSpec spec;
    spec.name = name;
    spec.urdf = text.str();
    register_robot(spec, trusted_limits());
    names.push_back(name);
  }
  return names;
}

std::vector<storage::RobotRecord> Service::list_robots() const {
  return store_.list_robots();
}

std::vector<Service::NameIssue> Service::stored_name_issues() const {
  std::vector<NameIssue> issues;
  std::map<std::string, const storage::RobotRecord*> by_folded_name;
  const std::vector<storage::RobotRecord> robots = store_.list_robots();
  for (const storage::RobotRecord& r : robots) {
    std::string problem = robot_name_problem(r.name, limits_.max_name_bytes);
    const auto [earlier, first] = by_folded_name.emplace(case_folded(r.name), &r);
    if (problem.empty() && !first) {
      problem = "name " + quoted_text(r.name) + ": differs only in letter case from robot " +
                std::to_string(earlier->second->id) + " " + quoted_text(earlier->second->name);
    }
    if (!problem.empty()) issues.push_back({r.id, r.name, std::move(problem)});
  }
  return issues;
}

std::shared_ptr<const Model> Service::model_for(const storage::RobotRecord& record) {
  {
    std::lock_guard lock(mutex_);
    if (const auto it = models_.find(record.id); it != models_.end()) return it->second;
  }
  UrdfOptions options;
  options.base_link = record.base_link;
  options.tip_link = record.tip_link;
  options.overrides = parse_overrides_json(record.overrides_json);
  options.links = parse_link_options_json(record.overrides_json);
  options.limits = trusted_limits();
  auto model = std::make_shared<const Model>(load_urdf_string(record.urdf, options));
  std::lock_guard lock(mutex_);
  return models_.emplace(record.id, model).first->second;
}

Robot Service::robot(std::int64_t id) {
  {
    // Robot rows never change once stored (a new content is a new robot; a new name is added
    // to the cached record by register_robot), so a cached record stays valid until the robot
    // is deleted through this service (another process deleting it from the same file is seen
    // on the next restart).
    std::lock_guard lock(mutex_);
    const auto record = records_.find(id);
    const auto model = models_.find(id);
    if (record != records_.end() && model != models_.end()) return {record->second, model->second};
  }
  const auto record = store_.get_robot(id);
  if (!record) throw NotFound("robot " + std::to_string(id) + " does not exist");
  Robot robot{*record, model_for(*record)};
  std::lock_guard lock(mutex_);
  ++stats_.robot_store_reads;
  records_.emplace(id, *record);
  return robot;
}

Robot Service::robot(const std::string& name_or_id) {
  if (all_digits(name_or_id)) {
    const std::optional<std::int64_t> id = parse_id(name_or_id);
    if (!id) {
      throw NotFound("robot " + quoted_text(name_or_id) +
                     ": no robot has this name, and as an id it is out of range (1 to " +
                     std::to_string(std::numeric_limits<std::int64_t>::max()) + ")");
    }
    return robot(*id);
  }
  std::optional<std::int64_t> known;
  {
    // Names are as stable as the rows (see robot(id)); QueryPoint names its robot per call.
    std::lock_guard lock(mutex_);
    if (const auto it = ids_by_name_.find(name_or_id); it != ids_by_name_.end()) known = it->second;
  }
  if (known) return robot(*known);
  const auto record = store_.find_robot_by_name(name_or_id);
  if (!record) {
    std::vector<std::string> names;
    for (const auto& r : store_.list_robots()) {
      names.push_back(r.name);
      names.insert(names.end(), r.other_names.begin(), r.other_names.end());
    }
    std::string message = "robot " + quoted_text(name_or_id) + " does not exist";
    const std::vector<std::string> close = close_names(name_or_id, names, kSuggestedNames);
    if (names.empty()) {
      message += "; no robot is registered";
    } else if (close.empty()) {
      message += "; no registered name is close to it (ListRobots lists all " +
                 std::to_string(names.size()) + ")";
    } else {
      message += "; did you mean ";
      for (std::size_t i = 0; i < close.size(); ++i) {
        message += (i == 0 ? "" : i + 1 == close.size() ? " or " : ", ") + quoted_text(close[i]);
      }
      message += "?";
    }
    throw NotFound(message);
  }
  Robot robot{*record, model_for(*record)};
  std::lock_guard lock(mutex_);
  ++stats_.robot_store_reads;
  records_.insert_or_assign(record->id, *record);
  ids_by_name_.emplace(name_or_id, record->id);
  return robot;
}

std::optional<Service::ModelRef> Service::cached_model(const std::string& name_or_id) const {
  std::lock_guard lock(mutex_);
  std::optional<std::int64_t> id;
  if (all_digits(name_or_id)) {
    id = parse_id(name_or_id);
  } else if (const auto it = ids_by_name_.find(name_or_id); it != ids_by_name_.end()) {
    id = it->second;
  }
  if (id && records_.count(*id)) {
    if (const auto model = models_.find(*id); model != models_.end()) {
      return ModelRef{*id, model->second};
    }
  }
  return std::nullopt;
}

bool Service::robot_cached(const std::string& name_or_id) const {
  return cached_model(name_or_id).has_value();
}

Service::ModelRef Service::robot_model(const std::string& name_or_id) {
  if (std::optional<ModelRef> cached = cached_model(name_or_id)) return *cached;
  Robot robot = this->robot(name_or_id);  // not looked up before: reads the store, caches both
  return {robot.record.id, std::move(robot.model)};
}

void Service::forget_robot_record(std::int64_t robot_id) {
  std::lock_guard lock(mutex_);
  records_.erase(robot_id);
  std::erase_if(ids_by_name_, [&](const auto& entry) { return entry.second == robot_id; });
}

void Service::refresh_robot_record(std::int64_t robot_id) {
  {
    std::lock_guard lock(mutex_);
    if (!records_.count(robot_id)) return;
  }
  const std::optional<storage::RobotRecord> record = store_.get_robot(robot_id);
  if (!record) {
    forget_robot(robot_id);
    return;
  }
  std::lock_guard lock(mutex_);
  // Replaced only where still cached: a deletion seen meanwhile stays a deletion.
  if (const auto it = records_.find(robot_id); it != records_.end()) it->second = *record;
}

void Service::forget_robot(std::optional<std::int64_t> robot_id) {
  std::lock_guard lock(mutex_);
  if (robot_id) {
    models_.erase(*robot_id);
    records_.erase(*robot_id);
    std::erase_if(ids_by_name_, [&](const auto& entry) { return entry.second == *robot_id; });
  } else {
    models_.clear();
    records_.clear();
    ids_by_name_.clear();
  }
  for (auto it = lru_.begin(); it != lru_.end();) {
    if (!robot_id || it->value.record.robot_id == *robot_id) {
      stats_.bytes -= it->bytes;
      it = lru_.erase(it);
    } else {
      ++it;
    }
  }
  stats_.entries = lru_.size();
}

CacheCheck Service::revalidate_cache() {
  std::vector<std::int64_t> robot_ids, map_ids;
  {
    std::lock_guard lock(mutex_);
    for (const auto& entry : models_) robot_ids.push_back(entry.first);
    for (const auto& entry : records_) {
      if (!models_.count(entry.first)) robot_ids.push_back(entry.first);
    }
    for (const CacheEntry& entry : lru_) map_ids.push_back(entry.map_id);
  }
  // A map may be cached whole and as figures alone: counted once.
  std::sort(map_ids.begin(), map_ids.end());
  map_ids.erase(std::unique(map_ids.begin(), map_ids.end()), map_ids.end());
  // Read outside the lock; a robot or map cached meanwhile was read after the change listener
  // listened again, so its deletion is reported as a change.
  const std::vector<std::int64_t> robots = store_.existing_robots(robot_ids);
  const std::vector<std::int64_t> maps = store_.existing_maps(map_ids);
  const auto kept = [](const std::vector<std::int64_t>& found, std::int64_t id) {
    return std::find(found.begin(), found.end(), id) != found.end();
  };
  CacheCheck check;
  check.robots_kept = robots.size();
  check.maps_kept = maps.size();
  for (const std::int64_t id : robot_ids) {
    if (!kept(robots, id)) {
      forget_robot(id);  // with its maps
      ++check.robots_dropped;
    }
  }
  std::lock_guard lock(mutex_);
  for (auto it = lru_.begin(); it != lru_.end();) {
    if (!kept(maps, it->map_id)) {
      stats_.bytes -= it->bytes;
      it = lru_.erase(it);
    } else {
      ++it;
    }
  }
  stats_.entries = lru_.size();
  check.maps_dropped = map_ids.size() - check.maps_kept;
  return check;
}

bool Service::has_cached_answers() const {
  std::lock_guard lock(mutex_);
  return !records_.empty() || !lru_.empty();
}

void Service::delete_robot(std::int64_t id) {
  if (!store_.delete_robot(id)) throw NotFound("robot " + std::to_string(id) + " does not exist");
  forget_robot(id);
}

std::optional<Service::Cached> Service::cached(std::int64_t map_id) {
  return cached_where(
      [&](const CacheEntry& entry) { return entry.map_id == map_id && !entry.value.figures_only; },
      true);
}

std::optional<Service::Cached> Service::cached_figures(std::int64_t map_id) {
  return cached_where([&](const CacheEntry& entry) { return entry.map_id == map_id; }, true);
}

std::optional<Service::Cached> Service::cached(std::int64_t robot_id,
                                               std::string_view params_hash) {
  // A miss here is looked up by id next (and counted there), or built.
  return cached_where(
      [&](const CacheEntry& entry) {
        return entry.value.record.robot_id == robot_id &&
               entry.value.record.params_hash == params_hash && !entry.value.figures_only;
      },
      false);
}

template <typename Match>
std::optional<Service::Cached> Service::cached_where(const Match& match, bool count_miss) {
  std::lock_guard lock(mutex_);
  for (auto it = lru_.begin(); it != lru_.end(); ++it) {
    if (match(*it)) {
      lru_.splice(lru_.begin(), lru_, it);
      ++stats_.hits;
      return lru_.front().value;
    }
  }
  if (count_miss) ++stats_.misses;
  return std::nullopt;
}

MapHandle Service::handle_of(const Cached& entry) {
  MapHandle handle;
  handle.record = entry.record;
  handle.existed = true;
  handle.refine = map_params_from_json(entry.record.params_json).refine;
  handle.map = entry.map;
  handle.refinement = entry.refinement;
  handle.figures_only = entry.figures_only;
  handle.figure_columns = entry.columns;
  return handle;
}

void Service::remember(Cached entry) {
  const std::int64_t map_id = entry.record.id;
  std::size_t bytes = map_memory_bytes(*entry.map);
  if (entry.columns) {
    for (const auto& [name, values] : *entry.columns) bytes += values->size() * sizeof(double);
  }
  std::lock_guard lock(mutex_);
  for (auto it = lru_.begin(); it != lru_.end(); ++it) {
    if (it->map_id != map_id || it->value.figures_only != entry.figures_only) continue;
    // A map of figures alone with more columns replaces the one cached.
    const auto count = [](const Cached& c) { return c.columns ? c.columns->size() : 0; };
    if (!entry.figures_only || count(it->value) >= count(entry)) return;
    stats_.bytes -= it->bytes;
    lru_.erase(it);
    break;
  }
  lru_.push_front({map_id, std::move(entry), bytes});
  stats_.bytes += bytes;
  while (stats_.bytes > limits_.map_cache_bytes && lru_.size() > 1) {
    stats_.bytes -= lru_.back().bytes;
    lru_.pop_back();
  }
  stats_.entries = lru_.size();
}

CacheStats Service::cache_stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

std::string Service::validated_params_hash(std::int64_t robot_id, const MapParams& params,
                                           const BuildRefinement& refine) {
  const Robot r = robot(robot_id);
  const MapParams checked = validated(params, limits_.map);  // named before the refinement
  return params_hash(checked, r.model->dof(), validated(refine));
}

std::optional<MapHandle> Service::find_map(std::int64_t robot_id, const MapParams& params_in,
                                           const BuildRefinement& refine_in) {
  const std::string hash = validated_params_hash(robot_id, params_in, refine_in);
  if (auto entry = cached(robot_id, hash)) return handle_of(*entry);
  const auto record = store_.find_map(robot_id, hash);
  if (!record) return std::nullopt;
  MapHandle handle = get_map(record->id);
  handle.existed = true;
  return handle;
}

MapHandle Service::require_map(std::int64_t robot_id, const MapParams& params,
                               const BuildRefinement& refine) {
  if (std::optional<MapHandle> handle = find_map(robot_id, params, refine)) return *handle;
  const Robot r = robot(robot_id);
  std::string message = "robot " + quoted_text(r.record.name) +
                        " has no map with these parameters yet; build it with BuildMap";
  std::vector<storage::MapRecord> maps = store_.list_maps(robot_id);
  if (maps.empty()) throw NotApplicable(message + " (it has no maps)");
  std::sort(maps.begin(), maps.end(), [](const auto& a, const auto& b) { return a.id > b.id; });
  message += ", or select one of its " + std::to_string(maps.size()) +
             (maps.size() == 1 ? " map" : " maps") + " by id (map_id; CLI: --map ID): ";
  for (std::size_t i = 0; i < std::min(maps.size(), kListedMaps); ++i) {
    const StoredMapParams stored = map_params_from_json(maps[i].params_json);
    message += (i ? "; map " : "map ") + std::to_string(maps[i].id) + " (" +
               std::to_string(stored.params.samples) + " samples, seed " +
               std::to_string(stored.params.seed) + ", cuboid side " +
               number_text(stored.params.cuboid_side_m) + " m, " +
               std::to_string(stored.params.directions.size()) + " directions" +
               (stored.refine.enabled ? ", refined" : "") + ")";
  }
  if (maps.size() > kListedMaps) {
    message += "; and " + std::to_string(maps.size() - kListedMaps) +
               " more (safetymap robots --robot NAME lists them)";
  }
  throw NotApplicable(message);
}

MapHandle Service::build_map(std::int64_t robot_id, const MapParams& params_in,
                             const BuildControl& control, const BuildRefinement& refine_in) {
  const Robot r = robot(robot_id);
  const MapParams params = validated(params_in, limits_.map);
  const BuildRefinement refine = validated(refine_in);
  const std::string hash = params_hash(params, r.model->dof(), refine);
  if (auto entry = cached(robot_id, hash)) return handle_of(*entry);  // nothing is built
  if (const auto record = store_.find_map(robot_id, hash)) {
    MapHandle handle = get_map(record->id);
    handle.existed = true;  // no progress: nothing is built
    return handle;
  }
  store_.check_writable("put map");  // before computing a map that could not be stored
  // One build among the replicas sharing the database: the others wait for the claim, then find
  // the map stored (PostgreSQL; a replica that dies releases its claim with its connection).
  // While another replica builds, its published progress is this call's.
  const std::unique_ptr<storage::BuildClaim> claim = store_.claim_build(
      robot_id, hash, [&] { return control.cancel && control.cancel->load(); },
      [&](std::string_view phase, double fraction) {
        if (!control.progress) return;
        control.progress(phase == to_string(BuildPhase::kRefining) ? BuildPhase::kRefining
                                                                   : BuildPhase::kSampling,
                         fraction);
      });
  if (!claim) throw Cancelled();
  if (const auto record = store_.find_map(robot_id, hash)) {
    MapHandle handle = get_map(record->id);
    handle.existed = true;  // built by another replica while this one waited
    return handle;
  }
  BuildControl published = control;  // the progress goes to the waiting replicas too
  if (control.progress) {
    published.progress = [&](BuildPhase phase, double fraction) {
      control.progress(phase, fraction);
      claim->publish_progress(to_string(phase), fraction);
    };
  }
  auto map = std::make_shared<SafetyMap>(safetymap::build_map(*r.model, params, published));
  std::shared_ptr<const MapRefinement> refinement;
  if (refine.enabled) {
    check_cuboids(refine, *map);
    RefineOptions options;
    options.starts = refine.starts;
    options.cuboids = refine.cuboids;
    options.threads = control.threads;
    options.cancel = control.cancel;
    if (published.progress) {
      options.progress = [&](double f) { published.progress(BuildPhase::kRefining, f); };
    }
    refinement = std::make_shared<const MapRefinement>(refine_map(*r.model, *map, options));
  }
  storage::NewMap row;
  row.robot_id = robot_id;
  row.params_json = map_params_json(params, refine);
  row.params_hash = hash;
  row.sample_count = map->size();
  row.blobs.push_back({storage::kParamsBlob, 0, encode_params(params, r.model->dof())});
  std::int64_t seq = 0;
  for (std::string& block : encode_samples(*map))
    row.blobs.push_back({storage::kSamplesBlob, seq++, std::move(block)});
  if (refinement) row.refined = refinement_rows(*refinement);
  row.figure_columns = figure_columns_of(*map);
  MapHandle handle;
  handle.record = store_.put_map(row);
  handle.map = map;
  handle.refine = refine;
  handle.refinement = refinement;
  remember({handle.record, map, refinement});
  return handle;
}

MapHandle Service::get_map(std::int64_t map_id) {
  // A cached map is answered without the store: stored rows never change and ids are never
  // reused, and a deletion (here or, on a shared database, another replica's) leaves the cache.
  if (auto entry = cached(map_id)) return handle_of(*entry);
  const auto record = store_.get_map(map_id);
  if (!record) throw NotFound("map " + std::to_string(map_id) + " does not exist");
  MapHandle handle;
  handle.record = *record;
  handle.existed = true;
  handle.refine = map_params_from_json(record->params_json).refine;
  const Robot r = robot(record->robot_id);
  const auto params_blobs = store_.read_blobs(map_id, storage::kParamsBlob);
  if (params_blobs.size() != 1) {
    throw storage::StorageError(storage::ErrorKind::kCorrupt,
                                "map " + std::to_string(map_id) + " has no parameter blob");
  }
  auto map = std::make_shared<SafetyMap>();
  int dof = 0;
  map->params = decode_params(params_blobs[0].data, dof);
  map->dof = dof;
  map->drawn = map->params.samples;
  std::vector<std::string> blocks;
  for (storage::Blob& b : store_.read_blobs(map_id, storage::kSamplesBlob))
    blocks.push_back(std::move(b.data));
  decode_samples(blocks, *map);
  {
    std::lock_guard lock(mutex_);
    ++stats_.map_samples_decoded;
  }
  if (map->size() != record->sample_count || dof != r.model->dof()) {
    throw storage::StorageError(storage::ErrorKind::kCorrupt,
                                "map " + std::to_string(map_id) + " holds " +
                                    std::to_string(map->size()) + " samples, its record says " +
                                    std::to_string(record->sample_count));
  }
  handle.map = map;
  if (handle.refine.enabled) {
    handle.refinement = std::make_shared<const MapRefinement>(
        refinement_from_rows(store_.read_refined(map_id), *map, map_id));
  }
  remember({*record, map, handle.refinement});
  return handle;
}

MapHandle Service::get_map_figures(std::int64_t map_id, const MapViewRequest& view) {
  std::optional<Cached> entry = cached_figures(map_id);
  if (entry && !entry->figures_only) return handle_of(*entry);
  if (!entry) entry = read_map_cuboids(map_id);
  const std::vector<int> directions =
      check_view(view, *entry->map, view_grid(*entry->map, view.axis));
  if (view_reads_samples(view)) return get_map(map_id);
  const Cached figures = figures_with(&*entry, map_id, view_columns(view, directions));
  MapHandle handle = handle_of(figures);
  handle.existed = true;
  return handle;
}

namespace {

[[noreturn]] void corrupt_figures(std::int64_t map_id, const std::string& why) {
  throw storage::StorageError(storage::ErrorKind::kCorrupt,
                              "map " + std::to_string(map_id) + ": " + why);
}

}  // namespace

Service::Cached Service::figures_with(const Cached* entry, std::int64_t map_id,
                                      const std::vector<FigureColumnId>& columns) {
  std::vector<std::string> missing;
  for (const FigureColumnId& column : columns) {
    std::string name = figure_column_name(column);
    if (entry->columns && !entry->columns->count(name) &&
        std::find(missing.begin(), missing.end(), name) == missing.end()) {
      missing.push_back(std::move(name));
    }
  }
  if (missing.empty()) {
    remember(*entry);  // when just read; a cached entry stays as it is
    return *entry;
  }
  const std::vector<storage::FigureColumn> read = store_.read_figure_columns(map_id, missing);
  auto more_columns = std::make_shared<FigureColumnValues>(*entry->columns);
  for (std::size_t i = 0; i < missing.size(); ++i) {
    if (i >= read.size() || read[i].name != missing[i])
      corrupt_figures(map_id, "its figures lack the column " + missing[i]);
    try {
      (*more_columns)[missing[i]] = std::make_shared<const std::vector<double>>(
          decode_figure_column(read[i].data, entry->map->cuboids.size()));
    } catch (const InvalidInput& e) {
      corrupt_figures(map_id, "figure column " + missing[i] + ": " + e.what());
    }
  }
  Cached more = *entry;
  more.columns = std::move(more_columns);
  remember(more);
  return more;
}

Service::Cached Service::read_map_cuboids(std::int64_t map_id) {
  const auto record = store_.get_map(map_id);
  if (!record) throw NotFound("map " + std::to_string(map_id) + " does not exist");
  const std::vector<storage::FigureColumn> cuboids =
      store_.read_figure_columns(map_id, {std::string(kCuboidsColumn)});
  if (cuboids.empty()) return figures_of_map_without_columns(*record);
  const auto params_blobs = store_.read_blobs(map_id, storage::kParamsBlob);
  if (params_blobs.size() != 1) corrupt_figures(map_id, "it has no parameter blob");
  auto map = std::make_shared<SafetyMap>();
  map->params = decode_params(params_blobs[0].data, map->dof);
  map->drawn = map->params.samples;
  std::vector<std::int64_t> counts;
  try {
    counts = decode_cuboids_column(cuboids.front().data, *map);
  } catch (const InvalidInput& e) {
    corrupt_figures(map_id, e.what());
  }
  std::int64_t samples = 0;
  for (const std::int64_t n : counts) samples += n;
  if (map->num_directions() > 0 && samples != record->sample_count) {
    corrupt_figures(map_id, "its figures count " + std::to_string(samples) +
                                " samples, its record says " +
                                std::to_string(record->sample_count));
  }
  Cached entry{*record, map, nullptr, true, std::make_shared<const FigureColumnValues>()};
  if (map_params_from_json(record->params_json).refine.enabled) {
    entry.refinement = std::make_shared<const MapRefinement>(
        refinement_from_rows(store_.read_refined(map_id), *map, map_id));
  }
  {
    std::lock_guard lock(mutex_);
    ++stats_.map_figures_reads;
  }
  return entry;
}

Service::Cached Service::figures_of_map_without_columns(const storage::MapRecord& record) {
  const std::int64_t map_id = record.id;
  auto figures = std::make_shared<SafetyMap>();
  std::shared_ptr<const MapRefinement> refinement;
  if (std::optional<std::string> stored = store_.read_figures(map_id)) {
    // Stored by version-5 code: one row of every figure, read whole.
    const auto params_blobs = store_.read_blobs(map_id, storage::kParamsBlob);
    if (params_blobs.size() != 1) corrupt_figures(map_id, "it has no parameter blob");
    figures->params = decode_params(params_blobs[0].data, figures->dof);
    figures->drawn = figures->params.samples;
    try {
      decode_figures(*stored, *figures);
    } catch (const InvalidInput& e) {
      corrupt_figures(map_id, e.what());
    }
    if (map_params_from_json(record.params_json).refine.enabled) {
      refinement = std::make_shared<const MapRefinement>(
          refinement_from_rows(store_.read_refined(map_id), *figures, map_id));
    }
    std::lock_guard lock(mutex_);
    ++stats_.map_figures_reads;
  } else {
    // Stored before version 5: decoded once (and cached whole, as get_map does); its figures
    // are kept apart from the samples, so they outlive the samples in the cache.
    const MapHandle whole = get_map(map_id);
    figures->params = whole.map->params;
    figures->dof = whole.map->dof;
    figures->drawn = whole.map->drawn;
    figures->summaries = whole.map->summaries;
    figures->cuboids.reserve(whole.map->cuboids.size());
    for (const Cuboid& c : whole.map->cuboids) figures->cuboids.push_back({c.index, c.bounds, {}});
    refinement = whole.refinement;
  }
  // Added once, so that the next daemon reads the columns: they are the figures this map's
  // samples give, bit for bit, so no cached answer of any replica changes.
  const std::vector<storage::FigureColumn> columns = figure_columns_of(*figures);
  try {
    store_.check_writable("add map figure columns");
    if (store_.add_figure_columns(map_id, columns)) {
      spdlog::info("map {}: its figures were added as columns (stored before schema version 6)",
                   map_id);
    }
  } catch (const storage::StorageError& e) {
    if (e.kind() != storage::ErrorKind::kReadOnly) {
      spdlog::warn(
          "map {}: its figure columns were not added (its views read its figures "
          "whole until they are): {}",
          map_id, e.what());
    }
  }
  return {record, figures, refinement, true};
}

MapHandle Service::require_map_figures(std::int64_t robot_id, const MapParams& params,
                                       const BuildRefinement& refine, const MapViewRequest& view) {
  const std::string hash = validated_params_hash(robot_id, params, refine);
  if (auto entry = cached(robot_id, hash)) return handle_of(*entry);
  if (const auto record = store_.find_map(robot_id, hash)) return get_map_figures(record->id, view);
  return require_map(robot_id, params, refine);  // refuses it, naming the robot's maps
}

std::vector<storage::MapRecord> Service::list_maps(std::optional<std::int64_t> robot_id) const {
  return store_.list_maps(robot_id);
}

PayloadMapResult Service::payload_on_map(std::int64_t map_id, const Payload& payload,
                                         const PayloadMapOptions& options) {
  return payload_on_map(get_map(map_id), payload, options);
}

PayloadMapResult Service::payload_on_map(const MapHandle& map, const Payload& payload,
                                         const PayloadMapOptions& options) {
  return payload_on_map(map, ValidatedPayload(payload), options);
}

PayloadMapResult Service::payload_on_map(const MapHandle& map, const ValidatedPayload& payload,
                                         const PayloadMapOptions& options) {
  const Robot r = robot(map.record.robot_id);
  return apply_payload(*r.model, *map.map, payload, options);
}

QueryResult Service::query(std::int64_t robot_id, const Eigen::Ref<const VecX>& q,
                           const QueryRequest& request) {
  const Robot r = robot(robot_id);
  validate_query(*r.model, request);
  return query(r.model, q, request);
}

Workspace& Service::thread_workspace(const std::shared_ptr<const Model>& model) {
  // One workspace per model and thread. The weak pointer tells a model that is gone (a robot
  // deleted) from a new one that happens to get the same address.
  struct ThreadWorkspace {
    std::weak_ptr<const Model> model;
    std::unique_ptr<Workspace> workspace;
  };
  thread_local std::map<const Model*, ThreadWorkspace> workspaces;
  auto it = workspaces.find(model.get());
  if (it == workspaces.end() || it->second.model.expired()) {
    std::erase_if(workspaces, [](const auto& entry) { return entry.second.model.expired(); });
    it =
        workspaces.emplace(model.get(), ThreadWorkspace{model, std::make_unique<Workspace>(*model)})
            .first;
  }
  return *it->second.workspace;
}

QueryResult Service::query(const std::shared_ptr<const Model>& model,
                           const Eigen::Ref<const VecX>& q, const QueryRequest& request) {
  thread_local VelocitySolver solver;
  return engine::query(*model, thread_workspace(model), solver, q, request);
}

}  // namespace safetymap::engine
