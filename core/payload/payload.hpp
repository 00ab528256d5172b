#pragma once
// A rigid payload on the tip and the laws that update the pseudo kinetic energy matrix K_pseudo for
// it (docs/physics.md sections 4 and 5, paper section III).
#include <array>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/biomech/iso_ts_15066.hpp"
#include "core/dynamics/dynamics.hpp"
#include "core/payload/payload_shape.hpp"

namespace safetymap {

struct PointOfInterest {
  std::string name;
  Vec3 p_EP = Vec3::Zero();  // tip axes, from the tip origin
  // The body location it may strike and the contact area: adds the pressure limit p A on that
  // location's region (docs/physics.md section 7).
  std::optional<PressureContact> contact = std::nullopt;
};

/// The name under which results report a payload shape's leading point.
inline constexpr std::string_view kLeadingPointName = "leading";

struct Payload {
  double mass_kg = 0.0;
  Vec3 p_ECm = Vec3::Zero();   // centre of mass, tip axes, from the tip origin
  Mat3 I_Cm_E = Mat3::Zero();  // rotational inertia about the centre of mass, tip axes
  std::vector<PointOfInterest> points;
  // With a shape, every configuration and direction also evaluates the shape's leading point
  // along the direction (leading_point), with the contact `leading_contact` when given.
  std::optional<PayloadShape> shape = std::nullopt;
  std::optional<PressureContact> leading_contact = std::nullopt;
};

/// Builds I_Cm_E from the six numbers ixx, iyy, izz, ixy, ixz, iyz.
Mat3 inertia_from_components(double ixx, double iyy, double izz, double ixy, double ixz,
                             double iyz);

/// Throws InvalidInput naming the field ("points[2].position_m", "points[2].contact.area_cm2") for
/// a non-finite point, one beyond kMaxLengthM, or a bad contact. `field` is the points' field name.
void validate_point(const PointOfInterest& point, std::string_view field);

/// Throws InvalidInput naming the field ("payload.mass_kg", "payload.inertia",
/// "payload.points[2]", "payload.shape.box.half_extents_m[1]", "payload.leading_contact") for a
/// non-positive or non-finite mass, a non-finite or non-PSD inertia, a bad point, shape or
/// contact, or a leading contact without a shape. Returns warnings (triangle inequality
/// violated) and, with a shape, the note on how the leading point is chosen.
std::vector<std::string> validate_payload(const Payload& payload);

/// A payload validate_payload has accepted, with its warnings: what the whole-map update takes,
/// so that a caller reporting the warnings does not validate the payload a second time.
struct ValidatedPayload {
  explicit ValidatedPayload(Payload unchecked);  // validate_payload (InvalidInput)

  const Payload payload;
  const std::vector<std::string> warnings;
};

/// Spatial inertia C of the payload at the tip origin in W axes, for twists [v; w].
Mat6 payload_spatial_inertia(const Payload& payload, const Mat3& R_WE);

/// Exact update K_pseudo* = (I + K_pseudo C)^-1 K_pseudo; equals J (M + J^T C J)^-1 J^T for
/// every n.
Mat6 exact_update(const Mat6& K_pseudo, const Mat6& C);

namespace detail {

/// The payload constants of the factored update.
struct FactoredPayload {
  double sqrt_mass = 0.0;
  Vec3 p_ECm = Vec3::Zero();
  Mat3 L_E = Mat3::Zero();  // I_Cm_E = L_E L_E^T
};

/// 1 / (u^T K_pseudo_PP u), or unreachable (infinity) at or below kUnreachableRelTol * scale_vv.
inline ReflectedMass mass_from_block(const Mat3& K_pseudo_PP, const Vec3& u, double scale_vv) {
  // Column by column: Eigen's 3x3 product is a call at -O2.
  const double denominator =
      u.dot(K_pseudo_PP.col(0) * u[0] + K_pseudo_PP.col(1) * u[1] + K_pseudo_PP.col(2) * u[2]);
  if (!(scale_vv > 0.0) || denominator <= kUnreachableRelTol * scale_vv) {
    return {std::numeric_limits<double>::infinity(), false};
  }
  return {1.0 / denominator, true};
}

/// The prepared state of the factored update for L configurations at once, lane-minor
/// (v[...][l] belongs to configuration l), so that payload.cpp loads a value's L lanes as one
/// vector register. Plain arrays; [row][column].
template <int L>
struct FactoredState {
  double K_pseudo[6][6][L];  // payload-free K_pseudo
  double c[3][L];            // centre of mass offset in W (H = hat(c_W))
  double B[3][3][L];         // R_WE L_E (B B^T = I_W)
  double Q[3][3][L];         // K_pseudo_vw - H K_pseudo_ww
  double BtKww[3][3][L];     // B^T K_pseudo_ww
  double S_L[6][6][L];       // S = L D L^T, rows and columns ordered [w; v]: strictly lower L
  double S_d_inv[6][L];      // 1 / D
  double scale_vv[L];  // max |K_pseudo_vv| (its largest diagonal entry): unreachable threshold
};

}  // namespace detail

/// The exact update in factored form, for many configurations and points with one payload.
///
/// With C = G^T G, G = [[a I, -a H], [0, B^T]] (a = sqrt(m), H = hat(c_W), B B^T = I_W), the
/// push-through identity gives K_pseudo* = (I + K_pseudo C)^-1 K_pseudo = K_pseudo - K_pseudo G^T
/// S^-1 G K_pseudo with S = I + G K_pseudo G^T, which is symmetric positive definite with
/// eigenvalues >= 1, so its LDL^T factorisation (no pivoting, no square roots) always exists and is
/// backward stable. Preparing forms S from 3x3 blocks and factors it; each (point, direction) then
/// costs z = G K_pseudo w (a few 3x3 times 3-vector products) and one 6x6 triangular solve.
/// Straight-line code, no allocation (docs/payload.md). ExactPayloadUpdatePair does the same for
/// two configurations at once.
class ExactPayloadUpdate {
 public:
  /// Validates the payload (InvalidInput) and factors its rotational inertia.
  explicit ExactPayloadUpdate(const Payload& payload);

  /// Sets the configuration: the cached payload-free K_pseudo and the tip orientation R_WE.
  void prepare(const Mat6& K_pseudo, const Mat3& R_WE);

  /// Reflected mass along unit u at the point offset r_W (W axes) from the tip origin.
  ReflectedMass mass(const Vec3& u, const Vec3& r_W = Vec3::Zero()) const;

  /// K_pseudo*_PP: the translational 3x3 block of K_pseudo* at the point offset r_W from the tip
  /// origin. For many directions at one point: one block, then mass_along() per direction.
  Mat3 point_block(const Vec3& r_W = Vec3::Zero()) const;

  /// Reflected mass along unit u from a block returned by point_block().
  ReflectedMass mass_along(const Mat3& K_pseudo_PP, const Vec3& u) const {
    return detail::mass_from_block(K_pseudo_PP, u, state_.scale_vv[0]);
  }

  /// The whole K_pseudo* (6x6), for callers that need it.
  Mat6 K_pseudo_star() const;

 private:
  detail::FactoredPayload payload_;
  detail::FactoredState<1> state_;
};

/// ExactPayloadUpdate for two configurations at once (0 and 1): the same arithmetic in two-lane
/// vector code (one SSE register holds both configurations' values), so each result is bit for
/// bit the single update's, at about 1.7 times its throughput (docs/payload.md). For batches
/// such as whole-map updates. No allocation.
class ExactPayloadUpdatePair {
 public:
  explicit ExactPayloadUpdatePair(const Payload& payload);           // validates it (InvalidInput)
  explicit ExactPayloadUpdatePair(const ValidatedPayload& payload);  // not validated again

  /// Sets both configurations (cached K_pseudo and tip orientation of each).
  void prepare(const Mat6& K_pseudo0, const Mat3& R_WE0, const Mat6& K_pseudo1, const Mat3& R_WE1);

  /// Reflected masses along unit u at the offsets r_W0 (configuration 0) and r_W1 (1), W axes.
  std::array<ReflectedMass, 2> mass(const Vec3& u, const Vec3& r_W0 = Vec3::Zero(),
                                    const Vec3& r_W1 = Vec3::Zero()) const;

  /// K_pseudo*_PP of both configurations at the offsets r_W0 and r_W1.
  std::array<Mat3, 2> point_block(const Vec3& r_W0 = Vec3::Zero(),
                                  const Vec3& r_W1 = Vec3::Zero()) const;

  /// Reflected mass along unit u from configuration k's block (k = 0 or 1).
  ReflectedMass mass_along(int k, const Mat3& K_pseudo_PP, const Vec3& u) const {
    return detail::mass_from_block(K_pseudo_PP, u, state_.scale_vv[k]);
  }

 private:
  detail::FactoredPayload payload_;
  detail::FactoredState<2> state_;
};

enum class UpdateMethod { kExact, kSchur, kRotationLocked, kPointMass, kFromScratch };

/// "exact", "schur", "rotation_locked", "point_mass", "from_scratch"; InvalidInput otherwise.
UpdateMethod parse_update_method(std::string_view name);
std::string_view to_string(UpdateMethod method);

/// K_pseudo*_vv at the tip by the paper's eqs. 13-16 (3x3 blocks of Lambda = K_pseudo^-1). Throws
/// NotApplicable if n < 6 or K_pseudo is singular.
Mat3 schur_update_vv(const Mat6& K_pseudo, int dof, const Payload& payload, const Mat3& R_WE);
/// Paper eq. 17, rotation-locked limit: (Lambda_vv + m I)^-1. Same preconditions as Schur.
Mat3 rotation_locked_update_vv(const Mat6& K_pseudo, int dof, double mass_kg);
/// Point-mass limit: (K_pseudo_vv^-1 + m I)^-1, computed as K_pseudo_vv (I + m K_pseudo_vv)^-1
/// (any n).
Mat3 point_mass_update_vv(const Mat6& K_pseudo, double mass_kg);

/// The result of one update method at the tip, with the exact value beside it.
struct MethodMass {
  UpdateMethod method = UpdateMethod::kExact;
  ReflectedMass method_mass;    // by the chosen method
  ReflectedMass exact_mass;     // by the exact law
  double relative_error = 0.0;  // (method - exact) / exact; 0 when both are unreachable
};

/// Reflected mass at the tip along unit u after attaching the payload, by `method`
/// (kFromScratch is not a closed-form law: use attach_payload instead).
/// K_pseudo_star = exact_update(K_pseudo, payload_spatial_inertia(payload, R_WE)) is the caller's
/// (it needs it for other points too), so the exact law is evaluated once.
MethodMass payload_tip_mass(const Mat6& K_pseudo, const Mat6& K_pseudo_star, int dof,
                            const Payload& payload, const Mat3& R_WE, const Vec3& u,
                            UpdateMethod method);

/// A new model with the payload rigidly fixed to the tip body (reference for from_scratch).
Model attach_payload(const Model& model, const Payload& payload);

}  // namespace safetymap
