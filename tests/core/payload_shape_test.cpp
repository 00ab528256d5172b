// The payload's shape and its leading point (support point along u, docs/physics.md section 7).
// Hand values are worked out in the comments; each check states its tolerance.
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/common/error.hpp"
#include "core/payload/payload_shape.hpp"
#include "tests/support/error_of.hpp"

namespace safetymap {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr double kPi = 3.14159265358979323846;
constexpr double kHandTol = 1e-15;  // hand values: sums of a few decimals, cos(pi/2) ~ 6e-17

Mat3 rot_z(double degrees) {
  return Eigen::AngleAxisd(degrees * kPi / 180.0, Vec3::UnitZ()).toRotationMatrix();
}
Mat3 rot_y(double degrees) {
  return Eigen::AngleAxisd(degrees * kPi / 180.0, Vec3::UnitY()).toRotationMatrix();
}

void expect_near(const Vec3& got, const Vec3& want, double tol, const std::string& label) {
  EXPECT_LE((got - want).cwiseAbs().maxCoeff(), tol)
      << label << ": got " << got.transpose() << ", want " << want.transpose();
}

using safetymap::testing::error_of;

PayloadShape box(const Vec3& centre, const Vec3& half, const Mat3& R_EB = Mat3::Identity()) {
  return {BoxShape{centre, half, R_EB}};
}

TEST(PayloadShape, BoxLeadingCornerTurnsWithTheFlange) {
  // Box centre (0.1, 0, 0.05), half-extents (0.05, 0.02, 0.03), axis-aligned in tip axes.
  const PayloadShape b = box(Vec3(0.1, 0.0, 0.05), Vec3(0.05, 0.02, 0.03));
  const Vec3 u_W(1.0, 1.0, 1.0);  // not unit: normalised inside
  // R_WE = I: u_E = (+, +, +), corner (0.1 + 0.05, 0.02, 0.05 + 0.03) = (0.15, 0.02, 0.08).
  expect_near(leading_point(b, Mat3::Identity(), u_W), Vec3(0.15, 0.02, 0.08), kHandTol, "0 deg");
  // Flange turned 90 deg about z: u_E = R_WE^T u_W = (1, -1, 1), corner (0.15, -0.02, 0.08).
  expect_near(leading_point(b, rot_z(90.0), u_W), Vec3(0.15, -0.02, 0.08), kHandTol, "90 deg");
  // 180 deg: u_E = (-1, -1, 1), corner (0.05, -0.02, 0.08).
  expect_near(leading_point(b, rot_z(180.0), u_W), Vec3(0.05, -0.02, 0.08), kHandTol, "180 deg");
  // 270 deg: u_E = (-1, 1, 1), corner (0.05, 0.02, 0.08).
  expect_near(leading_point(b, rot_z(270.0), u_W), Vec3(0.05, 0.02, 0.08), kHandTol, "270 deg");
}

TEST(PayloadShape, BoxTiesGoToTheFaceOrEdgeCentre) {
  const PayloadShape b = box(Vec3(0.1, 0.0, 0.05), Vec3(0.05, 0.02, 0.03));
  // u along the face normal +x: the face centre (0.15, 0, 0.05).
  expect_near(leading_point(b, Mat3::Identity(), Vec3::UnitX()), Vec3(0.15, 0.0, 0.05), kHandTol,
              "+x face");
  // The same u with the flange at 90 deg about z: u_E = (cos 90, -1, 0) with cos 90 ~ 6e-17, a
  // tie: the -y face centre (0.1, -0.02, 0.05).
  expect_near(leading_point(b, rot_z(90.0), Vec3::UnitX()), Vec3(0.1, -0.02, 0.05), kHandTol,
              "-y face");
  // u = (1, 1, 0): the edge centre (0.15, 0.02, 0.05).
  expect_near(leading_point(b, Mat3::Identity(), Vec3(1.0, 1.0, 0.0)), Vec3(0.15, 0.02, 0.05),
              kHandTol, "edge");
}

TEST(PayloadShape, RotatedBox) {
  // Box axes turned 90 deg about tip z: box x lies along tip y, so the tip-axis extents are
  // (0.02, 0.05, 0.03). u = (1, 1, 1): u_B = R_EB^T u = (1, -1, 1), s h = (0.05, -0.02, 0.03),
  // R_EB s h = (0.02, 0.05, 0.03), corner (0.1 + 0.02, 0.05, 0.05 + 0.03) = (0.12, 0.05, 0.08).
  const PayloadShape b = box(Vec3(0.1, 0.0, 0.05), Vec3(0.05, 0.02, 0.03), rot_z(90.0));
  expect_near(leading_point(b, Mat3::Identity(), Vec3(1.0, 1.0, 1.0)), Vec3(0.12, 0.05, 0.08),
              kHandTol, "rotated box");
}

TEST(PayloadShape, Sphere) {
  // Centre (0.01, 0.02, 0.03), r = 0.05; u_W = (0, 0.6, 0.8), flange at 90 deg about z:
  // u_E = (0.6, 0, 0.8), p = c + r u_E = (0.01 + 0.03, 0.02, 0.03 + 0.04) = (0.04, 0.02, 0.07).
  const PayloadShape s{SphereShape{Vec3(0.01, 0.02, 0.03), 0.05}};
  expect_near(leading_point(s, rot_z(90.0), Vec3(0.0, 0.6, 0.8)), Vec3(0.04, 0.02, 0.07), kHandTol,
              "sphere");
}

TEST(PayloadShape, Cylinder) {
  // Centre (0, 0, 0.1), axis (0, 0, 2) (normalised to z), r = 0.04, half-length 0.06.
  const PayloadShape c{CylinderShape{Vec3(0.0, 0.0, 0.1), Vec3(0.0, 0.0, 2.0), 0.04, 0.06}};
  const Mat3 I = Mat3::Identity();
  // u along the axis: the end cap's centre (0, 0, 0.1 + 0.06); against it the other cap.
  expect_near(leading_point(c, I, Vec3::UnitZ()), Vec3(0.0, 0.0, 0.16), kHandTol, "+axis");
  expect_near(leading_point(c, I, -Vec3::UnitZ()), Vec3(0.0, 0.0, 0.04), kHandTol, "-axis");
  // u perpendicular to the axis: the middle of the side line, (0.04, 0, 0.1).
  expect_near(leading_point(c, I, Vec3::UnitX()), Vec3(0.04, 0.0, 0.1), kHandTol, "across");
  // u = (3, 0, 4) / 5: the rim point (0.04, 0, 0.16).
  expect_near(leading_point(c, I, Vec3(3.0, 0.0, 4.0)), Vec3(0.04, 0.0, 0.16), kHandTol, "rim");
  // Flange turned 90 deg about y (tip z along base x): u_W = x is along the axis in tip axes.
  expect_near(leading_point(c, rot_y(90.0), Vec3::UnitX()), Vec3(0.0, 0.0, 0.16), kHandTol,
              "turned, +axis");
  // Flange turned 90 deg about z: u_W = y is u_E = x, across the axis.
  expect_near(leading_point(c, rot_z(90.0), Vec3::UnitY()), Vec3(0.04, 0.0, 0.1), kHandTol,
              "turned, across");
  // Axis along tip x, r = 0.03, half-length 0.1, u = (1, 1, 0): rim point (0.1, 0.03, 0).
  const PayloadShape x{CylinderShape{Vec3::Zero(), Vec3::UnitX(), 0.03, 0.1}};
  expect_near(leading_point(x, I, Vec3(1.0, 1.0, 0.0)), Vec3(0.1, 0.03, 0.0), kHandTol, "x axis");
}

TEST(PayloadShape, Hull) {
  // Tetrahedron (0, 0, 0), (0.1, 0, 0), (0, 0.2, 0), (0, 0, 0.3).
  const PayloadShape h{
      HullShape{{Vec3::Zero(), Vec3(0.1, 0.0, 0.0), Vec3(0.0, 0.2, 0.0), Vec3(0.0, 0.0, 0.3)}}};
  const Mat3 I = Mat3::Identity();
  // u = (1, 1, 1): dot products 0, 0.1, 0.2, 0.3: the apex (0, 0, 0.3). Exact: a vertex.
  EXPECT_EQ(leading_point(h, I, Vec3(1.0, 1.0, 1.0)), Vec3(0.0, 0.0, 0.3));
  EXPECT_EQ(leading_point(h, I, Vec3::UnitX()), Vec3(0.1, 0.0, 0.0));
  // u = (2, 1, 0): 0, 0.2, 0.2, 0 - a tie: the mean of the edge's ends, (0.05, 0.1, 0).
  expect_near(leading_point(h, I, Vec3(2.0, 1.0, 0.0)), Vec3(0.05, 0.1, 0.0), kHandTol, "tie");
  // The same tip-axis direction from a flange turned 90 deg about z: u_W = R_WE (2, 1, 0) =
  // (-1, 2, 0); the dot products tie only up to round-off, still within the tie tolerance.
  expect_near(leading_point(h, rot_z(90.0), Vec3(-1.0, 2.0, 0.0)), Vec3(0.05, 0.1, 0.0), kHandTol,
              "turned tie");
  // A single point is its own leading point.
  const PayloadShape point{HullShape{{Vec3(0.01, -0.02, 0.03)}}};
  EXPECT_EQ(leading_point(point, rot_z(33.0), Vec3(0.3, -0.5, 0.1)), Vec3(0.01, -0.02, 0.03));
}

// ---- Independent check: the leading point against a dense sampling of the shape. ----

Mat3 random_rotation(std::mt19937& rng) {
  std::normal_distribution<double> normal;
  Eigen::Quaterniond q(normal(rng), normal(rng), normal(rng), normal(rng));
  q.normalize();
  return q.toRotationMatrix();
}

Vec3 random_direction(std::mt19937& rng) {
  std::normal_distribution<double> normal;
  return Vec3(normal(rng), normal(rng), normal(rng)).normalized();
}

// The analytic point's projection on u (base axes) is at least every sample's (to 1e-12 m,
// round-off) and at most the best sample's plus the sampling's bound.
void check_against_samples(const PayloadShape& shape, const std::vector<Vec3>& samples_E,
                           const Mat3& R_WE, const Vec3& u_W, double sampling_bound_m,
                           const std::string& label) {
  const double analytic = (R_WE * leading_point(shape, R_WE, u_W)).dot(u_W);
  double best = -std::numeric_limits<double>::infinity();
  for (const Vec3& s : samples_E) best = std::max(best, (R_WE * s).dot(u_W));
  EXPECT_LE(best, analytic + 1e-12) << label;
  EXPECT_LE(analytic, best + sampling_bound_m + 1e-12) << label;
}

TEST(PayloadShape, LeadingPointIsTheMaximumOverSampledSurfaces) {
  std::mt19937 rng(20261217);
  std::uniform_real_distribution<double> centre(-0.2, 0.2), size(0.01, 0.2);
  const auto random_centre = [&] { return Vec3(centre(rng), centre(rng), centre(rng)); };
  for (int trial = 0; trial < 40; ++trial) {
    const std::string label = "trial " + std::to_string(trial);
    const Mat3 R_WE = random_rotation(rng);
    const Vec3 u_W = random_direction(rng);

    // Box: a 9 x 9 grid on each face, corners included; a linear function's maximum over a box
    // is at a corner, so the bound is round-off only.
    const BoxShape b{random_centre(), Vec3(size(rng), size(rng), size(rng)), random_rotation(rng)};
    std::vector<Vec3> samples;
    for (int axis = 0; axis < 3; ++axis) {
      for (double side : {-1.0, 1.0}) {
        for (int i = 0; i <= 8; ++i) {
          for (int j = 0; j <= 8; ++j) {
            Vec3 s;
            s[axis] = side;
            s[(axis + 1) % 3] = -1.0 + 0.25 * i;
            s[(axis + 2) % 3] = -1.0 + 0.25 * j;
            samples.push_back(b.centre_m + b.R_EB * s.cwiseProduct(b.half_extents_m));
          }
        }
      }
    }
    check_against_samples({b}, samples, R_WE, u_W, 0.0, label + " box");

    // Sphere: a latitude-longitude grid of 1 deg steps. Every direction is within
    // 1 deg / sqrt(2) < 1 deg of a grid point, so the bound is r (1 - cos 1 deg).
    const SphereShape s{random_centre(), size(rng)};
    const double step = kPi / 180.0;
    samples.clear();
    for (int i = 0; i <= 180; ++i) {
      for (int j = 0; j < 360; ++j) {
        const double theta = i * step, phi = j * step;
        samples.push_back(s.centre_m + s.radius_m * Vec3(std::sin(theta) * std::cos(phi),
                                                         std::sin(theta) * std::sin(phi),
                                                         std::cos(theta)));
      }
    }
    check_against_samples({s}, samples, R_WE, u_W, s.radius_m * (1.0 - std::cos(step)),
                          label + " sphere");

    // Cylinder: N = 720 angles on 5 side lines and 5 rings per cap (rims included). The maximum
    // is on a rim, within half an angle step of a sample: bound r (1 - cos(pi / N)).
    const CylinderShape c{random_centre(), random_direction(rng) * size(rng), size(rng), size(rng)};
    const Vec3 a = c.axis.normalized();
    const Vec3 e1 = a.unitOrthogonal(), e2 = a.cross(e1);
    const int n = 720;
    samples.clear();
    for (int k = 0; k < n; ++k) {
      const double angle = 2.0 * kPi * k / n;
      const Vec3 radial = std::cos(angle) * e1 + std::sin(angle) * e2;
      for (double t : {-1.0, -0.5, 0.0, 0.5, 1.0}) {
        samples.push_back(c.centre_m + t * c.half_length_m * a + c.radius_m * radial);
      }
      for (double end : {-1.0, 1.0}) {
        for (double rho : {0.0, 0.25, 0.5, 0.75}) {
          samples.push_back(c.centre_m + end * c.half_length_m * a + rho * c.radius_m * radial);
        }
      }
    }
    check_against_samples({c}, samples, R_WE, u_W, c.radius_m * (1.0 - std::cos(kPi / n)),
                          label + " cylinder");

    // Hull of 1 to 40 random points: the maximum over its vertices, evaluated in base axes.
    HullShape h;
    const int count = 1 + trial % 40;
    for (int i = 0; i < count; ++i) h.points_m.push_back(random_centre());
    check_against_samples({h}, h.points_m, R_WE, u_W, 0.0, label + " hull");

    // The analytic point lies on the shape (to 1e-12 m).
    const Vec3 pb = b.R_EB.transpose() * (leading_point({b}, R_WE, u_W) - b.centre_m);
    EXPECT_TRUE((pb.cwiseAbs() - b.half_extents_m).maxCoeff() <= 1e-12) << label;
    EXPECT_NEAR((leading_point({s}, R_WE, u_W) - s.centre_m).norm(), s.radius_m, 1e-12) << label;
    const Vec3 pc = leading_point({c}, R_WE, u_W) - c.centre_m;
    EXPECT_LE(std::abs(pc.dot(a)), c.half_length_m + 1e-12) << label;
    EXPECT_LE((pc - pc.dot(a) * a).norm(), c.radius_m + 1e-12) << label;
  }
}

TEST(PayloadShape, BoxEqualsTheHullOfItsCornersExactly) {
  std::mt19937 rng(15066);
  std::uniform_real_distribution<double> centre(-0.3, 0.3), size(0.005, 0.3);
  for (int trial = 0; trial < 500; ++trial) {
    const BoxShape b{Vec3(centre(rng), centre(rng), centre(rng)),
                     Vec3(size(rng), size(rng), size(rng)), random_rotation(rng)};
    HullShape corners;
    for (double sx : {-1.0, 1.0}) {
      for (double sy : {-1.0, 1.0}) {
        for (double sz : {-1.0, 1.0}) {
          corners.points_m.push_back(b.centre_m +
                                     b.R_EB * Vec3(sx, sy, sz).cwiseProduct(b.half_extents_m));
        }
      }
    }
    const Mat3 R_WE = random_rotation(rng);
    const Vec3 u_W = random_direction(rng);
    // Generic directions: one corner leads, computed alike, so bit-for-bit equal.
    EXPECT_EQ(leading_point({b}, R_WE, u_W), leading_point({corners}, R_WE, u_W))
        << "trial " << trial;
  }
  // Along a face normal both break the tie to the face centre (to 1e-15 m: the hull averages).
  const BoxShape b{Vec3(0.1, 0.0, 0.05), Vec3(0.05, 0.02, 0.03), Mat3::Identity()};
  HullShape corners;
  for (double sx : {-1.0, 1.0}) {
    for (double sy : {-1.0, 1.0}) {
      for (double sz : {-1.0, 1.0}) {
        corners.points_m.push_back(b.centre_m + Vec3(sx, sy, sz).cwiseProduct(b.half_extents_m));
      }
    }
  }
  expect_near(leading_point({corners}, Mat3::Identity(), Vec3::UnitX()),
              leading_point({b}, Mat3::Identity(), Vec3::UnitX()), 1e-15, "face centre");
}

TEST(PayloadShape, ValidationNamesTheFieldAndValue) {
  const double nan = std::nan("");
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_NO_THROW(validate_payload_shape(box(Vec3::Zero(), Vec3(0.1, 0.1, 0.1))));
  EXPECT_THAT(error_of([] { validate_payload_shape(box(Vec3::Zero(), Vec3(0.1, -0.1, 0.1))); }),
              AllOf(HasSubstr("payload.shape.box.half_extents_m[1]"), HasSubstr("-0.1"),
                    HasSubstr("positive")));
  EXPECT_THAT(error_of([] { validate_payload_shape(box(Vec3::Zero(), Vec3(0.0, 0.1, 0.1))); }),
              AllOf(HasSubstr("payload.shape.box.half_extents_m[0] = 0 ")));
  EXPECT_THAT(
      error_of([&] { validate_payload_shape(box(Vec3(nan, 0, 0), Vec3(0.1, 0.1, 0.1))); }),
      AllOf(HasSubstr("payload.shape.box.centre_m"), HasSubstr("nan"), HasSubstr("non-finite")));
  EXPECT_THAT(error_of([] { validate_payload_shape(box(Vec3(0, 2e3, 0), Vec3(0.1, 0.1, 0.1))); }),
              AllOf(HasSubstr("payload.shape.box.centre_m = (0, 2e+03, 0)"), HasSubstr("1e+03 m")));
  EXPECT_THAT(error_of([] {
                validate_payload_shape(box(Vec3::Zero(), Vec3(0.1, 0.1, 0.1), 1.1 * rot_z(10)));
              }),
              AllOf(HasSubstr("payload.shape.box.R_EB"), HasSubstr("not a rotation")));
  EXPECT_THAT(
      error_of([] {
        validate_payload_shape(box(Vec3::Zero(), Vec3(0.1, 0.1, 0.1), Vec3(1, 1, -1).asDiagonal()));
      }),
      AllOf(HasSubstr("payload.shape.box.R_EB"), HasSubstr("det = -1")));

  EXPECT_THAT(error_of([] {
                validate_payload_shape({CylinderShape{Vec3::Zero(), Vec3::Zero(), 0.1, 0.1}});
              }),
              AllOf(HasSubstr("payload.shape.cylinder.axis = (0, 0, 0)"), HasSubstr("non-zero")));
  EXPECT_THAT(error_of([&] {
                validate_payload_shape({CylinderShape{Vec3::Zero(), Vec3::UnitZ(), inf, 0.1}});
              }),
              AllOf(HasSubstr("payload.shape.cylinder.radius_m = inf")));
  EXPECT_THAT(error_of([] {
                validate_payload_shape({CylinderShape{Vec3::Zero(), Vec3::UnitZ(), 0.1, -3.0}});
              }),
              AllOf(HasSubstr("payload.shape.cylinder.half_length_m = -3")));
  EXPECT_THAT(error_of([&] {
                validate_payload_shape({SphereShape{Vec3::Zero(), nan}});
              }),
              AllOf(HasSubstr("payload.shape.sphere.radius_m = nan")));
  EXPECT_THAT(error_of([] {
                validate_payload_shape({SphereShape{Vec3::Zero(), 5e3}});
              }),
              AllOf(HasSubstr("payload.shape.sphere.radius_m = 5e+03"), HasSubstr("more than")));

  EXPECT_THAT(error_of([] { validate_payload_shape({HullShape{}}); }),
              AllOf(HasSubstr("payload.shape.hull.points_m has 0 points"), HasSubstr("1 to 1024")));
  EXPECT_NO_THROW(
      validate_payload_shape({HullShape{std::vector<Vec3>(kMaxHullPoints, Vec3::Zero())}}));
  EXPECT_THAT(
      error_of([] {
        validate_payload_shape({HullShape{std::vector<Vec3>(kMaxHullPoints + 1, Vec3::Zero())}});
      }),
      AllOf(HasSubstr("payload.shape.hull.points_m has 1025 points")));
  EXPECT_THAT(error_of([&] {
                validate_payload_shape({HullShape{{Vec3::Zero(), Vec3(0.1, inf, 0.0)}}});
              }),
              AllOf(HasSubstr("payload.shape.hull.points_m[1] = (0.1, inf, 0)")));

  // The direction.
  const PayloadShape s{SphereShape{Vec3::Zero(), 0.1}};
  EXPECT_THAT(error_of([&] { leading_point(s, Mat3::Identity(), Vec3::Zero()); }),
              AllOf(HasSubstr("u = (0, 0, 0)"), HasSubstr("non-zero finite")));
  EXPECT_THAT(error_of([&] { leading_point(s, Mat3::Identity(), Vec3(nan, 0.0, 1.0)); }),
              HasSubstr("u = (nan, 0, 1)"));
  EXPECT_THAT(error_of([&] { leading_point({HullShape{}}, Mat3::Identity(), Vec3::UnitX()); }),
              HasSubstr("payload.shape.hull.points_m has 0 points"));
}

}  // namespace
}  // namespace safetymap
