// Refinement of cuboid extremes: bounds on the samples, constraints, determinism, a planar arm
// against dense brute force over its cuboid, progress, cancellation and input errors.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <sstream>

#include "core/common/error.hpp"
#include "core/model/urdf_loader.hpp"
#include "core/refine/refine.hpp"
#include "core/velocity/velocity.hpp"

namespace safetymap {
namespace {

using ::testing::HasSubstr;

const Model& puma() {
  static const Model model =
      load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf");
  return model;
}

const Model& panda() {
  static const Model model =
      load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/panda.urdf");
  return model;
}

const SafetyMap& puma_map() {
  static const SafetyMap map = [] {
    MapParams p;
    p.samples = 3000;
    p.seed = 5;
    return build_map(puma(), p);
  }();
  return map;
}

/// The `count` most populated cuboids.
std::vector<int> populated(const SafetyMap& map, int count) {
  std::vector<int> ids(map.cuboids.size());
  for (std::size_t c = 0; c < ids.size(); ++c) ids[c] = static_cast<int>(c);
  std::stable_sort(ids.begin(), ids.end(), [&](int a, int b) {
    return map.cuboids[a].samples.size() > map.cuboids[b].samples.size();
  });
  ids.resize(static_cast<std::size_t>(count));
  return ids;
}

struct Figures {
  double mass, omega_zero, omega_free;
  Vec3 p_WR;
};

/// The figures at q recomputed from scratch with the single-configuration functions.
Figures figures_at(const Model& model, const SafetyMap& map, const VecX& q, int d) {
  Workspace ws(model);
  compute_dynamics(model, ws, q);
  const Vec3& u = map.params.directions[static_cast<std::size_t>(d)];
  const Vec3 r_W = ws.X_WE.R * map.params.p_ER;
  Mat6X J;
  point_jacobian(ws, map.params.p_ER, J);
  VelocitySolver solver;
  return {reflected_mass(shift_pseudo_kinetic_energy(ws.K_pseudo, r_W), u).mass_kg,
          solver.omega_zero(J, model.velocity_limits(), u).velocity_mps,
          solver.omega_free(J, model.velocity_limits(), u).velocity_mps,
          ws.X_WE.apply(map.params.p_ER)};
}

/// Every documented property of one refined extreme.
void check_extreme(const Model& model, const SafetyMap& map, const CuboidRefinement& cell,
                   const RefinedExtreme& e, const std::vector<double>& values, bool maximum,
                   double Figures::*figure, double tol_m, const std::string& label) {
  ASSERT_TRUE(e.refined_run) << label;
  const int D = map.num_directions();
  // sampled is the extreme over the cuboid's samples, attained by sampled_sample.
  double sampled = maximum ? -HUGE_VAL : HUGE_VAL;
  for (std::int32_t k : map.cuboids[static_cast<std::size_t>(cell.cuboid)].samples) {
    const double v = values[static_cast<std::size_t>(k) * D + cell.direction];
    sampled = maximum ? std::max(sampled, v) : std::min(sampled, v);
  }
  EXPECT_EQ(e.sampled, sampled) << label;
  EXPECT_EQ(values[static_cast<std::size_t>(e.sampled_sample) * D + cell.direction], sampled);
  // The guarantee.
  if (maximum) {
    EXPECT_GE(e.refined, e.sampled) << label;
  } else {
    EXPECT_LE(e.refined, e.sampled) << label;
  }
  EXPECT_EQ(e.improved, e.refined != e.sampled) << label;
  // q within the limits, the reference point inside the cuboid, the value reproduced exactly.
  ASSERT_EQ(e.q.size(), model.dof());
  for (int i = 0; i < model.dof(); ++i) {
    EXPECT_GE(e.q[i], model.dof_at(i).lower) << label;
    EXPECT_LE(e.q[i], model.dof_at(i).upper) << label;
  }
  const Figures f = figures_at(model, map, e.q, cell.direction);
  EXPECT_EQ(f.*figure, e.refined) << label;
  EXPECT_EQ(f.p_WR, e.p_WR) << label;
  EXPECT_TRUE((f.p_WR.array() >= cell.box.min().array() - tol_m).all() &&
              (f.p_WR.array() <= cell.box.max().array() + tol_m).all())
      << label << " p_WR " << f.p_WR.transpose();
}

void check_cell(const Model& model, const SafetyMap& map, const CuboidRefinement& cell,
                double tol_m) {
  const std::string label =
      "cuboid " + std::to_string(cell.cuboid) + " direction " + std::to_string(cell.direction);
  EXPECT_TRUE(cell.box.isApprox(map.cuboids[static_cast<std::size_t>(cell.cuboid)].bounds));
  check_extreme(model, map, cell, cell.mass_max, map.reflected_mass_kg, true, &Figures::mass, tol_m,
                label + " mass_max");
  check_extreme(model, map, cell, cell.mass_min, map.reflected_mass_kg, false, &Figures::mass,
                tol_m, label + " mass_min");
  check_extreme(model, map, cell, cell.omega_zero_max, map.omega_zero_mps, true,
                &Figures::omega_zero, tol_m, label + " omega_zero_max");
  check_extreme(model, map, cell, cell.omega_free_max, map.omega_free_mps, true,
                &Figures::omega_free, tol_m, label + " omega_free_max");
}

TEST(Refine, ExtremesBoundTheSamplesAndSatisfyEveryConstraint) {
  const SafetyMap& map = puma_map();
  RefineOptions options;
  options.cuboids = populated(map, 3);
  options.starts = 2;
  const MapRefinement r = refine_map(puma(), map, options);
  ASSERT_EQ(r.cells.size(), 3u * 6u);
  int improved = 0;
  for (const CuboidRefinement& cell : r.cells) {
    check_cell(puma(), map, cell, options.position_tolerance_m);
    improved += cell.mass_max.improved + cell.mass_min.improved + cell.omega_zero_max.improved +
                cell.omega_free_max.improved;
    EXPECT_GT(cell.mass_min.evaluations, 0);
  }
  EXPECT_GT(improved, 3 * 6 * 4 / 2);  // sampling alone is rarely at the extreme
  EXPECT_GT(r.evaluations, 0);
}

TEST(Refine, PandaWithMapBoundsAndAnOffsetReferencePoint) {
  // The constraint box is the cuboid clipped to the map's bounds, at a point off the flange.
  MapParams p;
  p.samples = 2000;
  p.seed = 9;
  p.p_ER = Vec3(0.0, 0.0, 0.1);
  p.bounds = Eigen::AlignedBox3d(Vec3(-0.1, -0.6, 0.0), Vec3(0.6, 0.6, 0.9));
  p.directions = {Vec3::UnitX(), -Vec3::UnitZ()};
  const SafetyMap map = build_map(panda(), p);
  RefineOptions options;
  options.cuboids = populated(map, 2);
  options.starts = 2;
  const MapRefinement r = refine_map(panda(), map, options);
  for (const CuboidRefinement& cell : r.cells) {
    const Eigen::AlignedBox3d expected =
        map.cuboids[static_cast<std::size_t>(cell.cuboid)].bounds.intersection(*p.bounds);
    EXPECT_TRUE(cell.box.isApprox(expected));
    const std::string label = "panda cuboid " + std::to_string(cell.cuboid);
    check_extreme(panda(), map, cell, cell.mass_max, map.reflected_mass_kg, true, &Figures::mass,
                  options.position_tolerance_m, label);
    check_extreme(panda(), map, cell, cell.omega_free_max, map.omega_free_mps, true,
                  &Figures::omega_free, options.position_tolerance_m, label);
  }
}

TEST(Refine, DeterministicWhateverTheThreadCount) {
  const SafetyMap& map = puma_map();
  RefineOptions options;
  options.cuboids = populated(map, 2);
  options.directions = {0, 5};
  options.starts = 2;
  options.threads = 1;
  const MapRefinement a = refine_map(puma(), map, options);
  options.threads = 2;
  const MapRefinement b = refine_map(puma(), map, options);
  ASSERT_EQ(a.cells.size(), b.cells.size());
  EXPECT_EQ(a.evaluations, b.evaluations);
  for (std::size_t c = 0; c < a.cells.size(); ++c) {
    for (auto field : {&CuboidRefinement::mass_max, &CuboidRefinement::mass_min,
                       &CuboidRefinement::omega_zero_max, &CuboidRefinement::omega_free_max}) {
      const RefinedExtreme &x = a.cells[c].*field, &y = b.cells[c].*field;
      EXPECT_EQ(std::memcmp(&x.refined, &y.refined, sizeof(double)), 0);
      EXPECT_EQ(x.q, y.q);
      EXPECT_EQ(x.evaluations, y.evaluations);
    }
  }
  // refine_cuboid is the same computation for one cell.
  const CuboidRefinement one = refine_cuboid(puma(), map, options.cuboids[0], 5, options);
  EXPECT_EQ(one.mass_max.q, a.cells[1].mass_max.q);
  EXPECT_EQ(one.omega_free_max.refined, a.cells[1].omega_free_max.refined);
}

// ------------------------------------------------------------------ planar arm, brute force

constexpr double kL1 = 0.4, kL2 = 0.3;

std::string planar_urdf() {
  // Two revolute joints about z, a rod-like first link and a point-mass-like second link.
  std::ostringstream x;
  x << "<robot name='planar2'><link name='base'/>"
    << "<joint name='j1' type='revolute'><parent link='base'/><child link='l1'/><axis xyz='0 0 "
       "1'/><limit lower='-3' upper='3' effort='1' velocity='1.5'/></joint>"
    << "<link name='l1'><inertial><origin xyz='0.2 0 0'/><mass value='3'/><inertia ixx='0.001' "
       "ixy='0' ixz='0' iyy='0.04' iyz='0' izz='0.04'/></inertial></link>"
    << "<joint name='j2' type='revolute'><parent link='l1'/><child link='l2'/><origin xyz='" << kL1
    << " 0 0'/><axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='1' "
    << "velocity='2'/></joint><link name='l2'><inertial><origin xyz='0.25 0 0'/><mass value='1.5'/>"
    << "<inertia ixx='0.001' ixy='0' ixz='0' iyy='0.01' iyz='0' izz='0.01'/></inertial></link>"
    << "<joint name='jt' type='fixed'><parent link='l2'/><child link='tip'/><origin xyz='" << kL2
    << " 0 0'/></joint><link name='tip'/></robot>";
  return x.str();
}

TEST(Refine, PlanarArmMatchesDenseBruteForceOverTheCuboid) {
  const Model model = load_urdf_string(planar_urdf());
  MapParams p;
  p.samples = 4000;
  p.seed = 3;
  p.bounds = Eigen::AlignedBox3d(Vec3(-1, -1, -0.125), Vec3(1, 1, 0.125));
  p.directions = {Vec3::UnitX(), Vec3::UnitY(), Vec3(1, -1, 0).normalized()};
  const SafetyMap map = build_map(model, p);
  // The cuboid [0.25, 0.5] x [0, 0.25]: no singularity inside (0.25 < |p| < 0.56, between
  // |l1 - l2| = 0.1 and l1 + l2 = 0.7), both elbow branches within the joint limits.
  int id = -1;
  for (std::size_t c = 0; c < map.cuboids.size(); ++c) {
    if (map.cuboids[c].bounds.min().isApprox(Vec3(0.25, 0.0, -0.125))) id = static_cast<int>(c);
  }
  ASSERT_GE(id, 0);
  const Eigen::AlignedBox3d box = map.cuboids[static_cast<std::size_t>(id)].bounds;
  ASSERT_GT(map.cuboids[static_cast<std::size_t>(id)].samples.size(), 50u);

  // Brute force: a 301 x 301 grid over the box (edges included), both inverse kinematics
  // branches, within the joint limits.
  constexpr int kGrid = 301;
  Workspace ws(model);
  VelocitySolver solver;
  Mat6X J;
  const int D = map.num_directions();
  std::vector<double> mass_max(D, -HUGE_VAL), mass_min(D, HUGE_VAL), free_max(D, -HUGE_VAL);
  for (int a = 0; a < kGrid; ++a) {
    for (int b = 0; b < kGrid; ++b) {
      const double x = box.min().x() + (box.max().x() - box.min().x()) * a / (kGrid - 1);
      const double y = box.min().y() + (box.max().y() - box.min().y()) * b / (kGrid - 1);
      const double c2 = (x * x + y * y - kL1 * kL1 - kL2 * kL2) / (2 * kL1 * kL2);
      for (double branch : {1.0, -1.0}) {
        const double q2 = branch * std::acos(c2);
        const double q1 =
            std::atan2(y, x) - std::atan2(kL2 * std::sin(q2), kL1 + kL2 * std::cos(q2));
        if (std::abs(q1) > 3 || std::abs(q2) > 3) continue;
        const Eigen::Vector2d q(q1, q2);
        compute_dynamics(model, ws, q);
        ASSERT_LT((ws.X_WE.p - Vec3(x, y, 0)).norm(), 1e-12);
        point_jacobian(ws, Vec3::Zero(), J);
        for (int d = 0; d < D; ++d) {
          const Vec3& u = p.directions[static_cast<std::size_t>(d)];
          const double m = reflected_mass(ws.K_pseudo, u).mass_kg;
          mass_max[d] = std::max(mass_max[d], m);
          mass_min[d] = std::min(mass_min[d], m);
          free_max[d] =
              std::max(free_max[d], solver.omega_free(J, model.velocity_limits(), u).velocity_mps);
        }
      }
    }
  }
  // Default options (k = 4 starts, 1 rad apart where possible). The minimum along x has two
  // nearly equal local minima, one per elbow branch (1.14809 vs 1.14816 kg): the four most
  // extreme samples all lie on the wrong branch, and only the start separation puts a start on
  // the other one (with separation 0, even k = 16 ended 6e-5 relative above the grid).
  RefineOptions options;
  options.cuboids = {id};
  const MapRefinement r = refine_map(model, map, options);
  // Tolerance: the grid spacing h = 0.25 m / 300 bounds the brute force's own error by
  // |grad| h / sqrt(2) ~ 2e-3 relative at worst (optima on an edge); the refined values are
  // the exact optima, so they may exceed the grid's by that much but never fall short of it
  // by more than the optimiser's tolerance (1e-7 relative). Measured: the refined values are
  // within 3e-6 of the grid's for the masses and 1.6e-3 for omega_free (an optimum inside an
  // edge of the box, where the grid is coarsest).
  for (int d = 0; d < D; ++d) {
    const CuboidRefinement& cell = r.cells[static_cast<std::size_t>(d)];
    check_cell(model, map, cell, options.position_tolerance_m);
    const std::string label = "direction " + std::to_string(d);
    EXPECT_GE(cell.mass_max.refined, mass_max[d] * (1 - 1e-7)) << label;
    EXPECT_LE(cell.mass_max.refined, mass_max[d] * (1 + 2e-3)) << label;
    EXPECT_LE(cell.mass_min.refined, mass_min[d] * (1 + 1e-7)) << label;
    EXPECT_GE(cell.mass_min.refined, mass_min[d] * (1 - 2e-3)) << label;
    EXPECT_GE(cell.omega_free_max.refined, free_max[d] * (1 - 1e-7)) << label;
    EXPECT_LE(cell.omega_free_max.refined, free_max[d] * (1 + 2e-3)) << label;
    // Sampling alone is measurably off on at least one figure.
    EXPECT_TRUE(cell.mass_max.improved || cell.mass_min.improved || cell.omega_free_max.improved);
    std::printf(
        "planar direction %d: mass max %.9g (grid %.9g, sampled %.9g), min %.9g (grid "
        "%.9g, sampled %.9g), omega_free max %.9g (grid %.9g, sampled %.9g)\n",
        d, cell.mass_max.refined, mass_max[d], cell.mass_max.sampled, cell.mass_min.refined,
        mass_min[d], cell.mass_min.sampled, cell.omega_free_max.refined, free_max[d],
        cell.omega_free_max.sampled);
  }
}

TEST(Refine, IsoFiguresUseTheRefinedExtremes) {
  const SafetyMap& map = puma_map();
  RefineOptions options;
  options.starts = 1;
  const CuboidRefinement cell = refine_cuboid(puma(), map, populated(map, 1)[0], 0, options);
  IsoOptions iso;
  iso.regions = {"chest", "face"};
  iso.contact = ContactType::kTransient;
  const std::vector<RefinedRegion> regions = refined_iso_summaries(cell, iso);
  ASSERT_EQ(regions.size(), 2u);
  const SafeVelocity low = safe_velocity(cell.mass_max.refined, "chest", ContactType::kTransient);
  EXPECT_EQ(regions[0].region, "chest");
  EXPECT_EQ(regions[0].safe_velocity_min_mps, low.v_max_m_per_s);
  EXPECT_EQ(regions[0].safe_velocity_max_mps,
            safe_velocity(cell.mass_min.refined, "chest", ContactType::kTransient).v_max_m_per_s);
  EXPECT_LE(regions[0].safe_velocity_min_mps, regions[0].safe_velocity_max_mps);
  EXPECT_EQ(regions[0].robot_velocity_max_mps, cell.omega_free_max.refined);
  EXPECT_EQ(regions[0].robot_may_be_faster, cell.omega_free_max.refined > low.v_max_m_per_s);
  // The refined envelope is never less strict than the sampled one.
  const std::vector<RegionSummary> sampled = map_iso_summaries(map, cell.cuboid, 0, iso);
  EXPECT_LE(regions[0].safe_velocity_min_mps, sampled[0].safe_velocity_mps.min);
  EXPECT_FALSE(regions[1].permitted);  // no transient contact with the face
  RefineOptions mass_only = options;
  mass_only.velocities = false;
  EXPECT_THROW(refined_iso_summaries(refine_cuboid(puma(), map, cell.cuboid, 0, mass_only), iso),
               InvalidInput);
}

TEST(Refine, MapIsoFiguresTakeTheRefinedEnvelopeWhereItExists) {
  const SafetyMap& map = puma_map();
  RefineOptions options;
  options.starts = 2;
  const int c = populated(map, 1)[0];
  const CuboidRefinement cell = refine_cuboid(puma(), map, c, 0, options);
  ASSERT_TRUE(cell.mass_max.improved);  // else this test could not tell the two apart
  IsoOptions iso;
  iso.regions = {"chest", "hand_fingers"};
  const std::vector<RegionSummary> sampled = map_iso_summaries(map, c, 0, iso);
  const std::vector<RegionSummary> refined = map_iso_summaries(map, c, 0, iso, &cell);
  const std::vector<RegionSummary> none = map_iso_summaries(map, c, 0, iso, nullptr);
  ASSERT_EQ(refined.size(), 2u);
  for (std::size_t r = 0; r < refined.size(); ++r) {
    SCOPED_TRACE(iso.regions[r]);
    EXPECT_FALSE(sampled[r].refined);
    EXPECT_FALSE(none[r].refined);
    EXPECT_EQ(none[r].safe_velocity_mps.min, sampled[r].safe_velocity_mps.min);
    EXPECT_TRUE(refined[r].refined);
    const double low =
        safe_velocity(cell.mass_max.refined, iso.regions[r], iso.contact).v_max_m_per_s;
    const double high =
        safe_velocity(cell.mass_min.refined, iso.regions[r], iso.contact).v_max_m_per_s;
    EXPECT_EQ(refined[r].safe_velocity_mps.min, low);
    EXPECT_EQ(refined[r].safe_velocity_mps.max, high);
    EXPECT_LT(refined[r].safe_velocity_mps.min, sampled[r].safe_velocity_mps.min);  // mass max grew
    EXPECT_GE(refined[r].safe_velocity_mps.max, sampled[r].safe_velocity_mps.max);
    // The samples' percentiles and share stay.
    EXPECT_EQ(refined[r].safe_velocity_mps.median, sampled[r].safe_velocity_mps.median);
    EXPECT_EQ(refined[r].fraction_faster, sampled[r].fraction_faster);
    EXPECT_EQ(refined[r].robot_velocity_max_mps, cell.omega_free_max.refined);
    EXPECT_EQ(refined[r].robot_may_be_faster, cell.omega_free_max.refined > low);
  }
}

TEST(Refine, BuildRefinementIsValidatedAndCanonical) {
  BuildRefinement r;
  r.enabled = true;
  r.cuboids = {5, 1, 5, 3};
  EXPECT_EQ(validated(r).cuboids, (std::vector<int>{1, 3, 5}));
  BuildRefinement off;
  off.cuboids = {2};
  off.starts = 9;
  EXPECT_EQ(validated(off), BuildRefinement{});  // off has one identity
  r.starts = 65;
  EXPECT_THAT([&] { validated(r); },
              ::testing::ThrowsMessage<InvalidInput>("refine_starts = 65 must be 1 to 64"));
  r.starts = 4;
  r.cuboids = {1, -1};
  EXPECT_THAT([&] { validated(r); },
              ::testing::ThrowsMessage<InvalidInput>("refine_cuboids[1] = -1 must be >= 0"));
  r.cuboids = {static_cast<int>(puma_map().cuboids.size())};
  EXPECT_THAT([&] { check_cuboids(r, puma_map()); },
              ::testing::ThrowsMessage<InvalidInput>(::testing::HasSubstr(
                  "refine_cuboids: cuboid " + std::to_string(r.cuboids[0]) + " does not exist")));
}

// ------------------------------------------------------------ progress, cancel, bad input

TEST(Refine, ProgressAndCancellation) {
  const SafetyMap& map = puma_map();
  RefineOptions options;
  options.cuboids = populated(map, 2);
  options.directions = {0, 1};
  options.starts = 1;
  options.threads = 2;
  std::vector<double> fractions;
  options.progress = [&](double f) { fractions.push_back(f); };
  refine_map(puma(), map, options);
  ASSERT_GE(fractions.size(), 2u);
  EXPECT_EQ(fractions.front(), 0.0);
  EXPECT_EQ(fractions.back(), 1.0);
  EXPECT_TRUE(std::is_sorted(fractions.begin(), fractions.end()));

  std::atomic<bool> cancel{true};
  options.cancel = &cancel;
  EXPECT_THROW(refine_map(puma(), map, options), Cancelled);
  EXPECT_THROW(refine_cuboid(puma(), map, options.cuboids[0], 0, options), Cancelled);
  // Cancelled from the progress callback while cells are running.
  cancel = false;
  options.progress = [&](double) { cancel = true; };
  EXPECT_THROW(refine_map(puma(), map, options), Cancelled);
}

TEST(Refine, OptionsSelectWhatIsRefined) {
  const SafetyMap& map = puma_map();
  RefineOptions options;
  options.starts = 1;
  options.velocities = false;
  const CuboidRefinement c = refine_cuboid(puma(), map, populated(map, 1)[0], 2, options);
  EXPECT_TRUE(c.mass_max.refined_run);
  EXPECT_FALSE(c.omega_free_max.refined_run);
  EXPECT_TRUE(std::isnan(c.omega_free_max.refined));
  // Other algorithms and formulations keep the guarantee.
  for (auto [mass, velocity, formulation] :
       {std::tuple{RefineAlgorithm::kMma, RefineAlgorithm::kCobyla, VelocityFormulation::kLifted},
        std::tuple{RefineAlgorithm::kCobyla, RefineAlgorithm::kSlsqp,
                   VelocityFormulation::kValueFunction},
        std::tuple{RefineAlgorithm::kCcsaq, RefineAlgorithm::kMma,
                   VelocityFormulation::kValueFunction}}) {
    RefineOptions o;
    o.starts = 1;
    o.max_evaluations = 60;
    o.mass_algorithm = mass;
    o.velocity_algorithm = velocity;
    o.velocity_formulation = formulation;
    const CuboidRefinement cell = refine_cuboid(puma(), map, populated(map, 1)[0], 4, o);
    check_cell(puma(), map, cell, o.position_tolerance_m);
  }
}

TEST(Refine, BadInputNamesTheField) {
  const SafetyMap& map = puma_map();
  auto message = [&](const Model& model, RefineOptions o, int cuboid = 0, int direction = 0) {
    try {
      refine_cuboid(model, map, cuboid, direction, o);
    } catch (const InvalidInput& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_THAT(message(panda(), {}), HasSubstr("map has 6 joints but model 'panda' has 7"));
  EXPECT_THAT(message(puma(), {}, 100000), HasSubstr("cuboid id 100000"));
  EXPECT_THAT(message(puma(), {}, 0, 6), HasSubstr("direction index 6"));
  RefineOptions o;
  o.starts = 0;
  EXPECT_THAT(message(puma(), o), HasSubstr("starts = 0"));
  o = {};
  o.max_evaluations = 0;
  EXPECT_THAT(message(puma(), o), HasSubstr("max_evaluations = 0"));
  o = {};
  o.position_tolerance_m = -1;
  EXPECT_THAT(message(puma(), o), HasSubstr("position_tolerance_m"));
  o = {};
  o.velocity_algorithm = RefineAlgorithm::kMma;
  EXPECT_THAT(message(puma(), o), HasSubstr("lifted formulation needs slsqp or cobyla"));
}

}  // namespace
}  // namespace safetymap
