#pragma once
// Certified extremes per cuboid (docs/refine.md): starting from the k most extreme samples of a
// cuboid, NLopt maximises and minimises the reflected mass and maximises the omega_zero and
// omega_free velocities over q, with q within the joint limits and the reference point inside
// the cuboid (intersected with the map's bounds). The best feasible point is kept, so a refined
// maximum is never below the sampled one and a refined minimum never above it.
//
// "Certified" means: every refined value is attained by the returned configuration, which is
// re-checked against the constraints and re-evaluated with the map's own formulas. It is a
// better bound than sampling, not a proof of the global extreme (local optimisation from k
// starts; docs/refine.md gives the measured miss rates).
#include <atomic>
#include <cstdint>
#include <functional>
#include <limits>
#include <vector>

#include "core/safety_map/payload_map.hpp"
#include "core/safety_map/safety_map.hpp"

namespace safetymap {

/// Local NLopt algorithms the refinement can use (chosen by measurement: docs/refine.md).
enum class RefineAlgorithm {
  kSlsqp,   ///< NLOPT_LD_SLSQP: sequential quadratic programming, analytic gradients
  kMma,     ///< NLOPT_LD_MMA: method of moving asymptotes, analytic gradients
  kCcsaq,   ///< NLOPT_LD_CCSAQ: conservative convex separable quadratic approximations
  kCobyla,  ///< NLOPT_LN_COBYLA: derivative-free linear approximations
};
const char* to_string(RefineAlgorithm algorithm);

enum class RefineObjective { kMassMax, kMassMin, kOmegaZeroMax, kOmegaFreeMax };
const char* to_string(RefineObjective objective);

/// How a velocity maximum is posed to NLopt.
enum class VelocityFormulation {
  kLifted,         ///< over (q, qd, v): max v s.t. J_R(q) qd = v [u; 0], |qd| <= qd_max (smooth;
                   ///< a chain with more non-zero rows than 2n + 1 variables uses kValueFunction)
  kValueFunction,  ///< over q: max of the LP value v*(q) (piecewise smooth; gradient by the dual)
};
const char* to_string(VelocityFormulation formulation);

struct RefineOptions {
  int starts = 4;                      // k: most extreme samples each objective starts from
  double start_separation_rad = 1.0;   // |q_a - q_b| between starts where possible (0: off)
  int max_evaluations = 150;           // objective evaluations per start
  double position_tolerance_m = 1e-9;  // a point counts inside the cuboid up to this
  RefineAlgorithm mass_algorithm = RefineAlgorithm::kSlsqp;
  RefineAlgorithm velocity_algorithm = RefineAlgorithm::kSlsqp;
  VelocityFormulation velocity_formulation = VelocityFormulation::kLifted;
  double xtol_rel = 1e-8;  // NLopt stopping tolerances (per start)
  double ftol_rel = 1e-10;
  bool mass = true;                               // refine mass_max and mass_min
  bool velocities = true;                         // refine omega_zero_max and omega_free_max
  std::vector<int> cuboids;                       // ids to refine; empty: all
  std::vector<int> directions;                    // indices into the map's directions; empty: all
  int threads = 1;                                // 0: every core; results do not depend on it
  std::function<void(double fraction)> progress;  // called from the calling thread
  const std::atomic<bool>* cancel = nullptr;      // set to true: refine throws Cancelled
};

/// One refined extreme of one figure in one cuboid and direction.
struct RefinedExtreme {
  double sampled = std::numeric_limits<double>::quiet_NaN();  // extreme over the samples
  std::int32_t sampled_sample = -1;  // index (into the map's arrays) of the sample attaining it
  double refined = std::numeric_limits<double>::quiet_NaN();  // never worse than sampled
  VecX q;                    // configuration attaining `refined` (the sample's if not improved)
  Vec3 p_WR = Vec3::Zero();  // reference point at q
  bool improved = false;     // refined strictly beyond sampled
  bool refined_run = false;  // false: not requested (see RefineOptions::mass / velocities)
  int evaluations = 0;       // objective evaluations spent over all starts
};

struct CuboidRefinement {
  int cuboid = 0;
  int direction = 0;
  Eigen::AlignedBox3d box;        // the constraint: cuboid bounds within the map's bounds
  RefinedExtreme mass_max;        // kg (+infinity: a configuration in the box cannot move along u)
  RefinedExtreme mass_min;        // kg
  RefinedExtreme omega_zero_max;  // m/s
  RefinedExtreme omega_free_max;  // m/s
};

struct MapRefinement {
  std::vector<CuboidRefinement> cells;  // cuboid-major, then direction (in the order requested)
  std::int64_t evaluations = 0;
};

/// Refines one cuboid and direction of a map built from `model`. Throws InvalidInput for a
/// model/map mismatch, bad ids or options; Cancelled when options.cancel is set.
CuboidRefinement refine_cuboid(const Model& model, const SafetyMap& map, int cuboid, int direction,
                               const RefineOptions& options = {});

/// Refines every requested cuboid and direction, in parallel over cells. Deterministic: the
/// result depends only on the model, the map and the options (not on threads or timing).
MapRefinement refine_map(const Model& model, const SafetyMap& map,
                         const RefineOptions& options = {});

/// ISO/TS 15066 figures of one refined cell, worst case over the cuboid (the extremes may sit at
/// different configurations, so this is an envelope, not one configuration's pair).
struct RefinedRegion {
  std::string region;
  bool permitted = true;                // false: the standard permits no such contact
  double safe_velocity_min_mps = 0.0;   // v_safe(mass_max.refined): the binding limit
  double safe_velocity_max_mps = 0.0;   // v_safe(mass_min.refined)
  double robot_velocity_max_mps = 0.0;  // omega_free_max.refined
  bool robot_may_be_faster = false;     // robot_velocity_max_mps > safe_velocity_min_mps
};

/// Per region of iso.regions (contact iso.contact). Needs mass and velocities refined; throws
/// InvalidInput otherwise or for an unknown region.
std::vector<RefinedRegion> refined_iso_summaries(const CuboidRefinement& cell,
                                                 const IsoOptions& iso);

/// Refinement as an option of a map build; part of the map's identity (docs/refine.md).
struct BuildRefinement {
  bool enabled = false;
  std::vector<int> cuboids;  // cuboid ids to refine (sorted, unique); empty: every cuboid
  int starts = 4;            // k: RefineOptions::starts

  bool operator==(const BuildRefinement&) const = default;
};
inline constexpr int kMaxRefineStarts = 64;

/// Sorts and deduplicates the cuboid ids; throws InvalidInput naming refine_starts (1 to
/// kMaxRefineStarts) or a negative refine_cuboids entry.
BuildRefinement validated(const BuildRefinement& refinement);

/// Throws InvalidInput for a refine_cuboids id the map does not have.
void check_cuboids(const BuildRefinement& refinement, const SafetyMap& map);

/// The refined cell of (cuboid, direction), or nullptr when that cell was not refined.
const CuboidRefinement* find_cell(const MapRefinement& refinement, int cuboid, int direction);

/// The map's ISO/TS 15066 figures of one cell (map_iso_summaries), with the refined envelope
/// (RegionSummary::refined) when `cell` is given.
std::vector<RegionSummary> map_iso_summaries(const SafetyMap& map, int cuboid, int direction,
                                             const IsoOptions& iso, const CuboidRefinement* cell);

}  // namespace safetymap
