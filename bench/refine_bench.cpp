// Refinement of cuboid extremes and redundancy queries (docs/refine.md).
//
// Google Benchmark timings: one cuboid (6 directions, 4 objectives) for the PUMA 560 and the
// Panda, one Panda redundancy query, and 10k / 100k map builds for the cost comparison.
// With --study, before the timings, the tables behind docs/refine.md:
//   1. algorithm choice: SLSQP, MMA, CCSAQ, COBYLA (mass) and lifted / value-function
//      formulations (velocity) on the most populated cuboids of a 10k-sample map;
//   2. sampling against refinement: extremes of 10k and 100k (and with --million 1M) sample
//      maps against the refined 10k map, with the cost of each, over whole maps, including a
//      plain map of the same cost as build(10k) + refinement;
//   3. the number of starts k.
// Options: --study, --million, --cells=N (cuboids in study 1, default 10).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <map>
#include <memory>
#include <random>

#include "core/model/urdf_loader.hpp"
#include "core/refine/redundancy.hpp"
#include "core/refine/refine.hpp"

namespace {

using namespace safetymap;

/// Process CPU seconds: the studies run on one thread, and the build machine is shared.
double cpu_seconds() {
  return static_cast<double>(std::clock()) / CLOCKS_PER_SEC;
}

bool g_study = false, g_million = false;
int g_cells = 10;

const Model& robot(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Model>> cache;
  auto& slot = cache[name];
  if (!slot) {
    slot = std::make_unique<Model>(
        load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/" + name + ".urdf"));
  }
  return *slot;
}

MapParams params(std::int64_t samples) {
  MapParams p;
  p.samples = samples;
  p.seed = 1;
  return p;
}

double seconds_since(double start) {
  return cpu_seconds() - start;
}

const SafetyMap& built(const std::string& name, std::int64_t samples, double* seconds = nullptr) {
  static std::map<std::pair<std::string, std::int64_t>,
                  std::pair<std::unique_ptr<SafetyMap>, double>>
      cache;
  auto& slot = cache[{name, samples}];
  if (!slot.first) {
    BuildControl control;
    control.threads = 1;
    const double start = cpu_seconds();
    slot.first = std::make_unique<SafetyMap>(build_map(robot(name), params(samples), control));
    slot.second = seconds_since(start);
  }
  if (seconds) *seconds = slot.second;
  return *slot.first;
}

/// The `count` most populated cuboids (ties by id).
std::vector<int> populated_cuboids(const SafetyMap& map, int count) {
  std::vector<int> ids(map.cuboids.size());
  for (std::size_t c = 0; c < ids.size(); ++c) ids[c] = static_cast<int>(c);
  std::stable_sort(ids.begin(), ids.end(), [&](int a, int b) {
    return map.cuboids[a].samples.size() > map.cuboids[b].samples.size();
  });
  ids.resize(std::min<std::size_t>(ids.size(), static_cast<std::size_t>(count)));
  std::sort(ids.begin(), ids.end());
  return ids;
}

double relative_gain(const RefinedExtreme& e, bool maximum) {
  if (!e.refined_run || std::isinf(e.sampled)) return 0.0;
  if (std::isinf(e.refined)) return HUGE_VAL;
  if (e.sampled == 0.0) return e.refined > 0.0 ? HUGE_VAL : 0.0;
  return maximum ? e.refined / e.sampled - 1.0 : 1.0 - e.refined / e.sampled;
}

struct Quality {
  double median = 0, max = 0;
  int improved = 0, infinite = 0, cells = 0;
};

Quality quality(const MapRefinement& r, RefinedExtreme CuboidRefinement::*field, bool maximum) {
  std::vector<double> gains;
  Quality q;
  for (const CuboidRefinement& cell : r.cells) {
    const RefinedExtreme& e = cell.*field;
    if (!e.refined_run) continue;
    const double g = relative_gain(e, maximum);
    ++q.cells;
    q.improved += e.improved;
    if (std::isinf(g)) {
      ++q.infinite;
      continue;
    }
    gains.push_back(g);
  }
  if (!gains.empty()) {
    std::sort(gains.begin(), gains.end());
    q.median = gains[gains.size() / 2];
    q.max = gains.back();
  }
  return q;
}

// ---------------------------------------------------------------- study 1: algorithm choice

void algorithm_study(const std::string& name) {
  const SafetyMap& map = built(name, 10000);
  const std::vector<int> cells = populated_cuboids(map, g_cells);
  std::printf(
      "\n== %s: algorithm choice, %zu most populated cuboids of a 10k map, %d directions,"
      " starts 4 ==\n",
      name.c_str(), cells.size(), map.num_directions());
  struct Variant {
    const char* label;
    bool mass;
    RefineAlgorithm algorithm;
    VelocityFormulation formulation;
  };
  const std::vector<Variant> variants = {
      {"mass slsqp", true, RefineAlgorithm::kSlsqp, VelocityFormulation::kLifted},
      {"mass mma", true, RefineAlgorithm::kMma, VelocityFormulation::kLifted},
      {"mass ccsaq", true, RefineAlgorithm::kCcsaq, VelocityFormulation::kLifted},
      {"mass cobyla", true, RefineAlgorithm::kCobyla, VelocityFormulation::kLifted},
      {"velocity lifted slsqp", false, RefineAlgorithm::kSlsqp, VelocityFormulation::kLifted},
      {"velocity lifted cobyla", false, RefineAlgorithm::kCobyla, VelocityFormulation::kLifted},
      {"velocity value slsqp", false, RefineAlgorithm::kSlsqp, VelocityFormulation::kValueFunction},
      {"velocity value mma", false, RefineAlgorithm::kMma, VelocityFormulation::kValueFunction},
      {"velocity value cobyla", false, RefineAlgorithm::kCobyla,
       VelocityFormulation::kValueFunction},
  };
  std::vector<MapRefinement> results;
  std::vector<double> times;
  for (const Variant& v : variants) {
    RefineOptions o;
    o.cuboids = cells;
    o.mass = v.mass;
    o.velocities = !v.mass;
    if (v.mass)
      o.mass_algorithm = v.algorithm;
    else
      o.velocity_algorithm = v.algorithm;
    o.velocity_formulation = v.formulation;
    const double start = cpu_seconds();
    results.push_back(refine_map(robot(name), map, o));
    times.push_back(seconds_since(start));
  }
  // Best value over all variants of the same kind, per cell and objective.
  struct Field {
    const char* name;
    RefinedExtreme CuboidRefinement::*field;
    bool maximum, mass;
  };
  const std::vector<Field> fields = {
      {"mass_max", &CuboidRefinement::mass_max, true, true},
      {"mass_min", &CuboidRefinement::mass_min, false, true},
      {"omega_zero_max", &CuboidRefinement::omega_zero_max, true, false},
      {"omega_free_max", &CuboidRefinement::omega_free_max, true, false}};
  std::printf("%-24s %9s %9s  %-16s %8s %9s %9s %7s\n", "variant", "ms/cuboid", "evals/cell",
              "objective", "improved", "median", "max gain", "best");
  for (std::size_t v = 0; v < variants.size(); ++v) {
    const MapRefinement& r = results[v];
    bool first = true;
    for (const Field& f : fields) {
      if (f.mass != variants[v].mass) continue;
      int best = 0;
      for (std::size_t c = 0; c < r.cells.size(); ++c) {
        double top = f.maximum ? -HUGE_VAL : HUGE_VAL;
        for (std::size_t w = 0; w < variants.size(); ++w) {
          if (variants[w].mass != f.mass) continue;
          const double x = (results[w].cells[c].*f.field).refined;
          top = f.maximum ? std::max(top, x) : std::min(top, x);
        }
        const double mine = (r.cells[c].*f.field).refined;
        best += f.maximum ? mine >= top * (1 - 1e-6) : mine <= top * (1 + 1e-6);
      }
      const Quality q = quality(r, f.field, f.maximum);
      std::printf(
          "%-24s %9.1f %9.0f  %-16s %4d/%-3d %8.2f%% %8.2f%% %3d/%-3d%s\n",
          first ? variants[v].label : "",
          first ? 1e3 * times[v] / static_cast<double>(cells.size()) : 0.0,
          first ? static_cast<double>(r.evaluations) / static_cast<double>(r.cells.size()) : 0.0,
          f.name, q.improved, q.cells, 100 * q.median, 100 * q.max, best,
          static_cast<int>(r.cells.size()),
          q.infinite ? (" (+inf in " + std::to_string(q.infinite) + ")").c_str() : "");
      first = false;
    }
  }
}

// ------------------------------------------------------ study 2: sampling against refinement

struct CellKey {
  int x, y, z, d;
  bool operator<(const CellKey& o) const {
    return std::tie(x, y, z, d) < std::tie(o.x, o.y, o.z, o.d);
  }
};

void sampling_study(const std::string& name) {
  double build_small = 0.0;
  const SafetyMap& small = built(name, 10000, &build_small);
  RefineOptions o;
  const double start = cpu_seconds();
  const MapRefinement refined = refine_map(robot(name), small, o);
  const double refine_seconds = seconds_since(start);
  // The sample count a plain build could afford for the cost of build(10k) + refinement.
  const std::int64_t same_cost =
      10000 * static_cast<std::int64_t>(std::lround((build_small + refine_seconds) / build_small));
  std::vector<std::int64_t> sizes = {10000, 100000, same_cost};
  if (g_million) sizes.push_back(1000000);
  std::sort(sizes.begin(), sizes.end());
  sizes.erase(std::unique(sizes.begin(), sizes.end()), sizes.end());
  std::map<std::int64_t, double> build_seconds;
  for (std::int64_t n : sizes) built(name, n, &build_seconds[n]);
  std::printf("\n== %s: sampling against refinement (whole maps, 1 thread, CPU time) ==\n",
              name.c_str());
  for (std::int64_t n : sizes) {
    std::printf("  build %8lld samples: %8.2f s, %zu cuboids%s\n", static_cast<long long>(n),
                build_seconds[n], built(name, n).cuboids.size(),
                n == same_cost ? "  <- same cost as build 10k + refine" : "");
  }
  std::printf(
      "  refine the 10k map:    %8.2f s (%zu cuboids x %d directions, %.1f ms per cuboid,"
      " %lld evaluations)\n",
      refine_seconds, small.cuboids.size(), small.num_directions(),
      1e3 * refine_seconds / static_cast<double>(small.cuboids.size()),
      static_cast<long long>(refined.evaluations));
  struct Row {
    const char* name;
    RefinedExtreme CuboidRefinement::*field;
    const std::vector<double> SafetyMap::*values;
    bool maximum;
  };
  const std::vector<Row> rows = {
      {"mass_max", &CuboidRefinement::mass_max, &SafetyMap::reflected_mass_kg, true},
      {"mass_min", &CuboidRefinement::mass_min, &SafetyMap::reflected_mass_kg, false},
      {"omega_zero_max", &CuboidRefinement::omega_zero_max, &SafetyMap::omega_zero_mps, true},
      {"omega_free_max", &CuboidRefinement::omega_free_max, &SafetyMap::omega_free_mps, true}};
  std::printf(
      "  Per cell (cuboid x direction of the 10k map): how far the extreme moved beyond the"
      " 10k sampled one\n  (median / max, finite cells), and in how many cells refined-10k"
      " is at least as extreme as sampled-N ('beats').\n");
  for (const Row& row : rows) {
    const Quality q = quality(refined, row.field, row.maximum);
    std::printf("  %-15s refined-10k:    median %6.2f%% max %9.2f%% (+inf in %d)\n", row.name,
                100 * q.median, 100 * q.max, q.infinite);
    for (std::int64_t n : sizes) {
      if (n == 10000) continue;
      const SafetyMap& m = built(name, n);
      std::map<CellKey, double> extreme;
      const int D = m.num_directions();
      for (const Cuboid& c : m.cuboids) {
        for (int d = 0; d < D; ++d) {
          double e = row.maximum ? -HUGE_VAL : HUGE_VAL;
          for (std::int32_t k : c.samples) {
            const double v = (m.*row.values)[static_cast<std::size_t>(k) * D + d];
            e = row.maximum ? std::max(e, v) : std::min(e, v);
          }
          extreme[{c.index.x(), c.index.y(), c.index.z(), d}] = e;
        }
      }
      std::vector<double> moves;
      int beats = 0, cells = 0;
      for (const CuboidRefinement& cell : refined.cells) {
        const Cuboid& c = small.cuboids[static_cast<std::size_t>(cell.cuboid)];
        const auto it = extreme.find({c.index.x(), c.index.y(), c.index.z(), cell.direction});
        if (it == extreme.end()) continue;
        const RefinedExtreme& e = cell.*row.field;
        ++cells;
        beats += row.maximum ? e.refined >= it->second : e.refined <= it->second;
        if (std::isfinite(e.sampled) && std::isfinite(it->second) && e.sampled != 0.0) {
          moves.push_back(row.maximum ? it->second / e.sampled - 1 : 1 - it->second / e.sampled);
        }
      }
      std::sort(moves.begin(), moves.end());
      const std::string label = "sampled-" + std::to_string(n / 1000) + "k:";
      std::printf("  %-15s %-14s median %6.2f%% max %9.2f%%; refined-10k beats it in %d/%d cells\n",
                  "", label.c_str(), moves.empty() ? 0 : 100 * moves[moves.size() / 2],
                  moves.empty() ? 0 : 100 * moves.back(), beats, cells);
    }
  }
}

// -------------------------------------------------------- study 3: number of starts (k)

void starts_study(const std::string& name) {
  const SafetyMap& map = built(name, 10000);
  const std::vector<int> cells = populated_cuboids(map, g_cells);
  std::printf(
      "\n== %s: starts k and their separation (SLSQP mass, lifted SLSQP velocity), %zu"
      " cuboids ==\n",
      name.c_str(), cells.size());
  const std::vector<std::pair<int, double>> ks = {{1, 0.0}, {2, 0.0},  {4, 0.0}, {4, 0.25},
                                                  {4, 1.0}, {8, 0.25}, {8, 1.0}};
  std::vector<MapRefinement> results;
  std::vector<double> times;
  for (auto [k, separation] : ks) {
    RefineOptions o;
    o.cuboids = cells;
    o.starts = k;
    o.start_separation_rad = separation;
    const double start = cpu_seconds();
    results.push_back(refine_map(robot(name), map, o));
    times.push_back(seconds_since(start));
  }
  const std::vector<std::pair<const char*, std::pair<RefinedExtreme CuboidRefinement::*, bool>>>
      fields = {{"mass_max", {&CuboidRefinement::mass_max, true}},
                {"mass_min", {&CuboidRefinement::mass_min, false}},
                {"omega_zero_max", {&CuboidRefinement::omega_zero_max, true}},
                {"omega_free_max", {&CuboidRefinement::omega_free_max, true}}};
  std::printf("  %2s %5s %10s", "k", "sep", "ms/cuboid");
  for (const auto& f : fields) std::printf(" %26s", f.first);
  std::printf("\n");
  for (std::size_t v = 0; v < ks.size(); ++v) {
    std::printf("  %2d %5.2f %10.1f", ks[v].first, ks[v].second,
                1e3 * times[v] / static_cast<double>(cells.size()));
    for (const auto& [label, spec] : fields) {
      const auto [field, maximum] = spec;
      int best = 0;
      for (std::size_t c = 0; c < results[v].cells.size(); ++c) {
        double top = maximum ? -HUGE_VAL : HUGE_VAL;
        for (const MapRefinement& r : results) {
          const double x = (r.cells[c].*field).refined;
          top = maximum ? std::max(top, x) : std::min(top, x);
        }
        const double mine = (results[v].cells[c].*field).refined;
        best += maximum ? mine >= top * (1 - 1e-6) : mine <= top * (1 + 1e-6);
      }
      const Quality q = quality(results[v], field, maximum);
      std::printf("   med %6.2f%% best %3d/%-3zu", 100 * q.median, best, results[v].cells.size());
    }
    std::printf("\n");
  }
}

// ---------------------------------------------------------------- Google Benchmark timings

void BM_RefineCuboid(benchmark::State& state, const char* name) {
  const SafetyMap& map = built(name, 10000);
  const std::vector<int> cells = populated_cuboids(map, 4);
  RefineOptions o;
  std::size_t next = 0;
  for (auto _ : state) {
    o.cuboids = {cells[next++ % cells.size()]};
    benchmark::DoNotOptimize(refine_map(robot(name), map, o).cells.size());
  }
  state.counters["directions"] = map.num_directions();
}

void BM_Redundancy(benchmark::State& state, bool trace) {
  const Model& model = robot("panda");
  std::mt19937 rng(5);
  std::vector<VecX> starts;
  for (int i = 0; i < 16; ++i) {
    VecX q(model.dof());
    for (int j = 0; j < model.dof(); ++j) {
      const Dof& d = model.dof_at(j);
      q[j] = 0.5 * (d.lower + d.upper) +
             0.35 * (d.upper - d.lower) * std::uniform_real_distribution<double>(-1, 1)(rng);
    }
    starts.push_back(q);
  }
  MassReductionOptions o;
  if (!trace) o.trace_steps = 0;
  std::size_t next = 0;
  double gained = 0.0;
  for (auto _ : state) {
    MassReductionRequest r;
    r.q0 = starts[next++ % starts.size()];
    r.u = Vec3::UnitX();
    const MassReduction m = minimize_reflected_mass(model, r, o);
    gained += m.mass_before_kg - m.mass_after_kg;
  }
  state.counters["kg_lower"] = gained / static_cast<double>(state.iterations());
}

void BM_BuildMap(benchmark::State& state, const char* name) {
  for (auto _ : state) {
    BuildControl control;
    control.threads = 1;
    benchmark::DoNotOptimize(build_map(robot(name), params(state.range(0)), control).size());
  }
}

BENCHMARK_CAPTURE(BM_RefineCuboid, puma560, "puma560")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_RefineCuboid, panda, "panda")->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Redundancy, panda_traced, true)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Redundancy, panda_local_only, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_BuildMap, puma560, "puma560")
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);
BENCHMARK_CAPTURE(BM_BuildMap, panda, "panda")
    ->Arg(10000)
    ->Arg(100000)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--study") == 0) g_study = true;
    if (std::strcmp(argv[i], "--million") == 0) g_million = true;
    if (std::strncmp(argv[i], "--cells=", 8) == 0) g_cells = std::atoi(argv[i] + 8);
  }
  if (g_study) {
    for (const char* name : {"puma560", "panda"}) algorithm_study(name);
    for (const char* name : {"puma560", "panda"}) starts_study(name);
    for (const char* name : {"puma560", "panda"}) sampling_study(name);
    std::fflush(stdout);
  }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
