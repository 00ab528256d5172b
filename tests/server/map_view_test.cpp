// GetMap with a view (docs/api.md, "Views of a map") against the real safetymapd: every cell
// of several views equals the same reduction of GetMap's full reply, computed here, bit for bit;
// the JSON API answers as gRPC does; `safetymap map --view` prints the same CSV from the server
// as `safetymap local map --view` from the database; bad options are named with their value.
#include <cmath>
#include <cstring>
#include <map>
#include <sstream>

#include <gmock/gmock.h>
#include <google/protobuf/util/json_util.h>

#include "../support/cli_run.hpp"
#include "core/safety_map/codec.hpp"
#include "engine/service.hpp"
#include "metrics_scrape.hpp"
#include "server_harness.hpp"
#include "storage/sqlite/database.hpp"
#include "storage/store_url.hpp"
#include "tests/support/postgres_server.hpp"
#include "util/sha256.hpp"

// Last: it includes <resolv.h>, whose _res macro is a parameter name in Eigen's headers.
#include <httplib.h>

namespace safetymap::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

class MapView : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new TempDir();
    server_ = new ServerProcess(*dir_, dir_->file("view.db"), {"--http-listen", "127.0.0.1:0"});
    http_port_ = http_port(server_->log());
    auto stub = server_->stub();
    // 10 cm cuboids: many cuboids per column of layers, small enough to build in a second.
    pb::MapParameters fine = small_map(3000, 5);
    fine.set_cuboid_side_m(0.1);
    BuildRun run = build(*stub, "puma560", fine);
    ASSERT_TRUE(run.status.ok()) << run.status.error_message();
    fine_map_ = run.result.map().map_id();
    // Bounded: its grid's origin is the bounds' corner, not 0.
    pb::MapParameters bounded = small_map(2000, 6);
    bounded.set_cuboid_side_m(0.15);
    bounded.mutable_bounds_m()->mutable_min_m()->set_x(-0.33);
    bounded.mutable_bounds_m()->mutable_min_m()->set_y(-0.41);
    bounded.mutable_bounds_m()->mutable_min_m()->set_z(-0.27);
    bounded.mutable_bounds_m()->mutable_max_m()->set_x(0.6);
    bounded.mutable_bounds_m()->mutable_max_m()->set_y(0.6);
    bounded.mutable_bounds_m()->mutable_max_m()->set_z(0.9);
    run = build(*stub, "puma560", bounded);
    ASSERT_TRUE(run.status.ok()) << run.status.error_message();
    bounded_map_ = run.result.map().map_id();
    // Refined at three cuboids: their safe velocities' min and max are the refined masses'.
    pb::MapParameters refined = small_map(1500, 7);
    refined.mutable_refine()->set_enabled(true);
    for (int c : {0, 5, 9}) refined.mutable_refine()->add_cuboids(c);
    refined.mutable_refine()->set_starts(2);
    run = build(*stub, "puma560", refined);
    ASSERT_TRUE(run.status.ok()) << run.status.error_message();
    refined_map_ = run.result.map().map_id();
  }
  static void TearDownTestSuite() {
    delete server_;
    delete dir_;
  }
  std::unique_ptr<pb::SafetyMap::Stub> stub_ = server_->stub();
  static TempDir* dir_;
  static ServerProcess* server_;
  static int http_port_;
  static std::int64_t fine_map_, bounded_map_, refined_map_;
};
TempDir* MapView::dir_ = nullptr;
ServerProcess* MapView::server_ = nullptr;
int MapView::http_port_ = 0;
std::int64_t MapView::fine_map_ = 0;
std::int64_t MapView::bounded_map_ = 0;
std::int64_t MapView::refined_map_ = 0;

// One view as a test names it.
struct ViewCase {
  pb::ViewFigure figure;
  pb::ViewStatistic statistic;
  pb::MapAxis axis;
  std::optional<int> layer;
  pb::ViewExtreme extreme;
  std::vector<int> directions;
  std::string region;  // ISO figures
};

pb::GetMapRequest view_request(std::int64_t map_id, const ViewCase& v) {
  pb::GetMapRequest request;
  request.mutable_map()->set_map_id(map_id);
  pb::MapViewOptions* view = request.mutable_view();
  view->set_figure(v.figure);
  view->set_statistic(v.statistic);
  view->set_axis(v.axis);
  if (v.layer) view->set_layer(*v.layer);
  view->set_extreme(v.extreme);
  for (int d : v.directions) request.add_directions(d);
  if (!v.region.empty()) request.add_regions(v.region);
  return request;
}

double stat_of(const pb::Stats& s, pb::ViewStatistic statistic) {
  switch (statistic) {
    case pb::VIEW_STATISTIC_MIN:
      return s.min();
    case pb::VIEW_STATISTIC_P05:
      return s.p05();
    case pb::VIEW_STATISTIC_P95:
      return s.p95();
    case pb::VIEW_STATISTIC_MAX:
      return s.max();
    default:
      return s.median();
  }
}

// The figure of one cell of GetMap's full reply.
double figure_of(const pb::DirectionCell& cell, const ViewCase& v) {
  switch (v.figure) {
    case pb::VIEW_FIGURE_REFLECTED_MASS:
      return stat_of(cell.reflected_mass_kg(), v.statistic);
    case pb::VIEW_FIGURE_OMEGA_ZERO:
      return stat_of(cell.omega_zero_mps(), v.statistic);
    case pb::VIEW_FIGURE_OMEGA_FREE:
      return stat_of(cell.omega_free_mps(), v.statistic);
    case pb::VIEW_FIGURE_SAFE_VELOCITY:
      return stat_of(cell.regions(0).safe_velocity_mps(), v.statistic);
    default:
      return cell.regions(0).fraction_faster();
  }
}

int index_along(const pb::Cuboid& c, pb::MapAxis axis) {
  return axis == pb::MAP_AXIS_X ? c.index_x() : axis == pb::MAP_AXIS_Y ? c.index_y() : c.index_z();
}

bool same_bits(double a, double b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}

// The view computed here from GetMap's full reply (every cuboid, the case's directions and
// region): the plane's axes, the index ranges over every cuboid, and per cell the first cuboid
// (id order) and direction (request order) attaining the extreme.
struct Expected {
  pb::MapAxis column_axis, row_axis;
  int first_column = 0, first_row = 0, columns = 0, rows = 0, first_layer = 0, layers = 0;
  std::vector<double> values;
  std::vector<int> ids, directions;
};

Expected reduce(const pb::GetMapResponse& full, const ViewCase& v) {
  Expected e;
  const pb::MapAxis axis = v.axis == pb::MAP_AXIS_UNSPECIFIED ? pb::MAP_AXIS_Z : v.axis;
  e.column_axis = axis == pb::MAP_AXIS_X ? pb::MAP_AXIS_Y : pb::MAP_AXIS_X;
  e.row_axis = axis == pb::MAP_AXIS_Z ? pb::MAP_AXIS_Y : pb::MAP_AXIS_Z;
  int lo[3] = {INT32_MAX, INT32_MAX, INT32_MAX}, hi[3] = {INT32_MIN, INT32_MIN, INT32_MIN};
  const pb::MapAxis axes[3] = {e.column_axis, e.row_axis, axis};
  for (const pb::Cuboid& c : full.cuboids()) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::min(lo[a], index_along(c, axes[a]));
      hi[a] = std::max(hi[a], index_along(c, axes[a]));
    }
  }
  e.first_column = lo[0];
  e.first_row = lo[1];
  e.first_layer = lo[2];
  e.columns = hi[0] - lo[0] + 1;
  e.rows = hi[1] - lo[1] + 1;
  e.layers = hi[2] - lo[2] + 1;
  const auto cells = static_cast<std::size_t>(e.columns * e.rows);
  e.values.assign(cells, std::nan(""));
  e.ids.assign(cells, -1);
  e.directions.assign(cells, -1);
  bool largest = v.extreme == pb::VIEW_EXTREME_MAX;
  if (v.extreme == pb::VIEW_EXTREME_UNSPECIFIED)
    largest = v.figure != pb::VIEW_FIGURE_SAFE_VELOCITY;
  std::vector<int> directions = v.directions;
  if (directions.empty()) {
    for (int d = 0; d < full.map().params().directions_size(); ++d) directions.push_back(d);
  }
  for (const pb::Cuboid& c : full.cuboids()) {
    if (v.layer && index_along(c, axis) != *v.layer) continue;
    const auto at =
        static_cast<std::size_t>((index_along(c, e.row_axis) - e.first_row) * e.columns +
                                 index_along(c, e.column_axis) - e.first_column);
    for (int d : directions) {
      const pb::DirectionCell& cell = c.directions(d);
      EXPECT_EQ(cell.direction(), d);
      const double x = figure_of(cell, v);
      if (std::isnan(x)) continue;
      const double old = e.values[at];
      if (std::isnan(old) || (largest ? x > old : x < old)) {
        e.values[at] = x;
        e.ids[at] = c.cuboid_id();
        e.directions[at] = d;
      }
    }
  }
  return e;
}

pb::GetMapResponse full_reply(pb::SafetyMap::Stub& stub, std::int64_t map_id,
                              const std::string& region) {
  pb::GetMapRequest request;
  request.mutable_map()->set_map_id(map_id);
  if (!region.empty()) request.add_regions(region);
  pb::GetMapResponse full;
  const grpc::Status status = stub.GetMap(context().get(), request, &full);
  EXPECT_TRUE(status.ok()) << status.error_message();
  return full;
}

void expect_view(const pb::GetMapResponse& full, const pb::GetMapResponse& reply,
                 const ViewCase& v) {
  EXPECT_EQ(reply.cuboids_size(), 0);
  EXPECT_EQ(reply.map().map_id(), full.map().map_id());
  const pb::MapView& view = reply.view();
  const Expected e = reduce(full, v);
  EXPECT_EQ(view.column_axis(), e.column_axis);
  EXPECT_EQ(view.row_axis(), e.row_axis);
  EXPECT_EQ(view.first_column(), e.first_column);
  EXPECT_EQ(view.first_row(), e.first_row);
  EXPECT_EQ(view.columns(), e.columns);
  EXPECT_EQ(view.rows(), e.rows);
  EXPECT_EQ(view.first_layer(), e.first_layer);
  EXPECT_EQ(view.layers(), e.layers);
  EXPECT_EQ(view.cuboid_side_m(), full.map().params().cuboid_side_m());
  ASSERT_EQ(static_cast<std::size_t>(view.values_size()), e.values.size());
  ASSERT_EQ(static_cast<std::size_t>(view.cuboid_ids_size()), e.ids.size());
  const bool several = v.directions.size() != 1;
  ASSERT_EQ(static_cast<std::size_t>(view.directions_size()), several ? e.ids.size() : 0);
  int shown = 0;
  for (std::size_t i = 0; i < e.values.size(); ++i) {
    EXPECT_TRUE(same_bits(view.values(static_cast<int>(i)), e.values[i]))
        << "cell " << i << ": " << view.values(static_cast<int>(i)) << " != " << e.values[i];
    EXPECT_EQ(view.cuboid_ids(static_cast<int>(i)), e.ids[i]) << "cell " << i;
    if (several) {
      EXPECT_EQ(view.directions(static_cast<int>(i)), e.directions[i]) << "cell " << i;
    }
    shown += e.ids[i] >= 0;
  }
  EXPECT_GT(shown, 0);
  // The origin and edge place every cuboid where GetMap says it is.
  for (const pb::Cuboid& c : full.cuboids()) {
    const double side = view.cuboid_side_m();
    EXPECT_NEAR(view.origin_m().x() + side * c.index_x(), c.min_m().x(), 1e-12);
    EXPECT_NEAR(view.origin_m().y() + side * c.index_y(), c.min_m().y(), 1e-12);
    EXPECT_NEAR(view.origin_m().z() + side * c.index_z(), c.min_m().z(), 1e-12);
  }
}

// Views of every figure, statistic, axis and extreme: the first seven read the per-cuboid figures
// alone, the last two the samples (engine::view_reads_samples).
std::vector<ViewCase> base_cases() {
  return {
      {pb::VIEW_FIGURE_REFLECTED_MASS,
       pb::VIEW_STATISTIC_MEDIAN,
       pb::MAP_AXIS_UNSPECIFIED,
       std::nullopt,
       pb::VIEW_EXTREME_UNSPECIFIED,
       {0},
       ""},
      {pb::VIEW_FIGURE_REFLECTED_MASS,
       pb::VIEW_STATISTIC_MAX,
       pb::MAP_AXIS_Z,
       std::nullopt,
       pb::VIEW_EXTREME_MIN,
       {2},
       ""},
      {pb::VIEW_FIGURE_OMEGA_ZERO,
       pb::VIEW_STATISTIC_MIN,
       pb::MAP_AXIS_Z,
       std::nullopt,
       pb::VIEW_EXTREME_MIN,
       {1},
       ""},
      {pb::VIEW_FIGURE_OMEGA_FREE,
       pb::VIEW_STATISTIC_P95,
       pb::MAP_AXIS_X,
       std::nullopt,
       pb::VIEW_EXTREME_MAX,
       {4},
       ""},
      // The extreme over every direction, and over three of them in the request's order.
      {pb::VIEW_FIGURE_REFLECTED_MASS,
       pb::VIEW_STATISTIC_P05,
       pb::MAP_AXIS_Y,
       std::nullopt,
       pb::VIEW_EXTREME_UNSPECIFIED,
       {},
       ""},
      {pb::VIEW_FIGURE_OMEGA_FREE,
       pb::VIEW_STATISTIC_MEDIAN,
       pb::MAP_AXIS_Z,
       std::nullopt,
       pb::VIEW_EXTREME_MIN,
       {5, 1, 3},
       ""},
      {pb::VIEW_FIGURE_SAFE_VELOCITY,
       pb::VIEW_STATISTIC_MIN,
       pb::MAP_AXIS_Z,
       std::nullopt,
       pb::VIEW_EXTREME_UNSPECIFIED,
       {0},
       "hand_fingers"},
      {pb::VIEW_FIGURE_SAFE_VELOCITY,
       pb::VIEW_STATISTIC_MEDIAN,
       pb::MAP_AXIS_Z,
       std::nullopt,
       pb::VIEW_EXTREME_MAX,
       {},
       "hand_fingers"},
      {pb::VIEW_FIGURE_FRACTION_FASTER,
       pb::VIEW_STATISTIC_UNSPECIFIED,
       pb::MAP_AXIS_Z,
       std::nullopt,
       pb::VIEW_EXTREME_UNSPECIFIED,
       {3},
       "hand_fingers"},
  };
}

TEST_F(MapView, EveryCellEqualsTheReductionOfGetMapBitForBit) {
  const std::vector<ViewCase> cases = base_cases();
  for (const std::int64_t map_id : {fine_map_, bounded_map_, refined_map_}) {
    const pb::GetMapResponse plain = full_reply(*stub_, map_id, "");
    const pb::GetMapResponse iso = full_reply(*stub_, map_id, "hand_fingers");
    int refined_cells = 0;
    for (const pb::Cuboid& c : iso.cuboids()) {
      for (const pb::DirectionCell& d : c.directions()) refined_cells += d.regions(0).refined();
    }
    EXPECT_EQ(refined_cells, map_id == refined_map_ ? 3 * 6 : 0);
    std::vector<ViewCase> all = cases;
    // One layer of each axis: the middle one of the map's range.
    for (const pb::MapAxis axis : {pb::MAP_AXIS_X, pb::MAP_AXIS_Y, pb::MAP_AXIS_Z}) {
      int lo = INT32_MAX, hi = INT32_MIN;
      for (const pb::Cuboid& c : plain.cuboids()) {
        lo = std::min(lo, index_along(c, axis));
        hi = std::max(hi, index_along(c, axis));
      }
      all.push_back({pb::VIEW_FIGURE_REFLECTED_MASS,
                     pb::VIEW_STATISTIC_MEDIAN,
                     axis,
                     (lo + hi) / 2,
                     pb::VIEW_EXTREME_UNSPECIFIED,
                     {0},
                     ""});
      all.push_back({pb::VIEW_FIGURE_SAFE_VELOCITY,
                     pb::VIEW_STATISTIC_MAX,
                     axis,
                     hi,
                     pb::VIEW_EXTREME_MIN,
                     {},
                     "hand_fingers"});
    }
    for (std::size_t i = 0; i < all.size(); ++i) {
      SCOPED_TRACE("map " + std::to_string(map_id) + ", case " + std::to_string(i));
      pb::GetMapResponse reply;
      const grpc::Status status =
          stub_->GetMap(context().get(), view_request(map_id, all[i]), &reply);
      ASSERT_TRUE(status.ok()) << status.error_message();
      expect_view(all[i].region.empty() ? plain : iso, reply, all[i]);
    }
  }
}

// The database of a MapViewFromTheStore test as the daemon (--db) and raw SQL reach it.
class ViewDatabase {
 public:
  virtual ~ViewDatabase() = default;
  virtual std::string spec() const = 0;
  virtual void execute(const std::string& sql) const = 0;
  virtual std::int64_t query_int(const std::string& sql) const = 0;
  virtual std::string blob_literal(const std::string& bytes) const = 0;
};

std::string hex_of(const std::string& bytes) {
  static constexpr char kDigits[] = "0123456789abcdef";
  std::string hex;
  for (const char c : bytes) {
    hex.push_back(kDigits[static_cast<unsigned char>(c) >> 4]);
    hex.push_back(kDigits[static_cast<unsigned char>(c) & 15]);
  }
  return hex;
}

class SqliteViewDatabase final : public ViewDatabase {
 public:
  explicit SqliteViewDatabase(std::string path) : path_(std::move(path)) {}
  std::string spec() const override { return path_; }
  void execute(const std::string& sql) const override {
    storage::Database raw(path_, SQLITE_OPEN_READWRITE);
    raw.execute(sql, "test SQL");
  }
  std::int64_t query_int(const std::string& sql) const override {
    storage::Database raw(path_, SQLITE_OPEN_READONLY);
    return std::stoll(raw.query_text(sql, "test SQL"));
  }
  std::string blob_literal(const std::string& bytes) const override {
    return "X'" + hex_of(bytes) + "'";
  }

 private:
  std::string path_;
};

class PostgresViewDatabase final : public ViewDatabase {
 public:
  std::string spec() const override { return server_.uri(name_); }
  void execute(const std::string& sql) const override { server_.execute(name_, sql); }
  std::int64_t query_int(const std::string& sql) const override {
    return server_.query_int(name_, sql);
  }
  std::string blob_literal(const std::string& bytes) const override {
    return "'\\x" + hex_of(bytes) + "'::bytea";
  }

 private:
  test::PostgresServer& server_ = test::shared_postgres();
  std::string name_ = server_.create_database();
};

// A fresh daemon answers views from the figure columns stored with each map, without decoding a
// sample (safetymap_map_samples_decoded_total stays 0), a map stored by version-5 code from its
// one row of figures, read whole, and a map stored before version 5 (here: the rows and blobs the
// daemon writes, which older code writes too, without figures) from its samples, decoded once;
// both then gain their columns, which the next fresh daemon reads. Every cell equals GetMap's
// reduction bit for bit.
void views_from_the_store(const TempDir& dir, const ViewDatabase& db) {
  std::int64_t old_map = 0, version5_map = 0, fine_map = 0, refined_map = 0;
  pb::MapParameters fine = small_map(3000, 5);
  fine.set_cuboid_side_m(0.1);
  {
    ServerProcess server(dir, db.spec());
    pb::MapParameters params = small_map(2000, 8);
    params.set_cuboid_side_m(0.15);
    BuildRun run = build(*server.stub(), "puma560", params);
    ASSERT_TRUE(run.status.ok()) << run.status.error_message();
    old_map = run.result.map().map_id();
    params.set_seed(9);
    run = build(*server.stub(), "puma560", params);
    ASSERT_TRUE(run.status.ok()) << run.status.error_message();
    version5_map = run.result.map().map_id();
  }
  {
    // A version-5 database: the one row of figures version-5 code writes, from the whole map.
    std::string figures;
    {
      const std::unique_ptr<storage::Store> store = storage::open_store(db.spec(), {}).store;
      engine::Service service(*store);
      figures = encode_figures(*service.get_map(version5_map).map);
    }
    db.execute("DROP TABLE map_figure_columns");
    db.execute("INSERT INTO map_figures(map_id, sha256, data) VALUES(" +
               std::to_string(version5_map) + ", '" + sha256_hex(figures) + "', " +
               db.blob_literal(figures) + ")");
    db.execute("UPDATE schema_meta SET value = 5 WHERE key = 'schema_version'");
  }
  {
    ServerProcess server(dir, db.spec());  // migrates to version 6; the old maps have no columns
    auto stub = server.stub();
    BuildRun run = build(*stub, "puma560", fine);
    ASSERT_TRUE(run.status.ok()) << run.status.error_message();
    fine_map = run.result.map().map_id();
    pb::MapParameters refined = small_map(1500, 7);
    refined.mutable_refine()->set_enabled(true);
    for (int c : {0, 5, 9}) refined.mutable_refine()->add_cuboids(c);
    refined.mutable_refine()->set_starts(2);
    run = build(*stub, "puma560", refined);
    ASSERT_TRUE(run.status.ok()) << run.status.error_message();
    refined_map = run.result.map().map_id();
  }
  const auto columns_of = [&](std::int64_t map_id) {
    return db.query_int("SELECT count(*) FROM map_figure_columns WHERE map_id = " +
                        std::to_string(map_id));
  };
  constexpr std::int64_t kColumns = 1 + 3 * 5 * 6;  // the cuboids, per figure, statistic, direction
  EXPECT_EQ(columns_of(fine_map), kColumns);
  EXPECT_EQ(columns_of(refined_map), kColumns);
  EXPECT_EQ(columns_of(old_map) + columns_of(version5_map), 0);
  EXPECT_EQ(db.query_int("SELECT count(*) FROM map_figures"), 1);

  const std::vector<ViewCase> cases = base_cases();
  constexpr std::size_t kFromFigures = 7;  // base_cases(): the first seven read figures alone
  std::map<std::int64_t, std::vector<std::pair<ViewCase, pb::GetMapResponse>>> replies;
  for (int daemon = 0; daemon < 2; ++daemon) {
    SCOPED_TRACE("daemon " + std::to_string(daemon));
    ServerProcess server(dir, db.spec(), {"--metrics-listen", "127.0.0.1:0"});
    const int metrics = metrics_port(server.log());
    auto stub = server.stub();
    const auto view = [&](std::int64_t map_id, const ViewCase& v) {
      pb::GetMapResponse reply;
      const grpc::Status status = stub->GetMap(context().get(), view_request(map_id, v), &reply);
      EXPECT_TRUE(status.ok()) << status.error_message();
      replies[map_id].push_back({v, reply});
      return reply;
    };
    const auto counters = [&] {
      const auto s = scrape(metrics);
      return std::pair{value(s, "safetymap_map_samples_decoded_total"),
                       value(s, "safetymap_map_figures_reads_total")};
    };
    if (daemon == 0) {
      // The first view of the fine map selects it by robot and parameters.
      pb::GetMapRequest lookup = view_request(fine_map, cases[0]);
      lookup.mutable_map()->mutable_lookup()->set_robot("puma560");
      *lookup.mutable_map()->mutable_lookup()->mutable_params() = fine;
      pb::GetMapResponse looked_up;
      const grpc::Status status = stub->GetMap(context().get(), lookup, &looked_up);
      ASSERT_TRUE(status.ok()) << status.error_message();
      EXPECT_EQ(looked_up.map().map_id(), fine_map);
      replies[fine_map].push_back({cases[0], looked_up});
    }
    const std::vector<std::int64_t> with_columns =
        daemon == 0 ? std::vector{fine_map, refined_map}
                    : std::vector{fine_map, refined_map, old_map, version5_map};
    for (const std::int64_t map_id : with_columns) {
      for (std::size_t i = 0; i < kFromFigures; ++i) view(map_id, cases[i]);
      // One layer per axis, the middle of the range the view's grid reports.
      for (const pb::MapAxis axis : {pb::MAP_AXIS_X, pb::MAP_AXIS_Y, pb::MAP_AXIS_Z}) {
        ViewCase v{pb::VIEW_FIGURE_SAFE_VELOCITY,
                   pb::VIEW_STATISTIC_MAX,
                   axis,
                   std::nullopt,
                   pb::VIEW_EXTREME_MIN,
                   {},
                   "hand_fingers"};
        const pb::MapView grid = view(map_id, v).view();
        v.layer = grid.first_layer() + grid.layers() / 2;
        view(map_id, v);
      }
    }
    const double reads = static_cast<double>(with_columns.size());
    EXPECT_EQ(counters(), (std::pair{0.0, reads})) << "views of stored figures decoded samples";
    if (daemon == 1) break;
    for (std::size_t i = 0; i < kFromFigures; ++i) view(old_map, cases[i]);
    EXPECT_EQ(counters(), (std::pair{1.0, 2.0})) << "the map without figures is decoded once";
    for (std::size_t i = 0; i < kFromFigures; ++i) view(version5_map, cases[i]);
    EXPECT_EQ(counters(), (std::pair{1.0, 3.0})) << "the version-5 map is read from its figures";
    for (std::size_t i = kFromFigures; i < cases.size(); ++i) {
      for (const std::int64_t map_id : {fine_map, refined_map, old_map, version5_map})
        view(map_id, cases[i]);
    }
    EXPECT_EQ(counters(), (std::pair{4.0, 3.0})) << "the median and the share faster read samples";
    // The figures read once were added as columns; the version-5 row stays.
    EXPECT_EQ(columns_of(old_map), kColumns);
    EXPECT_EQ(columns_of(version5_map), kColumns);
    EXPECT_EQ(db.query_int("SELECT count(*) FROM map_figures"), 1);
  }

  ServerProcess server(dir, db.spec());
  auto stub = server.stub();
  for (const auto& [map_id, answered] : replies) {
    const pb::GetMapResponse plain = full_reply(*stub, map_id, "");
    const pb::GetMapResponse iso = full_reply(*stub, map_id, "hand_fingers");
    for (std::size_t i = 0; i < answered.size(); ++i) {
      SCOPED_TRACE("map " + std::to_string(map_id) + ", view " + std::to_string(i));
      const auto& [v, reply] = answered[i];
      EXPECT_EQ(reply.map().cuboid_count(), plain.map().cuboid_count());
      EXPECT_EQ(reply.map().sample_count(), plain.map().sample_count());
      EXPECT_EQ(reply.map().drawn(), plain.map().drawn());
      expect_view(v.region.empty() ? plain : iso, reply, v);
    }
  }
}

TEST(MapViewFromTheStore, AFreshDaemonViewsStoredAndMigratedMapsBitForBitSqlite) {
  TempDir dir;
  views_from_the_store(dir, SqliteViewDatabase(dir.file("stored.db")));
}

TEST(MapViewFromTheStore, AFreshDaemonViewsStoredAndMigratedMapsBitForBitPostgres) {
  TempDir dir;
  views_from_the_store(dir, PostgresViewDatabase());
}

// The JSON API's view is gRPC's, byte for byte in proto3 JSON (NaN for an empty cell).
TEST_F(MapView, JsonApiAnswersAsGrpc) {
  const ViewCase v{pb::VIEW_FIGURE_SAFE_VELOCITY,
                   pb::VIEW_STATISTIC_MIN,
                   pb::MAP_AXIS_Z,
                   std::nullopt,
                   pb::VIEW_EXTREME_UNSPECIFIED,
                   {0},
                   "chest"};
  const pb::GetMapRequest request = view_request(fine_map_, v);
  pb::GetMapResponse grpc_reply;
  ASSERT_TRUE(stub_->GetMap(context().get(), request, &grpc_reply).ok());
  std::string body;
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(request, &body).ok());
  httplib::Client http("127.0.0.1", http_port_);
  http.set_read_timeout(60, 0);
  const auto res = http.Post("/v1/GetMap", body, "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = true;
  std::string expected;
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(grpc_reply, &expected, options).ok());
  EXPECT_EQ(res->body, expected);
  EXPECT_THAT(res->body, HasSubstr("\"NaN\""));  // a grid has cells without a cuboid
  EXPECT_THAT(res->body, Not(HasSubstr("\"cuboids\":[{")));

  const auto bad = http.Post("/v1/GetMap",
                             R"({"map":{"mapId":")" + std::to_string(fine_map_) +
                                 R"("},"view":{"figure":"VIEW_FIGURE_OMEGA_FREE","layer":-9}})",
                             "application/json");
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400);
  EXPECT_THAT(bad->body, HasSubstr("view.layer = -9 holds no cuboid"));
}

std::vector<std::vector<std::string>> csv_rows(const std::string& text) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream lines(text);
  std::string line;
  while (std::getline(lines, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::vector<std::string> cells;
    std::istringstream parts(line);
    std::string cell;
    while (std::getline(parts, cell, ',')) cells.push_back(cell);
    rows.push_back(std::move(cells));
  }
  return rows;
}

// `map --view` prints the same bytes from the server as `local map --view` from the database,
// one row per cell holding a cuboid, each value the view's (so GetMap's) to the last bit.
TEST_F(MapView, CliPrintsTheSameCsvLocallyAndRemotely) {
  const std::string server = " --server " + server_->address();
  const std::string local = "local map --db " + dir_->file("view.db");
  const std::string id = std::to_string(fine_map_);
  const std::vector<std::string> cases = {
      "--view reflected_mass --direction-index 0",
      "--view omega_free --statistic p95 --axis x --extreme min",
      "--view safe_velocity --statistic min --region hand_fingers --direction-index 2 "
      "--contact quasi_static",
      "--view fraction_faster --region chest --layer 3",
  };
  for (const std::string& c : cases) {
    SCOPED_TRACE(c);
    const CliRun remote = run_cli("map --map " + id + " " + c + server);
    ASSERT_EQ(remote.status, 0) << remote.err;
    const CliRun here = run_cli(local + " --map " + id + " " + c);
    ASSERT_EQ(here.status, 0) << here.err;
    EXPECT_EQ(remote.out, here.out);
    const CliRun json = run_cli("map --map " + id + " " + c + " --json" + server);
    ASSERT_EQ(json.status, 0) << json.err;
    const CliRun local_json = run_cli(local + " --map " + id + " " + c + " --json");
    ASSERT_EQ(local_json.status, 0) << local_json.err;
    EXPECT_EQ(json.out, local_json.out);
    pb::GetMapResponse reply;
    ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(json.out, &reply).ok());
    const auto rows = csv_rows(remote.out);
    ASSERT_GE(rows.size(), 2u);
    const pb::MapView& v = reply.view();
    std::size_t listed = 0;
    for (int i = 0; i < v.cuboid_ids_size(); ++i) listed += v.cuboid_ids(i) >= 0;
    EXPECT_EQ(rows.size() - 1, listed);
    for (std::size_t r = 1; r < rows.size(); ++r) {
      ASSERT_GE(rows[r].size(), 6u);
      const int column = std::stoi(rows[r][0]) - v.first_column();
      const int row = std::stoi(rows[r][1]) - v.first_row();
      const int at = row * v.columns() + column;
      EXPECT_TRUE(same_bits(std::strtod(rows[r][4].c_str(), nullptr), v.values(at))) << r;
      EXPECT_EQ(std::stoi(rows[r][5]), v.cuboid_ids(at));
    }
  }
  const auto first = csv_rows(run_cli("map --map " + id + " " + cases[0] + server).out);
  EXPECT_EQ(first[0], (std::vector<std::string>{"x_index", "y_index", "x_centre_m", "y_centre_m",
                                                "reflected_mass_median_kg", "cuboid_id"}));
  const auto over = csv_rows(run_cli("map --map " + id + " --view omega_zero" + server).out);
  EXPECT_EQ(over[0].back(), "direction_index");

  CliRun r = run_cli("map --map " + id + " --view speed" + server);
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--view: 'speed' must be one of reflected_mass, omega_zero"));
  r = run_cli(local + " --map " + id + " --view omega_free --statistic mean");
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--statistic: 'mean' must be one of min, p05, median, p95, max"));
  r = run_cli("map --map " + id + " --axis w" + server);
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--axis needs --view"));
  r = run_cli(local + " --map " + id);
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.err, HasSubstr("--view: required"));
  r = run_cli(local + " --map " + id + " --view safe_velocity");
  EXPECT_EQ(r.status, 1);
  EXPECT_THAT(r.err, HasSubstr("regions: the safe velocity view needs exactly one body region"));
}

void expect_refused(pb::SafetyMap::Stub& stub, const pb::GetMapRequest& request,
                    const std::string& text) {
  pb::GetMapResponse reply;
  const grpc::Status status = stub.GetMap(context().get(), request, &reply);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr(text));
}

TEST_F(MapView, BadOptionsAreNamedWithTheirValue) {
  const ViewCase mass{pb::VIEW_FIGURE_REFLECTED_MASS,
                      pb::VIEW_STATISTIC_MEDIAN,
                      pb::MAP_AXIS_Z,
                      std::nullopt,
                      pb::VIEW_EXTREME_UNSPECIFIED,
                      {0},
                      ""};
  pb::GetMapRequest request = view_request(fine_map_, mass);
  request.mutable_view()->set_figure(pb::VIEW_FIGURE_UNSPECIFIED);
  expect_refused(*stub_, request, "view.figure: required");
  request.mutable_view()->set_figure(static_cast<pb::ViewFigure>(42));
  expect_refused(*stub_, request, "view.figure = 42 is not one of");
  request = view_request(fine_map_, mass);
  request.mutable_view()->set_statistic(static_cast<pb::ViewStatistic>(9));
  expect_refused(*stub_, request, "view.statistic = 9 is not one of");
  request = view_request(fine_map_, mass);
  request.mutable_view()->set_axis(static_cast<pb::MapAxis>(7));
  expect_refused(*stub_, request, "view.axis = 7 is not one of X, Y, Z");
  request = view_request(fine_map_, mass);
  request.mutable_view()->set_extreme(static_cast<pb::ViewExtreme>(-3));
  expect_refused(*stub_, request, "view.extreme = -3 is not one of");
  request = view_request(fine_map_, mass);
  request.mutable_view()->set_layer(100000);
  expect_refused(*stub_, request,
                 "view.layer = 100000 holds no cuboid; the map's cuboid "
                 "indices along z run from ");
  request = view_request(fine_map_, mass);
  request.add_cuboids(3);
  expect_refused(*stub_, request, "cuboids: a view covers every cuboid, and 1 are given");
  request = view_request(fine_map_, mass);
  request.set_series_limit(100);
  expect_refused(*stub_, request, "series_limit = 100: a view has no series");
  request = view_request(fine_map_, mass);
  request.add_directions(0);
  expect_refused(*stub_, request, "directions[1] = 0 repeats directions[0]");
  request = view_request(fine_map_, mass);
  request.set_directions(0, 6);
  expect_refused(*stub_, request, "directions[0] = 6 does not exist; the map has 6 directions");
  request = view_request(fine_map_, mass);
  request.add_regions("chest");
  expect_refused(*stub_, request,
                 "regions: the reflected mass view takes no body region; 1 "
                 "given (regions[0] = chest)");
  ViewCase faster = mass;
  faster.figure = pb::VIEW_FIGURE_FRACTION_FASTER;
  faster.region = "chest";
  request = view_request(fine_map_, faster);
  expect_refused(*stub_, request, "view.statistic: the fraction faster is one share per cuboid");
  request.mutable_view()->clear_statistic();
  request.add_regions("hand_fingers");
  expect_refused(*stub_, request,
                 "regions: the fraction faster view needs exactly one body "
                 "region; 2 given");
  request.set_regions(1, "elbow");
  expect_refused(*stub_, request, "elbow");
}

// A view's reply is bounded from its grid before it is built: over --max-message-bytes it is
// refused naming the grid, while a one-cuboid GetMap of the same map still answers.
TEST(MapViewLimits, AViewOverTheMessageLimitIsRefusedBeforeItIsBuilt) {
  TempDir dir;
  ServerProcess server(dir, dir.file("small.db"), {"--max-message-bytes", "4096"});
  auto stub = server.stub();
  pb::MapParameters params = small_map(1000, 3);
  params.set_cuboid_side_m(0.05);  // about 1 500 cells in x by y
  const BuildRun run = build(*stub, "puma560", params);
  ASSERT_TRUE(run.status.ok()) << run.status.error_message();
  pb::GetMapRequest request;
  request.mutable_map()->set_map_id(run.result.map().map_id());
  request.mutable_view()->set_figure(pb::VIEW_FIGURE_OMEGA_FREE);
  pb::GetMapResponse reply;
  grpc::Status status = stub->GetMap(context().get(), request, &reply);
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("reply: a view of "));
  EXPECT_THAT(status.error_message(), HasSubstr(" cells take up to "));
  EXPECT_THAT(status.error_message(), HasSubstr("more than the limit 4096 (--max-message-bytes)"));
  request.clear_view();
  request.add_cuboids(0);
  request.add_directions(0);
  status = stub->GetMap(context().get(), request, &reply);
  EXPECT_TRUE(status.ok()) << status.error_message();
}

}  // namespace
}  // namespace safetymap::testing
