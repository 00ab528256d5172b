// Projections of the cuboid grid coloured by a per-cuboid figure (paper Fig. 2, upper row).
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "core/common/error.hpp"
#include "export/svg.hpp"
#include "export/svg_util.hpp"

namespace safetymap::exporting {
namespace {

using detail::escape;
using detail::px;
using detail::text;

double pick(const Stats& s, Statistic stat) {
  switch (stat) {
    case Statistic::kMin:
      return s.min;
    case Statistic::kP05:
      return s.p05;
    case Statistic::kMedian:
      return s.median;
    case Statistic::kP95:
      return s.p95;
    default:
      return s.max;
  }
}

const char* stat_name(Statistic stat) {
  constexpr const char* kNames[] = {"min", "p05", "median", "p95", "max"};
  return kNames[static_cast<int>(stat)];
}

void check_direction(const SafetyMap& map, int direction) {
  if (direction < 0 || direction >= map.num_directions()) {
    throw InvalidInput("direction " + std::to_string(direction) + " does not exist; the map has " +
                       std::to_string(map.num_directions()) + " directions");
  }
}

// The colour scale: value -> t in [0, 1].
struct Scale {
  double lo = 0, hi = 1;
  bool log = false;
  double operator()(double v) const {
    const double t = log ? (std::log10(v) - std::log10(lo)) / (std::log10(hi) - std::log10(lo))
                         : (v - lo) / (hi - lo);
    return std::clamp(t, 0.0, 1.0);
  }
};

// Tick values of the colour bar: decades (or 1-2-5 per decade) on a log scale, 1-2-5 steps else.
std::vector<double> bar_ticks(const Scale& s) {
  std::vector<double> ticks;
  if (s.log) {
    for (double m : {1.0, 2.0, 5.0}) {
      for (int k = static_cast<int>(std::floor(std::log10(s.lo))); k <= std::ceil(std::log10(s.hi));
           ++k) {
        const double v = m * std::pow(10.0, k);
        if (v >= s.lo * (1 - 1e-9) && v <= s.hi * (1 + 1e-9)) ticks.push_back(v);
      }
      if (m == 1.0 && ticks.size() >= 3) break;  // decades alone suffice
    }
  } else {
    const double raw = (s.hi - s.lo) / 5, mag = std::pow(10.0, std::floor(std::log10(raw)));
    double step = mag;
    for (double m : {1.0, 2.0, 5.0, 10.0}) {
      step = m * mag;
      if (step >= raw) break;
    }
    for (double v = std::ceil(s.lo / step) * step; v <= s.hi + step * 1e-9; v += step) {
      ticks.push_back(std::abs(v) < step * 1e-9 ? 0.0 : v);
    }
  }
  std::sort(ticks.begin(), ticks.end());
  return ticks;
}

// One projected cell: the cuboids behind it and the reduced value.
struct Cell {
  std::vector<int> ids;
  double value = std::numeric_limits<double>::quiet_NaN();
  int best = -1;  // cuboid that gives `value` (the first id if none is finite)
};

void check_grid_plot(const SafetyMap& map, const GridPlot& plot) {
  const std::size_t N = map.cuboids.size();
  if (plot.values.values.size() != N) {
    throw InvalidInput("values has " + std::to_string(plot.values.values.size()) +
                       " entries but the map has " + std::to_string(N) + " cuboids");
  }
  if (plot.highlight && (*plot.highlight < 0 || *plot.highlight >= static_cast<int>(N))) {
    throw InvalidInput("highlight = " + std::to_string(*plot.highlight) +
                       " is not a cuboid of the map (" + std::to_string(N) + " cuboids)");
  }
  if (plot.width < 400 || plot.height < 300 || plot.width > 10000 || plot.height > 10000) {
    throw InvalidInput("figure size " + std::to_string(plot.width) + " x " +
                       std::to_string(plot.height) +
                       " must be between 400 x 300 and 10000 x 10000");
  }
}

// The colour scale over the finite values.
struct ColourFit {
  Scale scale;
  bool any_finite = false;
  std::size_t non_finite = 0;
};

ColourFit fit_colour_scale(const std::vector<double>& values, ColourScale asked) {
  ColourFit fit;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (double v : values) {
    if (!std::isfinite(v)) {
      ++fit.non_finite;
      continue;
    }
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  fit.any_finite = lo <= hi;
  if (!fit.any_finite) return fit;
  Scale& scale = fit.scale;
  scale.lo = lo;
  scale.hi = hi;
  scale.log =
      asked == ColourScale::kLog || (asked == ColourScale::kAuto && lo > 0 && hi / lo >= 30);
  if (scale.log && lo <= 0) {
    throw InvalidInput("a log colour scale needs positive values; the smallest is " +
                       format_number(lo));
  }
  if (hi - lo <= 1e-12 * std::max(1.0, std::abs(hi))) {  // one value: widen a little
    const double pad = std::max(std::abs(hi) * 0.05, 1e-9);
    scale.lo = scale.log ? lo / 1.1 : lo - pad;
    scale.hi = scale.log ? hi * 1.1 : hi + pad;
  }
  return fit;
}

std::string reduction_sentence(bool use_min) {
  return std::string("Each cell: the ") + (use_min ? "minimum" : "maximum") +
         " over the hidden axis of the cuboids behind it (conservative for " +
         (use_min ? "velocities" : "masses") + "); label: the cuboid that gives it.";
}

// The grid in cuboid indices (smallest index, cells per axis) and its origin in metres.
struct GridExtent {
  Eigen::Vector3i imin, n;
  Vec3 origin;
  double side;
};

GridExtent grid_extent(const SafetyMap& map) {
  GridExtent g;
  g.side = map.params.cuboid_side_m;
  g.imin = map.cuboids[0].index;
  Eigen::Vector3i imax = g.imin;
  for (const Cuboid& c : map.cuboids) {
    g.imin = g.imin.cwiseMin(c.index);
    imax = imax.cwiseMax(c.index);
  }
  g.origin = map.cuboids[0].bounds.min() - g.side * map.cuboids[0].index.cast<double>();
  g.n = imax - g.imin + Eigen::Vector3i::Ones();
  return g;
}

// Three panels side by side at one scale (pixels per cuboid side). Vertically: panel titles
// (24), panels, ticks and axis labels (36), colour bar block (74), centred between the header
// and the note.
struct GridLayout {
  double s;      // pixels per cuboid side
  double top;    // top of the panels
  double bar_y;  // top of the colour bar
  double left0;  // left end of the first panel's margin
  double font;   // size of the cell labels
};

constexpr double kPanelLeft = 50, kPanelGap = 22;

GridLayout grid_layout(double W, double H, double header, const Eigen::Vector3i& n) {
  constexpr double kAbove = 24, kBelow = 36, kBar = 74;
  const double area_top = header + 12, area_bottom = H - 24;
  GridLayout l;
  l.s = std::min({(W - 40 - 3 * kPanelLeft - 2 * kPanelGap) / (2 * n[0] + n[1]),
                  (area_bottom - area_top - kAbove - kBelow - kBar) / std::max(n[1], n[2]), 60.0});
  const double block = kAbove + l.s * std::max(n[1], n[2]) + kBelow + kBar;
  l.top = area_top + (area_bottom - area_top - block) / 2 + kAbove;
  l.bar_y = l.top + l.s * std::max(n[1], n[2]) + kBelow + 30;
  const double total = 3 * kPanelLeft + 2 * kPanelGap + l.s * (2 * n[0] + n[1]);
  l.left0 = (W - total) / 2;
  l.font = std::clamp(l.s * 0.36, 5.0, 11.0);
  return l;
}

// A projection: the horizontal and vertical axes shown and the hidden one.
struct Panel {
  int h, v, hidden;
  const char* name;
};

constexpr Panel kPanels[3] = {
    {0, 1, 2, "XY (top view)"}, {0, 2, 1, "XZ (front view)"}, {1, 2, 0, "YZ (side view)"}};
constexpr const char* kAxisNames = "xyz";

// Everything the parts of the figure are drawn from.
struct GridDrawing {
  const SafetyMap& map;
  const GridPlot& plot;
  std::string unit;  // " " + the values' unit, or empty
  bool use_min;
  ColourFit colour;
  GridExtent grid;
  GridLayout layout;
};

// Project: reduce the cuboids that share (index[h], index[v]).
std::map<std::pair<int, int>, Cell> project(const GridDrawing& d, const Panel& p) {
  std::map<std::pair<int, int>, Cell> cells;
  const std::vector<double>& values = d.plot.values.values;
  for (std::size_t c = 0; c < d.map.cuboids.size(); ++c) {
    Cell& cell = cells[{d.map.cuboids[c].index[p.h], d.map.cuboids[c].index[p.v]}];
    cell.ids.push_back(static_cast<int>(c));
    const double v = values[c];
    if (cell.best < 0) cell.best = static_cast<int>(c);
    if (std::isfinite(v) &&
        (!std::isfinite(cell.value) || (d.use_min ? v < cell.value : v > cell.value))) {
      cell.value = v;
      cell.best = static_cast<int>(c);
    }
  }
  return cells;
}

// One projected cell at (x, y): tooltip, coloured square and the id of the cuboid that gives it.
std::string cell_svg(const GridDrawing& d, const Panel& p, const std::pair<int, int>& key,
                     const Cell& cell, double x, double y) {
  const double s = d.layout.s, font = d.layout.font;
  const bool finite = std::isfinite(cell.value);
  const double t = finite ? d.colour.scale(cell.value) : 0.0;
  std::string ids, id_list;
  for (int id : cell.ids) {
    ids += (ids.empty() ? "" : " ") + std::to_string(id);
    id_list += (id_list.empty() ? "" : ", ") + std::to_string(id);
  }
  const std::string value_text = finite ? detail::short_number(cell.value) + d.unit + " (cuboid " +
                                              std::to_string(cell.best) + ")"
                                        : "no finite value";
  std::string out = "<g data-cell=\"" + std::to_string(key.first) + "," +
                    std::to_string(key.second) + "\" data-cuboids=\"" + ids + "\">";
  auto span = [&](int axis, int i) {
    return std::string(1, kAxisNames[axis]) + " " +
           detail::short_number(d.grid.origin[axis] + d.grid.side * i) + " to " +
           detail::short_number(d.grid.origin[axis] + d.grid.side * (i + 1)) + " m";
  };
  out += "<title>" +
         escape(span(p.h, key.first) + ", " + span(p.v, key.second) + ": cuboids " + id_list +
                "; " + (d.use_min ? "min " : "max ") + value_text) +
         "</title>";
  out += "<rect x=\"" + px(x) + "\" y=\"" + px(y) + "\" width=\"" + px(s) + "\" height=\"" + px(s) +
         "\" fill=\"" + (finite ? detail::viridis(t) : "url(#gp-hatch)") +
         "\" stroke=\"#ffffff\" stroke-width=\"0.8\"/>";
  out += text(x + s / 2, y + s / 2 + font * 0.35, std::to_string(cell.best),
              "text-anchor=\"middle\" font-size=\"" + px(font) + "\" fill=\"" +
                  (finite && !detail::dark_text_on(t) ? "#ffffff" : "#000000") + "\"");
  return out + "</g>\n";
}

// Ticks at cuboid boundaries (in metres), thinned so the labels do not collide, and the axis
// names of a panel.
std::string panel_axes(const GridDrawing& d, const Panel& p, double left, double top, double width,
                       double height) {
  const double s = d.layout.s, bottom = top + height;
  const GridExtent& g = d.grid;
  std::string out;
  const int step = std::max(1, static_cast<int>(std::ceil(30.0 / s)));
  for (int i = 0; i <= g.n[p.h]; i += step) {
    const double x = left + s * i;
    out += "<line x1=\"" + px(x) + "\" y1=\"" + px(bottom) + "\" x2=\"" + px(x) + "\" y2=\"" +
           px(bottom + 4) + "\" stroke=\"#333333\"/>\n";
    out += text(x, bottom + 14, detail::short_number(g.origin[p.h] + g.side * (g.imin[p.h] + i)),
                "text-anchor=\"middle\" font-size=\"9\"");
  }
  for (int j = 0; j <= g.n[p.v]; j += step) {
    const double y = bottom - s * j;
    out += "<line x1=\"" + px(left - 4) + "\" y1=\"" + px(y) + "\" x2=\"" + px(left) + "\" y2=\"" +
           px(y) + "\" stroke=\"#333333\"/>\n";
    out += text(left - 6, y + 3, detail::short_number(g.origin[p.v] + g.side * (g.imin[p.v] + j)),
                "text-anchor=\"end\" font-size=\"9\"");
  }
  out += text(left + width / 2, bottom + 28, std::string(1, kAxisNames[p.h]) + " (m)",
              "text-anchor=\"middle\" font-size=\"11\"");
  out += text(0, 0, std::string(1, kAxisNames[p.v]) + " (m)",
              "text-anchor=\"middle\" font-size=\"11\" transform=\"translate(" + px(left - 36) +
                  "," + px(top + height / 2) + ") rotate(-90)\"");
  return out;
}

// One panel with its left edge at `left`.
std::string panel_svg(const GridDrawing& d, const Panel& p, double left) {
  const double s = d.layout.s;
  const GridExtent& g = d.grid;
  const double width = s * g.n[p.h], height = s * g.n[p.v];
  const double top = d.layout.top, bottom = top + height;
  auto cx = [&](int i) { return left + s * (i - g.imin[p.h]); };        // left edge of index i
  auto cy = [&](int j) { return bottom - s * (j - g.imin[p.v] + 1); };  // top edge of index j

  std::string out = "<g data-panel=\"" + std::string(p.name).substr(0, 2) + "\">\n";
  out += text(
      left, top - 10,
      std::string(p.name) + ", " + (d.use_min ? "min" : "max") + " over " + kAxisNames[p.hidden],
      "font-size=\"12\" font-weight=\"bold\"");
  out += "<rect x=\"" + px(left) + "\" y=\"" + px(top) + "\" width=\"" + px(width) +
         "\" height=\"" + px(height) + "\" fill=\"#f2f2f2\" stroke=\"#bbbbbb\"/>\n";
  for (const auto& [key, cell] : project(d, p)) {
    out += cell_svg(d, p, key, cell, cx(key.first), cy(key.second));
  }
  if (d.plot.highlight) {
    const Eigen::Vector3i& i = d.map.cuboids[static_cast<std::size_t>(*d.plot.highlight)].index;
    out += "<rect data-kind=\"highlight\" x=\"" + px(cx(i[p.h])) + "\" y=\"" + px(cy(i[p.v])) +
           "\" width=\"" + px(s) + "\" height=\"" + px(s) +
           "\" fill=\"none\" stroke=\"#d62728\" stroke-width=\"2.5\"/>\n";
  }
  out += panel_axes(d, p, left, top, width, height);
  return out + "</g>\n";
}

// Where the colour bar goes: x0..x1 at height y, h tall.
struct BarBox {
  double x0, x1, y, h;
};

BarBox bar_box(const GridDrawing& d) {
  return {60, std::min(d.plot.width * 0.55, 460.0), d.layout.bar_y, 12};
}

// The colour bar with its ticks and its label.
std::string colour_bar(const GridDrawing& d) {
  const auto [bx0, bx1, by, bh] = bar_box(d);
  const Scale& scale = d.colour.scale;
  std::string out = "<g data-kind=\"colour-bar\">\n";
  constexpr int kSteps = 64;
  for (int i = 0; i < kSteps; ++i) {
    out += "<rect x=\"" + px(bx0 + (bx1 - bx0) * i / kSteps) + "\" y=\"" + px(by) + "\" width=\"" +
           px((bx1 - bx0) / kSteps + 0.6) + "\" height=\"" + px(bh) + "\" fill=\"" +
           detail::viridis((i + 0.5) / kSteps) + "\"/>\n";
  }
  out += "<rect x=\"" + px(bx0) + "\" y=\"" + px(by) + "\" width=\"" + px(bx1 - bx0) +
         "\" height=\"" + px(bh) + "\" fill=\"none\" stroke=\"#333333\"/>\n";
  if (d.colour.any_finite) {
    for (double v : bar_ticks(scale)) {
      const double x = bx0 + (bx1 - bx0) * scale(v);
      out += "<line x1=\"" + px(x) + "\" y1=\"" + px(by + bh) + "\" x2=\"" + px(x) + "\" y2=\"" +
             px(by + bh + 4) + "\" stroke=\"#333333\"/>\n";
      out +=
          text(x, by + bh + 15, detail::short_number(v), "text-anchor=\"middle\" font-size=\"9\"");
    }
  }
  const CuboidValues& values = d.plot.values;
  out += text(bx0, by - 6,
              values.label + (values.unit.empty() ? "" : " (" + values.unit + ")") +
                  (scale.log ? ", log scale" : ""),
              "font-size=\"11\"");
  return out + "</g>\n";
}

// The legend of the special cells, right of the colour bar.
std::string special_cells_legend(const GridDrawing& d) {
  const BarBox bar = bar_box(d);
  std::string out = "<g data-kind=\"legend\" font-size=\"10\">\n";
  double lx = bar.x1 + 30, ly = bar.y - 8;
  out += "<rect x=\"" + px(lx) + "\" y=\"" + px(ly) +
         "\" width=\"12\" height=\"12\" fill=\"#f2f2f2\" stroke=\"#bbbbbb\"/>";
  out += text(lx + 18, ly + 10, "not reached by any sample");
  ly += 18;
  out += "<rect x=\"" + px(lx) + "\" y=\"" + px(ly) +
         "\" width=\"12\" height=\"12\" fill=\"url(#gp-hatch)\" stroke=\"#bbbbbb\"/>";
  out += text(lx + 18, ly + 10, "no finite value");
  if (d.plot.highlight) {
    ly += 18;
    out += "<rect x=\"" + px(lx) + "\" y=\"" + px(ly) +
           "\" width=\"12\" height=\"12\" fill=\"none\" stroke=\"#d62728\" stroke-width=\"2.5\"/>";
    out += text(lx + 18, ly + 10, "cuboid " + std::to_string(*d.plot.highlight));
  }
  return out + "</g>\n";
}

std::string grid_note(const GridDrawing& d) {
  std::string note = std::to_string(d.map.cuboids.size()) + " cuboids of " +
                     detail::short_number(d.grid.side) +
                     " m side; the tooltip of a cell lists all cuboids behind it.";
  if (d.colour.non_finite) {
    note += " " + std::to_string(d.colour.non_finite) + " cuboids without a finite value.";
  }
  return text(20, d.plot.height - 10, note, "data-kind=\"note\" font-size=\"10\" fill=\"#444444\"");
}

}  // namespace

CuboidValues map_cuboid_values(const SafetyMap& map, int direction, MapFigure figure,
                               Statistic stat) {
  check_direction(map, direction);
  CuboidValues out;
  const int D = map.num_directions();
  for (std::size_t c = 0; c < map.cuboids.size(); ++c) {
    const DirectionSummary& s =
        map.summaries[c * static_cast<std::size_t>(D) + static_cast<std::size_t>(direction)];
    const Stats& figure_stats = figure == MapFigure::kReflectedMass ? s.reflected_mass_kg
                                : figure == MapFigure::kOmegaZero   ? s.omega_zero_mps
                                                                    : s.omega_free_mps;
    out.values.push_back(pick(figure_stats, stat));
  }
  const char* name = figure == MapFigure::kReflectedMass ? "reflected mass"
                     : figure == MapFigure::kOmegaZero   ? "max velocity (omega zero)"
                                                         : "max velocity (omega free)";
  out.label = std::string(stat_name(stat)) + " " + name + ", u = " +
              direction_label(map.params.directions[static_cast<std::size_t>(direction)]);
  out.unit = figure == MapFigure::kReflectedMass ? "kg" : "m/s";
  return out;
}

CuboidValues allowed_velocity_values(const SafetyMap& map, const PayloadMapResult& result,
                                     int direction, std::string_view point, std::string_view region,
                                     Statistic stat) {
  check_direction(map, direction);
  CuboidValues out;
  out.values.assign(map.cuboids.size(), std::numeric_limits<double>::quiet_NaN());
  bool found = false;
  for (const PayloadCell& cell : result.cells) {
    if (cell.direction != direction || cell.cuboid < 0 ||
        cell.cuboid >= static_cast<int>(map.cuboids.size())) {
      continue;
    }
    for (const PointSummary& p : cell.points) {
      if (p.name != point) continue;
      for (const RegionSummary& r : p.regions) {
        if (r.region != region) continue;
        out.values[static_cast<std::size_t>(cell.cuboid)] = pick(r.allowed_velocity_mps, stat);
        found = true;
      }
    }
  }
  if (!found) {
    throw InvalidInput("the payload result has no point '" + std::string(point) +
                       "' with region '" + std::string(region) + "' in direction " +
                       std::to_string(direction));
  }
  out.label = std::string(stat_name(stat)) + " allowed velocity, " +
              std::string(body_region(region).title) + ", " + std::string(point) + ", u = " +
              direction_label(map.params.directions[static_cast<std::size_t>(direction)]);
  out.unit = "m/s";
  return out;
}

std::string grid_projections_svg(const SafetyMap& map, const GridPlot& plot) {
  check_grid_plot(map, plot);
  const double W = plot.width, H = plot.height;
  const std::string unit = plot.values.unit.empty() ? "" : " " + plot.values.unit;
  const bool use_min = plot.reduce == Reduce::kMin;
  const ColourFit colour = fit_colour_scale(plot.values.values, plot.scale);

  const std::string reduction = reduction_sentence(use_min);
  std::string out =
      detail::svg_begin(plot.width, plot.height, plot.title,
                        "Projections XY, XZ and YZ of the Safety Map cuboid grid coloured by " +
                            plot.values.label + unit + ". " + reduction);
  out +=
      "<defs><pattern id=\"gp-hatch\" width=\"6\" height=\"6\" patternUnits=\"userSpaceOnUse\" "
      "patternTransform=\"rotate(45)\"><rect width=\"6\" height=\"6\" fill=\"#ffffff\"/>"
      "<line x1=\"0\" y1=\"0\" x2=\"0\" y2=\"6\" stroke=\"#999999\" stroke-width=\"2\"/>"
      "</pattern></defs>\n";
  out += text(20, 26, plot.title, "font-size=\"16\" font-weight=\"bold\"");
  const double header = plot.subtitle.empty() ? 46 : 62;  // baseline of the reduction sentence
  if (!plot.subtitle.empty())
    out += text(20, 46, plot.subtitle, "font-size=\"12\" fill=\"#444444\"");
  out += text(20, header, reduction, "font-size=\"11\" fill=\"#444444\"");
  if (map.cuboids.empty()) {
    out += text(W / 2, H / 2, "No cuboids in the map",
                "text-anchor=\"middle\" font-size=\"14\" fill=\"#888888\"");
    return out + "</svg>\n";
  }

  const GridExtent grid = grid_extent(map);
  const GridDrawing d{map, plot, unit, use_min, colour, grid, grid_layout(W, H, header, grid.n)};
  double left = d.layout.left0;
  for (const Panel& p : kPanels) {
    left += kPanelLeft;
    out += panel_svg(d, p, left);
    const double width = d.layout.s * grid.n[p.h];
    left = left + width + kPanelGap;
  }
  out += colour_bar(d);
  out += special_cells_legend(d);
  out += grid_note(d);
  return out + "</svg>\n";
}

}  // namespace safetymap::exporting
