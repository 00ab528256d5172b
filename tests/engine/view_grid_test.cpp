// engine/map_view.hpp on hand-made maps: the grid of each axis, the extreme over layers and
// directions with its ties and NaN cells, an empty map, and the refusal of a grid too large.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>

#include "core/common/error.hpp"
#include "core/model/urdf_loader.hpp"
#include "core/safety_map/codec.hpp"
#include "engine/map_view.hpp"

namespace safetymap::engine {
namespace {

using ::testing::HasSubstr;

Stats all(double v) {
  return {v, v, v, v, v};
}

// Three cuboids of 0.5 m: (0,0,0), (0,0,2) and (1,-1,0); two directions; reflected mass median
// per cuboid and direction as given, omega_free NaN in (0,0,2).
SafetyMap hand_made_map() {
  SafetyMap map;
  map.params.cuboid_side_m = 0.5;
  map.params.directions = {Vec3::UnitX(), Vec3::UnitY()};
  for (const Eigen::Vector3i& index :
       {Eigen::Vector3i(0, 0, 0), Eigen::Vector3i(0, 0, 2), Eigen::Vector3i(1, -1, 0)}) {
    Cuboid c;
    c.index = index;
    c.bounds = Eigen::AlignedBox3d(0.5 * index.cast<double>(),
                                   0.5 * (index.array() + 1).cast<double>().matrix());
    map.cuboids.push_back(c);
  }
  const double mass[3][2] = {
      {2.0, 5.0}, {3.0, 5.0}, {std::numeric_limits<double>::infinity(), 1.0}};
  for (int c = 0; c < 3; ++c) {
    for (int d = 0; d < 2; ++d) {
      DirectionSummary s;
      s.count = 1;
      s.reflected_mass_kg = all(mass[c][d]);
      s.omega_free_mps = all(c == 1 ? std::nan("") : 0.5 + c);
      map.summaries.push_back(s);
    }
  }
  return map;
}

TEST(MapView, GridsOfEachAxisSpanTheMapsIndices) {
  const SafetyMap map = hand_made_map();
  const ViewGrid z = view_grid(map, 2);
  EXPECT_EQ(z.column_axis, 0);
  EXPECT_EQ(z.row_axis, 1);
  EXPECT_EQ(z.first_column, 0);
  EXPECT_EQ(z.columns, 2);
  EXPECT_EQ(z.first_row, -1);
  EXPECT_EQ(z.rows, 2);
  EXPECT_EQ(z.first_layer, 0);
  EXPECT_EQ(z.layers, 3);
  const ViewGrid x = view_grid(map, 0);
  EXPECT_EQ(x.column_axis, 1);
  EXPECT_EQ(x.row_axis, 2);
  EXPECT_EQ(x.cells(), 6u);  // y -1..0 by z 0..2
  const ViewGrid y = view_grid(map, 1);
  EXPECT_EQ(y.column_axis, 0);
  EXPECT_EQ(y.row_axis, 2);
  EXPECT_THROW(view_grid(map, 3), InvalidInput);
}

TEST(MapView, TheExtremeOverLayersAndDirectionsSkipsNanAndKeepsTheFirstOnATie) {
  const SafetyMap map = hand_made_map();
  MapViewRequest request;  // reflected mass median, worst case (largest), every direction
  MapView v = map_view(map, nullptr, request);
  // Row y = -1: (1,-1) holds +inf (direction 0), the largest. Row y = 0: (0,0) 5 in both
  // cuboids' direction 1: the first cuboid keeps it.
  ASSERT_EQ(v.values.size(), 4u);
  EXPECT_TRUE(std::isnan(v.values[0]));  // (0,-1): no cuboid
  EXPECT_EQ(v.cuboid_ids[0], -1);
  EXPECT_EQ(v.directions[0], -1);
  EXPECT_EQ(v.values[1], std::numeric_limits<double>::infinity());
  EXPECT_EQ(v.cuboid_ids[1], 2);
  EXPECT_EQ(v.directions[1], 0);
  EXPECT_EQ(v.values[2], 5.0);
  EXPECT_EQ(v.cuboid_ids[2], 0);
  EXPECT_EQ(v.directions[2], 1);
  request.extreme = ViewExtreme::kMin;
  request.directions = {1, 0};
  v = map_view(map, nullptr, request);
  EXPECT_EQ(v.values[1], 1.0);
  EXPECT_EQ(v.directions[1], 1);
  EXPECT_EQ(v.values[2], 2.0);
  EXPECT_EQ(v.cuboid_ids[2], 0);
  // One direction: no direction column. NaN figures are skipped.
  request.figure = ViewFigure::kOmegaFree;
  request.extreme = ViewExtreme::kMax;
  request.directions = {0};
  v = map_view(map, nullptr, request);
  EXPECT_TRUE(v.directions.empty());
  EXPECT_EQ(v.values[2], 0.5);
  EXPECT_EQ(v.cuboid_ids[2], 0);
  request.layer = 2;  // only (0,0,2), whose omega_free is NaN
  v = map_view(map, nullptr, request);
  EXPECT_TRUE(std::isnan(v.values[2]));
  EXPECT_EQ(v.cuboid_ids[2], -1);
}

TEST(MapView, AnEmptyMapHasAnEmptyGridAndNoLayer) {
  SafetyMap map;
  MapViewRequest request;
  const MapView v = map_view(map, nullptr, request);
  EXPECT_EQ(v.grid.cells(), 0u);
  EXPECT_TRUE(v.values.empty());
  request.layer = 0;
  try {
    map_view(map, nullptr, request);
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("view.layer = 0 holds no cuboid; the map has none"));
  }
}

TEST(MapView, AGridTooLargeIsRefusedBeforeItIsAllocated) {
  SafetyMap map = hand_made_map();
  map.cuboids[2].index = Eigen::Vector3i(1 << 20, -(1 << 20), 0);
  ViewGrid huge;
  huge.columns = std::int64_t{1} << 40;
  huge.rows = std::int64_t{1} << 40;
  EXPECT_EQ(huge.cells(), std::numeric_limits<std::size_t>::max());
  try {
    map_view(map, nullptr, MapViewRequest{});
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_THAT(e.what(), HasSubstr("view: the map's cuboids span 1048577 x 1048577 cells across "
                                    "z, more than 16777216; view along another axis"));
  }
}

// Which views read samples: the share faster and the safe velocity's percentiles.
TEST(MapView, OnlyTheShareFasterAndTheSafeVelocitysPercentilesReadSamples) {
  MapViewRequest request;
  for (const ViewFigure figure :
       {ViewFigure::kReflectedMass, ViewFigure::kOmegaZero, ViewFigure::kOmegaFree}) {
    request.figure = figure;
    EXPECT_FALSE(view_reads_samples(request));
  }
  request.figure = ViewFigure::kSafeVelocity;
  request.iso.regions = {"hand_fingers"};
  for (const auto& [statistic, reads] :
       {std::pair{ViewStatistic::kMin, false}, std::pair{ViewStatistic::kMax, false},
        std::pair{ViewStatistic::kP05, true}, std::pair{ViewStatistic::kMedian, true},
        std::pair{ViewStatistic::kP95, true}}) {
    request.statistic = statistic;
    EXPECT_EQ(view_reads_samples(request), reads);
  }
  request.statistic.reset();
  EXPECT_TRUE(view_reads_samples(request));  // the median
  request.figure = ViewFigure::kFractionFaster;
  EXPECT_TRUE(view_reads_samples(request));
}

bool same_bits(double a, double b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}

// A map of figures alone (encode_figures, decode_figures) gives the views that read no samples:
// every cell of the safe velocity's min and max, of every body region and contact type, equals
// map_iso_summaries over the cuboid's samples bit for bit; the mass views equal the whole map's.
// A view that reads samples is refused on it.
TEST(MapView, AMapOfFiguresAloneGivesTheSafeVelocitysExtremesBitForBit) {
  const Model model = load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf");
  MapParams params;
  params.samples = 1200;
  params.cuboid_side_m = 0.2;
  const SafetyMap map = build_map(model, params);
  SafetyMap figures;
  figures.params = map.params;
  figures.dof = map.dof;
  decode_figures(encode_figures(map), figures);
  const ViewGrid grid = view_grid(figures, 2);
  int cells = 0;
  for (const BodyRegion& region : body_regions()) {
    for (const ContactType contact : {ContactType::kTransient, ContactType::kQuasiStatic}) {
      for (const ViewStatistic statistic : {ViewStatistic::kMin, ViewStatistic::kMax}) {
        MapViewRequest request;
        request.figure = ViewFigure::kSafeVelocity;
        request.statistic = statistic;
        request.iso.regions = {std::string(region.name)};
        request.iso.contact = contact;
        for (int d = 0; d < map.num_directions(); ++d) {
          request.directions = {d};
          // One layer and one direction: each cell shows one cuboid.
          for (int layer = grid.first_layer; layer < grid.first_layer + grid.layers; ++layer) {
            request.layer = layer;
            const MapView view = map_view(figures, nullptr, request);
            for (std::size_t i = 0; i < view.values.size(); ++i) {
              if (view.cuboid_ids[i] < 0) continue;
              const Stats expected = map_iso_summaries(map, view.cuboid_ids[i], d, request.iso)
                                         .front()
                                         .safe_velocity_mps;
              const double want = statistic == ViewStatistic::kMin ? expected.min : expected.max;
              ASSERT_TRUE(same_bits(view.values[i], want))
                  << region.name << ", cuboid " << view.cuboid_ids[i] << ", direction " << d << ": "
                  << view.values[i] << " != " << want;
              ++cells;
            }
          }
        }
      }
    }
  }
  EXPECT_EQ(cells, static_cast<int>(body_regions().size() * 2 * 2 * map.cuboids.size() *
                                    static_cast<std::size_t>(map.num_directions())));

  MapViewRequest mass;
  mass.statistic = ViewStatistic::kP95;
  const MapView from_figures = map_view(figures, nullptr, mass),
                whole = map_view(map, nullptr, mass);
  ASSERT_EQ(from_figures.values.size(), whole.values.size());
  for (std::size_t i = 0; i < whole.values.size(); ++i) {
    EXPECT_TRUE(same_bits(from_figures.values[i], whole.values[i])) << "cell " << i;
  }
  EXPECT_EQ(from_figures.cuboid_ids, whole.cuboid_ids);
  EXPECT_EQ(from_figures.directions, whole.directions);

  MapViewRequest median;
  median.figure = ViewFigure::kSafeVelocity;
  median.iso.regions = {"hand_fingers"};
  EXPECT_THROW(map_view(figures, nullptr, median), std::logic_error);
}

}  // namespace
}  // namespace safetymap::engine
