#pragma once
// The storage interface of the Safety Map service: robots and their computed maps.
// Backends: SqliteStore (storage/sqlite/sqlite_store.hpp) and PostgresStore
// (storage/postgres/postgres_store.hpp). Every failure throws StorageError (storage/error.hpp).
#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "storage/error.hpp"

namespace safetymap::storage {

/// A robot as submitted. Its content (everything but the name) identifies it.
struct NewRobot {
  std::string name;
  std::string urdf;
  std::string base_link;
  std::string tip_link;
  std::string overrides_json;  // opaque to storage; callers should canonicalize it
};

struct RobotRecord {
  std::int64_t id = 0;
  std::string name;
  std::string urdf;
  std::string content_hash;  // robot_content_hash() of the content
  std::string base_link;
  std::string tip_link;
  std::string overrides_json;
  std::int64_t created_unix_ms = 0;           // 0 for rows that predate schema version 2
  std::vector<std::string> other_names = {};  // every name but `name`, byte-wise sorted (v4)

  bool operator==(const RobotRecord&) const = default;
};

/// One opaque chunk of a map. (kind, seq) is unique within a map; kinds are caller-chosen,
/// non-empty and NUL-free (e.g. "samples", "summary"); seq >= 0 orders the chunks of a kind.
struct Blob {
  std::string kind;
  std::int64_t seq = 0;
  std::string data;  // raw bytes, may contain NULs

  bool operator==(const Blob&) const = default;
};

/// One refined extreme of a map: per cuboid, direction and figure, the sampled and the refined
/// value and the configuration attaining the refined one (schema version 3).
struct RefinedExtremeRow {
  std::int32_t cuboid = 0;
  std::int32_t direction = 0;
  std::string figure;    // "mass_max", "mass_min", "omega_zero_max" or "omega_free_max"
  double sampled = 0.0;  // NaN is stored as NULL and read back as NaN
  std::int64_t sampled_sample = -1;
  double refined = 0.0;
  std::vector<double> q;  // stored as little-endian binary64
  std::array<double, 3> reference_point_m{};
  bool improved = false;
  std::int64_t evaluations = 0;
};

/// One column of a map's per-cuboid figures (schema version 6): opaque bytes under a
/// caller-chosen name, unique within the map, non-empty and NUL-free.
struct FigureColumn {
  std::string name;
  std::string data;

  bool operator==(const FigureColumn&) const = default;
};

struct NewMap {
  std::int64_t robot_id = 0;
  std::string params_json;
  std::string params_hash;  // caller-defined identity of the parameters
  std::int64_t sample_count = 0;
  std::vector<Blob> blobs;
  std::vector<RefinedExtremeRow> refined = {};  // stored in the same transaction as the blobs
  std::vector<FigureColumn> figure_columns =
      {};  // its figures (schema version 6), same transaction
  // The figures as one opaque row (schema version 5; empty: none). Only copies of a map stored so
  // write it (safetymap migrate); this build writes figure_columns.
  std::string figures = {};
};

inline constexpr std::string_view kMapStatusComplete = "complete";

struct MapRecord {
  std::int64_t id = 0;
  std::int64_t robot_id = 0;
  std::string params_json;
  std::string params_hash;
  std::string status;  // always kMapStatusComplete: incomplete maps are never visible
  std::int64_t sample_count = 0;
  std::int64_t created_unix_ms = 0;  // 0 for rows that predate schema version 2
  std::string checksum;              // map_checksum() of the blobs

  bool operator==(const MapRecord&) const = default;
};

/// Lower-case hex SHA-256 identifying a robot's content: urdf, base_link, tip_link and
/// overrides_json, each length-prefixed (the name is not part of the content).
std::string robot_content_hash(const NewRobot& robot);

/// A blob's identity and the lower-case hex SHA-256 of its data.
struct BlobDigest {
  std::string kind;
  std::int64_t seq = 0;
  std::string sha256;
};

/// Lower-case hex SHA-256 over the blob checksums in (kind, seq) order (kinds compared
/// byte-wise): for each blob the bytes of kind, NUL, decimal seq, NUL, its hex SHA-256, newline.
std::string map_checksum(std::vector<BlobDigest> digests);
std::string map_checksum(const std::vector<Blob>& blobs);

/// A write committed on a store's database, by this store or another one on the same database
/// (another replica).
struct StoreChange {
  enum class Kind {
    kRobotStored,
    kRobotDeleted,  // with its maps
    kMapStored,
    kMapDeleted,
    kMissed,  // changes may have gone unseen (the listener (re)connected): check what is cached
    kLost,    // the listener lost the database (or cannot reach it); kMissed follows once back
  };
  Kind kind = Kind::kMissed;
  std::int64_t robot_id = 0;  // the robot, or the map's robot
  std::int64_t map_id = 0;    // 0 for robot changes

  bool operator==(const StoreChange&) const = default;
};

/// Held while one process builds a map (Store::claim_build); released when destroyed, and by
/// the database when the process holding it dies.
class BuildClaim {
 public:
  virtual ~BuildClaim() = default;
  /// Lets the processes waiting for this claim see how far the build is (phase: "sampling" or
  /// "refining"; fraction 0 to 1 within it). Best effort: never throws.
  virtual void publish_progress(std::string_view phase, double fraction) {
    (void)phase, (void)fraction;
  }
};

/// What a waiting claim_build learns of the build it waits for.
using BuilderProgress = std::function<void(std::string_view phase, double fraction)>;

/// Thread-safe storage of robots and maps. Reads see committed data only; a map and all its
/// blobs become visible atomically.
class Store {
 public:
  virtual ~Store() = default;

  /// Stores a robot, or returns the existing one with the same content hash, adding the name to
  /// its other_names when it is none of its names yet (one content is one robot, whatever it is
  /// called). Names are unique regardless of ASCII letter case across all robots: throws
  /// kAlreadyExists naming the robot that has the name (or one differing only in case).
  virtual RobotRecord put_robot(const NewRobot& robot) = 0;
  virtual std::optional<RobotRecord> get_robot(std::int64_t id) const = 0;
  /// The robot with this name or other name (exact spelling).
  virtual std::optional<RobotRecord> find_robot_by_name(std::string_view name) const = 0;
  virtual std::optional<RobotRecord> find_robot_by_hash(std::string_view content_hash) const = 0;
  /// All robots in id order.
  virtual std::vector<RobotRecord> list_robots() const = 0;
  /// Deletes a robot with all its maps and blobs; false if there was no such robot.
  virtual bool delete_robot(std::int64_t id) = 0;

  /// Stores a complete map with all its blobs atomically, or returns the existing map with the
  /// same (robot_id, params_hash) unchanged. Throws kNotFound for an unknown robot.
  virtual MapRecord put_map(const NewMap& map) = 0;
  virtual std::optional<MapRecord> get_map(std::int64_t id) const = 0;
  virtual std::optional<MapRecord> find_map(std::int64_t robot_id,
                                            std::string_view params_hash) const = 0;
  /// Maps in id order: of one robot, or of all robots for std::nullopt.
  virtual std::vector<MapRecord> list_maps(std::optional<std::int64_t> robot_id) const = 0;
  /// Deletes a map and its blobs; false if there was no such map.
  virtual bool delete_map(std::int64_t id) = 0;

  /// The blobs of one kind in seq order (empty if the map has none of that kind), each verified
  /// against its stored SHA-256. Throws kNotFound for an unknown map, kCorrupt on a mismatch.
  virtual std::vector<Blob> read_blobs(std::int64_t map_id, std::string_view kind) const = 0;
  /// The refined extremes of a map, ordered by cuboid, direction, figure (empty for a map built
  /// without refinement). Throws kNotFound for an unknown map.
  virtual std::vector<RefinedExtremeRow> read_refined(std::int64_t map_id) const = 0;
  /// The per-cuboid figures stored with a map, verified against their stored SHA-256; nullopt for
  /// a map stored without them (before schema version 5, or by older code). Throws kNotFound for
  /// an unknown map, kCorrupt on a mismatch.
  virtual std::optional<std::string> read_figures(std::int64_t map_id) const = 0;
  /// The figure columns of a map with these names that it has, in the order given, each verified
  /// against its stored SHA-256 (a name it lacks is left out; `names` empty: every column, by
  /// name). A map stored without columns (before schema version 6, or by older code) has none.
  /// Throws kNotFound for an unknown map, kCorrupt on a mismatch.
  virtual std::vector<FigureColumn> read_figure_columns(
      std::int64_t map_id, const std::vector<std::string>& names) const = 0;
  /// Adds figure columns to a stored map that has none (one stored before schema version 6, whose
  /// figures were computed since): all of them in one transaction, or nothing. Returns false,
  /// writing nothing, when the map is gone or has columns already (another process added them).
  /// The map's record, blobs and checksum are unchanged. Throws as other writes do (kReadOnly).
  virtual bool add_figure_columns(std::int64_t map_id,
                                  const std::vector<FigureColumn>& columns) = 0;
  /// Re-verifies every blob of a map and the map checksum; throws kCorrupt or kNotFound.
  virtual void verify_map(std::int64_t map_id) const = 0;

  /// Throws the kReadOnly error that `operation` would throw on a store opened read-only, so
  /// that a caller can refuse work whose result it could not store.
  virtual void check_writable(std::string_view operation) const = 0;

  /// Calls on_change from a thread of the store for every write committed on the database (by
  /// any store on it), and with kMissed whenever changes may have gone unseen (at the start,
  /// before watch_changes returns when the database is reachable, and after each reconnect:
  /// notifications are not replayed), and with kLost once when the database is lost (or cannot
  /// be reached when watching starts) until kMissed says it is back. Replaces an earlier callback;
  /// nullptr stops, and returns once no call is running. A backend whose database only this
  /// process writes to (SQLite) never calls it.
  virtual void watch_changes(std::function<void(const StoreChange&)> on_change) { (void)on_change; }

  /// Claims the build of the map (robot_id, params_hash) among every process sharing the
  /// database: waits while another holds the claim, calling `cancelled` about every 50 ms, and
  /// returns nullptr when it returns true; meanwhile `builder_progress` (may be empty) gets the
  /// holder's published progress whenever it changed. A backend that only this process writes
  /// to (SQLite) returns a claim at once.
  virtual std::unique_ptr<BuildClaim> claim_build(std::int64_t robot_id,
                                                  std::string_view params_hash,
                                                  const std::function<bool()>& cancelled,
                                                  const BuilderProgress& builder_progress) {
    (void)robot_id, (void)params_hash, (void)cancelled, (void)builder_progress;
    return std::make_unique<BuildClaim>();
  }

  /// Of these robot ids (maps ids), the ones still stored, in the order given. Rows never
  /// change once stored and ids are never reused, so this tells which cached rows are valid.
  virtual std::vector<std::int64_t> existing_robots(const std::vector<std::int64_t>& ids) const {
    std::vector<std::int64_t> found;
    for (const std::int64_t id : ids) {
      if (get_robot(id)) found.push_back(id);
    }
    return found;
  }
  virtual std::vector<std::int64_t> existing_maps(const std::vector<std::int64_t>& ids) const {
    std::vector<std::int64_t> found;
    for (const std::int64_t id : ids) {
      if (get_map(id)) found.push_back(id);
    }
    return found;
  }
};

}  // namespace safetymap::storage
