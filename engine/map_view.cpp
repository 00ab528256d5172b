#include "engine/map_view.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "core/common/error.hpp"
#include "engine/query.hpp"

namespace safetymap::engine {
namespace {

constexpr const char* kAxisNames[] = {"x", "y", "z"};

bool iso_figure(ViewFigure figure) {
  return figure == ViewFigure::kSafeVelocity || figure == ViewFigure::kFractionFaster;
}

const char* figure_name(ViewFigure figure) {
  switch (figure) {
    case ViewFigure::kReflectedMass:
      return "reflected mass";
    case ViewFigure::kOmegaZero:
      return "omega_zero";
    case ViewFigure::kOmegaFree:
      return "omega_free";
    case ViewFigure::kSafeVelocity:
      return "safe velocity";
    case ViewFigure::kFractionFaster:
      return "fraction faster";
  }
  return "?";
}

double statistic_of(const Stats& s, ViewStatistic statistic) {
  switch (statistic) {
    case ViewStatistic::kMin:
      return s.min;
    case ViewStatistic::kP05:
      return s.p05;
    case ViewStatistic::kMedian:
      return s.median;
    case ViewStatistic::kP95:
      return s.p95;
    case ViewStatistic::kMax:
      return s.max;
  }
  return s.median;
}

bool takes_largest(const MapViewRequest& request) {
  if (request.extreme == ViewExtreme::kWorst) return request.figure != ViewFigure::kSafeVelocity;
  return request.extreme == ViewExtreme::kMax;
}

// v_safe is non-increasing in the mass when no finite mass gives less than +infinity does (the
// formula's steps are correctly rounded, hence monotone; +infinity takes its own branch).
bool safe_velocity_falls_with_mass(const IsoOptions& iso) {
  const std::string& region = iso.regions.front();
  return safe_velocity(std::numeric_limits<double>::max(), region, iso.contact).v_max_m_per_s >=
         safe_velocity(std::numeric_limits<double>::infinity(), region, iso.contact).v_max_m_per_s;
}

bool exact_from_figures(const MapViewRequest& request) {
  if (request.figure != ViewFigure::kSafeVelocity) return !iso_figure(request.figure);
  const ViewStatistic statistic = request.statistic.value_or(ViewStatistic::kMedian);
  return (statistic == ViewStatistic::kMin || statistic == ViewStatistic::kMax) &&
         request.iso.regions.size() == 1 && safe_velocity_falls_with_mass(request.iso);
}

std::vector<int> all_indices(int n) {
  std::vector<int> out(static_cast<std::size_t>(n));
  for (int i = 0; i < n; ++i) out[static_cast<std::size_t>(i)] = i;
  return out;
}

}  // namespace

bool view_reads_samples(const MapViewRequest& request) {
  return !exact_from_figures(request);
}

// A view's statistic is the column's of the same name.
static_assert(static_cast<int>(ViewStatistic::kMin) == static_cast<int>(MapStatistic::kMin) &&
              static_cast<int>(ViewStatistic::kP05) == static_cast<int>(MapStatistic::kP05) &&
              static_cast<int>(ViewStatistic::kMedian) == static_cast<int>(MapStatistic::kMedian) &&
              static_cast<int>(ViewStatistic::kP95) == static_cast<int>(MapStatistic::kP95) &&
              static_cast<int>(ViewStatistic::kMax) == static_cast<int>(MapStatistic::kMax));

std::vector<FigureColumnId> view_columns(const MapViewRequest& request,
                                         const std::vector<int>& directions) {
  const ViewStatistic statistic = request.statistic.value_or(ViewStatistic::kMedian);
  MapFigure figure = MapFigure::kReflectedMass;
  auto column_statistic = static_cast<MapStatistic>(static_cast<int>(statistic));
  switch (request.figure) {
    case ViewFigure::kOmegaZero:
      figure = MapFigure::kOmegaZero;
      break;
    case ViewFigure::kOmegaFree:
      figure = MapFigure::kOmegaFree;
      break;
    case ViewFigure::kSafeVelocity:
      // v_safe of the largest mass is the smallest velocity (map_view).
      column_statistic = statistic == ViewStatistic::kMin ? MapStatistic::kMax : MapStatistic::kMin;
      break;
    case ViewFigure::kReflectedMass:
    case ViewFigure::kFractionFaster:
      break;
  }
  std::vector<FigureColumnId> columns;
  for (int d : directions) columns.push_back({figure, column_statistic, d});
  return columns;
}

std::size_t ViewGrid::cells() const {
  const auto c = static_cast<std::uint64_t>(columns), r = static_cast<std::uint64_t>(rows);
  if (r > 0 && c > std::numeric_limits<std::size_t>::max() / r)
    return std::numeric_limits<std::size_t>::max();
  return static_cast<std::size_t>(c * r);
}

ViewGrid view_grid(const SafetyMap& map, int axis) {
  if (axis < 0 || axis > 2)
    throw InvalidInput("view.axis = " + std::to_string(axis) + " must be x, y or z");
  ViewGrid grid;
  grid.origin_m = map.params.bounds ? Vec3(map.params.bounds->min()) : Vec3::Zero();
  grid.cuboid_side_m = map.params.cuboid_side_m;
  grid.axis = axis;
  grid.column_axis = axis == 0 ? 1 : 0;
  grid.row_axis = axis == 2 ? 1 : 2;
  if (map.cuboids.empty()) return grid;
  Eigen::Vector3i low = map.cuboids.front().index, high = low;
  for (const Cuboid& c : map.cuboids) {
    low = low.cwiseMin(c.index);
    high = high.cwiseMax(c.index);
  }
  const auto span = [&](int a) {
    return static_cast<std::int64_t>(high[a]) - static_cast<std::int64_t>(low[a]) + 1;
  };
  grid.first_column = low[grid.column_axis];
  grid.first_row = low[grid.row_axis];
  grid.first_layer = low[axis];
  grid.columns = span(grid.column_axis);
  grid.rows = span(grid.row_axis);
  grid.layers = span(axis);
  return grid;
}

std::vector<int> check_view(const MapViewRequest& request, const SafetyMap& map,
                            const ViewGrid& grid) {
  if (request.statistic && request.figure == ViewFigure::kFractionFaster) {
    throw InvalidInput(
        "view.statistic: the fraction faster is one share per cuboid and takes no statistic; "
        "leave it unset");
  }
  check_regions(request.iso);
  const std::size_t regions = request.iso.regions.size();
  if (iso_figure(request.figure) && regions != 1) {
    throw InvalidInput("regions: the " + std::string(figure_name(request.figure)) +
                       " view needs exactly one body region; " + std::to_string(regions) +
                       " given");
  }
  if (!iso_figure(request.figure) && regions != 0) {
    throw InvalidInput("regions: the " + std::string(figure_name(request.figure)) +
                       " view takes no body region; " + std::to_string(regions) +
                       " given (regions[0] = " + request.iso.regions.front() + ")");
  }
  if (request.layer) {
    const std::int64_t layer = *request.layer;
    if (grid.layers == 0) {
      throw InvalidInput("view.layer = " + std::to_string(layer) +
                         " holds no cuboid; the map has none");
    }
    if (layer < grid.first_layer || layer >= grid.first_layer + grid.layers) {
      throw InvalidInput("view.layer = " + std::to_string(layer) +
                         " holds no cuboid; the map's cuboid indices along " +
                         kAxisNames[grid.axis] + " run from " + std::to_string(grid.first_layer) +
                         " to " + std::to_string(grid.first_layer + grid.layers - 1));
    }
  }
  const int D = map.num_directions();
  if (request.directions.empty()) return all_indices(D);
  std::vector<int> first_at(static_cast<std::size_t>(D), -1);
  for (std::size_t i = 0; i < request.directions.size(); ++i) {
    const int d = request.directions[i];
    const std::string field = "directions[" + std::to_string(i) + "] = " + std::to_string(d);
    if (d < 0 || d >= D) {
      throw InvalidInput(field + " does not exist; the map has " + std::to_string(D) +
                         " directions");
    }
    int& first = first_at[static_cast<std::size_t>(d)];
    if (first >= 0) {
      throw InvalidInput(field + " repeats directions[" + std::to_string(first) +
                         "]; give each once");
    }
    first = static_cast<int>(i);
  }
  return request.directions;
}

MapView map_view(const SafetyMap& map, const MapRefinement* refinement,
                 const MapViewRequest& request, const std::atomic<bool>* cancel,
                 const FigureColumnValues* columns) {
  MapView view;
  view.grid = view_grid(map, request.axis);
  const std::vector<int> directions = check_view(request, map, view.grid);
  const ViewGrid& g = view.grid;
  const std::size_t cells = g.cells();
  if (cells > kMaxViewCells) {
    throw InvalidInput("view: the map's cuboids span " + std::to_string(g.columns) + " x " +
                       std::to_string(g.rows) + " cells across " + kAxisNames[g.axis] +
                       ", more than " + std::to_string(kMaxViewCells) +
                       "; view along another axis");
  }
  view.values.assign(cells, std::numeric_limits<double>::quiet_NaN());
  view.cuboid_ids.assign(cells, -1);
  const bool several = directions.size() > 1;
  if (several) view.directions.assign(cells, -1);
  const bool largest = takes_largest(request);
  const ViewStatistic statistic = request.statistic.value_or(ViewStatistic::kMedian);
  const int D = map.num_directions();
  const bool from_figures = exact_from_figures(request);
  if (!from_figures && map.size() == 0 && !map.cuboids.empty()) {
    throw std::logic_error("map_view: this view reads samples; the map holds figures alone");
  }
  // Per direction of the request's, its column when the figures come from columns.
  std::vector<const std::vector<double>*> column_of(directions.size(), nullptr);
  if (columns) {
    const std::vector<FigureColumnId> needed = view_columns(request, directions);
    for (std::size_t i = 0; i < needed.size(); ++i) {
      const auto it = columns->find(figure_column_name(needed[i]));
      if (!from_figures || it == columns->end() || it->second->size() != map.cuboids.size())
        throw std::logic_error("map_view: the view reads a column the map lacks");
      column_of[i] = it->second.get();
    }
  } else if (map.summaries.size() != map.cuboids.size() * static_cast<std::size_t>(D)) {
    throw std::logic_error("map_view: the map has no summaries");
  }
  for (std::size_t c = 0; c < map.cuboids.size(); ++c) {
    if (cancel && cancel->load()) throw Cancelled();
    const Eigen::Vector3i& index = map.cuboids[c].index;
    if (request.layer && index[g.axis] != *request.layer) continue;
    const std::size_t at = static_cast<std::size_t>(index[g.row_axis] - g.first_row) *
                               static_cast<std::size_t>(g.columns) +
                           static_cast<std::size_t>(index[g.column_axis] - g.first_column);
    const int cuboid = static_cast<int>(c);
    for (std::size_t i = 0; i < directions.size(); ++i) {
      const int d = directions[i];
      double v = 0.0;
      const auto summary = [&]() -> const DirectionSummary& {
        return map.summaries[c * static_cast<std::size_t>(D) + static_cast<std::size_t>(d)];
      };
      if (request.figure == ViewFigure::kSafeVelocity && from_figures) {
        // As map_iso_summaries sets them (GetMap), from the cuboid's extremes alone.
        const bool lowest = statistic == ViewStatistic::kMin;
        const CuboidRefinement* refined = refinement ? find_cell(*refinement, cuboid, d) : nullptr;
        if (refined) {
          const RefinedRegion region = refined_iso_summaries(*refined, request.iso).front();
          v = lowest ? region.safe_velocity_min_mps : region.safe_velocity_max_mps;
        } else {
          // The column holds the same mass (view_columns).
          const double mass = columns  ? (*column_of[i])[c]
                              : lowest ? summary().reflected_mass_kg.max
                                       : summary().reflected_mass_kg.min;
          v = safe_velocity(mass, request.iso.regions.front(), request.iso.contact).v_max_m_per_s;
        }
      } else if (columns) {
        v = (*column_of[i])[c];
      } else if (iso_figure(request.figure)) {
        const CuboidRefinement* refined = refinement ? find_cell(*refinement, cuboid, d) : nullptr;
        const RegionSummary region =
            map_iso_summaries(map, cuboid, d, request.iso, refined).front();
        v = request.figure == ViewFigure::kFractionFaster
                ? region.fraction_faster
                : statistic_of(region.safe_velocity_mps, statistic);
      } else {
        const DirectionSummary& s = summary();
        const Stats& stats = request.figure == ViewFigure::kReflectedMass ? s.reflected_mass_kg
                             : request.figure == ViewFigure::kOmegaZero   ? s.omega_zero_mps
                                                                          : s.omega_free_mps;
        v = statistic_of(stats, statistic);
      }
      if (std::isnan(v)) continue;
      const double old = view.values[at];
      // The first cuboid (in id order) and direction (in the request's order) attaining it.
      if (std::isnan(old) || (largest ? v > old : v < old)) {
        view.values[at] = v;
        view.cuboid_ids[at] = cuboid;
        if (several) view.directions[at] = d;
      }
    }
  }
  return view;
}

}  // namespace safetymap::engine
