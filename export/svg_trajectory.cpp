// Speed against permitted speed along a trajectory (export/svg.hpp).
#include <algorithm>
#include <cmath>
#include <limits>

#include "core/common/error.hpp"
#include "export/svg.hpp"
#include "export/svg_util.hpp"

namespace safetymap::exporting {
namespace {

using detail::escape;
using detail::px;
using detail::short_number;
using detail::text;

void check_plot(const TrajectoryPlot& plot) {
  if (plot.points.empty()) throw InvalidInput("trajectory plot: no points to draw");
  if (plot.width < 200 || plot.width > 10000 || plot.panel_height < 80 ||
      plot.panel_height > 2000) {
    throw InvalidInput("trajectory plot: width " + std::to_string(plot.width) +
                       " or panel height " + std::to_string(plot.panel_height) +
                       " outside [200, 10000] and [80, 2000]");
  }
  for (const SpeedCurve& c : plot.points) {
    const std::size_t n = c.t_s.size();
    if (c.speed_mps.size() != n || c.permitted_mps.size() != n) {
      throw InvalidInput("trajectory plot: point '" + c.point + "' has series of unequal lengths");
    }
    if (n < 2)
      throw InvalidInput("trajectory plot: point '" + c.point + "' has fewer than 2 samples");
    for (std::size_t k = 0; k < n; ++k) {
      if (!std::isfinite(c.t_s[k]) || (k > 0 && c.t_s[k] < c.t_s[k - 1])) {
        throw InvalidInput("trajectory plot: time " + std::to_string(k) + " of point '" + c.point +
                           "' is not finite or goes back");
      }
      if (!(c.speed_mps[k] >= 0.0) || !std::isfinite(c.speed_mps[k])) {
        throw InvalidInput("trajectory plot: speed " + std::to_string(k) + " of point '" + c.point +
                           "' is negative or not finite");
      }
    }
  }
}

// A "nice" upper end of a linear axis from 0: 1, 2 or 5 times a power of ten.
double nice_top(double value) {
  if (!(value > 0.0)) return 1.0;
  const double decade = std::pow(10.0, std::floor(std::log10(value)));
  for (double f : {1.0, 2.0, 5.0, 10.0}) {
    if (value <= f * decade) return f * decade;
  }
  return 10.0 * decade;
}

// speed / permitted speed at sample k; 0 where the point does not move (no permitted speed).
double ratio_at(const SpeedCurve& c, std::size_t k) {
  if (!std::isfinite(c.permitted_mps[k]) || !(c.speed_mps[k] > 0.0)) return 0.0;
  return c.permitted_mps[k] > 0.0 ? c.speed_mps[k] / c.permitted_mps[k]
                                  : std::numeric_limits<double>::infinity();
}

// The points that are not a link's, then one curve per link that limits somewhere (at each
// sample, its point with the largest ratio); the links that never limit.
struct GroupedCurves {
  std::vector<SpeedCurve> panels;
  std::vector<std::string> panel_links;  // per panel: its link ("" for a point's own)
  std::vector<int> limiting_at;          // per panel: the samples where it limits (links)
  std::vector<std::string> quiet;
};

GroupedCurves group_links(const TrajectoryPlot& plot) {
  GroupedCurves out;
  for (const SpeedCurve& c : plot.points) {
    if (!c.link.empty()) continue;
    out.panels.push_back(c);
    out.panel_links.emplace_back();
    out.limiting_at.push_back(0);
  }
  // At each sample, the curve with the largest ratio limits.
  const std::size_t n = plot.points.front().t_s.size();
  const detail::LinkGroups groups =
      detail::group_by_link(plot.points, n, [&](std::size_t k) -> const std::string* {
        double largest = 0.0;
        const std::string* owner = nullptr;
        for (const SpeedCurve& c : plot.points) {
          if (ratio_at(c, k) > largest) {
            largest = ratio_at(c, k);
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
    SpeedCurve envelope;
    envelope.point = names[l];
    envelope.regions = plot.points[members[l].front()].regions;
    envelope.t_s = plot.points[members[l].front()].t_s;
    for (std::size_t k = 0; k < n; ++k) {
      const SpeedCurve* best = &plot.points[members[l].front()];
      for (std::size_t p : members[l]) {
        if (ratio_at(plot.points[p], k) > ratio_at(*best, k)) best = &plot.points[p];
      }
      envelope.speed_mps.push_back(best->speed_mps[k]);
      envelope.permitted_mps.push_back(best->permitted_mps[k]);
    }
    out.panels.push_back(std::move(envelope));
    out.panel_links.push_back(names[l]);
    out.limiting_at.push_back(limiting[l]);
  }
  return out;
}

}  // namespace

std::string trajectory_svg(const TrajectoryPlot& plot_in) {
  check_plot(plot_in);
  const GroupedCurves groups = group_links(plot_in);
  TrajectoryPlot plot = plot_in;
  plot.points = groups.panels;
  const double left = 70, right = 20, top = 56, gap = 34;
  const double bottom = groups.quiet.empty() ? 40 : 58;
  const double panel = plot.panel_height;
  const int height = static_cast<int>(top + plot.points.size() * (panel + gap) - gap + bottom);
  const double t0 = plot.points.front().t_s.front(), t1 = plot.points.front().t_s.back();
  const double span = t1 > t0 ? t1 - t0 : 1.0;
  const double x_of = (plot.width - left - right) / span;
  auto x = [&](double t) { return left + (t - t0) * x_of; };

  std::string out = detail::svg_begin(plot.width, height, plot.title,
                                      "Speed of each point against its ISO/TS 15066 permitted "
                                      "speed along the trajectory");
  out += text(left, 20, plot.title, "font-size=\"15\" font-weight=\"bold\"");
  out += text(left, 38, plot.subtitle, "fill=\"#444444\"");
  for (std::size_t p = 0; p < plot.points.size(); ++p) {
    const SpeedCurve& c = plot.points[p];
    const double y0 = top + p * (panel + gap);  // the panel's top
    double largest = 0.0;
    for (std::size_t k = 0; k < c.t_s.size(); ++k) {
      largest = std::max(largest, c.speed_mps[k]);
      if (std::isfinite(c.permitted_mps[k])) largest = std::max(largest, c.permitted_mps[k]);
    }
    const double v_top = nice_top(largest * 1.05);
    auto y = [&](double v) { return y0 + panel - std::min(v, v_top) / v_top * panel; };
    int over = 0;
    for (std::size_t k = 0; k < c.t_s.size(); ++k) {
      if (std::isfinite(c.permitted_mps[k]) && c.speed_mps[k] > c.permitted_mps[k]) ++over;
    }
    const std::string& link = groups.panel_links[p];
    out += "<g data-point=\"" + escape(c.point) + "\" data-over=\"" + std::to_string(over) + "\"" +
           (link.empty() ? std::string()
                         : " data-link=\"" + escape(link) + "\" data-limiting=\"" +
                               std::to_string(groups.limiting_at[p]) + "\"") +
           ">\n";
    out += "<rect x=\"" + px(left) + "\" y=\"" + px(y0) + "\" width=\"" +
           px(plot.width - left - right) + "\" height=\"" + px(panel) +
           "\" fill=\"none\" stroke=\"#999999\"/>\n";
    for (int i = 0; i <= 4; ++i) {
      const double v = v_top * i / 4.0;
      out += text(left - 6, y(v) + 4, short_number(v), "text-anchor=\"end\"");
    }
    out += text(left + 6, y0 + 14,
                (link.empty() ? "" : "link ") + c.point +
                    (c.regions.empty() ? "" : " (" + c.regions + ")") +
                    (over > 0 ? ": " + std::to_string(over) + " samples above the limit" : ""),
                "font-weight=\"bold\"");
    if (!link.empty()) {
      out += text(left + 6, y0 + 28,
                  "its point with the largest ratio; the largest of all points at " +
                      std::to_string(groups.limiting_at[p]) + " of " +
                      std::to_string(c.t_s.size()) + " samples",
                  "fill=\"#444444\"");
    }
    out +=
        text(16, y0 + panel / 2, "m/s", "transform=\"rotate(-90 16 " + px(y0 + panel / 2) + ")\"");
    // The speed, one polyline.
    out +=
        "<polyline class=\"speed\" fill=\"none\" stroke=\"#1f77b4\" stroke-width=\"1.5\" points=\"";
    for (std::size_t k = 0; k < c.t_s.size(); ++k) {
      out += px(x(c.t_s[k])) + "," + px(y(c.speed_mps[k])) + " ";
    }
    out += "\"/>\n";
    // The permitted speed, a polyline per stretch where the point moves.
    std::string stretch;
    int stretch_points = 0;
    auto flush = [&] {
      if (stretch_points >= 1) {
        out +=
            "<polyline class=\"permitted\" fill=\"none\" stroke=\"#d62728\" "
            "stroke-dasharray=\"6 3\" stroke-width=\"1.5\" points=\"" +
            stretch + "\"/>\n";
      }
      stretch.clear();
      stretch_points = 0;
    };
    for (std::size_t k = 0; k < c.t_s.size(); ++k) {
      if (!std::isfinite(c.permitted_mps[k])) {
        flush();
        continue;
      }
      stretch += px(x(c.t_s[k])) + "," + px(y(c.permitted_mps[k])) + " ";
      ++stretch_points;
    }
    flush();
    for (std::size_t k = 0; k < c.t_s.size(); ++k) {
      if (!std::isfinite(c.permitted_mps[k]) || c.speed_mps[k] <= c.permitted_mps[k]) continue;
      out += "<circle class=\"over\" cx=\"" + px(x(c.t_s[k])) + "\" cy=\"" + px(y(c.speed_mps[k])) +
             "\" r=\"2.5\" fill=\"#d62728\"/>\n";
    }
    out += "</g>\n";
  }
  const double axis_y = top + plot.points.size() * (panel + gap) - gap;
  for (int i = 0; i <= 5; ++i) {
    const double t = t0 + span * i / 5.0;
    out += text(x(t), axis_y + 16, short_number(t), "text-anchor=\"middle\"");
  }
  out += text(plot.width / 2.0, axis_y + 32, "time (s)", "text-anchor=\"middle\"");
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
