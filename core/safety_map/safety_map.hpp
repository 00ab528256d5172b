#pragma once
// The payload-free Safety Map (docs/physics.md section 8): configurations sampled within the
// joint limits, binned by a reference point into workspace cuboids, with everything a later
// payload query needs so that it never recomputes dynamics.
#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/dynamics/dynamics.hpp"

namespace safetymap {

struct MapParams {
  double cuboid_side_m = 0.25;   // the paper's 25 cm
  std::int64_t samples = 10000;  // configurations drawn
  std::uint64_t seed = 1;
  std::vector<Vec3> directions = default_directions();  // unit vectors, W axes
  Vec3 p_ER = Vec3::Zero();                   // reference point, tip axes (tip origin default)
  std::optional<Eigen::AlignedBox3d> bounds;  // samples whose reference point is outside drop

  static std::vector<Vec3> default_directions();  // +x, -x, +y, -y, +z, -z
};

/// Limits that keep a build bounded (configurable by the service).
struct MapLimits {
  std::int64_t max_samples = 2'000'000;
  int max_directions = 64;
};

/// Throws InvalidInput naming the field: side, samples, directions (normalised here), bounds.
MapParams validated(const MapParams& params, const MapLimits& limits = {});

/// Percentile summary of one figure over the samples of a cuboid (linear interpolation between
/// order statistics; +infinity counts as the largest value).
struct Stats {
  double min = 0, p05 = 0, median = 0, p95 = 0, max = 0;
};
Stats summarize(std::vector<double>& values);  // reorders values; empty -> all NaN

struct Cuboid {
  Eigen::Vector3i index;  // integer cell: bounds = origin + side * [index, index + 1)
  Eigen::AlignedBox3d bounds;
  std::vector<std::int32_t> samples;  // indices into the map's sample arrays
};

struct DirectionSummary {
  std::int64_t count = 0;
  Stats reflected_mass_kg;
  Stats omega_zero_mps;
  Stats omega_free_mps;
};

/// Samples in structure-of-arrays form (sample k, direction d at k * D + d).
struct SafetyMap {
  MapParams params;
  int dof = 0;
  std::int64_t drawn = 0;                   // configurations drawn (== params.samples)
  std::vector<double> q;                    // N x dof
  std::vector<Mat6> K_pseudo;               // pseudo kinetic energy matrix, payload-free
  std::vector<Pose> X_WE;                   // tip pose
  std::vector<std::int32_t> cuboid;         // cuboid id of each sample
  std::vector<double> reflected_mass_kg;    // N x D, +infinity where unreachable
  std::vector<double> omega_zero_mps;       // N x D
  std::vector<double> omega_free_mps;       // N x D
  std::vector<Cuboid> cuboids;              // sorted by index (x, then y, then z)
  std::vector<DirectionSummary> summaries;  // cuboid c, direction d at c * D + d

  std::int64_t size() const { return static_cast<std::int64_t>(K_pseudo.size()); }
  int num_directions() const { return static_cast<int>(params.directions.size()); }
  Eigen::Map<const VecX> configuration(std::int64_t k) const { return {q.data() + k * dof, dof}; }
};

/// The phases of a map build, in order: drawing and binning samples, then (when asked for) the
/// refinement of the sampled extremes (core/refine).
enum class BuildPhase { kSampling, kRefining };
const char* to_string(BuildPhase phase);

struct BuildControl {
  int threads = 0;  // 0: every core
  // Called from the calling thread; the fraction runs from 0 to 1 within each phase.
  std::function<void(BuildPhase phase, double fraction)> progress;
  const std::atomic<bool>* cancel = nullptr;  // set to true to stop; build throws Cancelled
};

class Cancelled : public std::runtime_error {
 public:
  Cancelled() : std::runtime_error("map build cancelled") {}
};

/// Builds the payload-free map. Same model and params give the same map bit for bit,
/// whatever the thread count (sample k has its own random stream).
SafetyMap build_map(const Model& model, const MapParams& params, const BuildControl& control = {});

/// Recomputes cuboids (bins) and per-direction summaries from the sample arrays.
void index_and_summarize(SafetyMap& map);

/// The configuration of sample k (its own stream: splitmix64 of seed and k).
void sample_configuration(const Model& model, std::uint64_t seed, std::int64_t k, VecX& q);

}  // namespace safetymap
