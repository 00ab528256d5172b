#pragma once
// ISO/TS 15066:2016 Annex A biomechanical limits (power and force limiting) and the
// biomechanically safe relative speed they imply. See docs/biomech.md.
#include <cmath>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace safetymap {

/// One specific body area of Table A.2 with its quasi-static maximum permissible pressure.
struct BodyLocation {
  std::string_view name;          // stable snake_case key, e.g. "forehead"
  std::string_view title;         // wording of the standard, e.g. "Middle of forehead"
  double max_pressure_n_per_cm2;  // quasi-static p_s
};

/// One body region of Tables A.2 and A.3 (quasi-static values).
struct BodyRegion {
  std::string_view name;            // stable snake_case key, e.g. "skull_forehead"
  std::string_view title;           // wording of the standard, e.g. "Skull and forehead"
  double max_force_n;               // quasi-static F
  double spring_constant_n_per_mm;  // effective spring constant k
  double effective_mass_kg;         // effective human mass m_H
  bool transient_permitted;         // false for skull/forehead and face
  std::span<const BodyLocation> locations;
};

enum class ContactType { kQuasiStatic, kTransient };

/// Table A.2's footnote: transient contact limits (force and pressure) are twice the quasi-static
/// ones, where the region permits transient contact.
inline constexpr double kTransientFactor = 2.0;

/// The contact for the pressure form F = p A: the body location whose pressure limit applies and
/// the contact area A.
struct PressureContact {
  std::string location;  // a BodyLocation::name of the region
  double contact_area_cm2 = 0.0;
};

/// Which limit of Table A.2 sets v_max: the region's force F or the location's pressure p A.
enum class BindingLimit { kForce, kPressure };

/// "force" or "pressure".
std::string_view to_string(BindingLimit binding);

struct SafeVelocity {
  bool permitted = true;         // false: the standard permits no such contact; v_max is 0
  double v_max_m_per_s = 0.0;    // the binding limit's F / sqrt(mu k)
  double reduced_mass_kg = 0.0;  // mu = (1/m_H + 1/m_R)^-1
  double force_limit_n = 0.0;    // the binding force: F, or p A when pressure binds
  double energy_limit_j = 0.0;   // force_limit_n^2 / (2 k)
  BindingLimit binding = BindingLimit::kForce;
  double force_form_v_max_m_per_s = 0.0;  // F / sqrt(mu k) (transient F doubled)
  // With a contact: p A / sqrt(mu k) (transient p doubled) and the force p A; without: empty.
  std::optional<double> pressure_form_v_max_m_per_s;
  std::optional<double> pressure_force_n;
  std::string note;  // why contact is refused, or empty
};

/// The twelve body regions, in the order of the standard.
std::span<const BodyRegion> body_regions();

/// Region by snake_case name; throws InvalidInput listing the valid names.
const BodyRegion& body_region(std::string_view name);

/// Location of a region by snake_case name; throws InvalidInput listing the region's locations.
const BodyLocation& body_location(const BodyRegion& region, std::string_view name);

/// The region whose Table A.2 row lists `location`. Throws InvalidInput naming `field` and the
/// value and listing every location.
const BodyRegion& region_of_location(std::string_view location,
                                     std::string_view field = "contact.location");

/// Throws InvalidInput naming `field` ("points[2].contact") for an unknown location or an area
/// that is not positive and finite, or above kMaxContactAreaCm2.
void validate_contact(const PressureContact& contact, std::string_view field);

/// A contact area beyond any payload surface (1 m^2).
inline constexpr double kMaxContactAreaCm2 = 1e4;

/// The regions a point is compared with: `regions`, then the region of its contact's location
/// when that is not among them.
std::vector<std::string> compared_regions(const std::vector<std::string>& regions,
                                          const std::optional<PressureContact>& point_contact);

/// safe_velocity of a point that may carry a contact: with the contact's pressure limit on the
/// region of its location; on any other region the force form alone, with a note saying that the
/// point's contact lies elsewhere.
SafeVelocity point_safe_velocity(double robot_mass_kg, std::string_view region, ContactType contact,
                                 const std::optional<PressureContact>& point_contact);

/// v_max and the binding limit of safe_velocity at one robot mass.
struct SpeedAtMass {
  double v_max_m_per_s = 0.0;
  BindingLimit binding = BindingLimit::kForce;
};

/// safe_velocity's constants for one region, contact type and pressure contact, resolved once,
/// for many masses (a trajectory's states): no lookup and no allocation per mass. at() is bit for
/// bit safe_velocity's v_max_m_per_s and binding.
struct RegionSpeedLaw {
  const BodyRegion* region = nullptr;
  bool permitted = true;  // false: no such contact (transient on skull/forehead or face)
  double force_n = 0.0;   // F, doubled for transient contact
  double k_n_per_m = 0.0;
  std::optional<double> pressure_force_n;  // p A, doubled for transient contact

  /// mu = (1/m_H + 1/m_R)^-1, m_H for an infinite robot mass.
  double reduced_mass(double robot_mass_kg) const {
    const double m_h = region->effective_mass_kg;
    return std::isinf(robot_mass_kg) ? m_h : 1.0 / (1.0 / m_h + 1.0 / robot_mass_kg);
  }
  /// Throws InvalidInput for a mass that is not positive (NaN included); +infinity is allowed.
  SpeedAtMass at(double robot_mass_kg) const;
};

/// The law of safe_velocity(mass, region, contact, pressure); throws what it throws for the
/// region, location and area.
RegionSpeedLaw region_speed_law(std::string_view region, ContactType contact,
                                const std::optional<PressureContact>& pressure = std::nullopt);
/// The law of point_safe_velocity(mass, region, contact, point_contact).
RegionSpeedLaw point_region_speed_law(std::string_view region, ContactType contact,
                                      const std::optional<PressureContact>& point_contact);

/// Maximum permissible relative speed of a robot of reflected mass robot_mass_kg (> 0, or
/// +infinity for a direction the robot cannot move in, giving mu = m_H) striking `region`.
/// Without a contact: the force form F. With one: the stricter (smaller v_max) of the force form
/// F and the pressure form p A; `binding` says which, kForce on a tie, and both figures are
/// reported. Transient contact uses twice the quasi-static force and pressure; where the standard
/// permits no transient contact (skull/forehead, face) the result has permitted = false and every
/// v_max 0. Throws InvalidInput naming the field and value for a bad mass, region, location or
/// area.
SafeVelocity safe_velocity(double robot_mass_kg, std::string_view region, ContactType contact,
                           const std::optional<PressureContact>& pressure = std::nullopt);

}  // namespace safetymap
