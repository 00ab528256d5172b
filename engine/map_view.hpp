#pragma once
// One view of a stored map (GetMap with a view, `safetymap map --view`): a grid over the plane of
// two axes, each cell the extreme, over the layers along the third axis (or one layer) and over
// the chosen directions, of one figure and statistic of the cuboids there. Every value is copied
// from the figures GetMap returns for a cuboid, so a view and GetMap agree bit for bit.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/refine/refine.hpp"
#include "core/safety_map/codec.hpp"
#include "core/safety_map/payload_map.hpp"

namespace safetymap::engine {

enum class ViewFigure { kReflectedMass, kOmegaZero, kOmegaFree, kSafeVelocity, kFractionFaster };
enum class ViewStatistic { kMin, kP05, kMedian, kP95, kMax };
// kWorst: the largest mass, velocity or share faster, the smallest safe velocity.
enum class ViewExtreme { kWorst, kMax, kMin };

/// The grid of a view along `axis` (0 x, 1 y, 2 z): the map's index ranges.
struct ViewGrid {
  Vec3 origin_m = Vec3::Zero();
  double cuboid_side_m = 0.0;
  int axis = 2, column_axis = 0, row_axis = 1;
  int first_column = 0, first_row = 0, first_layer = 0;
  std::int64_t columns = 0, rows = 0, layers = 0;

  /// rows x columns; SIZE_MAX where that does not fit.
  std::size_t cells() const;
};

/// Throws InvalidInput for an axis outside 0 to 2. A map without cuboids has an empty grid.
ViewGrid view_grid(const SafetyMap& map, int axis);

struct MapViewRequest {
  ViewFigure figure = ViewFigure::kReflectedMass;
  std::optional<ViewStatistic> statistic;  // unset: median (the only one kFractionFaster takes)
  int axis = 2;
  std::optional<int> layer;  // unset: every layer
  ViewExtreme extreme = ViewExtreme::kWorst;
  std::vector<int> directions;  // the map's direction indices; empty: all
  IsoOptions iso;               // one region for kSafeVelocity and kFractionFaster, else none
};

struct MapView {
  ViewGrid grid;
  std::vector<double> values;            // rows x columns, row-major; NaN: no cuboid
  std::vector<std::int32_t> cuboid_ids;  // -1: no cuboid
  std::vector<std::int32_t> directions;  // with several directions: the one shown; -1: none
};

/// Throws InvalidInput naming the request field (view.statistic, view.layer, regions,
/// directions[i]) and its value. Returns the request's directions resolved (empty: all).
std::vector<int> check_view(const MapViewRequest& request, const SafetyMap& map,
                            const ViewGrid& grid);

/// The most cells a view has (268 MB of cells); a larger grid is refused naming its size.
inline constexpr std::size_t kMaxViewCells = std::size_t{1} << 24;

/// Whether the view reads the map's samples: the share faster, and the safe velocity's p05,
/// median and p95 (no per-cuboid figure gives them exactly). The other views read only the
/// per-cuboid figures (a map of figures alone, Service::get_map_figures, will do): the safe
/// velocity's min and max are v_safe of the cuboid's largest and smallest mass (v_safe falls as
/// the mass grows, in floating point too: checked per region), or the refined ones.
bool view_reads_samples(const MapViewRequest& request);

/// The figure columns a view that reads no samples reads, per direction of `directions` (the
/// resolved ones, check_view): its figure and statistic; for the safe velocity's min (max) the
/// largest (smallest) reflected mass.
std::vector<FigureColumnId> view_columns(const MapViewRequest& request,
                                         const std::vector<int>& directions);

/// The figure columns read of a map of figures alone (Service::get_map_figures), by
/// figure_column_name: each cuboid's value. Such a map has no summaries.
using FigureColumnValues =
    std::map<std::string, std::shared_ptr<const std::vector<double>>, std::less<>>;

/// The view; `refinement` (null: none) sets the safe velocities of refined cells as GetMap does.
/// The figures come from `columns` when given (view_columns must be among them), else from the
/// map's summaries. Throws Cancelled when `cancel` becomes true; std::logic_error when the view
/// reads samples or columns the map lacks.
MapView map_view(const SafetyMap& map, const MapRefinement* refinement,
                 const MapViewRequest& request, const std::atomic<bool>* cancel = nullptr,
                 const FigureColumnValues* columns = nullptr);

}  // namespace safetymap::engine
