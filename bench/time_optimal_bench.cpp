// The time-optimal timing on the shipped PUMA 560 with the paper's payload as a box (its leading
// point checked), one point of interest and the chest: the whole call at N = 250, 1000 and 4000
// grid intervals on one and two threads, reported per grid point, against the existing linear
// check (check_trajectory) at about as many samples, measured in the same run.
// Measured 2026-12-25 on a quiet machine (docs/benchmarks.md, section 7, third round):
// BM_TimeOptimal/N:1000 4.42 and 4.51 ms on two threads, 7.14 and 7.32 ms on one (88.9 M
// instructions per timing, 115.3 M before the round), against 7.03 ms for the linear check. The
// issue's goal is 5 ms.
#include <benchmark/benchmark.h>

#include <string>
#include <vector>

#include "core/model/urdf_loader.hpp"
#include "engine/time_optimal.hpp"
#include "server/malloc_retention.hpp"

namespace {

using namespace safetymap;
using namespace safetymap::engine;

const Model& puma() {
  static const Model model =
      load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf");
  return model;
}

VecX vec(std::initializer_list<double> values) {
  VecX v(static_cast<Eigen::Index>(values.size()));
  Eigen::Index i = 0;
  for (double x : values) v[i++] = x;
  return v;
}

TrajectoryRequest path() {
  TrajectoryRequest r;
  r.waypoints = {{0.0, vec({0.0, 0.3, -0.5, 0.0, 0.4, 0.0}), std::nullopt},
                 {0.6, vec({0.3, 0.4, -0.6, 0.2, 0.4, 0.1}), std::nullopt},
                 {1.2, vec({0.9, 0.6, -0.9, 0.5, 0.2, 0.4}), std::nullopt},
                 {2.0, vec({1.5, 0.8, -1.2, 0.9, -0.1, 0.8}), std::nullopt}};
  r.iso.regions = {"chest"};
  Payload payload;
  payload.mass_kg = 2.0;
  payload.p_ECm = Vec3(0.05, 0.01, 0.015);
  payload.I_Cm_E = Vec3(0.2, 0.3, 0.4).asDiagonal();
  BoxShape box;
  box.centre_m = Vec3(0.0, 0.0, 0.1);
  box.half_extents_m = Vec3(0.2, 0.05, 0.1);
  payload.shape = PayloadShape{box};
  r.payload = payload;
  r.points.push_back({PointOfInterest{"tool", Vec3(0.0, 0.0, 0.15)}, {}});
  return r;
}

// range(0): grid intervals N; range(1): threads that evaluate the states. Real time, and the CPU
// time of the whole process (every thread).
void BM_TimeOptimal(benchmark::State& state) {
  TimeOptimalRequest r;
  r.path = path();
  r.acceleration_limits = VecX::Constant(6, 4.0);
  r.grid_points = static_cast<int>(state.range(0));
  r.threads = static_cast<int>(state.range(1));
  Workspace ws(puma());
  int passes = 0;
  for (auto _ : state) {
    const TimeOptimalTrajectory t = time_optimal_trajectory(puma(), ws, r);
    passes = t.passes;
    benchmark::DoNotOptimize(t.duration_s);
  }
  state.counters["solves"] = passes;
  state.counters["threads"] = state_threads(r.threads, time_optimal_states(r.grid_points));
  state.counters["per_grid_point"] = benchmark::Counter(
      static_cast<double>(r.grid_points),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_TimeOptimal)
    ->ArgNames({"N", "threads"})
    ->Args({250, 1})
    ->Args({1000, 1})
    ->Args({4000, 1})
    ->Args({250, 2})
    ->Args({1000, 2})
    ->Args({4000, 2})
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// The reference: the linear check of 3 segments at resolution 332 (1002 samples), with its
// re-check between the samples (8017 samples).
void BM_CheckTrajectoryReference(benchmark::State& state) {
  TrajectoryRequest r = path();
  r.resolution = 332;
  Workspace ws(puma());
  for (auto _ : state) {
    const TrajectoryCheck c = check_trajectory(puma(), ws, r);
    benchmark::DoNotOptimize(c.max_ratio);
  }
  // Each segment is checked at resolution + 2 samples, both ends included.
  const double checked =
      static_cast<double>((r.waypoints.size() - 1) * static_cast<std::size_t>(r.resolution + 2));
  state.counters["per_sample"] = benchmark::Counter(
      checked, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_CheckTrajectoryReference)->Unit(benchmark::kMillisecond);

// The re-check alone: the part of the check above that samples between the checked samples.
void BM_CheckTrajectoryRecheck(benchmark::State& state) {
  TrajectoryRequest r = path();
  r.resolution = 332;
  Workspace ws(puma());
  std::size_t samples = 0;
  for (auto _ : state) {
    const TrajectoryVerification v = verify_trajectory(puma(), ws, r);
    benchmark::DoNotOptimize(v.max_ratio);
    samples = v.samples;
  }
  state.counters["per_sample"] = benchmark::Counter(
      static_cast<double>(samples),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_CheckTrajectoryRecheck)->Unit(benchmark::kMillisecond);

}  // namespace

// The engine as safetymapd runs it: with the daemon's allocator settings, under which a timing's
// buffers (about 0.7 MB at N = 1000) are reused from call to call instead of being given back to
// the system and faulted in again (docs/benchmarks.md, section 7). --glibc-defaults measures
// without them.
int main(int argc, char** argv) {
  bool glibc_defaults = false;
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--glibc-defaults") glibc_defaults = true;
  }
  if (!glibc_defaults) safetymap::server::bound_malloc_retention();
  std::vector<char*> rest;
  for (int i = 0; i < argc; ++i) {
    if (std::string(argv[i]) != "--glibc-defaults") rest.push_back(argv[i]);
  }
  int count = static_cast<int>(rest.size());
  benchmark::Initialize(&count, rest.data());
  if (benchmark::ReportUnrecognizedArguments(count, rest.data())) return 1;
  benchmark::AddCustomContext("malloc", glibc_defaults ? "glibc defaults" : "as safetymapd");
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
