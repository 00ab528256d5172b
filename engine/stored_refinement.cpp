#include "engine/stored_refinement.hpp"

#include <array>
#include <map>
#include <utility>

#include "core/common/error.hpp"

namespace safetymap::engine {
namespace {

constexpr std::array<const char*, 4> kFigures = {"mass_max", "mass_min", "omega_zero_max",
                                                 "omega_free_max"};

// CuboidRefinement or const CuboidRefinement.
template <typename Cell>
auto& extreme(Cell& cell, int figure) {
  switch (figure) {
    case 0:
      return cell.mass_max;
    case 1:
      return cell.mass_min;
    case 2:
      return cell.omega_zero_max;
    default:
      return cell.omega_free_max;
  }
}

int figure_index(const std::string& name) {
  for (std::size_t i = 0; i < kFigures.size(); ++i) {
    if (name == kFigures[i]) return static_cast<int>(i);
  }
  return -1;
}

[[noreturn]] void corrupt(std::int64_t map_id, const std::string& what) {
  throw storage::StorageError(storage::ErrorKind::kCorrupt,
                              "map " + std::to_string(map_id) + " refined extremes: " + what);
}

}  // namespace

std::string refinement_identity(const BuildRefinement& refinement) {
  if (!refinement.enabled) return {};
  std::string out = "refine:starts=" + std::to_string(refinement.starts) + ";cuboids=";
  if (refinement.cuboids.empty()) return out + "all";
  for (std::size_t i = 0; i < refinement.cuboids.size(); ++i) {
    out += (i ? "," : "") + std::to_string(refinement.cuboids[i]);
  }
  return out;
}

std::vector<storage::RefinedExtremeRow> refinement_rows(const MapRefinement& refinement) {
  std::vector<storage::RefinedExtremeRow> rows;
  rows.reserve(refinement.cells.size() * kFigures.size());
  for (const CuboidRefinement& cell : refinement.cells) {
    for (int f = 0; f < static_cast<int>(kFigures.size()); ++f) {
      const RefinedExtreme& e = extreme(cell, f);
      storage::RefinedExtremeRow row;
      row.cuboid = cell.cuboid;
      row.direction = cell.direction;
      row.figure = kFigures[static_cast<std::size_t>(f)];
      row.sampled = e.sampled;
      row.sampled_sample = e.sampled_sample;
      row.refined = e.refined;
      row.q.assign(e.q.data(), e.q.data() + e.q.size());
      row.reference_point_m = {e.p_WR.x(), e.p_WR.y(), e.p_WR.z()};
      row.improved = e.improved;
      row.evaluations = e.evaluations;
      rows.push_back(std::move(row));
    }
  }
  return rows;
}

MapRefinement refinement_from_rows(const std::vector<storage::RefinedExtremeRow>& rows,
                                   const SafetyMap& map, std::int64_t map_id) {
  std::map<std::pair<int, int>, std::pair<CuboidRefinement, int>> cells;  // cell, figures seen
  for (const storage::RefinedExtremeRow& row : rows) {
    const int f = figure_index(row.figure);
    if (f < 0) corrupt(map_id, "unknown figure '" + row.figure + "'");
    if (row.cuboid >= static_cast<int>(map.cuboids.size()) ||
        row.direction >= map.num_directions()) {
      corrupt(map_id, "cuboid " + std::to_string(row.cuboid) + ", direction " +
                          std::to_string(row.direction) + " is not in the map");
    }
    if (static_cast<int>(row.q.size()) != map.dof) {
      corrupt(map_id, "a configuration has " + std::to_string(row.q.size()) + " joints, the map " +
                          std::to_string(map.dof));
    }
    auto& [cell, seen] = cells[{row.cuboid, row.direction}];
    cell.cuboid = row.cuboid;
    cell.direction = row.direction;
    RefinedExtreme& e = extreme(cell, f);
    e.sampled = row.sampled;
    e.sampled_sample = static_cast<std::int32_t>(row.sampled_sample);
    e.refined = row.refined;
    e.q = Eigen::Map<const VecX>(row.q.data(), static_cast<Eigen::Index>(row.q.size()));
    e.p_WR = Vec3(row.reference_point_m[0], row.reference_point_m[1], row.reference_point_m[2]);
    e.improved = row.improved;
    e.refined_run = true;
    e.evaluations = static_cast<int>(row.evaluations);
    seen |= 1 << f;
  }
  MapRefinement out;
  for (auto& [key, entry] : cells) {
    auto& [cell, seen] = entry;
    if (seen != (1 << kFigures.size()) - 1) {
      corrupt(map_id, "cuboid " + std::to_string(key.first) + ", direction " +
                          std::to_string(key.second) + " lacks a figure");
    }
    cell.box = map.cuboids[static_cast<std::size_t>(key.first)].bounds;
    if (map.params.bounds) cell.box = cell.box.intersection(*map.params.bounds);
    for (int f = 0; f < static_cast<int>(kFigures.size()); ++f) {
      out.evaluations += extreme(cell, f).evaluations;
    }
    out.cells.push_back(std::move(cell));
  }
  return out;
}

}  // namespace safetymap::engine
