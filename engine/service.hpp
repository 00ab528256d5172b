#pragma once
// The Safety Map use cases over a Store: robots, build-or-fetch maps, payload on a map and
// single-configuration queries, with a bounded in-memory map cache. Thread-safe. Both the
// server's handlers and the CLI's local commands call this; neither duplicates it.
#include <atomic>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "core/model/urdf_loader.hpp"
#include "core/refine/refine.hpp"
#include "core/safety_map/payload_map.hpp"
#include "engine/map_view.hpp"
#include "engine/query.hpp"
#include "storage/store.hpp"

namespace safetymap::engine {

/// A named thing that does not exist (robot, map).
class NotFound : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ServiceLimits {
  ModelLimits model;
  MapLimits map;
  std::size_t max_urdf_bytes = 4 << 20;
  std::size_t max_name_bytes = 256;  // robot names (engine/names.hpp)
  std::size_t map_cache_bytes = std::size_t{1} << 30;
};

struct RobotSpec {
  std::string name;
  std::string urdf;
  std::string base_link;
  std::string tip_link;
  std::map<std::string, JointOverride> overrides;
  LinkOptions links;  // capsules and body regions per link (issue #26)
};

struct Robot {
  storage::RobotRecord record;
  std::shared_ptr<const Model> model;
};

struct MapHandle {
  storage::MapRecord record;
  std::shared_ptr<const SafetyMap> map;
  BuildRefinement refine;                           // how the map was built (off: no refinement)
  std::shared_ptr<const MapRefinement> refinement;  // its refined cells; null when off
  bool existed = false;  // true when found in the store rather than built now
  // True when `map` holds only the per-cuboid figures (get_map_figures): cuboids with their
  // index and bounds but no sample lists, and no sample arrays.
  bool figures_only = false;
  // Of a map of figures alone, the figure columns read (its summaries are then empty); null: the
  // map's summaries hold every figure.
  std::shared_ptr<const FigureColumnValues> figure_columns;
};

struct CacheStats {
  std::uint64_t hits = 0, misses = 0;
  std::size_t bytes = 0, entries = 0;
  std::uint64_t robot_store_reads = 0;    // robots read from the store (not cached before)
  std::uint64_t map_samples_decoded = 0;  // maps whose samples were read and decoded
  std::uint64_t map_figures_reads = 0;    // maps whose stored figures alone were read
};

/// What Service::revalidate_cache kept and dropped.
struct CacheCheck {
  std::size_t robots_kept = 0, robots_dropped = 0, maps_kept = 0, maps_dropped = 0;
};

class Service {
 public:
  Service(storage::Store& store, ServiceLimits limits = {});

  /// Validates the name (check_robot_name) and the model (loading it with limits.model); same
  /// content returns the stored robot.
  Robot register_robot(const RobotSpec& spec);
  /// Registers the robots shipped in robots/ under their file stems; returns their names.
  std::vector<std::string> register_shipped_robots();
  std::vector<storage::RobotRecord> list_robots() const;
  /// Stored robots whose names break the grammar (stored by older builds or under a larger
  /// limits.max_name_bytes), or differ from an earlier robot's only in letter case. They stay
  /// reachable by id and by their exact name; nothing renames them.
  struct NameIssue {
    std::int64_t robot_id = 0;
    std::string name;
    std::string problem;  // as robot_name_problem() says it
  };
  std::vector<NameIssue> stored_name_issues() const;
  /// By decimal id or by name; throws NotFound (suggesting up to three close names).
  Robot robot(const std::string& name_or_id);
  Robot robot(std::int64_t id);
  /// A robot's id and model by decimal id or name, without copying its stored record (the
  /// URDF text): the per-call lookup of QueryPoint. Throws NotFound like robot().
  struct ModelRef {
    std::int64_t id = 0;
    std::shared_ptr<const Model> model;
  };
  ModelRef robot_model(const std::string& name_or_id);
  /// Whether robot_model() answers from memory (no store read) for this name or id.
  bool robot_cached(const std::string& name_or_id) const;
  /// Removes the robot and its maps; throws NotFound.
  void delete_robot(std::int64_t id);

  /// The stored map for these parameters and refinement, or a new one built (progress/cancel
  /// for the sampling, then the refining phase) and stored with its refined extremes in one
  /// transaction. A refined and an unrefined map of the same parameters are different maps.
  MapHandle build_map(std::int64_t robot_id, const MapParams& params,
                      const BuildControl& control = {}, const BuildRefinement& refine = {});
  /// The map without building; nullopt when it was never built.
  std::optional<MapHandle> find_map(std::int64_t robot_id, const MapParams& params,
                                    const BuildRefinement& refine = {});
  /// find_map, or NotApplicable naming the robot and listing the maps it does have (up to
  /// kListedMaps, newest first) with their parameters and how to select one by id.
  MapHandle require_map(std::int64_t robot_id, const MapParams& params,
                        const BuildRefinement& refine = {});
  static constexpr std::size_t kListedMaps = 8;
  MapHandle get_map(std::int64_t map_id);
  /// The map a view reads, after check_view's checks: the whole map when it is cached whole or
  /// the view reads samples (view_reads_samples); else its per-cuboid figures without samples
  /// (figures_only) holding at least the columns the view reads (view_columns), read from the
  /// figure columns stored with the map and kept in the cache, where later views add theirs. A map
  /// stored without columns (before schema version 6) is read once from its version-5 figures or,
  /// older, from its samples, and the daemon caches all its figures; its columns are then added
  /// to the store when it is writable (a failure to add them is logged, the view answered).
  MapHandle get_map_figures(std::int64_t map_id, const MapViewRequest& view);
  /// get_map_figures selected as require_map selects (and refuses) a map.
  MapHandle require_map_figures(std::int64_t robot_id, const MapParams& params,
                                const BuildRefinement& refine, const MapViewRequest& view);
  std::vector<storage::MapRecord> list_maps(std::optional<std::int64_t> robot_id) const;

  PayloadMapResult payload_on_map(std::int64_t map_id, const Payload& payload,
                                  const PayloadMapOptions& options);
  /// The same on a map already looked up (get_map, require_map): not looked up again.
  PayloadMapResult payload_on_map(const MapHandle& map, const Payload& payload,
                                  const PayloadMapOptions& options);
  PayloadMapResult payload_on_map(const MapHandle& map, const ValidatedPayload& payload,
                                  const PayloadMapOptions& options);

  QueryResult query(std::int64_t robot_id, const Eigen::Ref<const VecX>& q,
                    const QueryRequest& request);
  /// The same on a model from robot_model(); `request` must have passed validate_query.
  static QueryResult query(const std::shared_ptr<const Model>& model,
                           const Eigen::Ref<const VecX>& q, const QueryRequest& request);
  /// This thread's workspace for a model from robot_model() (one per model and thread).
  static Workspace& thread_workspace(const std::shared_ptr<const Model>& model);

  CacheStats cache_stats() const;
  const ServiceLimits& limits() const { return limits_; }
  /// Drops what the caches hold of a robot (its record, model, name and cached maps); of every
  /// robot for nullopt. For writes another replica made on a shared database.
  void forget_robot(std::optional<std::int64_t> robot_id);
  /// Drops only a robot's cached record and names (its model and maps stay): after another
  /// replica stored it again, e.g. under a further name, the next call reads the record anew.
  void forget_robot_record(std::int64_t robot_id);
  /// Reads a cached robot's record anew after it was stored again (a further name), so that its
  /// names stay answerable from the cache if the store becomes unreachable later; forgets the
  /// robot when the store no longer has it. Throws what the store throws (the caller then forgets
  /// the record). A robot not cached is left alone.
  void refresh_robot_record(std::int64_t robot_id);
  /// Keeps what the caches hold of robots and maps that are still stored and drops the rest:
  /// after changes may have gone unseen (a replica reconnecting to a shared database). Rows
  /// never change once stored and ids are never reused, so a row that exists is still valid.
  CacheCheck revalidate_cache();
  /// Whether anything could be answered without the store: a cached robot or map.
  bool has_cached_answers() const;

  /// The identity of a map's parameters for a robot (sha256 of their fixed encoding, with the
  /// refinement's when it is on).
  static std::string params_hash(const MapParams& params, int dof,
                                 const BuildRefinement& refine = {});
  /// The stored joint overrides ({"joint":{"armature":..,"velocity_limit":..}}, joints sorted,
  /// 17 significant digits: the bytes are part of the robot's content hash).
  static std::string overrides_json(const std::map<std::string, JointOverride>& overrides);
  static std::map<std::string, JointOverride> parse_overrides_json(const std::string& json);
  /// The stored options: overrides_json's bytes when `links` is empty (so that a robot without
  /// link options keeps its content hash), else with the key kLinkOptionsKey added last:
  /// {"capsules":[{"link":..,"radius":..,"segment":[x1,..,z2]}],"regions":{"link":[..]},
  /// "hulls":[{"link":..,"collision":..,"path":..,"vertices":[x,y,z,..],..}],
  /// "unread_meshes":[{"link":..,"collision":..,"path":..,"reason":..}]}.
  static std::string robot_options_json(const std::map<std::string, JointOverride>& overrides,
                                        const LinkOptions& links);
  static LinkOptions parse_link_options_json(const std::string& json);
  static constexpr std::string_view kLinkOptionsKey = "@links";

 private:
  Robot register_robot(const RobotSpec& spec, const ModelLimits& model_limits);
  ModelLimits trusted_limits() const;
  std::optional<ModelRef> cached_model(const std::string& name_or_id) const;
  std::shared_ptr<const Model> model_for(const storage::RobotRecord& record);
  // The map and its refinement (null when off) from the in-memory cache.
  struct Cached {
    storage::MapRecord record;
    std::shared_ptr<const SafetyMap> map;
    std::shared_ptr<const MapRefinement> refinement;
    bool figures_only = false;  // a map of figures alone (get_map_figures)
    // Of a map of figures alone, the columns read; null: its summaries hold every figure.
    std::shared_ptr<const FigureColumnValues> columns = {};
  };
  // A map's figures as a view needs them (get_map_figures): its cuboids, the columns
  // `columns` added to `entry`'s (null: none cached).
  Cached figures_with(const Cached* entry, std::int64_t map_id,
                      const std::vector<FigureColumnId>& columns);
  // The cuboids of a map (its figures' first column), or all its figures for a map stored
  // without columns.
  Cached read_map_cuboids(std::int64_t map_id);
  // A map stored without columns: its figures from its version-5 row or its samples, then
  // added to the store as columns (best effort).
  Cached figures_of_map_without_columns(const storage::MapRecord& record);
  // A cached map by id (counting a hit or a miss), or by robot and parameters (a hit only).
  std::optional<Cached> cached(std::int64_t map_id);
  std::optional<Cached> cached(std::int64_t robot_id, std::string_view params_hash);
  /// params_hash of the validated parameters for this robot (throws as validated() does).
  std::string validated_params_hash(std::int64_t robot_id, const MapParams& params,
                                    const BuildRefinement& refine);
  // A cached map of figures alone, or a whole map, by id (counting a hit or a miss).
  std::optional<Cached> cached_figures(std::int64_t map_id);
  template <typename Match>
  std::optional<Cached> cached_where(const Match& match, bool count_miss);
  static MapHandle handle_of(const Cached& entry);
  void remember(Cached entry);

  storage::Store& store_;
  ServiceLimits limits_;
  mutable std::mutex mutex_;
  std::map<std::int64_t, std::shared_ptr<const Model>> models_;
  std::map<std::int64_t, storage::RobotRecord> records_;          // robots looked up before (by id)
  std::map<std::string, std::int64_t, std::less<>> ids_by_name_;  // names looked up before
  struct CacheEntry {
    std::int64_t map_id;
    Cached value;
    std::size_t bytes;
  };
  std::list<CacheEntry> lru_;  // most recent first
  CacheStats stats_;
};

/// Approximate bytes a decoded map occupies in memory.
std::size_t map_memory_bytes(const SafetyMap& map);
/// The same per sample, without the per-cuboid summaries (far fewer cuboids than samples).
std::size_t map_memory_bytes_per_sample(int dof, int directions);

}  // namespace safetymap::engine
