#include "rpc/convert_view.hpp"

#include <string>

#include "core/common/error.hpp"
#include "rpc/convert.hpp"

namespace safetymap::rpc {
namespace {

[[noreturn]] void unknown(const char* field, int value, const char* valid) {
  throw InvalidInput(std::string(field) + " = " + std::to_string(value) + " is not one of " +
                     valid);
}

engine::ViewFigure figure_from_proto(pb::ViewFigure figure) {
  switch (figure) {
    case pb::VIEW_FIGURE_REFLECTED_MASS:
      return engine::ViewFigure::kReflectedMass;
    case pb::VIEW_FIGURE_OMEGA_ZERO:
      return engine::ViewFigure::kOmegaZero;
    case pb::VIEW_FIGURE_OMEGA_FREE:
      return engine::ViewFigure::kOmegaFree;
    case pb::VIEW_FIGURE_SAFE_VELOCITY:
      return engine::ViewFigure::kSafeVelocity;
    case pb::VIEW_FIGURE_FRACTION_FASTER:
      return engine::ViewFigure::kFractionFaster;
    default:
      break;
  }
  if (figure == pb::VIEW_FIGURE_UNSPECIFIED) {
    throw InvalidInput(
        "view.figure: required (REFLECTED_MASS, OMEGA_ZERO, OMEGA_FREE, SAFE_VELOCITY or "
        "FRACTION_FASTER)");
  }
  unknown("view.figure", figure,
          "REFLECTED_MASS, OMEGA_ZERO, OMEGA_FREE, SAFE_VELOCITY, FRACTION_FASTER");
}

std::optional<engine::ViewStatistic> statistic_from_proto(pb::ViewStatistic statistic) {
  switch (statistic) {
    case pb::VIEW_STATISTIC_UNSPECIFIED:
      return std::nullopt;
    case pb::VIEW_STATISTIC_MIN:
      return engine::ViewStatistic::kMin;
    case pb::VIEW_STATISTIC_P05:
      return engine::ViewStatistic::kP05;
    case pb::VIEW_STATISTIC_MEDIAN:
      return engine::ViewStatistic::kMedian;
    case pb::VIEW_STATISTIC_P95:
      return engine::ViewStatistic::kP95;
    case pb::VIEW_STATISTIC_MAX:
      return engine::ViewStatistic::kMax;
    default:
      break;
  }
  unknown("view.statistic", statistic, "MIN, P05, MEDIAN, P95, MAX");
}

engine::ViewExtreme extreme_from_proto(pb::ViewExtreme extreme) {
  switch (extreme) {
    case pb::VIEW_EXTREME_UNSPECIFIED:
      return engine::ViewExtreme::kWorst;
    case pb::VIEW_EXTREME_MAX:
      return engine::ViewExtreme::kMax;
    case pb::VIEW_EXTREME_MIN:
      return engine::ViewExtreme::kMin;
    default:
      break;
  }
  unknown("view.extreme", extreme, "UNSPECIFIED (the worst case), MAX, MIN");
}

int axis_from_proto(pb::MapAxis axis) {
  switch (axis) {
    case pb::MAP_AXIS_X:
      return 0;
    case pb::MAP_AXIS_Y:
      return 1;
    case pb::MAP_AXIS_UNSPECIFIED:
    case pb::MAP_AXIS_Z:
      return 2;
    default:
      break;
  }
  unknown("view.axis", axis, "X, Y, Z");
}

pb::MapAxis axis_to_proto(int axis) {
  return axis == 0 ? pb::MAP_AXIS_X : axis == 1 ? pb::MAP_AXIS_Y : pb::MAP_AXIS_Z;
}

}  // namespace

engine::MapViewRequest view_from_proto(const pb::GetMapRequest& request) {
  if (request.cuboids_size() > 0) {
    throw InvalidInput(
        "cuboids: a view covers every cuboid, and " + std::to_string(request.cuboids_size()) +
        " are given; leave cuboids empty (one cuboid's detail: GetMap without view)");
  }
  if (request.series_limit() != 0) {
    throw InvalidInput("series_limit = " + std::to_string(request.series_limit()) +
                       ": a view has no series; leave it 0");
  }
  const pb::MapViewOptions& v = request.view();
  engine::MapViewRequest out;
  out.figure = figure_from_proto(v.figure());
  out.statistic = statistic_from_proto(v.statistic());
  out.axis = axis_from_proto(v.axis());
  if (v.has_layer()) out.layer = v.layer();
  out.extreme = extreme_from_proto(v.extreme());
  out.directions.assign(request.directions().begin(), request.directions().end());
  out.iso.regions.assign(request.regions().begin(), request.regions().end());
  out.iso.contact = from_proto(request.contact());
  return out;
}

void to_proto(const engine::MapView& view, pb::MapView* out) {
  const engine::ViewGrid& g = view.grid;
  to_proto(g.origin_m, out->mutable_origin_m());
  out->set_cuboid_side_m(g.cuboid_side_m);
  out->set_axis(axis_to_proto(g.axis));
  out->set_column_axis(axis_to_proto(g.column_axis));
  out->set_row_axis(axis_to_proto(g.row_axis));
  out->set_first_column(g.first_column);
  out->set_first_row(g.first_row);
  out->set_columns(static_cast<std::int32_t>(g.columns));
  out->set_rows(static_cast<std::int32_t>(g.rows));
  out->set_first_layer(g.first_layer);
  out->set_layers(static_cast<std::int32_t>(g.layers));
  out->mutable_values()->Assign(view.values.begin(), view.values.end());
  out->mutable_cuboid_ids()->Assign(view.cuboid_ids.begin(), view.cuboid_ids.end());
  out->mutable_directions()->Assign(view.directions.begin(), view.directions.end());
}

}  // namespace safetymap::rpc
