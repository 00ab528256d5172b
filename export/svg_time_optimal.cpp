// A time-optimal timing drawn (export/svg.hpp): the checked points' speeds against their permitted
// speeds along t, and s-dot against each of its bounds along s.
#include <algorithm>
#include <cmath>
#include <limits>

#include "core/common/error.hpp"
#include "core/common/number_text.hpp"
#include "export/svg.hpp"
#include "export/svg_util.hpp"

namespace safetymap::exporting {
namespace {

using detail::escape;
using detail::px;
using detail::short_number;
using detail::text;

void check_series(const std::vector<double>& series, std::size_t n, const std::string& what) {
  if (series.size() != n) {
    throw InvalidInput("time-optimal plot: " + what + " has " + std::to_string(series.size()) +
                       " values for " + std::to_string(n) + " grid points");
  }
}

void check_plot(const TimeOptimalPlot& plot) {
  if (plot.width < 200 || plot.width > 10000 || plot.panel_height < 80 ||
      plot.panel_height > 2000) {
    throw InvalidInput("time-optimal plot: width " + std::to_string(plot.width) +
                       " or panel height " + std::to_string(plot.panel_height) +
                       " outside [200, 10000] and [80, 2000]");
  }
  const std::size_t n = plot.s.size();
  if (n < 2) throw InvalidInput("time-optimal plot: fewer than 2 grid points");
  check_series(plot.t_s, n, "t_s");
  check_series(plot.sdot, n, "sdot");
  check_series(plot.joint_sdot_bound, n, "the joint velocity bound");
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isfinite(plot.s[k]) || !std::isfinite(plot.t_s[k]) ||
        (k > 0 && (plot.s[k] < plot.s[k - 1] || plot.t_s[k] < plot.t_s[k - 1]))) {
      throw InvalidInput("time-optimal plot: grid point " + std::to_string(k) +
                         " has s or t not finite or going back");
    }
    if (!(plot.sdot[k] >= 0.0) || !std::isfinite(plot.sdot[k])) {
      throw InvalidInput("time-optimal plot: sdot at grid point " + std::to_string(k) +
                         " is negative or not finite");
    }
  }
  for (const TimingCurve& c : plot.points) {
    check_series(c.speed_mps, n, "the speed of point '" + c.point + "'");
    check_series(c.permitted_mps, n, "the permitted speed of point '" + c.point + "'");
    check_series(c.sdot_bound, n, "the s-dot bound of point '" + c.point + "'");
  }
}

double nice_top(double value) {
  if (!(value > 0.0) || !std::isfinite(value)) return 1.0;
  const double decade = std::pow(10.0, std::floor(std::log10(value)));
  for (double f : {1.0, 2.0, 5.0, 10.0}) {
    if (value <= f * decade) return f * decade;
  }
  return 10.0 * decade;
}

// ys against xs as polylines, broken where a value is not finite (no motion, no bound): each
// carries its exact numbers in data-values ("x,y x,y ...", the shortest text that reads back
// exactly) and its pixels in points.
template <class ToX, class ToY>
void polylines(std::string& out, const std::string& attributes, const std::vector<double>& xs,
               const std::vector<double>& ys, ToX x_px, ToY y_px) {
  std::string values, pixels;
  auto flush = [&] {
    if (!values.empty()) {
      out += "<polyline " + attributes + " fill=\"none\" stroke-width=\"1.5\" data-values=\"" +
             values + "\" points=\"" + pixels + "\"/>\n";
    }
    values.clear();
    pixels.clear();
  };
  for (std::size_t k = 0; k < xs.size(); ++k) {
    if (!std::isfinite(ys[k])) {
      flush();
      continue;
    }
    values += (values.empty() ? "" : " ") + number_text(xs[k]) + "," + number_text(ys[k]);
    pixels += (pixels.empty() ? "" : " ") + px(x_px(xs[k])) + "," + px(y_px(ys[k]));
  }
  flush();
}

// The points that are not a link's, one curve per link that limits somewhere (at each grid
// point, its point with the smallest s-dot bound), and the links that never limit.
struct GroupedCurves {
  std::vector<TimingCurve> own, links;
  std::vector<int> limiting_at;  // per curve of `links`: the grid points where it limits
  std::vector<std::string> quiet;
};

GroupedCurves group_links(const TimeOptimalPlot& plot) {
  const std::size_t n = plot.s.size();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  GroupedCurves out;
  for (const TimingCurve& c : plot.points) {
    if (c.link.empty()) out.own.push_back(c);
  }
  // At each grid point, the curve with the smallest s-dot bound limits.
  const detail::LinkGroups groups =
      detail::group_by_link(plot.points, n, [&](std::size_t k) -> const std::string* {
        double smallest = std::numeric_limits<double>::infinity();
        const std::string* owner = nullptr;
        for (const TimingCurve& c : plot.points) {
          if (std::isfinite(c.sdot_bound[k]) && c.sdot_bound[k] < smallest) {
            smallest = c.sdot_bound[k];
            owner = &c.link;
          }
        }
        return owner;
      });
  const std::vector<std::string>& names = groups.links;
  const std::vector<std::vector<std::size_t>>& members = groups.members;
  const std::vector<int>& limiting = groups.limiting_at;
  for (std::size_t l = 0; l < names.size(); ++l) {
    if (limiting[l] == 0) {
      out.quiet.push_back(names[l]);
      continue;
    }
    TimingCurve envelope;
    envelope.point = names[l];
    envelope.regions = plot.points[members[l].front()].regions;
    for (std::size_t k = 0; k < n; ++k) {
      const TimingCurve* best = nullptr;
      for (std::size_t p : members[l]) {
        const TimingCurve& c = plot.points[p];
        if (std::isfinite(c.sdot_bound[k]) &&
            (best == nullptr || c.sdot_bound[k] < best->sdot_bound[k])) {
          best = &c;
        }
      }
      envelope.speed_mps.push_back(best ? best->speed_mps[k] : nan);
      envelope.permitted_mps.push_back(best ? best->permitted_mps[k] : nan);
      envelope.sdot_bound.push_back(best ? best->sdot_bound[k] : nan);
    }
    out.links.push_back(std::move(envelope));
    out.limiting_at.push_back(limiting[l]);
  }
  return out;
}

}  // namespace

std::string time_optimal_svg(const TimeOptimalPlot& plot) {
  check_plot(plot);
  const GroupedCurves groups = group_links(plot);
  const double left = 70, right = 20, top = 56, gap = 60;
  const double bottom = groups.quiet.empty() ? 40 : 58;
  const double panel = plot.panel_height;
  const std::size_t panels = 2 + groups.links.size();
  const int height =
      static_cast<int>(top + static_cast<double>(panels) * (panel + gap) - gap + bottom);
  const double inner = plot.width - left - right;
  const std::size_t n = plot.s.size();

  std::string out = detail::svg_begin(plot.width, height, plot.title,
                                      "The time-optimal timing: each checked point's speed against "
                                      "its ISO/TS 15066 permitted speed along t, and s-dot against "
                                      "each of its bounds along s");
  out += text(left, 20, plot.title, "font-size=\"15\" font-weight=\"bold\"");
  out += text(left, 38, plot.subtitle, "fill=\"#444444\"");

  auto frame = [&](double y0, const std::string& label, double low, double high,
                   const std::string& axis, double y_top) {
    out += "<rect x=\"" + px(left) + "\" y=\"" + px(y0) + "\" width=\"" + px(inner) +
           "\" height=\"" + px(panel) + "\" fill=\"none\" stroke=\"#999999\"/>\n";
    for (int i = 0; i <= 4; ++i) {
      out += text(left - 6, y0 + panel - panel * i / 4.0 + 4, short_number(y_top * i / 4.0),
                  "text-anchor=\"end\"");
    }
    out += text(16, y0 + panel / 2, label,
                "transform=\"rotate(-90 16 " + px(y0 + panel / 2) + ")\" text-anchor=\"middle\"");
    for (int i = 0; i <= 5; ++i) {
      out += text(left + inner * i / 5.0, y0 + panel + 16, short_number(low + (high - low) * i / 5),
                  "text-anchor=\"middle\"");
    }
    out += text(left + inner / 2, y0 + panel + 32, axis, "text-anchor=\"middle\"");
  };

  // Panel 1: speed (solid) and permitted speed (dashed) of every point that is not a link's
  // along t; then one panel per limiting link, its binding point's.
  const double t0 = plot.t_s.front(), t1 = plot.t_s.back();
  const double t_span = t1 > t0 ? t1 - t0 : 1.0;
  auto speed_panel = [&](double y0, const std::vector<TimingCurve>& curves, int first_colour,
                         const std::string& opening) {
    double largest = 0.0;
    for (const TimingCurve& c : curves) {
      for (std::size_t k = 0; k < n; ++k) {
        if (std::isfinite(c.speed_mps[k])) largest = std::max(largest, c.speed_mps[k]);
        if (std::isfinite(c.permitted_mps[k])) largest = std::max(largest, c.permitted_mps[k]);
      }
    }
    const double v_top = nice_top(largest * 1.05);
    auto x = [&](double t) { return left + (t - t0) / t_span * inner; };
    auto y = [&](double v) { return y0 + panel - std::min(v, v_top) / v_top * panel; };
    out += opening;
    frame(y0, "m/s", t0, t0 + t_span, "time (s)", v_top);
    for (std::size_t p = 0; p < curves.size(); ++p) {
      const TimingCurve& c = curves[p];
      const std::string colour = detail::curve_colour(first_colour + static_cast<int>(p));
      const std::string name = escape(c.point);
      out += text(left + 6, y0 + 14 + 14 * static_cast<double>(p),
                  c.point + (c.regions.empty() ? "" : " (" + c.regions + ")"),
                  "fill=\"" + colour + "\"");
      polylines(out, "class=\"speed\" data-point=\"" + name + "\" stroke=\"" + colour + "\"",
                plot.t_s, c.speed_mps, x, y);
      polylines(out,
                "class=\"permitted\" data-point=\"" + name + "\" stroke=\"" + colour +
                    "\" stroke-dasharray=\"6 3\"",
                plot.t_s, c.permitted_mps, x, y);
    }
  };
  speed_panel(top, groups.own, 0, "<g data-panel=\"speed\">\n");
  out += "</g>\n";
  for (std::size_t l = 0; l < groups.links.size(); ++l) {
    const double y0 = top + static_cast<double>(1 + l) * (panel + gap);
    const int colour = static_cast<int>(groups.own.size() + l);
    speed_panel(y0, {groups.links[l]}, colour,
                "<g data-panel=\"link\" data-link=\"" + escape(groups.links[l].point) +
                    "\" data-limiting=\"" + std::to_string(groups.limiting_at[l]) + "\">\n");
    out += text(left + 6, y0 + 28,
                "link " + groups.links[l].point +
                    ": its point with the smallest s-dot bound; "
                    "the smallest of all points at " +
                    std::to_string(groups.limiting_at[l]) + " of " + std::to_string(n) +
                    " grid points",
                "fill=\"#444444\"");
    out += "</g>\n";
  }

  // Panel 2: s-dot (solid) against the bound of each point (dashed) and of the joint
  // velocities (dotted) along s. Bounds above the axis (a point that barely moves) are drawn at
  // its top.
  {
    const double y0 = top + static_cast<double>(panels - 1) * (panel + gap);
    const double s0 = plot.s.front(), s1 = plot.s.back();
    const double span = s1 > s0 ? s1 - s0 : 1.0;
    double largest = 0.0;
    for (double v : plot.sdot) largest = std::max(largest, v);
    const double v_top = nice_top(largest * 1.5);
    auto x = [&](double s) { return left + (s - s0) / span * inner; };
    auto y = [&](double v) { return y0 + panel - std::min(v, v_top) / v_top * panel; };
    out += "<g data-panel=\"sdot\">\n";
    frame(y0, "s-dot", s0, s0 + span, "s (the input's time, s)", v_top);
    polylines(out, "class=\"sdot\" stroke=\"#000000\"", plot.s, plot.sdot, x, y);
    polylines(out, "class=\"joint-bound\" stroke=\"#7f7f7f\" stroke-dasharray=\"2 2\"", plot.s,
              plot.joint_sdot_bound, x, y);
    std::vector<TimingCurve> bounded = groups.own;
    bounded.insert(bounded.end(), groups.links.begin(), groups.links.end());
    for (std::size_t p = 0; p < bounded.size(); ++p) {
      const TimingCurve& c = bounded[p];
      const std::string colour = detail::curve_colour(static_cast<int>(p));
      polylines(out,
                "class=\"point-bound\" data-point=\"" + escape(c.point) + "\" stroke=\"" + colour +
                    "\" stroke-dasharray=\"6 3\"",
                plot.s, c.sdot_bound, x, y);
    }
    out += text(left + 6, y0 + 14,
                "s-dot (solid black), joint velocity bound (dotted grey), each point's bound "
                "(dashed, its colour)",
                "fill=\"#444444\"");
    out += "</g>\n";
  }
  if (!groups.quiet.empty()) {
    std::string names;
    for (const std::string& l : groups.quiet) names += (names.empty() ? "" : ", ") + l;
    out += text(left, height - 10, "links that never limit (not drawn): " + names,
                "class=\"quiet-links\" fill=\"#444444\"");
  }
  out += text(plot.width - right, 20, "speed (solid), permitted speed (dashed)",
              "fill=\"#444444\" text-anchor=\"end\"");
  out += "</svg>\n";
  return out;
}

}  // namespace safetymap::exporting
