#pragma once
// Builds a Model from URDF text with urdfdom.
#include <map>
#include <optional>
#include <string>
#include <utility>

#include "core/common/error.hpp"
#include "core/model/model.hpp"

namespace safetymap {

/// A URDF over one of the ModelLimits; `limit()` is the field's name (e.g. "max_links").
class UrdfLimitExceeded : public InvalidInput {
 public:
  UrdfLimitExceeded(const std::string& message, std::string limit)
      : InvalidInput(message), limit_(std::move(limit)) {}
  const std::string& limit() const { return limit_; }

 private:
  std::string limit_;
};

struct JointOverride {
  std::optional<double> velocity_limit;  // replaces <limit velocity>, rad/s or m/s
  std::optional<double> armature;        // rotor inertia added to M_ii, kg m^2 (or kg)
  /// Position (rad or m) at which a movable joint off the base-to-tip path is held while its
  /// links are merged into the chain; 0 when not given. Only for such joints.
  std::optional<double> held;
  /// rad/s^2 or m/s^2 (URDF has none), for time-optimal timings that give none.
  std::optional<double> acceleration_limit;
};

struct UrdfOptions {
  std::string base_link;  // empty: the URDF root link
  std::string tip_link;   // empty: the single leaf below the base (error if several)
  std::map<std::string, JointOverride> overrides;  // keyed by joint name
  LinkOptions links;                               // capsules and body regions per link (issue #26)
  bool strict = false;  // physically impossible inertias (triangle inequality, mass 0 with
                        // a rotational inertia) become errors instead of warnings
  ModelLimits limits;
  std::string source;  // the file the URDF came from, for warnings (empty: not a file)
};

/// Throws InvalidInput unless `urdf_xml` is UTF-8 without a NUL byte: the parser reads past the
/// end of other text. load_urdf_string() checks it first; a client checks it before sending.
void check_urdf_text(const std::string& urdf_xml);
/// Parses URDF text. Throws InvalidInput with a message naming the link/joint and bad value,
/// UrdfLimitExceeded (before parsing) for text over options.limits. Movable joints off the
/// base-to-tip path (fingers, a head, a linkage's passive joints) are held (at 0 or at their
/// `held` override) and their links merged into the body they hang from; Model::warnings()
/// says so, as it does for impossible inertias and an implausible scale.
Model load_urdf_string(const std::string& urdf_xml, const UrdfOptions& options = {});
/// Reads and parses a URDF file.
Model load_urdf_file(const std::string& path, const UrdfOptions& options = {});

}  // namespace safetymap
