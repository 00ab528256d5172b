#include "core/biomech/iso_ts_15066.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "core/common/error.hpp"

namespace safetymap {
namespace {

// ISO/TS 15066:2016 "Robots and robotic devices - Collaborative robots", Annex A:
//   Table A.2 (biomechanical limits): quasi-static maximum permissible pressure p_s per body
//     area (N/cm^2) and quasi-static maximum permissible force F per body region (N);
//     transient limits are 2 x these (footnote), none for skull/forehead and face (A.3.2).
//   Table A.3 (body model): effective spring constant k (N/mm) and effective mass m_H (kg).
// Checked against docs/physics.md section 7 and public transcriptions of both tables
// (see docs/biomech.md). D / ND: dominant / non-dominant hand.
constexpr std::array kSkull{
    BodyLocation{"forehead", "Middle of forehead", 130.0},
    BodyLocation{"temple", "Temple", 110.0},
};
constexpr std::array kFace{BodyLocation{"masticatory_muscle", "Masticatory muscle", 110.0}};
constexpr std::array kNeck{
    BodyLocation{"neck_muscle", "Neck muscle", 140.0},
    BodyLocation{"seventh_neck_muscle", "Seventh neck muscle", 210.0},
};
constexpr std::array kBack{
    BodyLocation{"shoulder_joint", "Shoulder joint", 160.0},
    BodyLocation{"fifth_lumbar_vertebra", "Fifth lumbar vertebra", 210.0},
};
constexpr std::array kChest{
    BodyLocation{"sternum", "Sternum", 120.0},
    BodyLocation{"pectoral_muscle", "Pectoral muscle", 170.0},
};
constexpr std::array kAbdomen{BodyLocation{"abdominal_muscle", "Abdominal muscle", 140.0}};
constexpr std::array kPelvis{BodyLocation{"pelvic_bone", "Pelvic bone", 210.0}};
constexpr std::array kUpperArm{
    BodyLocation{"deltoid_muscle", "Deltoid muscle", 190.0},
    BodyLocation{"humerus", "Humerus", 220.0},
};
constexpr std::array kLowerArm{
    BodyLocation{"radial_bone", "Radial bone", 190.0},
    BodyLocation{"forearm_muscle", "Forearm muscle", 180.0},
    BodyLocation{"arm_nerve", "Arm nerve", 180.0},
};
constexpr std::array kHand{
    BodyLocation{"forefinger_pad_dominant", "Forefinger pad D", 300.0},
    BodyLocation{"forefinger_pad_non_dominant", "Forefinger pad ND", 270.0},
    BodyLocation{"forefinger_end_joint_dominant", "Forefinger end joint D", 280.0},
    BodyLocation{"forefinger_end_joint_non_dominant", "Forefinger end joint ND", 220.0},
    BodyLocation{"thenar_eminence", "Thenar eminence", 200.0},
    BodyLocation{"palm_dominant", "Palm D", 260.0},
    BodyLocation{"palm_non_dominant", "Palm ND", 260.0},
    BodyLocation{"back_of_hand_dominant", "Back of the hand D", 200.0},
    BodyLocation{"back_of_hand_non_dominant", "Back of the hand ND", 190.0},
};
constexpr std::array kThigh{
    BodyLocation{"thigh_muscle", "Thigh muscle", 250.0},
    BodyLocation{"kneecap", "Kneecap", 220.0},
};
constexpr std::array kLowerLeg{
    BodyLocation{"middle_of_shin", "Middle of shin", 220.0},
    BodyLocation{"calf_muscle", "Calf muscle", 210.0},
};

// Fields: name, title, F (N), k (N/mm), m_H (kg), transient contact permitted, locations.
constexpr std::array kRegions{
    BodyRegion{"skull_forehead", "Skull and forehead", 130.0, 150.0, 4.4, false, kSkull},
    BodyRegion{"face", "Face", 65.0, 75.0, 4.4, false, kFace},
    BodyRegion{"neck", "Neck", 150.0, 50.0, 1.2, true, kNeck},
    BodyRegion{"back_shoulders", "Back and shoulders", 210.0, 35.0, 40.0, true, kBack},
    BodyRegion{"chest", "Chest", 140.0, 25.0, 40.0, true, kChest},
    BodyRegion{"abdomen", "Abdomen", 110.0, 10.0, 40.0, true, kAbdomen},
    BodyRegion{"pelvis", "Pelvis", 180.0, 25.0, 40.0, true, kPelvis},
    BodyRegion{"upper_arm_elbow", "Upper arms and elbow joints", 150.0, 30.0, 3.0, true, kUpperArm},
    BodyRegion{"lower_arm_wrist", "Lower arms and wrist joints", 160.0, 40.0, 2.0, true, kLowerArm},
    BodyRegion{"hand_fingers", "Hands and fingers", 140.0, 75.0, 0.6, true, kHand},
    BodyRegion{"thigh_knee", "Thighs and knees", 220.0, 50.0, 75.0, true, kThigh},
    BodyRegion{"lower_leg", "Lower legs", 130.0, 60.0, 75.0, true, kLowerLeg},
};

template <typename Range>
std::string quoted_names(const Range& items) {
  std::string out;
  for (const auto& item : items) {
    if (!out.empty()) out += ", ";
    out += "'" + std::string(item.name) + "'";
  }
  return out;
}

}  // namespace

std::string_view to_string(BindingLimit binding) {
  return binding == BindingLimit::kPressure ? "pressure" : "force";
}

std::span<const BodyRegion> body_regions() {
  return kRegions;
}

const BodyRegion& body_region(std::string_view name) {
  for (const BodyRegion& region : kRegions) {
    if (region.name == name) return region;
  }
  throw InvalidInput("region: unknown body region '" + std::string(name) +
                     "'; valid regions: " + quoted_names(kRegions));
}

const BodyLocation& body_location(const BodyRegion& region, std::string_view name) {
  for (const BodyLocation& location : region.locations) {
    if (location.name == name) return location;
  }
  throw InvalidInput("location: unknown body location '" + std::string(name) + "' for region '" +
                     std::string(region.name) +
                     "'; valid locations: " + quoted_names(region.locations));
}

const BodyRegion& region_of_location(std::string_view location, std::string_view field) {
  for (const BodyRegion& region : kRegions) {
    for (const BodyLocation& candidate : region.locations) {
      if (candidate.name == location) return region;
    }
  }
  std::string all;
  for (const BodyRegion& region : kRegions) {
    if (!all.empty()) all += ", ";
    all += quoted_names(region.locations);
  }
  throw InvalidInput(std::string(field) + " = '" + std::string(location.substr(0, 64)) +
                     "' is not a body location of ISO/TS 15066 Table A.2; valid locations: " + all);
}

void validate_contact(const PressureContact& contact, std::string_view field) {
  region_of_location(contact.location, std::string(field) + ".location");
  const double area = contact.contact_area_cm2;
  if (!(area > 0.0) || !std::isfinite(area) || area > kMaxContactAreaCm2) {
    throw InvalidInput(std::string(field) + ".area_cm2 = " + format_number(area) +
                       " must be positive, finite and at most " +
                       format_number(kMaxContactAreaCm2));
  }
}

std::vector<std::string> compared_regions(const std::vector<std::string>& regions,
                                          const std::optional<PressureContact>& point_contact) {
  std::vector<std::string> out = regions;
  if (point_contact) {
    const std::string_view own = region_of_location(point_contact->location).name;
    if (std::find(out.begin(), out.end(), own) == out.end()) out.emplace_back(own);
  }
  return out;
}

RegionSpeedLaw region_speed_law(std::string_view region_name, ContactType contact,
                                const std::optional<PressureContact>& pressure) {
  RegionSpeedLaw law;
  law.region = &body_region(region_name);
  const BodyLocation* location = nullptr;
  if (pressure) {
    location = &body_location(*law.region, pressure->location);
    const double area = pressure->contact_area_cm2;
    if (!(area > 0.0) || !std::isfinite(area)) {
      throw InvalidInput("contact_area_cm2 = " + format_number(area) +
                         " must be positive and finite");
    }
  }
  if (contact == ContactType::kTransient && !law.region->transient_permitted) {
    law.permitted = false;
    if (location) law.pressure_force_n = 0.0;
    return law;
  }
  const double factor = contact == ContactType::kTransient ? kTransientFactor : 1.0;
  law.k_n_per_m = law.region->spring_constant_n_per_mm * 1000.0;
  law.force_n = factor * law.region->max_force_n;
  if (location) {
    law.pressure_force_n = factor * location->max_pressure_n_per_cm2 * pressure->contact_area_cm2;
  }
  return law;
}

RegionSpeedLaw point_region_speed_law(std::string_view region, ContactType contact,
                                      const std::optional<PressureContact>& point_contact) {
  if (point_contact && region_of_location(point_contact->location).name == region) {
    return region_speed_law(region, contact, point_contact);
  }
  return region_speed_law(region, contact);
}

namespace {

void check_robot_mass(double robot_mass_kg) {
  // +infinity is allowed (unreachable direction); NaN, zero and negative masses are not.
  if (!(robot_mass_kg > 0.0)) {
    throw InvalidInput("robot_mass_kg = " + format_number(robot_mass_kg) +
                       " must be positive (or +inf for a direction the robot cannot move in)");
  }
}

}  // namespace

SpeedAtMass RegionSpeedLaw::at(double robot_mass_kg) const {
  check_robot_mass(robot_mass_kg);
  if (!permitted) return {};
  const double sqrt_mu_k = std::sqrt(reduced_mass(robot_mass_kg) * k_n_per_m);
  // v_max is proportional to the force, so the smaller force is the stricter limit.
  if (pressure_force_n && *pressure_force_n < force_n) {
    return {*pressure_force_n / sqrt_mu_k, BindingLimit::kPressure};
  }
  return {force_n / sqrt_mu_k, BindingLimit::kForce};
}

SafeVelocity point_safe_velocity(double robot_mass_kg, std::string_view region, ContactType contact,
                                 const std::optional<PressureContact>& point_contact) {
  if (!point_contact) return safe_velocity(robot_mass_kg, region, contact);
  const BodyRegion& own = region_of_location(point_contact->location);
  if (own.name == region) return safe_velocity(robot_mass_kg, region, contact, point_contact);
  SafeVelocity out = safe_velocity(robot_mass_kg, region, contact);
  if (out.note.empty()) {
    out.note = "force limit only: the point's contact is at '" + point_contact->location +
               "' (region '" + std::string(own.name) + "')";
  }
  return out;
}

SafeVelocity safe_velocity(double robot_mass_kg, std::string_view region_name, ContactType contact,
                           const std::optional<PressureContact>& pressure) {
  check_robot_mass(robot_mass_kg);
  const RegionSpeedLaw law = region_speed_law(region_name, contact, pressure);
  SafeVelocity out;
  out.reduced_mass_kg = law.reduced_mass(robot_mass_kg);
  if (!law.permitted) {
    out.permitted = false;
    if (law.pressure_force_n) out.pressure_form_v_max_m_per_s = out.pressure_force_n = 0.0;
    out.note = "ISO/TS 15066 permits no transient contact with region '" +
               std::string(law.region->name) + "' (A.3.2); v_max is 0";
    return out;
  }
  const double sqrt_mu_k = std::sqrt(out.reduced_mass_kg * law.k_n_per_m);
  out.force_limit_n = law.force_n;
  out.force_form_v_max_m_per_s = law.force_n / sqrt_mu_k;
  out.v_max_m_per_s = out.force_form_v_max_m_per_s;
  if (law.pressure_force_n) {
    out.pressure_force_n = *law.pressure_force_n;
    out.pressure_form_v_max_m_per_s = *law.pressure_force_n / sqrt_mu_k;
    if (*law.pressure_force_n < law.force_n) {
      out.binding = BindingLimit::kPressure;
      out.force_limit_n = *law.pressure_force_n;
      out.v_max_m_per_s = *out.pressure_form_v_max_m_per_s;
    }
  }
  out.energy_limit_j = out.force_limit_n * out.force_limit_n / (2.0 * law.k_n_per_m);
  return out;
}

}  // namespace safetymap
