#pragma once
// A payload applied to a stored payload-free map with the exact update (no dynamics are
// recomputed: only the cached K_pseudo and tip pose, plus kinematics from q for velocities), and
// the ISO/TS 15066 comparison per cuboid, direction and body region.
#include <optional>
#include <string>
#include <vector>

#include "core/biomech/iso_ts_15066.hpp"
#include "core/payload/payload.hpp"
#include "core/safety_map/safety_map.hpp"

namespace safetymap {

/// Per body region: where the robot can move faster than the biomechanically safe velocity.
struct RegionSummary {
  std::string region;
  bool permitted = true;         // false: the standard permits no such contact at all
  double fraction_faster = 0.0;  // share of samples with robot max velocity > safe velocity
  Stats safe_velocity_mps;       // v_safe(m_u) over the samples
  Stats allowed_velocity_mps;    // min(robot max velocity, v_safe) over the samples
  // Set from refined extremes (core/refine): safe_velocity_mps.min / .max are then
  // v_safe(refined mass max / min), and the robot's refined omega_free max is compared with the
  // lowest safe velocity. The percentiles and fraction_faster stay those of the samples.
  bool refined = false;
  double robot_velocity_max_mps = 0.0;
  bool robot_may_be_faster = false;
  // The limit that sets the safe velocity: the region's force, or the pressure p A of the point's
  // contact (then `contact` is set). v_max is proportional to the limiting force for every mass,
  // so one limit binds for every sample. limit_force_n is the binding force (F or p A, transient
  // contact doubled); pressure_force_n is p A when the contact lies on this region.
  BindingLimit binding = BindingLimit::kForce;
  double limit_force_n = 0.0;
  std::optional<PressureContact> contact;
  std::optional<double> pressure_force_n;
  std::string note;  // for a point whose contact lies on another region: that it does
};

struct IsoOptions {
  std::vector<std::string> regions;  // snake_case names (see body_regions())
  ContactType contact = ContactType::kTransient;
};

/// Compares per-sample masses and robot velocities (both `count` long) with each region of
/// compared_regions(iso.regions, point_contact), the point's contact applied to its own region.
std::vector<RegionSummary> iso_summaries(
    const std::vector<double>& mass_kg, const std::vector<double>& velocity_mps,
    const IsoOptions& iso, const std::optional<PressureContact>& point_contact = std::nullopt);

/// ISO figures of the payload-free map for cuboid c and direction d (robot velocity: omega_free).
std::vector<RegionSummary> map_iso_summaries(const SafetyMap& map, int cuboid, int direction,
                                             const IsoOptions& iso);

struct PayloadMapOptions {
  std::vector<int> cuboids;     // ids to evaluate; empty: all
  std::vector<int> directions;  // indices into the map's directions; empty: all
  bool velocities = false;      // omega_zero / omega_free / lever arm at every point
  IsoOptions iso;               // empty regions: no comparison
  int threads = 0;              // 0: every core
  const std::atomic<bool>* cancel = nullptr;
  bool keep_samples = false;  // also return per-sample values (for pictures)
};

/// One point (the tip first, then each point of interest, then the shape's leading point named
/// kLeadingPointName when the payload has a shape) in one cuboid and direction. The leading point
/// is found per sample: the shape turns with the flange.
struct PointSummary {
  std::string name;  // "tip" or the point of interest's name
  Stats reflected_mass_kg;
  bool has_velocities = false;
  Stats omega_zero_mps;
  Stats omega_free_mps;
  Stats lever_arm_mps;                 // the tip's omega_free optimum mapped to the point
  std::vector<RegionSummary> regions;  // robot velocity: omega_free at the point (or, without
                                       // velocities, the map's stored omega_free at the tip)
  // With keep_samples: per sample of the cell, the mass and the robot velocity used above.
  std::vector<double> sample_mass_kg, sample_velocity_mps;
};

struct PayloadCell {
  int cuboid = 0;
  int direction = 0;
  std::int64_t count = 0;
  std::vector<PointSummary> points;
};

struct PayloadMapResult {
  std::vector<PayloadCell> cells;              // cuboid-major, then direction
  std::uint64_t mass_matrix_evaluations = 0;   // proof of no dynamics recomputation: stays 0
  std::uint64_t velocity_linear_programs = 0;  // velocity LPs solved (opposite directions share)
};

/// The points a payload is evaluated at, in the order of PayloadCell::points: the tip, each
/// point of interest, then the shape's leading point (kLeadingPointName) when it has a shape.
std::vector<PointOfInterest> payload_points(const Payload& payload);

/// Throws InvalidInput for a bad payload, cuboid id or direction index.
PayloadMapResult apply_payload(const Model& model, const SafetyMap& map, const Payload& payload,
                               const PayloadMapOptions& options);
/// The same for a payload already validated: it is not validated again.
PayloadMapResult apply_payload(const Model& model, const SafetyMap& map,
                               const ValidatedPayload& payload, const PayloadMapOptions& options);

}  // namespace safetymap
