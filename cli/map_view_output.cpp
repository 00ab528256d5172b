#include "cli/map_view_output.hpp"

#include <cmath>
#include <limits>
#include <ostream>
#include <string>
#include <utility>

#include "cli/text_table.hpp"

namespace safetymap::client {
namespace {

namespace pb = ::safetymap::v1;

template <typename Enum>
Enum choice(const Args& args, const std::string& flag,
            const std::vector<std::pair<std::string, Enum>>& choices, Enum fallback) {
  const std::optional<std::string> text = args.get(flag);
  if (!text) return fallback;
  std::string valid;
  for (const auto& [name, value] : choices) {
    if (*text == name) return value;
    valid += (valid.empty() ? "" : ", ") + name;
  }
  throw UsageError("--" + flag + ": '" + *text + "' must be one of " + valid);
}

const char* axis_name(pb::MapAxis axis) {
  return axis == pb::MAP_AXIS_X ? "x" : axis == pb::MAP_AXIS_Y ? "y" : "z";
}

double component(const pb::Vec3& v, pb::MapAxis axis) {
  return axis == pb::MAP_AXIS_X ? v.x() : axis == pb::MAP_AXIS_Y ? v.y() : v.z();
}

// The value column's name, with its statistic and unit, e.g. reflected_mass_median_kg.
std::string value_column(const pb::MapViewOptions& view) {
  const char* statistic = "median";
  switch (view.statistic()) {
    case pb::VIEW_STATISTIC_MIN:
      statistic = "min";
      break;
    case pb::VIEW_STATISTIC_P05:
      statistic = "p05";
      break;
    case pb::VIEW_STATISTIC_P95:
      statistic = "p95";
      break;
    case pb::VIEW_STATISTIC_MAX:
      statistic = "max";
      break;
    default:
      break;
  }
  const std::string s = statistic;
  switch (view.figure()) {
    case pb::VIEW_FIGURE_REFLECTED_MASS:
      return "reflected_mass_" + s + "_kg";
    case pb::VIEW_FIGURE_OMEGA_ZERO:
      return "omega_zero_" + s + "_mps";
    case pb::VIEW_FIGURE_OMEGA_FREE:
      return "omega_free_" + s + "_mps";
    case pb::VIEW_FIGURE_SAFE_VELOCITY:
      return "safe_velocity_" + s + "_mps";
    default:
      return "fraction_faster";
  }
}

}  // namespace

std::vector<FlagSpec> view_flags() {
  return {
      {"view", true, false,
       "one view of the map as CSV: reflected_mass, omega_zero, omega_free, safe_velocity or "
       "fraction_faster (the last two with one --region)"},
      {"statistic", true, false, "the view's statistic: min, p05, median (default), p95 or max"},
      {"axis", true, false, "the axis across the view's layers: x, y or z (default)"},
      {"layer", true, false, "one layer: the cuboid index along --axis (default: every layer)"},
      {"extreme", true, false,
       "over the layers and directions: worst (default: the largest mass, velocity or share, "
       "the smallest safe velocity), max or min"},
  };
}

void add_view(const Args& args, pb::GetMapRequest& request) {
  if (!args.has("view")) {
    for (const char* flag : {"statistic", "axis", "layer", "extreme"}) {
      if (args.has(flag)) throw UsageError("--" + std::string(flag) + " needs --view");
    }
    return;
  }
  pb::MapViewOptions* view = request.mutable_view();
  view->set_figure(choice<pb::ViewFigure>(args, "view",
                                          {{"reflected_mass", pb::VIEW_FIGURE_REFLECTED_MASS},
                                           {"omega_zero", pb::VIEW_FIGURE_OMEGA_ZERO},
                                           {"omega_free", pb::VIEW_FIGURE_OMEGA_FREE},
                                           {"safe_velocity", pb::VIEW_FIGURE_SAFE_VELOCITY},
                                           {"fraction_faster", pb::VIEW_FIGURE_FRACTION_FASTER}},
                                          pb::VIEW_FIGURE_UNSPECIFIED));
  view->set_statistic(choice<pb::ViewStatistic>(args, "statistic",
                                                {{"min", pb::VIEW_STATISTIC_MIN},
                                                 {"p05", pb::VIEW_STATISTIC_P05},
                                                 {"median", pb::VIEW_STATISTIC_MEDIAN},
                                                 {"p95", pb::VIEW_STATISTIC_P95},
                                                 {"max", pb::VIEW_STATISTIC_MAX}},
                                                pb::VIEW_STATISTIC_UNSPECIFIED));
  view->set_axis(choice<pb::MapAxis>(
      args, "axis", {{"x", pb::MAP_AXIS_X}, {"y", pb::MAP_AXIS_Y}, {"z", pb::MAP_AXIS_Z}},
      pb::MAP_AXIS_UNSPECIFIED));
  if (const auto layer = args.integer<std::int32_t>("layer", std::numeric_limits<int>::min(),
                                                    std::numeric_limits<int>::max())) {
    view->set_layer(*layer);
  }
  view->set_extreme(choice<pb::ViewExtreme>(args, "extreme",
                                            {{"worst", pb::VIEW_EXTREME_UNSPECIFIED},
                                             {"max", pb::VIEW_EXTREME_MAX},
                                             {"min", pb::VIEW_EXTREME_MIN}},
                                            pb::VIEW_EXTREME_UNSPECIFIED));
}

void print_view_csv(const pb::GetMapRequest& request, const pb::GetMapResponse& response,
                    std::ostream& out) {
  const pb::MapView& v = response.view();
  const std::string c = axis_name(v.column_axis()), r = axis_name(v.row_axis());
  const bool several = v.directions_size() > 0;
  std::vector<std::string> header = {
      c + "_index", r + "_index", c + "_centre_m", r + "_centre_m", value_column(request.view()),
      "cuboid_id"};
  if (several) header.emplace_back("direction_index");
  TextTable table(std::move(header));
  const double c0 = component(v.origin_m(), v.column_axis());
  const double r0 = component(v.origin_m(), v.row_axis());
  for (int row = 0; row < v.rows(); ++row) {
    for (int column = 0; column < v.columns(); ++column) {
      const int at = row * v.columns() + column;
      if (v.cuboid_ids(at) < 0) continue;
      const int ci = v.first_column() + column, ri = v.first_row() + row;
      std::vector<std::string> cells = {std::to_string(ci),
                                        std::to_string(ri),
                                        table_number(c0 + v.cuboid_side_m() * (ci + 0.5), true),
                                        table_number(r0 + v.cuboid_side_m() * (ri + 0.5), true),
                                        table_number(v.values(at), true),
                                        std::to_string(v.cuboid_ids(at))};
      if (several) cells.push_back(std::to_string(v.directions(at)));
      table.row(std::move(cells));
    }
  }
  table.print(out, true);
}

}  // namespace safetymap::client
