// ISO/TS 15066 safe velocity: v_max = F / sqrt(mu k), mu = (1/m_H + 1/m_R)^-1, k in N/m.
// Expected values are worked out by hand in the comments.
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/biomech/iso_ts_15066.hpp"
#include "core/common/error.hpp"
#include "tests/support/error_of.hpp"

namespace safetymap {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr double kInf = std::numeric_limits<double>::infinity();

using safetymap::testing::error_of;

TEST(Biomech, TableHasTwelveRegionsWithStableNames) {
  const std::set<std::string> expected{
      "skull_forehead",  "face",         "neck",       "back_shoulders",
      "chest",           "abdomen",      "pelvis",     "upper_arm_elbow",
      "lower_arm_wrist", "hand_fingers", "thigh_knee", "lower_leg"};
  std::set<std::string> names;
  for (const BodyRegion& r : body_regions()) {
    names.insert(std::string(r.name));
    EXPECT_GT(r.max_force_n, 0.0);
    EXPECT_GT(r.spring_constant_n_per_mm, 0.0);
    EXPECT_GT(r.effective_mass_kg, 0.0);
    EXPECT_FALSE(r.locations.empty()) << r.name;
    for (const BodyLocation& l : r.locations) EXPECT_GT(l.max_pressure_n_per_cm2, 0.0);
  }
  EXPECT_EQ(names, expected);
  EXPECT_EQ(body_regions().size(), 12u);
}

TEST(Biomech, TableValuesSpotChecked) {
  const BodyRegion& skull = body_region("skull_forehead");
  EXPECT_EQ(skull.max_force_n, 130.0);
  EXPECT_EQ(skull.spring_constant_n_per_mm, 150.0);
  EXPECT_EQ(skull.effective_mass_kg, 4.4);
  EXPECT_FALSE(skull.transient_permitted);
  EXPECT_EQ(body_location(skull, "forehead").max_pressure_n_per_cm2, 130.0);
  EXPECT_EQ(body_location(skull, "temple").max_pressure_n_per_cm2, 110.0);
  EXPECT_FALSE(body_region("face").transient_permitted);
  EXPECT_TRUE(body_region("neck").transient_permitted);
  const BodyRegion& hand = body_region("hand_fingers");
  EXPECT_EQ(hand.locations.size(), 9u);
  EXPECT_EQ(body_location(hand, "forefinger_pad_dominant").max_pressure_n_per_cm2, 300.0);
  EXPECT_EQ(body_location(hand, "back_of_hand_non_dominant").max_pressure_n_per_cm2, 190.0);
  EXPECT_EQ(body_region("abdomen").spring_constant_n_per_mm, 10.0);
  EXPECT_EQ(body_region("lower_leg").effective_mass_kg, 75.0);
}

TEST(Biomech, QuasiStaticAgainstHandValues) {
  // upper_arm_elbow, m_R = 3 kg = m_H: mu = 1.5 kg, k = 30 000 N/m, mu k = 45 000,
  // sqrt = 150 sqrt(2), v = 150 / (150 sqrt 2) = 1/sqrt(2) = 0.70711 m/s.
  SafeVelocity v = safe_velocity(3.0, "upper_arm_elbow", ContactType::kQuasiStatic);
  EXPECT_TRUE(v.permitted);
  EXPECT_NEAR(v.reduced_mass_kg, 1.5, 1e-15);
  EXPECT_NEAR(v.v_max_m_per_s, 1.0 / std::sqrt(2.0), 1e-15);
  EXPECT_DOUBLE_EQ(v.force_limit_n, 150.0);
  // E = F^2 / (2k) = 22 500 / 60 000 = 0.375 J = mu v^2 / 2 = 1.5 * 0.5 / 2.
  EXPECT_NEAR(v.energy_limit_j, 0.375, 1e-15);
  EXPECT_NEAR(0.5 * v.reduced_mass_kg * v.v_max_m_per_s * v.v_max_m_per_s, 0.375, 1e-15);

  // neck, m_R = 1.2 kg: mu = 0.6, k = 50 000, mu k = 30 000, sqrt = 173.205,
  // v = 150 / 173.205 = sqrt(3)/2 = 0.86603 m/s.
  v = safe_velocity(1.2, "neck", ContactType::kQuasiStatic);
  EXPECT_NEAR(v.v_max_m_per_s, std::sqrt(3.0) / 2.0, 1e-15);

  // lower_leg, m_R = 75 kg: mu = 37.5, k = 60 000, mu k = 2.25e6, sqrt = 1500,
  // v = 130 / 1500 = 0.086667 m/s.
  v = safe_velocity(75.0, "lower_leg", ContactType::kQuasiStatic);
  EXPECT_NEAR(v.reduced_mass_kg, 37.5, 1e-13);
  EXPECT_NEAR(v.v_max_m_per_s, 130.0 / 1500.0, 1e-15);

  // chest, m_R = 40 kg: mu = 20, k = 25 000, mu k = 5e5, sqrt = 707.107,
  // v = 140 / 707.107 = 0.19799 m/s.
  v = safe_velocity(40.0, "chest", ContactType::kQuasiStatic);
  EXPECT_NEAR(v.v_max_m_per_s, 0.19799, 1e-5);
  EXPECT_NEAR(v.v_max_m_per_s, 140.0 / std::sqrt(5e5), 1e-15);

  // hand_fingers, m_R = 10 kg: mu = 0.6*10/10.6 = 0.566038, k = 75 000, mu k = 42 452.8,
  // sqrt = 206.041, v = 140 / 206.041 = 0.67948 m/s.
  v = safe_velocity(10.0, "hand_fingers", ContactType::kQuasiStatic);
  EXPECT_NEAR(v.reduced_mass_kg, 0.566038, 1e-6);
  EXPECT_NEAR(v.v_max_m_per_s, 0.67948, 1e-5);

  // skull_forehead quasi-static is permitted, m_R = 4.4: mu = 2.2, k = 150 000,
  // mu k = 330 000, sqrt = 574.456, v = 130 / 574.456 = 0.22630 m/s.
  v = safe_velocity(4.4, "skull_forehead", ContactType::kQuasiStatic);
  EXPECT_TRUE(v.permitted);
  EXPECT_NEAR(v.v_max_m_per_s, 0.22630, 1e-5);
}

TEST(Biomech, TransientDoublesTheLimit) {
  // lower_leg, m_R = 75: 2 * 130 / 1500 = 0.17333 m/s.
  const SafeVelocity qs = safe_velocity(75.0, "lower_leg", ContactType::kQuasiStatic);
  const SafeVelocity tr = safe_velocity(75.0, "lower_leg", ContactType::kTransient);
  EXPECT_TRUE(tr.permitted);
  EXPECT_DOUBLE_EQ(tr.force_limit_n, 260.0);
  EXPECT_NEAR(tr.v_max_m_per_s, 260.0 / 1500.0, 1e-15);
  EXPECT_DOUBLE_EQ(tr.v_max_m_per_s, 2.0 * qs.v_max_m_per_s);
  EXPECT_DOUBLE_EQ(tr.energy_limit_j, 4.0 * qs.energy_limit_j);
  for (const BodyRegion& r : body_regions()) {
    if (!r.transient_permitted) continue;
    EXPECT_DOUBLE_EQ(safe_velocity(5.0, r.name, ContactType::kTransient).v_max_m_per_s,
                     2.0 * safe_velocity(5.0, r.name, ContactType::kQuasiStatic).v_max_m_per_s)
        << r.name;
  }
}

TEST(Biomech, TransientRefusedForSkullAndFace) {
  for (const char* name : {"skull_forehead", "face"}) {
    const SafeVelocity v = safe_velocity(4.0, name, ContactType::kTransient);
    EXPECT_FALSE(v.permitted) << name;
    EXPECT_EQ(v.v_max_m_per_s, 0.0);
    EXPECT_THAT(v.note, AllOf(HasSubstr(name), HasSubstr("transient")));
  }
  // Also in the pressure form.
  const SafeVelocity v =
      safe_velocity(4.0, "skull_forehead", ContactType::kTransient, PressureContact{"temple", 1.0});
  EXPECT_FALSE(v.permitted);
  EXPECT_EQ(v.v_max_m_per_s, 0.0);
  EXPECT_EQ(v.force_form_v_max_m_per_s, 0.0);
  EXPECT_EQ(v.pressure_form_v_max_m_per_s, 0.0);
}

TEST(Biomech, PressureBindsForASmallArea) {
  // hand_fingers (Table A.2: F = 140 N; palm_dominant p = 260 N/cm^2), A = 0.5 cm^2:
  // p A = 130 N < F = 140 N, so pressure binds. m_R = 10 kg: sqrt(mu k) = 206.041 (as above),
  // pressure form v = 130 / 206.041 = 0.63094 m/s, force form 140 / 206.041 = 0.67948 m/s;
  // transient doubles both: 1.26189 and 1.35896 m/s. Tolerances: 1e-5 on the 5-digit hand
  // values, 1e-14 against the closed form.
  const PressureContact palm{"palm_dominant", 0.5};
  SafeVelocity v = safe_velocity(10.0, "hand_fingers", ContactType::kQuasiStatic, palm);
  EXPECT_EQ(v.binding, BindingLimit::kPressure);
  EXPECT_DOUBLE_EQ(v.force_limit_n, 130.0);
  ASSERT_TRUE(v.pressure_force_n && v.pressure_form_v_max_m_per_s);
  EXPECT_DOUBLE_EQ(*v.pressure_force_n, 130.0);
  EXPECT_NEAR(v.v_max_m_per_s, 0.63094, 1e-5);
  EXPECT_NEAR(v.v_max_m_per_s, 130.0 / std::sqrt(6.0 / 10.6 * 75000.0), 1e-14);
  EXPECT_EQ(v.v_max_m_per_s, *v.pressure_form_v_max_m_per_s);
  EXPECT_NEAR(v.force_form_v_max_m_per_s, 0.67948, 1e-5);
  // E = (p A)^2 / (2 k) = 16 900 / 150 000 = 0.112667 J.
  EXPECT_NEAR(v.energy_limit_j, 16900.0 / 150000.0, 1e-15);
  v = safe_velocity(10.0, "hand_fingers", ContactType::kTransient, palm);
  EXPECT_EQ(v.binding, BindingLimit::kPressure);
  EXPECT_DOUBLE_EQ(v.force_limit_n, 260.0);
  EXPECT_NEAR(v.v_max_m_per_s, 1.26189, 1e-5);
  EXPECT_NEAR(v.force_form_v_max_m_per_s, 1.35896, 1e-5);
}

TEST(Biomech, ForceBindsForALargeArea) {
  // chest (Table A.2: F = 140 N; sternum p = 120 N/cm^2), A = 2 cm^2: p A = 240 N > F = 140 N,
  // so the force binds. m_R = 40 kg: sqrt(mu k) = 707.107, force form v = 140 / 707.107 =
  // 0.19799 m/s (the force form without a contact, bit for bit), pressure form 240 / 707.107 =
  // 0.33941 m/s. Before the stricter rule the pressure form alone (0.33941) was answered.
  // Tolerances: 1e-5 on the 5-digit hand values.
  const PressureContact sternum{"sternum", 2.0};
  SafeVelocity v = safe_velocity(40.0, "chest", ContactType::kQuasiStatic, sternum);
  const SafeVelocity no_contact = safe_velocity(40.0, "chest", ContactType::kQuasiStatic);
  EXPECT_EQ(v.binding, BindingLimit::kForce);
  EXPECT_NEAR(v.v_max_m_per_s, 0.19799, 1e-5);
  EXPECT_EQ(v.v_max_m_per_s, no_contact.v_max_m_per_s);
  EXPECT_EQ(v.force_form_v_max_m_per_s, v.v_max_m_per_s);
  EXPECT_EQ(v.force_limit_n, 140.0);
  EXPECT_EQ(v.energy_limit_j, no_contact.energy_limit_j);
  ASSERT_TRUE(v.pressure_force_n && v.pressure_form_v_max_m_per_s);
  EXPECT_DOUBLE_EQ(*v.pressure_force_n, 240.0);
  EXPECT_NEAR(*v.pressure_form_v_max_m_per_s, 0.33941, 1e-5);
  // Transient: 2 F = 280 N against 2 p A = 480 N, force still binds: 280 / 707.107 = 0.39598.
  v = safe_velocity(40.0, "chest", ContactType::kTransient, sternum);
  EXPECT_EQ(v.binding, BindingLimit::kForce);
  EXPECT_NEAR(v.v_max_m_per_s, 0.39598, 1e-5);
  EXPECT_NEAR(*v.pressure_form_v_max_m_per_s, 0.67882, 1e-5);
}

TEST(Biomech, EqualLimitsReportForceAndNoContactReportsNoPressure) {
  // back_shoulders: F = 210 N, fifth_lumbar_vertebra p = 210 N/cm^2, A = 1 cm^2: p A = F
  // exactly. A tie reports kForce, with both figures equal (exact comparison).
  const SafeVelocity tie = safe_velocity(5.0, "back_shoulders", ContactType::kQuasiStatic,
                                         PressureContact{"fifth_lumbar_vertebra", 1.0});
  EXPECT_EQ(tie.binding, BindingLimit::kForce);
  EXPECT_EQ(tie.v_max_m_per_s, *tie.pressure_form_v_max_m_per_s);
  // Without a contact: the force form, no pressure figures.
  const SafeVelocity none = safe_velocity(5.0, "back_shoulders", ContactType::kQuasiStatic);
  EXPECT_EQ(none.binding, BindingLimit::kForce);
  EXPECT_EQ(none.v_max_m_per_s, none.force_form_v_max_m_per_s);
  EXPECT_FALSE(none.pressure_form_v_max_m_per_s);
  EXPECT_FALSE(none.pressure_force_n);
  EXPECT_EQ(none.v_max_m_per_s, tie.v_max_m_per_s);
}

TEST(Biomech, InfiniteRobotMassGivesHumanMass) {
  // abdomen, m_R = inf: mu = m_H = 40, k = 10 000, mu k = 4e5, sqrt = 632.456,
  // v = 110 / 632.456 = 0.17393 m/s.
  const SafeVelocity v = safe_velocity(kInf, "abdomen", ContactType::kQuasiStatic);
  EXPECT_EQ(v.reduced_mass_kg, 40.0);
  EXPECT_NEAR(v.v_max_m_per_s, 0.17393, 1e-5);
  EXPECT_NEAR(v.v_max_m_per_s, 110.0 / std::sqrt(4e5), 1e-15);
  // A very heavy robot approaches the same limit from above.
  EXPECT_GT(safe_velocity(1e9, "abdomen", ContactType::kQuasiStatic).v_max_m_per_s,
            v.v_max_m_per_s);
  EXPECT_NEAR(safe_velocity(1e9, "abdomen", ContactType::kQuasiStatic).v_max_m_per_s,
              v.v_max_m_per_s, 1e-8);
}

TEST(Biomech, Errors) {
  std::string msg = error_of([] { safe_velocity(-1.0, "chest", ContactType::kQuasiStatic); });
  EXPECT_THAT(msg, AllOf(HasSubstr("robot_mass_kg"), HasSubstr("-1")));
  msg = error_of([] { safe_velocity(std::nan(""), "chest", ContactType::kQuasiStatic); });
  EXPECT_THAT(msg, AllOf(HasSubstr("robot_mass_kg"), HasSubstr("nan")));
  msg = error_of([] { safe_velocity(0.0, "chest", ContactType::kQuasiStatic); });
  EXPECT_THAT(msg, AllOf(HasSubstr("robot_mass_kg"), HasSubstr("0")));
  msg = error_of([] { safe_velocity(-kInf, "chest", ContactType::kQuasiStatic); });
  EXPECT_THAT(msg, AllOf(HasSubstr("robot_mass_kg"), HasSubstr("-inf")));

  msg = error_of([] { safe_velocity(5.0, "elbow", ContactType::kQuasiStatic); });
  EXPECT_THAT(msg, AllOf(HasSubstr("region"), HasSubstr("'elbow'"), HasSubstr("'skull_forehead'"),
                         HasSubstr("'upper_arm_elbow'"), HasSubstr("'lower_leg'")));
  msg = error_of([] { body_region("Chest"); });
  EXPECT_THAT(msg, AllOf(HasSubstr("'Chest'"), HasSubstr("'chest'")));

  msg = error_of([] {
    safe_velocity(5.0, "chest", ContactType::kQuasiStatic, PressureContact{"sternum", -2.5});
  });
  EXPECT_THAT(msg, AllOf(HasSubstr("contact_area_cm2"), HasSubstr("-2.5")));
  msg = error_of([] {
    safe_velocity(5.0, "chest", ContactType::kQuasiStatic, PressureContact{"sternum", kInf});
  });
  EXPECT_THAT(msg, AllOf(HasSubstr("contact_area_cm2"), HasSubstr("inf")));
  msg = error_of([] {
    safe_velocity(5.0, "chest", ContactType::kQuasiStatic, PressureContact{"palm", 1.0});
  });
  EXPECT_THAT(msg, AllOf(HasSubstr("location"), HasSubstr("'palm'"), HasSubstr("'chest'"),
                         HasSubstr("'sternum'"), HasSubstr("'pectoral_muscle'")));
}

// A point's contact: its pressure applies on its own location's region only, which is compared
// whether asked for or not; other regions keep the force limit and say why.
TEST(Biomech, PointContactAppliesOnItsOwnRegion) {
  const std::optional<PressureContact> palm = PressureContact{"palm_dominant", 0.5};
  EXPECT_EQ(region_of_location("palm_dominant").name, "hand_fingers");
  EXPECT_EQ(region_of_location("sternum").name, "chest");
  EXPECT_EQ(compared_regions({"chest"}, palm), (std::vector<std::string>{"chest", "hand_fingers"}));
  EXPECT_EQ(compared_regions({"hand_fingers", "chest"}, palm),
            (std::vector<std::string>{"hand_fingers", "chest"}));
  EXPECT_EQ(compared_regions({"chest"}, std::nullopt), (std::vector<std::string>{"chest"}));

  // Hand, quasi-static, 5 kg robot: F = 140 N; p A = 260 N/cm^2 x 0.5 cm^2 = 130 N binds.
  const SafeVelocity hand =
      point_safe_velocity(5.0, "hand_fingers", ContactType::kQuasiStatic, palm);
  EXPECT_EQ(hand.binding, BindingLimit::kPressure);
  EXPECT_DOUBLE_EQ(hand.force_limit_n, 130.0);
  EXPECT_EQ(hand.v_max_m_per_s,
            safe_velocity(5.0, "hand_fingers", ContactType::kQuasiStatic, palm).v_max_m_per_s);
  const SafeVelocity chest = point_safe_velocity(5.0, "chest", ContactType::kQuasiStatic, palm);
  EXPECT_EQ(chest.binding, BindingLimit::kForce);
  EXPECT_DOUBLE_EQ(chest.force_limit_n, 140.0);
  EXPECT_FALSE(chest.pressure_force_n.has_value());
  EXPECT_EQ(chest.note,
            "force limit only: the point's contact is at 'palm_dominant' (region 'hand_fingers')");
  EXPECT_EQ(to_string(BindingLimit::kPressure), "pressure");
  EXPECT_EQ(to_string(BindingLimit::kForce), "force");
}

TEST(Biomech, ContactErrorsNameTheField) {
  std::string msg = error_of([] { validate_contact({"palm", 1.0}, "points[3].contact"); });
  EXPECT_THAT(msg, AllOf(HasSubstr("points[3].contact.location = 'palm' is not a body location of "
                                   "ISO/TS 15066 Table A.2; valid locations: 'forehead'"),
                         HasSubstr("'palm_dominant'"), HasSubstr("'calf_muscle'")));
  msg = error_of([] { validate_contact({"sternum", 0.0}, "payload.leading_contact"); });
  EXPECT_EQ(msg, "payload.leading_contact.area_cm2 = 0 must be positive, finite and at most 1e+04");
  msg = error_of([] { validate_contact({"sternum", 2e4}, "c"); });
  EXPECT_THAT(msg, HasSubstr("c.area_cm2 = 2e+04"));
}

// The prepared law gives point_safe_velocity's v_max and binding bit for bit: every region, both
// contact types, without a contact, with one on the region and with one elsewhere; masses from
// 1e-3 kg to 1e4 kg and +infinity.
TEST(Biomech, RegionSpeedLawEqualsPointSafeVelocityBitForBit) {
  const std::vector<std::optional<PressureContact>> contacts = {
      std::nullopt, PressureContact{"sternum", 2.0}, PressureContact{"forehead", 0.5},
      PressureContact{"deltoid_muscle", 40.0}};
  const std::vector<double> masses = {1e-3, 0.37, 1.0, 2.5,
                                      11.7, 80.0, 1e4, std::numeric_limits<double>::infinity()};
  int compared = 0;
  for (const BodyRegion& region : body_regions()) {
    for (ContactType type : {ContactType::kQuasiStatic, ContactType::kTransient}) {
      for (const auto& contact : contacts) {
        const RegionSpeedLaw law = point_region_speed_law(region.name, type, contact);
        for (double mass : masses) {
          const SafeVelocity full = point_safe_velocity(mass, region.name, type, contact);
          const SpeedAtMass at = law.at(mass);
          EXPECT_EQ(std::bit_cast<std::uint64_t>(at.v_max_m_per_s),
                    std::bit_cast<std::uint64_t>(full.v_max_m_per_s))
              << region.name << " " << mass;
          EXPECT_EQ(at.binding, full.binding) << region.name << " " << mass;
          EXPECT_EQ(law.reduced_mass(mass), full.reduced_mass_kg);
          ++compared;
        }
      }
    }
  }
  EXPECT_EQ(compared, 12 * 2 * 4 * 8);
  const RegionSpeedLaw chest = region_speed_law("chest", ContactType::kTransient);
  EXPECT_EQ(
      error_of([&] { chest.at(0.0); }),
      "robot_mass_kg = 0 must be positive (or +inf for a direction the robot cannot move in)");
  EXPECT_EQ(error_of([&] { chest.at(std::nan("")); }),
            "robot_mass_kg = nan must be positive (or +inf for a direction the robot cannot move "
            "in)");
}

}  // namespace
}  // namespace safetymap
