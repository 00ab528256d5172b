#pragma once
// The lowest reflected mass at a fixed tool pose (docs/refine.md): for an arm with more than six
// joints, search the self-motion of a configuration q0 (the tip pose held by equality
// constraints, q within the joint limits) for the configuration with the smallest m_u at the tip
// or a point of interest, and report the ISO/TS 15066 safe velocity gained.
#include <atomic>
#include <string>

#include "core/biomech/iso_ts_15066.hpp"
#include "core/refine/refine.hpp"

namespace safetymap {

struct MassReductionRequest {
  VecX q0;                       // start configuration, within the joint limits
  Vec3 u = Vec3::UnitX();        // direction of the collision, W axes (normalised here)
  Vec3 p_EP = Vec3::Zero();      // point of interest, tip axes (default: the tip origin)
  std::string region = "chest";  // ISO/TS 15066 body region (see body_regions())
  ContactType contact = ContactType::kTransient;
};

struct MassReductionOptions {
  double position_tolerance_m = 1e-6;       // accepted |p_WE(q) - p_WE(q0)|
  double orientation_tolerance_rad = 1e-6;  // accepted |log(R_WE(q0)^T R_WE(q))|
  int trace_steps = 400;         // self-motion tracing: steps along each null-space direction
  double trace_step_rad = 0.02;  // joint-space length of one tracing step
  int starts = 3;                // local searches from the lowest traced local minima (+ q0)
  int max_evaluations = 300;     // per local search
  RefineAlgorithm algorithm = RefineAlgorithm::kSlsqp;  // slsqp or cobyla (equalities needed)
  const std::atomic<bool>* cancel = nullptr;            // set to true: throws Cancelled
};

struct MassReduction {
  VecX q;                              // the configuration found (q0 when nothing is lower)
  double mass_before_kg = 0.0;         // m_u at q0 (+infinity: u unreachable there)
  double mass_after_kg = 0.0;          // m_u at q, <= mass_before_kg
  double position_error_m = 0.0;       // achieved |p_WE(q) - p_WE(q0)|
  double orientation_error_rad = 0.0;  // achieved |log(R_WE(q0)^T R_WE(q))|
  SafeVelocity safe_before;            // safe_velocity(mass_before_kg, region, contact)
  SafeVelocity safe_after;
  double safe_velocity_gain_mps = 0.0;  // safe_after.v_max - safe_before.v_max (>= 0)
  int traced_points = 0;                // self-motion points visited by the tracing
  int evaluations = 0;                  // objective evaluations of the local searches
};

/// Throws NotApplicable ("no redundancy: ...") when the model has 6 joints or fewer,
/// InvalidInput naming the field for a bad request or options, Cancelled when cancelled.
MassReduction minimize_reflected_mass(const Model& model, const MassReductionRequest& request,
                                      const MassReductionOptions& options = {});

/// Damped Newton projection of q onto the tip pose X_WE_target (q stays within the limits).
/// Returns whether the pose error fell below 1e-12 m / 1e-12 rad within `iterations` steps.
bool project_to_pose(const Model& model, Workspace& ws, const Pose& X_WE_target, VecX& q,
                     int iterations = 20);

}  // namespace safetymap
