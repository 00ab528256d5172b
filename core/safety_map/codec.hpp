#pragma once
// Fixed byte-order encoding of a Safety Map, for storage: little-endian IEEE-754 binary64 and
// little-endian integers, independent of the host.
//
// Parameters block: "SMP1", u32 dof, f64 side, i64 samples, u64 seed, f64 p_ER[3],
//   u8 has_bounds, f64 min[3], f64 max[3], u32 D, f64 directions[D][3].
// Sample block: "SMS1", u32 dof, u32 D, u32 count, then per sample: q[dof], K_pseudo upper triangle
//   (21, row by row), R_WE (9, row-major), p_WE (3), then per direction: reflected mass,
//   omega_zero, omega_free.
// Figures block: "SMF1", u32 D, u64 cuboids, i32 index[cuboids][3], then per cuboid and direction:
//   i64 count, then min, p05, median, p95, max of reflected mass, omega_zero and omega_free.
// Figure columns (the same figures, one column each): "cuboids": "SMC1", u32 D, u64 cuboids,
//   then per cuboid i32 index[3], u32 sample count; and per figure, statistic and direction
//   ("reflected_mass.median.0"): "SMV1", u64 cuboids, f64 value[cuboids].
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/safety_map/safety_map.hpp"

namespace safetymap {

/// Bytes one sample occupies in a sample block.
std::size_t encoded_sample_bytes(int dof, int directions);

std::string encode_params(const MapParams& params, int dof);
/// Throws InvalidInput describing the first inconsistency (truncated, bad tag, bad count).
MapParams decode_params(const std::string& bytes, int& dof);

/// Sample blocks of at most samples_per_block samples each.
std::vector<std::string> encode_samples(const SafetyMap& map, int samples_per_block = 4096);

/// Rebuilds the sample arrays from blocks (params and dof must already be set), then the
/// cuboids and summaries. Throws InvalidInput on any inconsistency.
void decode_samples(const std::vector<std::string>& blocks, SafetyMap& map);

/// A map's per-cuboid figures (the cuboids' indices and summaries): what a view of the map reads.
std::string encode_figures(const SafetyMap& map);
/// Sets the cuboids (index and bounds, no sample lists) and summaries of `map` (params and dof
/// already set; no samples): the map a view reads. Throws InvalidInput on any inconsistency.
void decode_figures(const std::string& bytes, SafetyMap& map);

enum class MapFigure { kReflectedMass, kOmegaZero, kOmegaFree };
enum class MapStatistic { kMin, kP05, kMedian, kP95, kMax };

/// One value column of a map's figures: one statistic of one figure in one direction.
struct FigureColumnId {
  MapFigure figure = MapFigure::kReflectedMass;
  MapStatistic statistic = MapStatistic::kMedian;
  int direction = 0;
  bool operator==(const FigureColumnId&) const = default;
};

/// The column of the cuboids' indices and sample counts, which every read of columns starts with.
inline constexpr std::string_view kCuboidsColumn = "cuboids";
/// "reflected_mass.median.0", "omega_zero.p05.3", ...
std::string figure_column_name(const FigureColumnId& column);
/// The figure and statistic of a summary the column holds.
double& figure_value(DirectionSummary& summary, MapFigure figure, MapStatistic statistic);
double figure_value(const DirectionSummary& summary, MapFigure figure, MapStatistic statistic);

/// Every column of a map's figures as (name, bytes): kCuboidsColumn, then per figure, statistic
/// and direction. Bit for bit the figures encode_figures holds.
std::vector<std::pair<std::string, std::string>> encode_figure_columns(const SafetyMap& map);
/// From the cuboids column: the cuboids (index and bounds, no sample lists) of `map` (params and
/// dof already set; its summaries are left as they are); returns each cuboid's sample count.
/// Throws InvalidInput on any inconsistency.
std::vector<std::int64_t> decode_cuboids_column(const std::string& bytes, SafetyMap& map);
/// One value column: each of `cuboids` cuboids' value. Throws InvalidInput.
std::vector<double> decode_figure_column(const std::string& bytes, std::size_t cuboids);

}  // namespace safetymap
