// Safety Map build, binning, summaries, codec and payload-on-map against single-configuration
// functions and recomputation from scratch.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <functional>
#include <random>

#include "core/common/error.hpp"
#include "core/model/urdf_loader.hpp"
#include "core/safety_map/codec.hpp"
#include "core/safety_map/payload_map.hpp"
#include "core/velocity/velocity.hpp"

namespace safetymap {
namespace {

using ::testing::HasSubstr;

const Model& puma() {
  static const Model model =
      load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf");
  return model;
}

Payload paper_payload() {
  Payload p;
  p.mass_kg = 2.0;
  p.p_ECm = Vec3(0.05, 0.01, 0.015);
  p.I_Cm_E = Vec3(0.2, 0.3, 0.4).asDiagonal();
  p.points.push_back({"tool_tip", Vec3(0.0, 0.0, 0.1)});
  return p;
}

template <typename T>
bool same_bytes(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0;
}

TEST(SafetyMap, SameMapWhateverTheThreadCount) {
  MapParams params;
  params.samples = 3000;
  params.seed = 77;
  BuildControl one, two, three;
  one.threads = 1;
  two.threads = 2;
  three.threads = 3;
  const SafetyMap a = build_map(puma(), params, one);
  const SafetyMap b = build_map(puma(), params, two);
  const SafetyMap c = build_map(puma(), params, three);
  for (const SafetyMap* m : {&b, &c}) {
    EXPECT_TRUE(same_bytes(a.q, m->q));
    EXPECT_TRUE(same_bytes(a.K_pseudo, m->K_pseudo));
    EXPECT_TRUE(same_bytes(a.reflected_mass_kg, m->reflected_mass_kg));
    EXPECT_TRUE(same_bytes(a.omega_zero_mps, m->omega_zero_mps));
    EXPECT_TRUE(same_bytes(a.omega_free_mps, m->omega_free_mps));
    EXPECT_EQ(a.cuboid, m->cuboid);
  }
  params.seed = 78;
  EXPECT_FALSE(same_bytes(a.q, build_map(puma(), params, one).q));
}

TEST(SafetyMap, SamplesEqualSingleConfigurationFunctions) {
  MapParams params;
  params.samples = 400;
  params.p_ER = Vec3(0.0, 0.0, 0.05);
  params.directions.push_back(Vec3(1, 1, 0));  // normalised by the build
  const SafetyMap map = build_map(puma(), params);
  ASSERT_EQ(map.size(), 400);
  Workspace ws(puma());
  VelocitySolver solver;
  Mat6X J_WR(6, 6);
  VecX q(6);
  const VecX qd_max = puma().velocity_limits();
  for (std::int64_t k = 0; k < map.size(); k += 37) {
    sample_configuration(puma(), params.seed, k, q);
    EXPECT_EQ(q, VecX(map.configuration(k)));
    for (int i = 0; i < 6; ++i) {
      EXPECT_GE(q[i], puma().dof_at(i).lower);
      EXPECT_LE(q[i], puma().dof_at(i).upper);
    }
    compute_dynamics(puma(), ws, q);
    EXPECT_EQ(ws.K_pseudo, map.K_pseudo[static_cast<std::size_t>(k)]);
    point_jacobian(ws, params.p_ER, J_WR);
    const Mat6 K_pseudo_R = shift_pseudo_kinetic_energy(ws.K_pseudo, ws.X_WE.R * params.p_ER);
    for (int d = 0; d < map.num_directions(); ++d) {
      const Vec3 u = map.params.directions[static_cast<std::size_t>(d)];
      const std::size_t at = static_cast<std::size_t>(k * map.num_directions() + d);
      EXPECT_EQ(map.reflected_mass_kg[at], reflected_mass(K_pseudo_R, u).mass_kg);
      EXPECT_EQ(map.omega_zero_mps[at], solver.omega_zero(J_WR, qd_max, u).velocity_mps);
      EXPECT_EQ(map.omega_free_mps[at], solver.omega_free(J_WR, qd_max, u).velocity_mps);
    }
    // Binned by the reference point into the cuboid that contains it.
    const Cuboid& c =
        map.cuboids[static_cast<std::size_t>(map.cuboid[static_cast<std::size_t>(k)])];
    const Vec3 p = map.X_WE[static_cast<std::size_t>(k)].apply(params.p_ER);
    EXPECT_TRUE((p.array() >= c.bounds.min().array()).all() &&
                (p.array() < c.bounds.max().array()).all());
  }
}

TEST(SafetyMap, SummariesArePercentilesOfTheCuboidSamples) {
  MapParams params;
  params.samples = 2000;
  const SafetyMap map = build_map(puma(), params);
  std::int64_t total = 0;
  for (std::size_t c = 0; c < map.cuboids.size(); ++c) {
    total += static_cast<std::int64_t>(map.cuboids[c].samples.size());
    if (c > 0) {
      const auto& a = map.cuboids[c - 1].index;
      const auto& b = map.cuboids[c].index;
      EXPECT_TRUE(std::lexicographical_compare(a.data(), a.data() + 3, b.data(), b.data() + 3));
    }
    for (int d = 0; d < map.num_directions(); ++d) {
      std::vector<double> v;
      for (std::int32_t k : map.cuboids[c].samples) v.push_back(map.omega_free_mps[k * 6 + d]);
      std::sort(v.begin(), v.end());
      const DirectionSummary& s = map.summaries[c * 6 + d];
      EXPECT_EQ(s.count, static_cast<std::int64_t>(v.size()));
      EXPECT_EQ(s.omega_free_mps.min, v.front());
      EXPECT_EQ(s.omega_free_mps.max, v.back());
      if (v.size() % 2 == 1) {
        EXPECT_EQ(s.omega_free_mps.median, v[v.size() / 2]);
      }
      EXPECT_LE(s.omega_free_mps.p05, s.omega_free_mps.median);
      EXPECT_LE(s.omega_free_mps.median, s.omega_free_mps.p95);
    }
  }
  EXPECT_EQ(total, map.size());
  std::vector<double> four{4, 1, 3, 2};
  const Stats s = summarize(four);
  EXPECT_DOUBLE_EQ(s.median, 2.5);          // linear interpolation between 2 and 3
  EXPECT_DOUBLE_EQ(s.p05, 1.0 + 0.05 * 3);  // position 0.15 between 1 and 2
}

TEST(SafetyMap, SummaryEqualsSortedOrderStatistics) {
  // Against a full sort, bit for bit: sizes 1 to 300, many ties, +infinity (unreachable).
  std::mt19937 rng(12);
  for (std::size_t n = 1; n <= 300; n += (n < 40 ? 1 : 13)) {
    for (int trial = 0; trial < 4; ++trial) {
      std::vector<double> v(n);
      for (double& x : v) {
        const int pick = std::uniform_int_distribution<int>(0, 9)(rng);
        x = pick == 0 ? std::numeric_limits<double>::infinity()
                      : (trial % 2 == 0 ? std::uniform_real_distribution<double>(0, 5)(rng)
                                        : static_cast<double>(pick));  // odd trials: ties
      }
      std::vector<double> sorted = v;
      std::sort(sorted.begin(), sorted.end());
      auto expected = [&](double fraction) {
        const double position = fraction * static_cast<double>(n - 1);
        const std::size_t lower = static_cast<std::size_t>(std::floor(position));
        const double weight = position - static_cast<double>(lower);
        const double a = sorted[lower];
        if (weight == 0.0 || lower + 1 >= n) return a;
        const double b = sorted[lower + 1];
        return a == b ? a : a + weight * (b - a);
      };
      const Stats s = summarize(v);
      SCOPED_TRACE("n = " + std::to_string(n));
      EXPECT_EQ(s.min, sorted.front());
      EXPECT_EQ(s.max, sorted.back());
      EXPECT_EQ(s.p05, expected(0.05));
      EXPECT_EQ(s.median, expected(0.5));
      EXPECT_EQ(s.p95, expected(0.95));
    }
  }
}

TEST(SafetyMap, BoundsDropSamplesOutside) {
  MapParams params;
  params.samples = 2000;
  params.bounds = Eigen::AlignedBox3d(Vec3(0, -0.5, 0), Vec3(0.5, 0.5, 0.5));
  const SafetyMap map = build_map(puma(), params);
  EXPECT_GT(map.size(), 0);
  EXPECT_LT(map.size(), 2000);
  EXPECT_EQ(map.drawn, 2000);
  for (const Pose& X_WE : map.X_WE) EXPECT_TRUE(params.bounds->contains(X_WE.p));
  for (const Cuboid& c : map.cuboids) {
    EXPECT_TRUE(((c.bounds.min() - params.bounds->min()) / 0.25)
                    .array()
                    .round()
                    .isApprox(((c.bounds.min() - params.bounds->min()) / 0.25).array()));
  }
}

TEST(SafetyMap, CodecRoundTripIsBitExact) {
  MapParams params;
  params.samples = 1500;
  params.bounds = Eigen::AlignedBox3d(Vec3(-1, -1, -1), Vec3(1, 1, 1));
  const SafetyMap map = build_map(puma(), params);
  const std::vector<std::string> blocks = encode_samples(map, 500);
  EXPECT_EQ(blocks.size(), static_cast<std::size_t>((map.size() + 499) / 500));
  EXPECT_EQ(blocks[0].size(), 16 + 500 * encoded_sample_bytes(6, 6));
  EXPECT_LE(encoded_sample_bytes(6, 6), 600u);
  int dof = 0;
  SafetyMap back;
  back.params = decode_params(encode_params(map.params, map.dof), dof);
  back.dof = dof;
  back.drawn = map.drawn;
  decode_samples(blocks, back);
  EXPECT_EQ(encode_params(back.params, dof), encode_params(map.params, 6));
  EXPECT_TRUE(same_bytes(map.q, back.q));
  EXPECT_TRUE(same_bytes(map.K_pseudo, back.K_pseudo));
  EXPECT_TRUE(same_bytes(map.reflected_mass_kg, back.reflected_mass_kg));
  EXPECT_TRUE(same_bytes(map.omega_free_mps, back.omega_free_mps));
  EXPECT_EQ(map.cuboid, back.cuboid);
  std::string damaged = blocks[0];
  damaged.resize(damaged.size() - 3);
  EXPECT_THROW(decode_samples({damaged}, back), InvalidInput);
  EXPECT_THROW(decode_params("XXXX", dof), InvalidInput);
}

// The per-cuboid figures alone: the cuboids' indices and bounds and the summaries, bit for bit,
// without samples; a damaged block is refused saying what is wrong.
TEST(SafetyMap, FiguresRoundTripIsBitExact) {
  MapParams params;
  params.samples = 1500;
  params.cuboid_side_m = 0.15;
  params.bounds = Eigen::AlignedBox3d(Vec3(-0.93, -1, -0.7), Vec3(1, 1, 1.2));
  const SafetyMap map = build_map(puma(), params);
  const std::string figures = encode_figures(map);
  const std::size_t D = 6;
  EXPECT_EQ(figures.size(), 16 + map.cuboids.size() * (12 + D * 128));
  SafetyMap back;
  back.params = map.params;
  back.dof = map.dof;
  decode_figures(figures, back);
  EXPECT_EQ(back.size(), 0);
  ASSERT_EQ(back.cuboids.size(), map.cuboids.size());
  for (std::size_t c = 0; c < map.cuboids.size(); ++c) {
    EXPECT_EQ(back.cuboids[c].index, map.cuboids[c].index);
    EXPECT_TRUE(same_bytes(std::vector<Vec3>{back.cuboids[c].bounds.min()},
                           std::vector<Vec3>{map.cuboids[c].bounds.min()}));
    EXPECT_TRUE(same_bytes(std::vector<Vec3>{back.cuboids[c].bounds.max()},
                           std::vector<Vec3>{map.cuboids[c].bounds.max()}));
    EXPECT_TRUE(back.cuboids[c].samples.empty());
  }
  EXPECT_TRUE(same_bytes(back.summaries, map.summaries));
  EXPECT_EQ(encode_figures(back), figures);

  const auto refused = [&](std::string bytes, const std::string& why) {
    SafetyMap target;
    target.params = map.params;
    try {
      decode_figures(bytes, target);
      ADD_FAILURE() << "accepted: " << why;
    } catch (const InvalidInput& e) {
      EXPECT_THAT(e.what(), HasSubstr(why));
    }
  };
  refused(figures.substr(0, figures.size() - 3), "map figures: size mismatch");
  refused(figures + "x", "map figures: size mismatch");
  refused("SMS1" + figures.substr(4), "map figures: bad tag");
  std::string fewer_directions = figures;
  fewer_directions[4] = 5;
  refused(fewer_directions, "direction count differs from the map's");
  if (map.cuboids.size() > 1) {
    std::string swapped = figures;
    std::swap_ranges(swapped.begin() + 16, swapped.begin() + 28, swapped.begin() + 28);
    refused(swapped, "cuboid indices out of order");
  }
}

// The same figures as columns: the cuboids (index, bounds, sample count) and, per figure,
// statistic and direction, every cuboid's value, bit for bit; a damaged column is refused saying
// what is wrong.
TEST(SafetyMap, FigureColumnsRoundTripAreBitExact) {
  MapParams params;
  params.samples = 1200;
  params.cuboid_side_m = 0.15;
  params.bounds = Eigen::AlignedBox3d(Vec3(-0.93, -1, -0.7), Vec3(1, 1, 1.2));
  const SafetyMap map = build_map(puma(), params);
  const auto columns = encode_figure_columns(map);
  const std::size_t D = 6, n = map.cuboids.size();
  ASSERT_EQ(columns.size(), 1 + 3 * 5 * D);
  EXPECT_EQ(columns[0].first, "cuboids");
  EXPECT_EQ(columns[0].second.size(), 16 + 16 * n);
  SafetyMap back;
  back.params = map.params;
  back.dof = map.dof;
  const std::vector<std::int64_t> counts = decode_cuboids_column(columns[0].second, back);
  ASSERT_EQ(back.cuboids.size(), n);
  for (std::size_t c = 0; c < n; ++c) {
    EXPECT_EQ(back.cuboids[c].index, map.cuboids[c].index);
    EXPECT_TRUE(same_bytes(std::vector<Vec3>{back.cuboids[c].bounds.min()},
                           std::vector<Vec3>{map.cuboids[c].bounds.min()}));
    EXPECT_EQ(counts[c], map.summaries[c * D].count);
  }
  std::size_t i = 1;
  for (const MapFigure figure :
       {MapFigure::kReflectedMass, MapFigure::kOmegaZero, MapFigure::kOmegaFree}) {
    for (const MapStatistic statistic :
         {MapStatistic::kMin, MapStatistic::kP05, MapStatistic::kMedian, MapStatistic::kP95,
          MapStatistic::kMax}) {
      for (std::size_t d = 0; d < D; ++d, ++i) {
        const FigureColumnId id{figure, statistic, static_cast<int>(d)};
        ASSERT_EQ(columns[i].first, figure_column_name(id));
        const std::vector<double> values = decode_figure_column(columns[i].second, n);
        std::vector<double> want;
        for (std::size_t c = 0; c < n; ++c)
          want.push_back(figure_value(map.summaries[c * D + d], figure, statistic));
        EXPECT_TRUE(same_bytes(values, want)) << columns[i].first;
      }
    }
  }
  EXPECT_EQ(columns[1].first, "reflected_mass.min.0");
  EXPECT_EQ(columns.back().first, "omega_free.max.5");

  const auto refused = [&](const std::function<void()>& decode, const std::string& why) {
    try {
      decode();
      ADD_FAILURE() << "accepted: " << why;
    } catch (const InvalidInput& e) {
      EXPECT_THAT(e.what(), HasSubstr(why));
    }
  };
  const std::string& cuboids = columns[0].second;
  const std::string& values = columns[1].second;
  SafetyMap target;
  target.params = map.params;
  refused([&] { decode_cuboids_column(cuboids.substr(0, cuboids.size() - 3), target); },
          "map figure column cuboids: size mismatch");
  refused([&] { decode_cuboids_column("SMV1" + cuboids.substr(4), target); },
          "map figure column cuboids: bad tag");
  refused([&] { decode_figure_column(values, n + 1); }, "map figure column: it holds " +
                                                            std::to_string(n) + " values for " +
                                                            std::to_string(n + 1) + " cuboids");
  refused([&] { decode_figure_column(values + "x", n); }, "map figure column: it holds");
  refused([&] { decode_figure_column(values.substr(0, 7), n); }, "map figure column: truncated");
}

TEST(SafetyMap, ProgressAndCancellation) {
  MapParams params;
  params.samples = 20000;
  std::vector<double> seen;
  BuildControl control;
  control.progress = [&](BuildPhase phase, double f) {
    EXPECT_EQ(phase, BuildPhase::kSampling);  // a core build only samples
    seen.push_back(f);
  };
  build_map(puma(), params, control);
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.back(), 1.0);
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));

  std::atomic<bool> cancel{false};
  BuildControl cancelling;
  cancelling.cancel = &cancel;
  cancelling.progress = [&](BuildPhase, double f) {
    if (f > 0.0) cancel = true;
  };
  params.samples = 200000;
  EXPECT_THROW(build_map(puma(), params, cancelling), Cancelled);
}

TEST(SafetyMap, ParameterErrorsNameTheField) {
  auto error = [](MapParams p) {
    try {
      validated(p);
    } catch (const InvalidInput& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  MapParams p;
  p.cuboid_side_m = 0;
  EXPECT_EQ(error(p), "cuboid_side_m = 0 must be positive and finite");
  p = {};
  p.samples = 0;
  EXPECT_EQ(error(p), "samples = 0 must be between 1 and the limit max_samples = 2000000");
  p = {};
  p.directions[2] = Vec3::Zero();
  EXPECT_EQ(error(p), "directions[2] = (0, 0, 0) must be a finite non-zero vector");
  p = {};
  p.directions.clear();
  EXPECT_EQ(error(p), "directions: at least one is needed");
  p = {};
  p.bounds = Eigen::AlignedBox3d(Vec3(0, 0, 0), Vec3(1, -1, 1));
  EXPECT_THAT(error(p), HasSubstr("bounds: min (0, 0, 0) must be finite and below max (1, -1, 1)"));
}

TEST(PayloadMap, MatchesPerSampleComputationWithoutDynamics) {
  MapParams params;
  params.samples = 600;
  const SafetyMap map = build_map(puma(), params);
  const Payload payload = paper_payload();
  PayloadMapOptions options;
  options.velocities = true;
  options.iso.regions = {"chest", "hand_fingers"};
  const PayloadMapResult result = apply_payload(puma(), map, payload, options);
  EXPECT_EQ(result.mass_matrix_evaluations, 0u);
  ASSERT_EQ(result.cells.size(), map.cuboids.size() * 6);

  // Recompute one cell from scratch: the model with the payload attached, CRBA and K_pseudo again.
  const PayloadCell& cell = result.cells[3];
  const Model loaded = attach_payload(puma(), payload);
  Workspace ws(loaded), ws_free(puma());
  VelocitySolver solver;
  Mat6X J_WP(6, 6);
  const Vec3 u = map.params.directions[static_cast<std::size_t>(cell.direction)];
  std::vector<double> tip_mass, poi_mass, poi_free, poi_zero, poi_lever;
  for (std::int32_t k : map.cuboids[static_cast<std::size_t>(cell.cuboid)].samples) {
    compute_dynamics(loaded, ws, map.configuration(k));
    tip_mass.push_back(reflected_mass(ws.K_pseudo, u).mass_kg);
    const Vec3 r_W = ws.X_WE.R * payload.points[0].p_EP;
    poi_mass.push_back(reflected_mass(shift_pseudo_kinetic_energy(ws.K_pseudo, r_W), u).mass_kg);
    compute_dynamics(puma(), ws_free, map.configuration(k));
    point_jacobian(ws_free, payload.points[0].p_EP, J_WP);
    poi_free.push_back(solver.omega_free(J_WP, puma().velocity_limits(), u).velocity_mps);
    poi_zero.push_back(solver.omega_zero(J_WP, puma().velocity_limits(), u).velocity_mps);
    const VelocityResult tip_free = solver.omega_free(ws_free.J_WE, puma().velocity_limits(), u);
    poi_lever.push_back(lever_arm(J_WP, tip_free, u).velocity_mps);
  }
  const Stats zero = summarize(poi_zero), lever = summarize(poi_lever);
  // Tolerances: LP optima agree to ~1e-15 m/s; 1e-12 absolute.
  EXPECT_NEAR(cell.points[1].omega_zero_mps.median, zero.median, 1e-12);
  EXPECT_NEAR(cell.points[1].omega_zero_mps.min, zero.min, 1e-12);
  EXPECT_NEAR(cell.points[1].lever_arm_mps.median, lever.median, 1e-12);
  EXPECT_NEAR(cell.points[1].lever_arm_mps.max, lever.max, 1e-12);
  const Stats tip = summarize(tip_mass), poi = summarize(poi_mass), free = summarize(poi_free);
  ASSERT_EQ(cell.points.size(), 2u);
  EXPECT_EQ(cell.points[0].name, "tip");
  EXPECT_NEAR(cell.points[0].reflected_mass_kg.median, tip.median, 1e-10 * tip.median);
  EXPECT_NEAR(cell.points[0].reflected_mass_kg.max, tip.max, 1e-10 * tip.max);
  EXPECT_NEAR(cell.points[1].reflected_mass_kg.min, poi.min, 1e-10 * poi.min);
  EXPECT_NEAR(cell.points[1].omega_free_mps.median, free.median, 1e-12);
  ASSERT_EQ(cell.points[1].regions.size(), 2u);
  EXPECT_EQ(cell.points[1].regions[0].region, "chest");
  EXPECT_GE(cell.points[1].regions[0].fraction_faster, 0.0);
  EXPECT_LE(cell.points[1].regions[0].fraction_faster, 1.0);
  EXPECT_LE(cell.points[1].regions[0].allowed_velocity_mps.max,
            cell.points[1].omega_free_mps.max + 1e-15);
}

// Chosen cuboids (out of order, one repeated) and directions give, bit for bit, the whole-map
// update's cells: samples are evaluated once each in storage order (paired differently than in
// the whole map) and summarised per chosen cuboid.
TEST(PayloadMap, CuboidSelectionsEqualTheWholeMap) {
  MapParams params;
  params.samples = 1500;
  const SafetyMap map = build_map(puma(), params);
  ASSERT_GT(map.cuboids.size(), 4u);
  PayloadMapOptions all;
  all.velocities = true;
  const PayloadMapResult whole = apply_payload(puma(), map, paper_payload(), all);
  PayloadMapOptions some = all;
  some.cuboids = {3, 1, 3};
  some.directions = {4, 0};
  const PayloadMapResult part = apply_payload(puma(), map, paper_payload(), some);
  ASSERT_EQ(part.cells.size(), 6u);
  auto same = [](const Stats& a, const Stats& b) {
    EXPECT_EQ(a.min, b.min);
    EXPECT_EQ(a.p05, b.p05);
    EXPECT_EQ(a.median, b.median);
    EXPECT_EQ(a.p95, b.p95);
    EXPECT_EQ(a.max, b.max);
  };
  for (const PayloadCell& cell : part.cells) {
    SCOPED_TRACE(::testing::Message()
                 << "cuboid " << cell.cuboid << " direction " << cell.direction);
    const PayloadCell& reference =
        whole.cells[static_cast<std::size_t>(cell.cuboid * 6 + cell.direction)];
    ASSERT_EQ(reference.cuboid, cell.cuboid);
    ASSERT_EQ(reference.direction, cell.direction);
    EXPECT_EQ(cell.count, reference.count);
    ASSERT_EQ(cell.points.size(), reference.points.size());
    for (std::size_t p = 0; p < cell.points.size(); ++p) {
      same(cell.points[p].reflected_mass_kg, reference.points[p].reflected_mass_kg);
      same(cell.points[p].omega_free_mps, reference.points[p].omega_free_mps);
      same(cell.points[p].lever_arm_mps, reference.points[p].lever_arm_mps);
    }
  }
}

// Opposite directions share their velocity LPs (the LPs are symmetric under qd -> -qd): -x
// chosen together with +x gives what -x alone gives, to LP round-off (1e-12 m/s), and the same
// masses bit for bit. Also with a reference point away from the tip (tip LPs recomputed).
TEST(PayloadMap, OppositeDirectionsShareTheirLinearPrograms) {
  for (const Vec3& p_ER : {Vec3(Vec3::Zero()), Vec3(0.0, 0.0, 0.2)}) {
    MapParams params;
    params.samples = 400;
    params.p_ER = p_ER;
    const SafetyMap map = build_map(puma(), params);
    PayloadMapOptions both, alone;
    both.velocities = alone.velocities = true;
    both.directions = {0, 1};  // +x, -x
    alone.directions = {1};
    const PayloadMapResult a = apply_payload(puma(), map, paper_payload(), both);
    const PayloadMapResult b = apply_payload(puma(), map, paper_payload(), alone);
    ASSERT_EQ(a.cells.size(), 2 * b.cells.size());
    // Per sample and solved direction: omega_free at the tip (for the lever arm) and at the
    // tool tip, and omega_zero at the tip when the map's stored figures are not the tip's. -x
    // mirrors +x, so both directions cost what -x alone does.
    const std::uint64_t per_direction = p_ER.isZero() ? 2 : 3;
    const std::uint64_t solved = static_cast<std::uint64_t>(map.size()) * per_direction;
    EXPECT_EQ(a.velocity_linear_programs, solved);
    EXPECT_EQ(b.velocity_linear_programs, solved);
    for (std::size_t c = 0; c < b.cells.size(); ++c) {
      const PayloadCell& mirrored = a.cells[2 * c + 1];
      const PayloadCell& direct = b.cells[c];
      ASSERT_EQ(mirrored.direction, 1);
      for (std::size_t p = 0; p < direct.points.size(); ++p) {
        SCOPED_TRACE(::testing::Message() << "cell " << c << " point " << p);
        const PointSummary& m = mirrored.points[p];
        const PointSummary& d = direct.points[p];
        EXPECT_EQ(m.reflected_mass_kg.median, d.reflected_mass_kg.median);
        EXPECT_NEAR(m.omega_zero_mps.median, d.omega_zero_mps.median, 1e-12);
        EXPECT_NEAR(m.omega_free_mps.min, d.omega_free_mps.min, 1e-12);
        EXPECT_NEAR(m.omega_free_mps.max, d.omega_free_mps.max, 1e-12);
        EXPECT_NEAR(m.lever_arm_mps.median, d.lever_arm_mps.median, 1e-12);
        EXPECT_NEAR(m.lever_arm_mps.min, d.lever_arm_mps.min, 1e-12);
      }
    }
  }
}

TEST(PayloadMap, ReferencePointAwayFromTheTipRecomputesTipVelocities) {
  MapParams params;
  params.samples = 300;
  params.p_ER = Vec3(0, 0, 0.2);
  const SafetyMap map = build_map(puma(), params);
  PayloadMapOptions options;
  options.velocities = true;
  options.keep_samples = true;
  options.cuboids = {0};
  options.directions = {1};
  const PayloadMapResult result = apply_payload(puma(), map, paper_payload(), options);
  ASSERT_EQ(result.cells.size(), 1u);
  Workspace ws(puma());
  VelocitySolver solver;
  std::vector<double> tip_free;
  const Vec3 u = map.params.directions[1];
  for (std::int32_t k : map.cuboids[0].samples) {
    forward_kinematics(puma(), ws, map.configuration(k));
    tip_jacobian(puma(), ws);
    tip_free.push_back(solver.omega_free(ws.J_WE, puma().velocity_limits(), u).velocity_mps);
  }
  EXPECT_EQ(result.cells[0].points[0].sample_velocity_mps, tip_free);
  EXPECT_EQ(result.cells[0].points[0].sample_mass_kg.size(), tip_free.size());
}

TEST(PayloadMap, IsoSummaryAgainstDirectEvaluation) {
  const std::vector<double> mass{2.0, 5.0, 20.0};
  const std::vector<double> velocity{0.1, 0.5, 2.0};
  IsoOptions iso;
  iso.regions = {"chest"};
  iso.contact = ContactType::kQuasiStatic;
  const RegionSummary r = iso_summaries(mass, velocity, iso)[0];
  int faster = 0;
  for (int k = 0; k < 3; ++k) {
    faster +=
        velocity[k] > safe_velocity(mass[k], "chest", ContactType::kQuasiStatic).v_max_m_per_s;
  }
  EXPECT_DOUBLE_EQ(r.fraction_faster, faster / 3.0);
  // Heavier robots have lower safe speeds: the max safe speed belongs to the 2 kg sample.
  EXPECT_DOUBLE_EQ(r.safe_velocity_mps.max,
                   safe_velocity(2.0, "chest", ContactType::kQuasiStatic).v_max_m_per_s);
}

// A box payload's leading point, per sample and direction, against recomputation from scratch:
// the model with the payload attached, CRBA and K_pseudo again at every sample, the leading
// point from that sample's tip orientation, its Jacobian and linear programs again.
TEST(PayloadMap, BoxLeadingPointMatchesRecomputationPerSample) {
  MapParams params;
  params.samples = 800;
  const SafetyMap map = build_map(puma(), params);
  Payload payload = paper_payload();
  payload.shape = PayloadShape{BoxShape{Vec3(0.02, 0.0, 0.08), Vec3(0.04, 0.03, 0.06),
                                        rotation_from_rpy(Vec3(0.1, -0.2, 0.3))}};
  payload.leading_contact = PressureContact{"sternum", 0.5};  // 60 N < F = 140 N: pressure binds
  PayloadMapOptions options;
  options.velocities = true;
  options.iso.regions = {"chest"};
  options.iso.contact = ContactType::kQuasiStatic;
  const PayloadMapResult result = apply_payload(puma(), map, payload, options);
  EXPECT_EQ(result.mass_matrix_evaluations, 0u);

  const Model loaded = attach_payload(puma(), payload);
  Workspace ws(loaded), ws_free(puma());
  VelocitySolver solver;
  Mat6X J_WP(6, 6);
  const VecX qd_max = puma().velocity_limits();
  int cells_checked = 0;
  for (const PayloadCell& cell : result.cells) {
    if (cell.count < 8) continue;
    ASSERT_EQ(cell.points.size(), 3u);
    const PointSummary& leading = cell.points[2];
    EXPECT_EQ(leading.name, "leading");
    const Vec3 u = map.params.directions[static_cast<std::size_t>(cell.direction)];
    std::vector<double> mass, free, zero, lever, safe;
    std::vector<Vec3> corners;
    int faster = 0;
    for (std::int32_t k : map.cuboids[static_cast<std::size_t>(cell.cuboid)].samples) {
      compute_dynamics(loaded, ws, map.configuration(k));
      const Vec3 p_EP = leading_point(*payload.shape, ws.X_WE.R, u);
      if (std::find(corners.begin(), corners.end(), p_EP) == corners.end()) corners.push_back(p_EP);
      mass.push_back(
          reflected_mass(shift_pseudo_kinetic_energy(ws.K_pseudo, ws.X_WE.R * p_EP), u).mass_kg);
      compute_dynamics(puma(), ws_free, map.configuration(k));
      point_jacobian(ws_free, p_EP, J_WP);
      free.push_back(solver.omega_free(J_WP, qd_max, u).velocity_mps);
      zero.push_back(solver.omega_zero(J_WP, qd_max, u).velocity_mps);
      lever.push_back(lever_arm(J_WP, solver.omega_free(ws_free.J_WE, qd_max, u), u).velocity_mps);
      const SafeVelocity s =
          safe_velocity(mass.back(), "chest", ContactType::kQuasiStatic, payload.leading_contact);
      EXPECT_EQ(s.binding, BindingLimit::kPressure);
      safe.push_back(s.v_max_m_per_s);
      faster += free.back() > s.v_max_m_per_s;
    }
    // The leading corner changes within a cell as the flange turns.
    EXPECT_GT(corners.size(), 1u) << "cuboid " << cell.cuboid << " direction " << cell.direction;
    const Stats m = summarize(mass), f = summarize(free), z = summarize(zero), l = summarize(lever),
                v = summarize(safe);
    // Tolerances: masses relative 1e-10 (a different algorithm: the exact update against CRBA
    // from scratch), LP optima 1e-12 m/s absolute.
    EXPECT_NEAR(leading.reflected_mass_kg.min, m.min, 1e-10 * m.min);
    EXPECT_NEAR(leading.reflected_mass_kg.median, m.median, 1e-10 * m.median);
    EXPECT_NEAR(leading.reflected_mass_kg.max, m.max, 1e-10 * m.max);
    EXPECT_NEAR(leading.omega_free_mps.median, f.median, 1e-12);
    EXPECT_NEAR(leading.omega_free_mps.max, f.max, 1e-12);
    EXPECT_NEAR(leading.omega_zero_mps.min, z.min, 1e-12);
    EXPECT_NEAR(leading.lever_arm_mps.median, l.median, 1e-12);
    ASSERT_EQ(leading.regions.size(), 1u);
    const RegionSummary& chest = leading.regions[0];
    EXPECT_EQ(chest.binding, BindingLimit::kPressure);
    EXPECT_DOUBLE_EQ(chest.limit_force_n, 60.0);  // 120 N/cm^2 x 0.5 cm^2
    EXPECT_NEAR(chest.safe_velocity_mps.median, v.median, 1e-10 * v.median);
    EXPECT_NEAR(chest.fraction_faster, faster / static_cast<double>(cell.count), 1e-12);
    // The tip and the tool point keep the force limit: the contact is the leading point's.
    EXPECT_EQ(cell.points[0].regions[0].binding, BindingLimit::kForce);
    EXPECT_DOUBLE_EQ(cell.points[0].regions[0].limit_force_n, 140.0);
    ++cells_checked;
  }
  EXPECT_GT(cells_checked, 10);
}

// A point's contact adds its region and applies its pressure there only; the other requested
// regions keep the force limit, with a note that says so.
TEST(PayloadMap, PointContactAppliesToItsOwnRegion) {
  MapParams params;
  params.samples = 300;
  const SafetyMap map = build_map(puma(), params);
  Payload payload = paper_payload();
  payload.points[0].contact = PressureContact{"palm_dominant", 0.25};  // 2 x 65 N < 2 x 140 N
  PayloadMapOptions options;
  options.iso.regions = {"chest"};
  options.cuboids = {0};
  const PayloadMapResult result = apply_payload(puma(), map, payload, options);
  const PointSummary& tool = result.cells[0].points[1];
  ASSERT_EQ(tool.regions.size(), 2u);
  EXPECT_EQ(tool.regions[0].region, "chest");
  EXPECT_EQ(tool.regions[0].binding, BindingLimit::kForce);
  EXPECT_EQ(tool.regions[0].note,
            "force limit only: the point's contact is at 'palm_dominant' (region 'hand_fingers')");
  EXPECT_EQ(tool.regions[1].region, "hand_fingers");
  EXPECT_EQ(tool.regions[1].binding, BindingLimit::kPressure);
  EXPECT_DOUBLE_EQ(tool.regions[1].limit_force_n, 2 * 260.0 * 0.25);  // transient: doubled
  EXPECT_DOUBLE_EQ(*tool.regions[1].pressure_force_n, 130.0);
  ASSERT_EQ(result.cells[0].points[0].regions.size(), 1u);  // the tip: chest only
}

TEST(PayloadMap, ShapeAndContactErrorsNameTheField) {
  MapParams params;
  params.samples = 50;
  const SafetyMap map = build_map(puma(), params);
  Payload payload = paper_payload();
  payload.leading_contact = PressureContact{"sternum", 1.0};
  EXPECT_THAT([&] { apply_payload(puma(), map, payload, {}); },
              ::testing::ThrowsMessage<InvalidInput>(
                  HasSubstr("payload.leading_contact is given without payload.shape")));
  payload.shape = PayloadShape{SphereShape{Vec3::Zero(), 0.05}};
  payload.points[0].name = "leading";
  EXPECT_THAT([&] { apply_payload(puma(), map, payload, {}); },
              ::testing::ThrowsMessage<InvalidInput>(HasSubstr(
                  "payload.points[0].name = 'leading' is the name of the shape's leading point")));
  payload.points[0].name = "tool";
  payload.points[0].contact = PressureContact{"elbow", 1.0};
  EXPECT_THAT([&] { apply_payload(puma(), map, payload, {}); },
              ::testing::ThrowsMessage<InvalidInput>(
                  HasSubstr("payload.points[0].contact.location = 'elbow' is not a body location "
                            "of ISO/TS 15066 Table A.2; valid locations: 'forehead'")));
  payload.points[0].contact = PressureContact{"sternum", -2.0};
  EXPECT_THAT([&] { apply_payload(puma(), map, payload, {}); },
              ::testing::ThrowsMessage<InvalidInput>(HasSubstr(
                  "payload.points[0].contact.area_cm2 = -2 must be positive, finite and at most "
                  "1e+04")));
}

TEST(PayloadMap, BadSelectionsAreRejected) {
  MapParams params;
  params.samples = 100;
  const SafetyMap map = build_map(puma(), params);
  PayloadMapOptions options;
  options.cuboids = {100000};
  EXPECT_THAT([&] { apply_payload(puma(), map, paper_payload(), options); },
              ::testing::ThrowsMessage<InvalidInput>(HasSubstr("cuboid 100000 does not exist")));
  options.cuboids.clear();
  options.directions = {6};
  EXPECT_THAT([&] { apply_payload(puma(), map, paper_payload(), options); },
              ::testing::ThrowsMessage<InvalidInput>(
                  HasSubstr("direction 6 does not exist; the map has 6 directions")));
  options.directions.clear();
  options.iso.regions = {"elbowz"};
  EXPECT_THROW(apply_payload(puma(), map, paper_payload(), options), InvalidInput);
}

}  // namespace
}  // namespace safetymap
