#pragma once
// Internal helpers of the SVG figures: escaping, number formatting, colours, log axes.
#include <algorithm>
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace safetymap::exporting::detail {

/// Text or attribute value with &, <, >, " and ' escaped; invalid control characters dropped.
std::string escape(std::string_view text);

/// A coordinate with one decimal ("12.3", "-4").
std::string px(double value);

/// A tick label with up to 3 significant digits ("0.25", "-1.5", "1e+03").
std::string short_number(double value);

/// `text` cut to `max_chars` code points with an ellipsis.
std::string truncate(std::string_view text, std::size_t max_chars);

/// Distinct colours for scatter series i = 0, 1, ... and, from a disjoint set, for curves
/// (colour-blind safe palettes first, then hues spread by the golden angle).
std::string series_colour(int i);
std::string curve_colour(int i);

/// Viridis colour at t in [0, 1], and whether black text reads better on it than white.
std::string viridis(double t);
bool dark_text_on(double t);

/// Whole decades 10^lo .. 10^hi mapped to pixels p_lo .. p_hi.
struct LogAxis {
  int lo = -1, hi = 1;
  double p_lo = 0, p_hi = 1;
  double operator()(double value) const;  // pixel of a positive value
  bool contains(double value) const;
};

/// The decade range enclosing [vmin, vmax] (positive; equal ends widen by one decade each side).
LogAxis decades(double vmin, double vmax, double p_lo, double p_hi);

/// Label of 10^k: plain for -3 <= k <= 4 ("0.01", "1000"), else "10" with a raised exponent.
std::string decade_label(int k);

/// Opening of a standalone SVG document with <title>, <desc>, a white background and a font.
std::string svg_begin(int width, int height, std::string_view title, std::string_view desc);

/// A <text> element; `content` is escaped unless `markup` is true.
std::string text(double x, double y, std::string_view content, std::string_view attributes = {},
                 bool markup = false);

/// The curves that belong to a link (`Curve::link` not empty), grouped by link in the order the
/// links first appear, and the samples at which each link limits: `owner(k)` is the link of the
/// curve that limits at sample k (null or empty: none, or a curve of no link).
struct LinkGroups {
  std::vector<std::string> links;
  std::vector<std::vector<std::size_t>> members;  // per link: the indices of its curves
  std::vector<int> limiting_at;                   // per link: the samples where it limits
};

template <class Curve, class Owner>
LinkGroups group_by_link(const std::vector<Curve>& curves, std::size_t samples, Owner owner) {
  LinkGroups out;
  for (std::size_t p = 0; p < curves.size(); ++p) {
    if (curves[p].link.empty()) continue;
    const auto it = std::find(out.links.begin(), out.links.end(), curves[p].link);
    if (it == out.links.end()) {
      out.links.push_back(curves[p].link);
      out.members.push_back({p});
    } else {
      out.members[static_cast<std::size_t>(it - out.links.begin())].push_back(p);
    }
  }
  out.limiting_at.assign(out.links.size(), 0);
  for (std::size_t k = 0; k < samples; ++k) {
    const std::string* link = owner(k);
    if (link == nullptr || link->empty()) continue;
    ++out.limiting_at[static_cast<std::size_t>(
        std::find(out.links.begin(), out.links.end(), *link) - out.links.begin())];
  }
  return out;
}

}  // namespace safetymap::exporting::detail
