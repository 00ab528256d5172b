// The Safety Map figure of one cuboid and direction (paper Fig. 2, lower row).
#include <algorithm>
#include <cmath>
#include <limits>

#include "core/common/error.hpp"
#include "export/csv_json.hpp"
#include "export/svg.hpp"
#include "export/svg_util.hpp"

namespace safetymap::exporting {
namespace {

using detail::escape;
using detail::px;
using detail::text;

constexpr int kMarkerShapes = 7;
constexpr const char* kDashes[] = {"none", "7,4", "2,3", "9,3,2,3", "4,2", "12,4"};

// One marker of shape s (circle, square, triangle up, diamond, triangle down, cross, plus).
std::string marker(int shape, double x, double y, double r) {
  auto pt = [](double a, double b) { return px(a) + "," + px(b); };
  switch (shape % kMarkerShapes) {
    case 0:
      return "<circle cx=\"" + px(x) + "\" cy=\"" + px(y) + "\" r=\"" + px(r) + "\"/>";
    case 1:
      return "<rect x=\"" + px(x - 0.85 * r) + "\" y=\"" + px(y - 0.85 * r) + "\" width=\"" +
             px(1.7 * r) + "\" height=\"" + px(1.7 * r) + "\"/>";
    case 2:
      return "<path d=\"M" + pt(x, y - 1.15 * r) + "L" + pt(x + r, y + 0.75 * r) + "L" +
             pt(x - r, y + 0.75 * r) + "Z\"/>";
    case 3:
      return "<path d=\"M" + pt(x, y - 1.2 * r) + "L" + pt(x + r, y) + "L" + pt(x, y + 1.2 * r) +
             "L" + pt(x - r, y) + "Z\"/>";
    case 4:
      return "<path d=\"M" + pt(x, y + 1.15 * r) + "L" + pt(x + r, y - 0.75 * r) + "L" +
             pt(x - r, y - 0.75 * r) + "Z\"/>";
    case 5:
      return "<path fill=\"none\" stroke-width=\"1.4\" d=\"M" + pt(x - r, y - r) + "L" +
             pt(x + r, y + r) + "M" + pt(x - r, y + r) + "L" + pt(x + r, y - r) + "\"/>";
    default:
      return "<path fill=\"none\" stroke-width=\"1.4\" d=\"M" + pt(x - 1.2 * r, y) + "L" +
             pt(x + 1.2 * r, y) + "M" + pt(x, y - 1.2 * r) + "L" + pt(x, y + 1.2 * r) + "\"/>";
  }
}

bool valid(double m, double v) {
  return std::isfinite(m) && std::isfinite(v) && m > 0 && v > 0;
}

void check_range(const std::optional<std::array<double, 2>>& r, const char* field) {
  if (r && !((*r)[0] > 0 && std::isfinite((*r)[1]) && (*r)[0] <= (*r)[1])) {
    throw InvalidInput(std::string(field) + " = [" + format_number((*r)[0]) + ", " +
                       format_number((*r)[1]) + "] must be positive, finite and ordered");
  }
}

struct Curve {
  const BodyRegion* region = nullptr;
  std::optional<PressureContact> contact;
  bool permitted = true;
  BindingLimit binding = BindingLimit::kForce;
  double force_n = 0.0;                       // the binding force: F or p A
  std::vector<std::array<double, 2>> points;  // (mass, velocity)
};

// "Chest: force 280 N" or "Chest, sternum 0.5 cm^2: pressure 120 N".
std::string curve_label(const Curve& c) {
  std::string label(c.region->title);
  if (c.contact) {
    label += ", " + c.contact->location + " " + detail::short_number(c.contact->contact_area_cm2) +
             " cm^2";
  }
  return label + ": " + std::string(to_string(c.binding)) + " " + detail::short_number(c.force_n) +
         " N";
}

// Decade grid lines, ticks and labels of one log axis (x: horizontal).
std::string log_axis(const detail::LogAxis& a, bool x, double other_lo, double other_hi) {
  std::string out = std::string("<g data-axis=\"") + (x ? "x" : "y") + "\">\n";
  const int span = a.hi - a.lo;
  const int step = std::max(1, static_cast<int>(std::ceil(span / 8.0)));
  auto line = [&](double p, double from, double to, const char* attrs) {
    return x ? "<line x1=\"" + px(p) + "\" y1=\"" + px(from) + "\" x2=\"" + px(p) + "\" y2=\"" +
                   px(to) + "\" " + attrs + "/>\n"
             : "<line x1=\"" + px(from) + "\" y1=\"" + px(p) + "\" x2=\"" + px(to) + "\" y2=\"" +
                   px(p) + "\" " + attrs + "/>\n";
  };
  if (span <= 5) {  // minor grid at 2..9 x 10^k
    for (int k = a.lo; k < a.hi; ++k) {
      for (int m = 2; m <= 9; ++m) {
        const double v = m * std::pow(10.0, k), p = a(v);
        out += line(p, other_lo, other_hi, "stroke=\"#eeeeee\"");
        if (span > 2 || (m != 2 && m != 5)) continue;  // short axes: label 2 and 5 as well
        out += x ? text(p, other_lo + 17, detail::short_number(v),
                        "text-anchor=\"middle\" fill=\"#555555\"")
                 : text(other_lo - 8, p + 4, detail::short_number(v),
                        "text-anchor=\"end\" fill=\"#555555\"");
      }
    }
  }
  for (int k = a.lo; k <= a.hi; ++k) {
    const double p = a(std::pow(10.0, k));
    out += line(p, other_lo, other_hi, "stroke=\"#cccccc\"");
    const std::string tick =
        "class=\"tick\" data-log10=\"" + std::to_string(k) + "\" stroke=\"#333333\"";
    out += x ? line(p, other_lo, other_lo + 5, tick.c_str())
             : line(p, other_lo, other_lo - 5, tick.c_str());
    if ((k - a.lo) % step != 0) continue;
    out += x ? text(p, other_lo + 17, detail::decade_label(k), "text-anchor=\"middle\"", true)
             : text(other_lo - 8, p + 4, detail::decade_label(k), "text-anchor=\"end\"", true);
  }
  return out + "</g>\n";
}

// The plot area (pixels): x0..x1 left to right, y0..y1 top to bottom; the legend is on the right.
struct Frame {
  double W, H, x0, x1, y0, y1;
};

Frame frame_of(const SafetyMapPlot& plot) {
  const double W = plot.width, H = plot.height;
  return {W, H, 78, W - 232, 66, H - 74};
}

void check_plot(const SafetyMapPlot& plot) {
  if (plot.width < 400 || plot.height < 300 || plot.width > 10000 || plot.height > 10000) {
    throw InvalidInput("figure size " + std::to_string(plot.width) + " x " +
                       std::to_string(plot.height) +
                       " must be between 400 x 300 and 10000 x 10000");
  }
  for (const Series& s : plot.series) {
    if (s.mass_kg.size() != s.velocity_mps.size()) {
      throw InvalidInput("series '" + s.name + "' has " + std::to_string(s.mass_kg.size()) +
                         " masses but " + std::to_string(s.velocity_mps.size()) + " velocities");
    }
  }
  check_range(plot.mass_range_kg, "mass_range_kg");
  check_range(plot.velocity_range_mps, "velocity_range_mps");
}

// The ranges of mass and velocity the axes must show.
struct Extent {
  double m_lo, m_hi, v_lo, v_hi;
  bool have_data;  // some point a log-log plot can show
};

// The extent of the points that a log-log plot can show, the mass range replaced by the one
// asked for (or a default without data).
Extent data_extent(const SafetyMapPlot& plot) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  Extent e{kInf, 0, kInf, 0, false};
  for (const Series& s : plot.series) {
    for (std::size_t k = 0; k < s.mass_kg.size(); ++k) {
      if (!valid(s.mass_kg[k], s.velocity_mps[k])) continue;
      e.m_lo = std::min(e.m_lo, s.mass_kg[k]);
      e.m_hi = std::max(e.m_hi, s.mass_kg[k]);
      e.v_lo = std::min(e.v_lo, s.velocity_mps[k]);
      e.v_hi = std::max(e.v_hi, s.velocity_mps[k]);
    }
  }
  e.have_data = e.m_hi > 0;
  if (plot.mass_range_kg) {
    e.m_lo = (*plot.mass_range_kg)[0];
    e.m_hi = (*plot.mass_range_kg)[1];
  } else if (!e.have_data) {
    e.m_lo = 0.1;
    e.m_hi = 100;
  }
  return e;
}

// ISO/TS 15066 curves over the whole mass axis (log-spaced masses); without a velocity range
// asked for, the velocity extent grows to take them in.
std::vector<Curve> iso_curves(const SafetyMapPlot& plot, const detail::LogAxis& xa, Extent& e) {
  std::vector<Curve> curves;
  std::vector<std::pair<std::string, std::optional<PressureContact>>> wanted;
  for (const std::string& name : plot.iso_regions) wanted.emplace_back(name, std::nullopt);
  for (const PressureContact& contact : plot.contacts) {
    wanted.emplace_back(region_of_location(contact.location).name, contact);
  }
  for (const auto& [name, contact] : wanted) {
    Curve c;
    c.region = &body_region(name);
    c.contact = contact;
    const SafeVelocity at_unit_mass = safe_velocity(1.0, name, plot.contact, contact);
    c.binding = at_unit_mass.binding;  // the same for every mass
    c.force_n = at_unit_mass.force_limit_n;
    constexpr int kSteps = 160;
    for (int i = 0; i <= kSteps; ++i) {
      const double m = std::pow(10.0, xa.lo + (xa.hi - xa.lo) * i / double(kSteps));
      const SafeVelocity sv = safe_velocity(m, name, plot.contact, contact);
      c.permitted = sv.permitted;
      if (!sv.permitted) break;
      c.points.push_back({m, sv.v_max_m_per_s});
      if (!plot.velocity_range_mps) {
        e.v_lo = std::min(e.v_lo, sv.v_max_m_per_s);
        e.v_hi = std::max(e.v_hi, sv.v_max_m_per_s);
      }
    }
    curves.push_back(std::move(c));
  }
  return curves;
}

// The velocity axis: the range asked for, else the extent (or a default when it is empty).
detail::LogAxis velocity_axis(const SafetyMapPlot& plot, Extent e, const Frame& f) {
  if (plot.velocity_range_mps) {
    e.v_lo = (*plot.velocity_range_mps)[0];
    e.v_hi = (*plot.velocity_range_mps)[1];
  } else if (!(e.v_hi > 0)) {
    e.v_lo = 0.01;
    e.v_hi = 10;
  }
  return detail::decades(e.v_lo, e.v_hi, f.y1, f.y0);
}

std::string contact_name(const SafetyMapPlot& plot) {
  return plot.contact == ContactType::kTransient ? "transient" : "quasi-static";
}

// The document's opening: description, clip path of the plot area, title and subtitle.
std::string document_begin(const SafetyMapPlot& plot, const std::vector<Curve>& curves,
                           const Frame& f) {
  std::string desc =
      "Safety Map: reflected mass (kg) against maximum velocity (m/s), log-log. Series:";
  for (const Series& s : plot.series) desc += " " + s.name + ";";
  desc += " ISO/TS 15066 " + contact_name(plot) + " limits:";
  for (const Curve& c : curves) desc += " " + std::string(c.region->name) + ";";
  std::string out = detail::svg_begin(plot.width, plot.height, plot.title, desc);
  out += "<defs><clipPath id=\"sm-plot-area\"><rect x=\"" + px(f.x0) + "\" y=\"" + px(f.y0) +
         "\" width=\"" + px(f.x1 - f.x0) + "\" height=\"" + px(f.y1 - f.y0) +
         "\"/></clipPath></defs>\n";
  out += text(f.x0, 26, plot.title, "font-size=\"16\" font-weight=\"bold\"");
  out += text(f.x0, 46, plot.subtitle, "font-size=\"12\" fill=\"#444444\"");
  return out;
}

// Both log axes, the frame of the plot area and the axis titles.
std::string axes(const detail::LogAxis& xa, const detail::LogAxis& ya, const Frame& f) {
  std::string out = log_axis(xa, true, f.y1, f.y0);
  out += log_axis(ya, false, f.x0, f.x1);
  out += "<rect x=\"" + px(f.x0) + "\" y=\"" + px(f.y0) + "\" width=\"" + px(f.x1 - f.x0) +
         "\" height=\"" + px(f.y1 - f.y0) + "\" fill=\"none\" stroke=\"#333333\"/>\n";
  out += text((f.x0 + f.x1) / 2, f.y1 + 40,
              "Reflected mass m<tspan dy=\"3\" font-size=\"9\">u</tspan><tspan dy=\"-3\" "
              "dx=\"4\">(kg)</tspan>",
              "text-anchor=\"middle\" font-size=\"13\"", true);
  out += text(0, 0,
              "Maximum velocity v<tspan dy=\"3\" font-size=\"9\">u</tspan><tspan dy=\"-3\" "
              "dx=\"4\">(m/s)</tspan>",
              "text-anchor=\"middle\" font-size=\"13\" transform=\"translate(24," +
                  px((f.y0 + f.y1) / 2) + ") rotate(-90)\"",
              true);
  return out;
}

// Per series: the points drawn, those that cannot be (non-finite or non-positive) and those
// outside the axes.
struct PointCounts {
  std::vector<std::int64_t> shown, invalid, outside;
};

// One group of markers per series.
std::string scatter_series(const SafetyMapPlot& plot, const detail::LogAxis& xa,
                           const detail::LogAxis& ya, PointCounts& counts) {
  counts.shown.assign(plot.series.size(), 0);
  counts.invalid.assign(plot.series.size(), 0);
  counts.outside.assign(plot.series.size(), 0);
  std::string out;
  for (std::size_t i = 0; i < plot.series.size(); ++i) {
    const Series& s = plot.series[i];
    const std::string colour = detail::series_colour(static_cast<int>(i));
    out += "<g data-series=\"" + escape(s.name) + "\" data-kind=\"scatter\" fill=\"" + colour +
           "\" stroke=\"" + colour + "\" fill-opacity=\"0.35\" stroke-width=\"0.8\">\n";
    for (std::size_t k = 0; k < s.mass_kg.size(); ++k) {
      const double m = s.mass_kg[k], v = s.velocity_mps[k];
      if (!valid(m, v)) {
        ++counts.invalid[i];
      } else if (!xa.contains(m) || !ya.contains(v)) {
        ++counts.outside[i];
      } else {
        ++counts.shown[i];
        out += marker(static_cast<int>(i), xa(m), ya(v), 3.2) + "\n";
      }
    }
    out += "</g>\n";
  }
  return out;
}

// A curve's label at its right end.
struct CurveLabel {
  double y;
  std::string text, colour;
};

// The ISO curves, and their labels at their right ends (pushed apart so they do not overlap).
std::string iso_curves_svg(const std::vector<Curve>& curves, const detail::LogAxis& xa,
                           const detail::LogAxis& ya, const Frame& f) {
  std::string out;
  std::vector<CurveLabel> labels;
  for (std::size_t i = 0; i < curves.size(); ++i) {
    const Curve& c = curves[i];
    const std::string colour = detail::curve_colour(static_cast<int>(i));
    out += "<g data-series=\"iso:" + escape(c.region->name) +
           (c.contact ? ":" + escape(c.contact->location) : std::string()) +
           "\" data-kind=\"iso-curve\" data-permitted=\"" + (c.permitted ? "true" : "false") +
           "\" data-binding=\"" + std::string(to_string(c.binding)) + "\">\n";
    if (c.permitted && !c.points.empty()) {
      std::string points;
      for (const auto& [m, v] : c.points) points += px(xa(m)) + "," + px(ya(v)) + " ";
      points.pop_back();
      out += "<polyline clip-path=\"url(#sm-plot-area)\" fill=\"none\" stroke=\"" + colour +
             "\" stroke-width=\"2\" stroke-dasharray=\"" + kDashes[i % 6] + "\" points=\"" +
             points + "\"/>\n";
      for (auto p = c.points.rbegin(); p != c.points.rend(); ++p) {
        if (ya.contains((*p)[1])) {
          labels.push_back({ya((*p)[1]) - 5, curve_label(c), colour});
          break;
        }
      }
    }
    out += "</g>\n";
  }
  std::sort(labels.begin(), labels.end(),
            [](const CurveLabel& a, const CurveLabel& b) { return a.y < b.y; });
  for (std::size_t i = 0; i < labels.size(); ++i) {
    labels[i].y = std::max(labels[i].y, i ? labels[i - 1].y + 13 : f.y0 + 12);
  }
  const double overflow = labels.empty() ? 0 : labels.back().y - (f.y1 - 4);
  out +=
      "<g data-kind=\"curve-labels\" font-size=\"11\" text-anchor=\"end\" stroke=\"#ffffff\" "
      "stroke-width=\"3\" paint-order=\"stroke\">\n";
  for (const CurveLabel& l : labels) {
    out += text(f.x1 - 5, l.y - std::max(0.0, overflow), l.text, "fill=\"" + l.colour + "\"");
  }
  out += "</g>\n";
  return out;
}

// The legend: one line per series (with its count of points drawn), then per ISO curve; what
// does not fit above the bottom of the plot area is summarised in one line.
std::string legend(const SafetyMapPlot& plot, const std::vector<Curve>& curves,
                   const PointCounts& counts, const Frame& f) {
  const double lx = f.x1 + 18;
  double ly = f.y0 + 8;
  const double max_y = f.y1;
  std::string legend = "<g data-kind=\"legend\">\n";
  legend += text(lx, ly, "Robot (one mark per sample)", "font-weight=\"bold\"");
  ly += 18;
  std::size_t left_out = 0;
  for (std::size_t i = 0; i < plot.series.size(); ++i) {
    if (ly > max_y) {
      ++left_out;
      continue;
    }
    const std::string colour = detail::series_colour(static_cast<int>(i));
    legend += "<g fill=\"" + colour + "\" stroke=\"" + colour + "\" fill-opacity=\"0.35\">" +
              marker(static_cast<int>(i), lx + 8, ly - 4, 4) + "</g>\n";
    const std::string count =
        counts.shown[i] ? "(" + std::to_string(counts.shown[i]) + ")" : "(no data)";
    legend += text(lx + 22, ly, detail::truncate(plot.series[i].name, 22) + " " + count);
    ly += 17;
  }
  if (!curves.empty()) {
    ly += 8;
    legend +=
        text(lx, ly,
             "ISO/TS 15066 v<tspan dy=\"3\" font-size=\"8\">max</tspan><tspan dy=\"-3\">(m</tspan>"
             "<tspan dy=\"3\" font-size=\"8\">R</tspan><tspan dy=\"-3\">)</tspan>",
             "font-weight=\"bold\"", true);
    ly += 14;
    legend += text(lx, ly, contact_name(plot) + " contact", "fill=\"#444444\"");
    ly += 18;
  }
  for (std::size_t i = 0; i < curves.size(); ++i) {
    if (ly > max_y) {
      ++left_out;
      continue;
    }
    const std::string colour = detail::curve_colour(static_cast<int>(i));
    const std::string title = curve_label(curves[i]);
    if (curves[i].permitted) {
      legend += "<line x1=\"" + px(lx) + "\" y1=\"" + px(ly - 4) + "\" x2=\"" + px(lx + 16) +
                "\" y2=\"" + px(ly - 4) + "\" stroke=\"" + colour + "\" stroke-width=\"2\" " +
                "stroke-dasharray=\"" + kDashes[i % 6] + "\"/>\n";
      legend += text(lx + 22, ly, detail::truncate(title, 40));
    } else {
      legend += text(lx + 22, ly,
                     detail::truncate(std::string(curves[i].region->title), 14) + ": not permitted",
                     "fill=\"#888888\"");
    }
    ly += 17;
  }
  if (left_out) legend += text(lx, ly, "+ " + std::to_string(left_out) + " more (see data)");
  return legend + "</g>\n";
}

// The note under the plot: how many points are not shown, and why.
std::string hidden_points_note(const SafetyMapPlot& plot, const PointCounts& counts,
                               const Frame& f) {
  std::int64_t n_invalid = 0, n_outside = 0;
  std::string per_series;
  for (std::size_t i = 0; i < plot.series.size(); ++i) {
    n_invalid += counts.invalid[i];
    n_outside += counts.outside[i];
    if (counts.invalid[i] + counts.outside[i] > 0 && per_series.size() < 60) {
      per_series += (per_series.empty() ? "" : ", ") + detail::truncate(plot.series[i].name, 16) +
                    " " + std::to_string(counts.invalid[i] + counts.outside[i]);
    }
  }
  std::string note;
  if (n_invalid) {
    note = "Not shown: " + std::to_string(n_invalid) +
           " samples with a non-finite or non-positive value (e.g. an unreachable direction)";
  }
  if (n_outside) {
    note += (note.empty() ? "Not shown: " : "; ") + std::to_string(n_outside) + " outside the axes";
  }
  if (!note.empty()) note += " [" + per_series + "].";
  return text(f.x0, f.H - 10, note, "data-kind=\"note\" font-size=\"10\" fill=\"#444444\"");
}

}  // namespace

std::string direction_label(const Vec3& u) {
  static const char* kAxes = "xyz";
  for (int i = 0; i < 3; ++i) {
    if (std::abs(std::abs(u[i]) - 1.0) < 1e-12 && u.norm() < 1.0 + 1e-12) {
      return std::string(u[i] > 0 ? "+" : "-") + kAxes[i];
    }
  }
  return "(" + detail::short_number(u.x()) + ", " + detail::short_number(u.y()) + ", " +
         detail::short_number(u.z()) + ")";
}

SafetyMapPlot cuboid_plot(const CuboidFigure& figure) {
  SafetyMapPlot plot;
  plot.series.push_back(figure.payload_free);
  for (const Series& point : figure.payload_points) {
    plot.series.push_back(point);
    if (plot.series.back().name == "tip") plot.series.back().name = "payload tip";
  }
  plot.iso_regions = figure.iso_regions;
  plot.contacts = figure.contacts;
  plot.contact = figure.contact;
  plot.title =
      "Safety Map, cuboid " + std::to_string(figure.cuboid) + ", u = " + figure.direction_label;
  plot.subtitle =
      figure.robot_name +
      (figure.payload_mass_kg ? ", with a " + format_number(*figure.payload_mass_kg) + " kg payload"
                              : "") +
      (figure.velocities_at_points ? "; omega free at each point" : "; omega free at the tip");
  return plot;
}

Series map_series(const SafetyMap& map, int cuboid, int direction, OmegaConstraint velocity,
                  std::string name) {
  if (cuboid < 0 || cuboid >= static_cast<int>(map.cuboids.size())) {
    throw InvalidInput("cuboid " + std::to_string(cuboid) + " does not exist; the map has " +
                       std::to_string(map.cuboids.size()) + " cuboids");
  }
  const int D = map.num_directions();
  if (direction < 0 || direction >= D) {
    throw InvalidInput("direction " + std::to_string(direction) + " does not exist; the map has " +
                       std::to_string(D) + " directions");
  }
  if (velocity == OmegaConstraint::kAxis) {
    throw InvalidInput("velocity = omega_axis is not stored in the map (omega_zero, omega_free)");
  }
  const std::vector<double>& v =
      velocity == OmegaConstraint::kZero ? map.omega_zero_mps : map.omega_free_mps;
  Series s;
  s.name = std::move(name);
  for (std::int32_t k : map.cuboids[static_cast<std::size_t>(cuboid)].samples) {
    const std::size_t at = static_cast<std::size_t>(k) * static_cast<std::size_t>(D) +
                           static_cast<std::size_t>(direction);
    s.mass_kg.push_back(map.reflected_mass_kg[at]);
    s.velocity_mps.push_back(v[at]);
  }
  return s;
}

std::string safety_map_svg(const SafetyMapPlot& plot) {
  check_plot(plot);
  const Frame f = frame_of(plot);
  Extent extent = data_extent(plot);
  const detail::LogAxis xa = detail::decades(extent.m_lo, extent.m_hi, f.x0, f.x1);
  const std::vector<Curve> curves = iso_curves(plot, xa, extent);
  const detail::LogAxis ya = velocity_axis(plot, extent, f);

  std::string out = document_begin(plot, curves, f);
  out += axes(xa, ya, f);
  PointCounts counts;
  out += scatter_series(plot, xa, ya, counts);
  out += iso_curves_svg(curves, xa, ya, f);
  if (!extent.have_data && curves.empty()) {
    out += text((f.x0 + f.x1) / 2, (f.y0 + f.y1) / 2, "No data",
                "text-anchor=\"middle\" font-size=\"14\" fill=\"#888888\"");
  }
  out += legend(plot, curves, counts, f);
  out += hidden_points_note(plot, counts, f);
  return out + "</svg>\n";
}

}  // namespace safetymap::exporting
