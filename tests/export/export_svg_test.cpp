// SVG figures: well-formed standalone XML (xmllint and a tag balance check), the expected series,
// ISO curves, decade ticks, edge cases, and grid projections that show every cuboid.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <regex>
#include <set>
#include <sstream>

#include <unistd.h>

#include "core/common/error.hpp"
#include "core/kinematics/kinematics.hpp"
#include "core/model/urdf_loader.hpp"
#include "export/svg.hpp"
#include "tests/support/error_of.hpp"
#include "tests/support/shipped_robots.hpp"

namespace safetymap::exporting {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

const Model& puma() {
  return testing::shipped_model("puma560");
}

const SafetyMap& small_map() {
  static const SafetyMap map = [] {
    MapParams params;
    params.samples = 2000;
    return build_map(puma(), params);
  }();
  return map;
}

Payload paper_payload() {
  return testing::paper_payload("tool_tip");
}

const PayloadMapResult& payload_result() {
  static const PayloadMapResult result = [] {
    PayloadMapOptions options;
    options.velocities = true;
    options.iso.regions = {"chest", "hand_fingers"};
    return apply_payload(puma(), small_map(), paper_payload(), options);
  }();
  return result;
}

// The cuboid with the most samples.
int busiest_cuboid(const SafetyMap& map) {
  std::size_t best = 0;
  for (std::size_t c = 1; c < map.cuboids.size(); ++c) {
    if (map.cuboids[c].samples.size() > map.cuboids[best].samples.size()) best = c;
  }
  return static_cast<int>(best);
}

// Per-sample values with the payload (the caller's job: the core keeps only summaries): the
// tip's reflected mass by the exact update (its velocity is the payload-free one) and the point
// of interest's mass and omega_free velocity.
std::pair<Series, Series> payload_series(const SafetyMap& map, int c, int d) {
  const Payload payload = paper_payload();
  ExactPayloadUpdate update(payload);
  Workspace ws(puma());
  VelocitySolver solver;
  Mat6X J(6, 6);
  const Vec3 u = map.params.directions[static_cast<std::size_t>(d)];
  Series tip{"payload-extended tip", {}, {}}, poi{"POI tool_tip", {}, {}};
  for (std::int32_t k : map.cuboids[static_cast<std::size_t>(c)].samples) {
    const std::size_t ks = static_cast<std::size_t>(k);
    update.prepare(map.K_pseudo[ks], map.X_WE[ks].R);
    tip.mass_kg.push_back(update.mass(u).mass_kg);
    tip.velocity_mps.push_back(map.omega_free_mps[ks * 6 + static_cast<std::size_t>(d)]);
    poi.mass_kg.push_back(update.mass(u, map.X_WE[ks].R * payload.points[0].p_EP).mass_kg);
    forward_kinematics(puma(), ws, map.configuration(k));
    tip_jacobian(puma(), ws);
    point_jacobian(ws, payload.points[0].p_EP, J);
    poi.velocity_mps.push_back(solver.omega_free(J, puma().velocity_limits(), u).velocity_mps);
  }
  return {tip, poi};
}

// xmllint --noout on a temporary file.
bool xmllint_ok(const std::string& svg) {
  const std::string path =
      std::string(SAFETYMAP_BINARY_DIR) + "/export_test_" + std::to_string(::getpid()) + ".svg";
  std::ofstream(path) << svg;
  const int rc = std::system(("xmllint --noout " + path).c_str());
  std::remove(path.c_str());
  return rc == 0;
}

// Every start tag closed in order; returns the root element's name or an error.
std::string balanced(const std::string& svg) {
  std::vector<std::string> stack;
  std::string root;
  for (std::size_t i = svg.find('<'); i != std::string::npos; i = svg.find('<', i + 1)) {
    if (svg.compare(i, 2, "<?") == 0 || svg.compare(i, 4, "<!--") == 0) continue;
    const std::size_t end = svg.find('>', i);
    if (end == std::string::npos) return "unterminated tag";
    std::string tag = svg.substr(i + 1, end - i - 1);
    if (tag[0] == '/') {
      if (stack.empty() || stack.back() != tag.substr(1))
        return "mismatched </" + tag.substr(1) + ">";
      stack.pop_back();
      continue;
    }
    const std::string name = tag.substr(0, tag.find_first_of(" \n/"));
    if (root.empty()) root = name;
    if (tag.back() != '/') stack.push_back(name);
  }
  return stack.empty() ? root : "unclosed <" + stack.back() + ">";
}

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t i = text.find(what); i != std::string::npos; i = text.find(what, i + 1)) ++n;
  return n;
}

// The content of the <g> with data-series="name" (series groups hold no nested <g>).
std::string series_group(const std::string& svg, const std::string& name) {
  const std::size_t start = svg.find("<g data-series=\"" + name + "\"");
  if (start == std::string::npos) return {};
  return svg.substr(start, svg.find("</g>", start) - start);
}

// The decades that carry a tick on one axis.
std::set<int> ticks(const std::string& svg, const std::string& axis) {
  const std::size_t start = svg.find("<g data-axis=\"" + axis + "\">");
  const std::string group = svg.substr(start, svg.find("</g>", start) - start);
  std::set<int> out;
  const std::regex tick("data-log10=\"(-?[0-9]+)\"");
  for (auto it = std::sregex_iterator(group.begin(), group.end(), tick);
       it != std::sregex_iterator(); ++it) {
    out.insert(std::stoi((*it)[1]));
  }
  return out;
}

void keep(const std::string& name, const std::string& svg) {
  if (const char* dir = std::getenv("SAFETYMAP_EXPORT_SVG_DIR"))
    std::ofstream(std::string(dir) + "/" + name) << svg;
}

void expect_well_formed(const std::string& svg) {
  EXPECT_TRUE(xmllint_ok(svg));
  EXPECT_EQ(balanced(svg), "svg");
  EXPECT_EQ(svg.find("href=\"http"), std::string::npos);  // no external resources
  EXPECT_NE(svg.find("width=\"800\" height=\"560\""), std::string::npos);
  EXPECT_NE(svg.find("<title>"), std::string::npos);
}

TEST(ExportSvg, SafetyMapLikeThePapersFigure2) {
  const SafetyMap& map = small_map();
  const int c = busiest_cuboid(map), d = 0;
  const auto [tip, poi] = payload_series(map, c, d);
  // The per-sample payload values agree with the payload query's summaries.
  const PayloadCell& cell = payload_result().cells[static_cast<std::size_t>(c * 6 + d)];
  std::vector<double> sorted = tip.mass_kg;
  EXPECT_NEAR(summarize(sorted).median, cell.points[0].reflected_mass_kg.median,
              1e-12 * cell.points[0].reflected_mass_kg.median);
  sorted = poi.velocity_mps;
  EXPECT_NEAR(summarize(sorted).median, cell.points[1].omega_free_mps.median, 1e-12);
  // ... and the query's own per-sample values (keep_samples), which a caller would pass.
  PayloadMapOptions options;
  options.velocities = true;
  options.keep_samples = true;
  options.cuboids = {c};
  options.directions = {d};
  const PayloadMapResult kept = apply_payload(puma(), map, paper_payload(), options);
  ASSERT_EQ(kept.cells.size(), 1u);
  for (const auto& [mine, theirs] :
       {std::pair{&tip, &kept.cells[0].points[0]}, std::pair{&poi, &kept.cells[0].points[1]}}) {
    ASSERT_EQ(theirs->sample_mass_kg.size(), mine->mass_kg.size());
    for (std::size_t k = 0; k < mine->mass_kg.size(); ++k) {
      EXPECT_NEAR(theirs->sample_mass_kg[k], mine->mass_kg[k], 1e-12 * mine->mass_kg[k]);
      EXPECT_NEAR(theirs->sample_velocity_mps[k], mine->velocity_mps[k], 1e-12);
    }
  }

  SafetyMapPlot plot;
  plot.title = "Safety Map, cuboid " + std::to_string(c) +
               ", u = " + direction_label(map.params.directions[0]);
  plot.subtitle = "PUMA 560, payload 2 kg, max velocity with free angular velocity";
  plot.series = {map_series(map, c, d), tip, poi};
  plot.iso_regions = {"chest", "hand_fingers", "lower_arm_wrist", "face"};
  const std::string svg = safety_map_svg(plot);
  keep("safety_map.svg", svg);
  expect_well_formed(svg);
  EXPECT_NE(svg.find("Reflected mass m"), std::string::npos);
  EXPECT_NE(svg.find("(kg)"), std::string::npos);
  EXPECT_NE(svg.find("(m/s)"), std::string::npos);
  EXPECT_NE(svg.find(plot.title), std::string::npos);

  const std::size_t n = map.cuboids[static_cast<std::size_t>(c)].samples.size();
  ASSERT_GT(n, 10u);
  EXPECT_EQ(count(series_group(svg, "payload-free tip"), "<circle"), n);  // every sample drawn
  EXPECT_EQ(count(series_group(svg, "payload-extended tip"), "<rect"), n);
  EXPECT_EQ(count(series_group(svg, "POI tool_tip"), "<path"), n);
  for (const char* region : {"chest", "hand_fingers", "lower_arm_wrist"}) {
    const std::string g = series_group(svg, std::string("iso:") + region);
    EXPECT_NE(g.find("data-permitted=\"true\""), std::string::npos) << region;
    EXPECT_EQ(count(g, "<polyline"), 1u) << region;
    EXPECT_NE(svg.find(std::string(body_region(region).title)), std::string::npos);  // labelled
  }
  const std::string face = series_group(svg, "iso:face");  // no transient contact permitted
  EXPECT_NE(face.find("data-permitted=\"false\""), std::string::npos);
  EXPECT_EQ(count(face, "<polyline"), 0u);
  EXPECT_NE(svg.find("not permitted"), std::string::npos);
  EXPECT_EQ(svg.find("Not shown"), std::string::npos);

  // Decade ticks covering every plotted mass and velocity.
  double m_lo = kInf, m_hi = 0, v_lo = kInf, v_hi = 0;
  for (const Series& s : plot.series) {
    for (std::size_t k = 0; k < s.mass_kg.size(); ++k) {
      m_lo = std::min(m_lo, s.mass_kg[k]);
      m_hi = std::max(m_hi, s.mass_kg[k]);
      v_lo = std::min(v_lo, s.velocity_mps[k]);
      v_hi = std::max(v_hi, s.velocity_mps[k]);
    }
  }
  const std::set<int> x = ticks(svg, "x"), y = ticks(svg, "y");
  EXPECT_LE(*x.begin(), std::floor(std::log10(m_lo)));
  EXPECT_GE(*x.rbegin(), std::ceil(std::log10(m_hi)));
  EXPECT_EQ(x.size(), static_cast<std::size_t>(*x.rbegin() - *x.begin() + 1));  // every decade
  EXPECT_LE(*y.begin(), std::floor(std::log10(v_lo)));
  EXPECT_GE(*y.rbegin(), std::ceil(std::log10(v_hi)));
}

TEST(ExportSvg, EdgeCases) {
  SafetyMapPlot plot;
  plot.title = "Edge cases";
  plot.series = {{"empty", {}, {}}};
  std::string svg = safety_map_svg(plot);
  keep("edge_empty.svg", svg);
  expect_well_formed(svg);
  EXPECT_NE(svg.find("No data"), std::string::npos);
  EXPECT_NE(svg.find("(no data)"), std::string::npos);
  EXPECT_NE(svg.find("<g data-series=\"empty\""), std::string::npos);

  // Non-finite and non-positive values are skipped and counted.
  plot.series = {{"mixed", {1.0, kNaN, kInf, -1.0, 0.0, 2.0}, {0.5, 1.0, 1.0, 1.0, 1.0, kInf}},
                 {"empty", {}, {}}};
  svg = safety_map_svg(plot);
  keep("edge_mixed.svg", svg);
  expect_well_formed(svg);
  EXPECT_EQ(count(series_group(svg, "mixed"), "<circle"), 1u);
  EXPECT_NE(svg.find("Not shown: 5 samples with a non-finite or non-positive value"),
            std::string::npos);

  // A single point: its decade is widened to one on either side.
  plot.series = {{"single", {1.0}, {1.0}}};
  svg = safety_map_svg(plot);
  expect_well_formed(svg);
  EXPECT_EQ(ticks(svg, "x"), (std::set<int>{-1, 0, 1}));
  EXPECT_EQ(ticks(svg, "y"), (std::set<int>{-1, 0, 1}));

  // Twelve decades: a tick at every decade, labels thinned, exponent notation.
  plot.series = {{"wide", {1e-6, 1.0, 1e6}, {1e-4, 1.0, 1e3}}};
  plot.iso_regions = {"chest"};
  svg = safety_map_svg(plot);
  keep("edge_wide.svg", svg);
  expect_well_formed(svg);
  std::set<int> expected;
  for (int k = -6; k <= 6; ++k) expected.insert(k);
  EXPECT_EQ(ticks(svg, "x"), expected);
  EXPECT_NE(svg.find("10<tspan dy=\"-5\" font-size=\"8\">-6</tspan>"), std::string::npos);
  const std::size_t x_axis = svg.find("<g data-axis=\"x\">");
  EXPECT_LE(count(svg.substr(x_axis, svg.find("</g>", x_axis) - x_axis), "<text"), 9u);

  // Names are escaped; a fixed range clips and counts what falls outside.
  plot.series = {{"a<b & \"c\"", {1.0, 500.0}, {0.5, 0.5}}};
  plot.mass_range_kg = std::array<double, 2>{0.5, 20.0};
  svg = safety_map_svg(plot);
  expect_well_formed(svg);
  EXPECT_NE(svg.find("data-series=\"a&lt;b &amp; &quot;c&quot;\""), std::string::npos);
  EXPECT_NE(svg.find("1 outside the axes"), std::string::npos);
  EXPECT_EQ(ticks(svg, "x"), (std::set<int>{-1, 0, 1, 2}));

  plot.series = {{"bad", {1.0}, {}}};
  EXPECT_THROW(safety_map_svg(plot), InvalidInput);
  plot.series.clear();
  plot.iso_regions = {"elbowz"};
  EXPECT_THROW(safety_map_svg(plot), InvalidInput);
  plot.iso_regions.clear();
  plot.mass_range_kg = std::array<double, 2>{0.0, 1.0};
  EXPECT_THROW(safety_map_svg(plot), InvalidInput);
  EXPECT_THROW(map_series(small_map(), -1, 0), InvalidInput);
  EXPECT_THROW(map_series(small_map(), 0, 6), InvalidInput);
  EXPECT_THROW(map_series(small_map(), 0, 0, OmegaConstraint::kAxis), InvalidInput);
}

struct ProjectedCell {
  std::vector<int> ids;
  int label = -1;
};

// The cells of one panel: data-cuboids and the visible label.
std::vector<ProjectedCell> panel_cells(const std::string& svg, const std::string& panel) {
  const std::size_t start = svg.find("<g data-panel=\"" + panel + "\">");
  EXPECT_NE(start, std::string::npos) << panel;
  const std::size_t end = svg.find("<g data-panel=", start + 1);
  const std::string body =
      svg.substr(start, end == std::string::npos ? std::string::npos : end - start);
  const std::regex cell(
      "<g data-cell=\"[-0-9]+,[-0-9]+\" data-cuboids=\"([0-9 "
      "]+)\">.*?<text[^>]*>([0-9]+)</text>\\s*</g>");
  std::vector<ProjectedCell> out;
  for (auto it = std::sregex_iterator(body.begin(), body.end(), cell); it != std::sregex_iterator();
       ++it) {
    ProjectedCell c;
    std::istringstream ids((*it)[1].str());
    for (int id; ids >> id;) c.ids.push_back(id);
    c.label = std::stoi((*it)[2]);
    out.push_back(c);
  }
  return out;
}

TEST(ExportSvg, GridProjectionsShowEveryCuboid) {
  const SafetyMap& map = small_map();
  const int N = static_cast<int>(map.cuboids.size());
  GridPlot plot;
  plot.title = "Allowed velocity, chest, u = +x";
  plot.subtitle = "PUMA 560 with the paper's 2 kg payload, tip";
  plot.values =
      allowed_velocity_values(map, payload_result(), 0, "tip", "chest", Statistic::kMedian);
  plot.highlight = busiest_cuboid(map);
  const std::string svg = grid_projections_svg(map, plot);
  keep("grid_allowed_velocity.svg", svg);
  expect_well_formed(svg);
  EXPECT_NE(svg.find("minimum over the hidden axis"), std::string::npos);
  EXPECT_NE(svg.find("median allowed velocity, Chest, tip, u = +x (m/s)"), std::string::npos);
  EXPECT_EQ(count(svg, "data-kind=\"highlight\""), 3u);
  for (const char* panel : {"XY", "XZ", "YZ"}) {
    std::vector<int> all;
    for (const ProjectedCell& c : panel_cells(svg, panel)) {
      all.insert(all.end(), c.ids.begin(), c.ids.end());
      // The label is the cuboid with the smallest value of the cell.
      ASSERT_NE(std::find(c.ids.begin(), c.ids.end(), c.label), c.ids.end());
      for (int id : c.ids)
        EXPECT_LE(plot.values.values[static_cast<std::size_t>(c.label)],
                  plot.values.values[static_cast<std::size_t>(id)]);
    }
    std::sort(all.begin(), all.end());
    ASSERT_EQ(all.size(), static_cast<std::size_t>(N)) << panel;  // each cuboid exactly once
    for (int i = 0; i < N; ++i) EXPECT_EQ(all[static_cast<std::size_t>(i)], i);
  }

  // Masses with max reduction and no-data cuboids.
  GridPlot masses;
  masses.title = "Median reflected mass, u = +z";
  masses.values = map_cuboid_values(map, 4, MapFigure::kReflectedMass, Statistic::kMedian);
  masses.values.values[0] = kNaN;
  masses.values.values[1] = kInf;
  masses.reduce = Reduce::kMax;
  const std::string m = grid_projections_svg(map, masses);
  keep("grid_reflected_mass.svg", m);
  expect_well_formed(m);
  EXPECT_NE(m.find("maximum over the hidden axis"), std::string::npos);
  EXPECT_NE(m.find("2 cuboids without a finite value"), std::string::npos);
  EXPECT_NE(m.find("url(#gp-hatch)\" stroke=\"#ffffff\""), std::string::npos);
  for (const ProjectedCell& c : panel_cells(m, "XZ")) {
    for (int id : c.ids) {
      const double v = masses.values.values[static_cast<std::size_t>(id)];
      if (std::isfinite(v)) {
        EXPECT_GE(masses.values.values[static_cast<std::size_t>(c.label)], v);
      }
    }
  }

  GridPlot wrong = plot;
  wrong.values.values.pop_back();
  EXPECT_THROW(grid_projections_svg(map, wrong), InvalidInput);
  wrong = plot;
  wrong.highlight = N;
  EXPECT_THROW(grid_projections_svg(map, wrong), InvalidInput);
  EXPECT_THROW(allowed_velocity_values(map, payload_result(), 0, "tip", "neck", Statistic::kMin),
               InvalidInput);
  GridPlot none;
  none.title = "Empty map";
  expect_well_formed(grid_projections_svg(SafetyMap{}, none));
}

TEST(ExportSvg, TrajectorySpeedsMarkEverySampleAboveItsLimit) {
  using safetymap::testing::error_of;
  TrajectoryPlot plot;
  plot.title = "Trajectory speeds";
  plot.subtitle = "scaling 0.5";
  SpeedCurve tip{"tip", "chest", {0.0, 0.5, 1.0, 1.5}, {0.2, 0.9, 1.2, 0.0}, {}};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  tip.permitted_mps = {0.6, 0.6, 0.7, nan};  // the last sample does not move
  // A user's point name is text, never markup.
  SpeedCurve tool{"<script>alert(1)</script>",
                  "hand_fingers",
                  tip.t_s,
                  {0.1, 0.1, 0.1, 0.1},
                  {5.0, 5.0, 5.0, 5.0}};
  plot.points = {tip, tool};
  const std::string svg = trajectory_svg(plot);
  EXPECT_NE(svg.find("<g data-point=\"tip\" data-over=\"2\">"), std::string::npos);
  EXPECT_NE(svg.find("data-point=\"&lt;script&gt;alert(1)&lt;/script&gt;\" data-over=\"0\""),
            std::string::npos);
  EXPECT_EQ(svg.find("<script"), std::string::npos);
  std::size_t circles = 0;
  for (std::size_t at = svg.find("class=\"over\""); at != std::string::npos;
       at = svg.find("class=\"over\"", at + 1)) {
    ++circles;
  }
  EXPECT_EQ(circles, 2u);
  // The permitted speed is broken where the point does not move: one stretch for the tip.
  std::size_t permitted = 0;
  for (std::size_t at = svg.find("class=\"permitted\""); at != std::string::npos;
       at = svg.find("class=\"permitted\"", at + 1)) {
    ++permitted;
  }
  EXPECT_EQ(permitted, 2u);  // the tip's one stretch and the tool's

  TrajectoryPlot bad = plot;
  bad.points[0].speed_mps.pop_back();
  EXPECT_EQ(error_of([&] { trajectory_svg(bad); }),
            "trajectory plot: point 'tip' has series of unequal lengths");
  bad = plot;
  bad.points[0].t_s[2] = 0.1;
  EXPECT_EQ(error_of([&] { trajectory_svg(bad); }),
            "trajectory plot: time 2 of point 'tip' is not finite or goes back");
  bad = plot;
  bad.points.clear();
  EXPECT_EQ(error_of([&] { trajectory_svg(bad); }), "trajectory plot: no points to draw");
}

TEST(ExportSvg, TimeOptimalPanelsBreakWhereThereIsNoBound) {
  using safetymap::testing::error_of;
  TimeOptimalPlot plot;
  plot.title = "Time-optimal timing";
  plot.s = {0.0, 0.5, 1.0};
  plot.t_s = {0.0, 0.8, 1.6};
  plot.sdot = {0.0, 1.25, 0.0};
  plot.joint_sdot_bound = {kInf, 2.0, 3.0};  // infinite: no joint moves
  TimingCurve tip{"<script>alert(1)</script>", "chest", {0.0, 0.5, 0.0}, {kNaN, 0.4, 0.3}, {}};
  tip.sdot_bound = {kNaN, 0.8, 0.9};
  plot.points = {tip};
  const std::string svg = time_optimal_svg(plot);
  EXPECT_TRUE(xmllint_ok(svg));
  EXPECT_EQ(balanced(svg), "svg");
  EXPECT_EQ(svg.find("<script"), std::string::npos);
  EXPECT_EQ(count(svg, "data-point=\"&lt;script&gt;alert(1)&lt;/script&gt;\""), 3u);
  EXPECT_NE(svg.find("class=\"sdot\" stroke=\"#000000\" fill=\"none\" stroke-width=\"1.5\" "
                     "data-values=\"0,0 0.5,1.25 1,0\""),
            std::string::npos);
  EXPECT_NE(svg.find("data-values=\"0.5,2 1,3\""), std::string::npos);        // joint bound
  EXPECT_NE(svg.find("data-values=\"0.8,0.4 1.6,0.3\""), std::string::npos);  // permitted
  EXPECT_NE(svg.find("data-values=\"0.5,0.8 1,0.9\""), std::string::npos);    // point bound

  TimeOptimalPlot bad = plot;
  bad.sdot.pop_back();
  EXPECT_EQ(error_of([&] { time_optimal_svg(bad); }),
            "time-optimal plot: sdot has 2 values for 3 grid points");
  bad = plot;
  bad.t_s[2] = 0.1;
  EXPECT_EQ(error_of([&] { time_optimal_svg(bad); }),
            "time-optimal plot: grid point 2 has s or t not finite or going back");
  bad = plot;
  bad.points[0].sdot_bound.pop_back();
  EXPECT_EQ(error_of([&] { time_optimal_svg(bad); }),
            "time-optimal plot: the s-dot bound of point '<script>alert(1)</script>' has 2 values "
            "for 3 grid points");
}

// A link's checked points share one panel, drawn only where the link limits somewhere: at each
// grid point its point with the smallest s-dot bound (the figures by hand below).
TEST(ExportSvg, TimeOptimalHasOnePanelPerLimitingLink) {
  TimeOptimalPlot plot;
  plot.title = "Time-optimal timing";
  plot.s = {0.0, 0.5, 1.0};
  plot.t_s = {0.0, 0.8, 1.6};
  plot.sdot = {0.5, 1.0, 0.5};
  plot.joint_sdot_bound = {4.0, 4.0, 4.0};
  // Bounds: tip 2, 2, 2; elbow.a 3, 1, 5; elbow.b 1.5, 4, 6; wrist 9, 9, 9. The elbow limits at
  // grid points 0 (b) and 1 (a), the tip at 2, the wrist nowhere.
  const TimingCurve tip{"tip", "chest", {0.1, 0.2, 0.1}, {0.2, 0.4, 0.2}, {2.0, 2.0, 2.0}};
  const TimingCurve a{"elbow:capsule0.end0", "chest",         {0.3, 0.6, 0.3},
                      {0.9, 0.6, 1.5},       {3.0, 1.0, 5.0}, "elbow"};
  const TimingCurve b{"elbow:capsule0.end1", "chest",         {0.2, 0.1, 0.05},
                      {0.3, 0.4, 0.6},       {1.5, 4.0, 6.0}, "elbow"};
  const TimingCurve wrist{"<b>wrist</b>:sphere0.centre",
                          "chest",
                          {0.1, 0.1, 0.1},
                          {0.9, 0.9, 0.9},
                          {9.0, 9.0, 9.0},
                          "<b>wrist</b>"};
  plot.points = {tip, a, b, wrist};
  const std::string svg = time_optimal_svg(plot);
  EXPECT_TRUE(xmllint_ok(svg));
  EXPECT_EQ(count(svg, "<g data-panel=\"link\""), 1u);
  EXPECT_NE(svg.find("<g data-panel=\"link\" data-link=\"elbow\" data-limiting=\"2\">"),
            std::string::npos);
  // The elbow's curve: b at grid point 0, a at 1 and 2 (a's bound 5 < b's 6).
  EXPECT_NE(svg.find("class=\"speed\" data-point=\"elbow\""), std::string::npos);
  EXPECT_NE(svg.find("data-values=\"0,0.2 0.8,0.6 1.6,0.3\""), std::string::npos);  // speed
  EXPECT_NE(svg.find("data-values=\"0,0.3 0.8,0.6 1.6,1.5\""), std::string::npos);  // permitted
  EXPECT_NE(svg.find("data-values=\"0,1.5 0.5,1 1,5\""), std::string::npos);        // bound
  // No curve of a single link point, and the wrist named as text in the quiet line.
  EXPECT_EQ(svg.find("data-point=\"elbow:capsule0.end0\""), std::string::npos);
  EXPECT_EQ(svg.find("sphere0.centre"), std::string::npos);
  EXPECT_NE(svg.find("links that never limit (not drawn): &lt;b&gt;wrist&lt;/b&gt;"),
            std::string::npos);
  EXPECT_EQ(svg.find("<b>"), std::string::npos);
}

TEST(ExportSvg, TrajectoryHasOnePanelPerLimitingLink) {
  TrajectoryPlot plot;
  plot.title = "Trajectory speeds";
  const std::vector<double> t = {0.0, 0.5, 1.0};
  // Ratios: tip 0.5, 0.5, 0.5; elbow.a 0.2, 0.9, 0.1; elbow.b 0.6, 0.1, 0.0 (still); wrist 0.1.
  const SpeedCurve tip{"tip", "chest", t, {0.5, 0.5, 0.5}, {1.0, 1.0, 1.0}};
  const SpeedCurve a{"elbow:box0.v0", "chest", t, {0.2, 0.9, 0.1}, {1.0, 1.0, 1.0}, "elbow"};
  const SpeedCurve b{"elbow:box0.v1", "chest", t, {0.6, 0.1, 0.0}, {1.0, 1.0, kNaN}, "elbow"};
  const SpeedCurve wrist{"wrist:box0.v0", "chest", t, {0.1, 0.1, 0.1}, {1.0, 1.0, 1.0}, "wrist"};
  plot.points = {tip, a, b, wrist};
  const std::string svg = trajectory_svg(plot);
  EXPECT_TRUE(xmllint_ok(svg));
  EXPECT_EQ(count(svg, "<g data-point="), 2u);  // the tip's panel and the elbow's
  EXPECT_NE(svg.find("<g data-point=\"elbow\" data-over=\"0\" data-link=\"elbow\" "
                     "data-limiting=\"2\">"),
            std::string::npos);
  EXPECT_NE(svg.find("links that never limit (not drawn): wrist"), std::string::npos);
  EXPECT_EQ(svg.find("box0.v1"), std::string::npos);
}

}  // namespace
}  // namespace safetymap::exporting
