#include "export/svg_util.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>

namespace safetymap::exporting::detail {

std::string escape(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&apos;";
        break;
      default:
        // XML 1.0 forbids control characters other than tab, LF and CR.
        if (static_cast<unsigned char>(c) >= 0x20 || c == '\t' || c == '\n' || c == '\r') out += c;
    }
  }
  return out;
}

std::string px(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.1f", value);
  std::string s = buffer;
  if (s.size() > 2 && s.compare(s.size() - 2, 2, ".0") == 0) s.resize(s.size() - 2);
  return s == "-0" ? "0" : s;
}

std::string short_number(double value) {
  if (std::abs(value) < 1e-12) return "0";
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.3g", value);
  return buffer;
}

std::string truncate(std::string_view text, std::size_t max_chars) {
  std::size_t chars = 0, cut = text.size();
  for (std::size_t i = 0; i < text.size(); ++i) {
    if ((static_cast<unsigned char>(text[i]) & 0xC0) == 0x80) continue;  // UTF-8 continuation
    if (++chars == max_chars) cut = i;
  }
  if (chars <= max_chars) return std::string(text);
  return std::string(text.substr(0, cut)) + "\u2026";
}

namespace {
// Scatter and curve colours beyond the palettes differ in lightness, so they never coincide.
std::string hue(double h, int lightness) {
  char buffer[40];
  std::snprintf(buffer, sizeof(buffer), "hsl(%.0f,65%%,%d%%)", std::fmod(h, 360.0), lightness);
  return buffer;
}
}  // namespace

std::string series_colour(int i) {
  static constexpr std::array<const char*, 6> kPalette = {"#0072B2", "#D55E00", "#009E73",
                                                          "#56B4E9", "#E69F00", "#CC79A7"};
  if (i >= 0 && i < static_cast<int>(kPalette.size())) return kPalette[static_cast<std::size_t>(i)];
  return hue(20 + i * 137.508, 45);
}

std::string curve_colour(int i) {
  static constexpr std::array<const char*, 6> kPalette = {"#000000", "#882255", "#999933",
                                                          "#332288", "#117733", "#AA4499"};
  if (i >= 0 && i < static_cast<int>(kPalette.size())) return kPalette[static_cast<std::size_t>(i)];
  return hue(80 + i * 137.508, 25);
}

namespace {
constexpr std::array<std::array<double, 3>, 9> kViridis = {{{68, 1, 84},
                                                            {71, 44, 122},
                                                            {59, 81, 139},
                                                            {44, 113, 142},
                                                            {33, 144, 141},
                                                            {39, 173, 129},
                                                            {92, 200, 99},
                                                            {170, 220, 50},
                                                            {253, 231, 37}}};
}  // namespace

std::string viridis(double t) {
  t = std::clamp(std::isfinite(t) ? t : 0.0, 0.0, 1.0) * (kViridis.size() - 1);
  const std::size_t i = std::min(static_cast<std::size_t>(t), kViridis.size() - 2);
  const double f = t - static_cast<double>(i);
  char buffer[16];
  std::array<int, 3> rgb{};
  for (std::size_t c = 0; c < 3; ++c) {
    rgb[c] = static_cast<int>(std::lround(kViridis[i][c] * (1 - f) + kViridis[i + 1][c] * f));
  }
  std::snprintf(buffer, sizeof(buffer), "#%02x%02x%02x", rgb[0], rgb[1], rgb[2]);
  return buffer;
}

bool dark_text_on(double t) {
  return t > 0.55;
}

double LogAxis::operator()(double value) const {
  const double f = (std::log10(value) - lo) / (hi - lo);
  return p_lo + f * (p_hi - p_lo);
}

bool LogAxis::contains(double value) const {
  const double e = std::log10(value);
  return e >= lo - 1e-12 && e <= hi + 1e-12;
}

LogAxis decades(double vmin, double vmax, double p_lo, double p_hi) {
  LogAxis a;
  a.lo = static_cast<int>(std::floor(std::log10(vmin) + 1e-12));
  a.hi = static_cast<int>(std::ceil(std::log10(vmax) - 1e-12));
  if (a.hi <= a.lo) {
    --a.lo;
    ++a.hi;
  }
  a.p_lo = p_lo;
  a.p_hi = p_hi;
  return a;
}

std::string decade_label(int k) {
  if (k >= 0 && k <= 4) return std::to_string(static_cast<long long>(std::pow(10, k) + 0.5));
  if (k < 0 && k >= -3) return "0." + std::string(static_cast<std::size_t>(-k - 1), '0') + "1";
  return "10<tspan dy=\"-5\" font-size=\"8\">" + std::to_string(k) + "</tspan>";
}

std::string svg_begin(int width, int height, std::string_view title, std::string_view desc) {
  const std::string w = std::to_string(width), h = std::to_string(height);
  return "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
         "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"" +
         w + "\" height=\"" + h + "\" viewBox=\"0 0 " + w + " " + h +
         "\" font-family=\"DejaVu Sans, Helvetica, Arial, sans-serif\" font-size=\"11\">\n"
         "<title>" +
         escape(title) + "</title>\n<desc>" + escape(desc) +
         "</desc>\n"
         "<rect width=\"" +
         w + "\" height=\"" + h + "\" fill=\"#ffffff\"/>\n";
}

std::string text(double x, double y, std::string_view content, std::string_view attributes,
                 bool markup) {
  std::string out = "<text x=\"" + px(x) + "\" y=\"" + px(y) + "\"";
  if (!attributes.empty()) out += " " + std::string(attributes);
  return out + ">" + (markup ? std::string(content) : escape(content)) + "</text>\n";
}

}  // namespace safetymap::exporting::detail
