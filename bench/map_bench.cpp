// Whole maps: build time, bytes stored per sample, and payload updates of the whole map against
// a rebuild in the same run, and a box payload's leading point against one fixed point of
// interest (PUMA 560 and Panda, 6 directions). --samples N (default 100000).
#include <benchmark/benchmark.h>

#include <sys/resource.h>
#include <cstring>
#include <map>
#include <memory>

#include "bench/ratio_reporter.hpp"
#include "core/model/urdf_loader.hpp"
#include "core/safety_map/codec.hpp"
#include "core/safety_map/payload_map.hpp"

namespace {

using namespace safetymap;

std::int64_t g_samples = 100000;

const Model& robot(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Model>> cache;
  auto& slot = cache[name];
  if (!slot) {
    slot = std::make_unique<Model>(
        load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/" + name + ".urdf"));
  }
  return *slot;
}

MapParams params() {
  MapParams p;
  p.samples = g_samples;
  return p;
}

const SafetyMap& built(const std::string& name) {
  static std::map<std::string, std::unique_ptr<SafetyMap>> cache;
  auto& slot = cache[name];
  if (!slot) slot = std::make_unique<SafetyMap>(build_map(robot(name), params()));
  return *slot;
}

Payload paper_payload(bool with_point) {
  Payload p;
  p.mass_kg = 2.0;
  p.p_ECm = Vec3(0.05, 0.01, 0.015);
  p.I_Cm_E = Vec3(0.2, 0.3, 0.4).asDiagonal();
  if (with_point) p.points.push_back({"tool_tip", Vec3(0, 0, 0.1)});
  return p;
}

long peak_rss_kb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss;
}

void BM_Rebuild_Map(benchmark::State& state, const char* name) {
  const long before = peak_rss_kb();
  for (auto _ : state) {
    const SafetyMap map = build_map(robot(name), params());
    benchmark::DoNotOptimize(map.K_pseudo.data());
    state.counters["samples"] = static_cast<double>(map.size());
    state.counters["bytes_per_sample"] =
        static_cast<double>(encoded_sample_bytes(map.dof, map.num_directions()));
  }
  state.counters["peak_rss_growth_MB"] = static_cast<double>(peak_rss_kb() - before) / 1024.0;
}

void BM_Ours_PayloadMass(benchmark::State& state, const char* name) {
  const SafetyMap& map = built(name);
  PayloadMapOptions options;
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        apply_payload(robot(name), map, paper_payload(false), options).cells.size());
  }
}

void BM_Ours_PayloadPointVelocities(benchmark::State& state, const char* name) {
  const SafetyMap& map = built(name);
  PayloadMapOptions options;
  options.velocities = true;
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        apply_payload(robot(name), map, paper_payload(true), options).cells.size());
  }
}

// The price of the leading point: a box payload's leading point per sample and direction against
// one fixed point of interest (the same payload otherwise), masses only and with velocities.
Payload box_payload() {
  Payload p = paper_payload(false);
  p.shape = PayloadShape{BoxShape{Vec3(0.02, 0.0, 0.08), Vec3(0.04, 0.03, 0.06),
                                  rotation_from_rpy(Vec3(0.1, -0.2, 0.3))}};
  return p;
}

void update(benchmark::State& state, const char* name, const Payload& payload, bool velocities) {
  const SafetyMap& map = built(name);
  PayloadMapOptions options;
  options.velocities = velocities;
  options.iso.regions = {"chest"};
  for (auto _ : state) {
    benchmark::DoNotOptimize(apply_payload(robot(name), map, payload, options).cells.size());
  }
}

void BM_LeadingBox_Mass(benchmark::State& state, const char* name) {
  update(state, name, box_payload(), false);
}
void BM_FixedPoint_Mass(benchmark::State& state, const char* name) {
  update(state, name, paper_payload(true), false);
}
void BM_LeadingBox_Velocities(benchmark::State& state, const char* name) {
  update(state, name, box_payload(), true);
}
void BM_FixedPoint_Velocities(benchmark::State& state, const char* name) {
  update(state, name, paper_payload(true), true);
}

#define SM_BENCH(fn)                                                                       \
  BENCHMARK_CAPTURE(fn, puma560, "puma560")->Unit(benchmark::kMillisecond)->Iterations(3); \
  BENCHMARK_CAPTURE(fn, panda, "panda")->Unit(benchmark::kMillisecond)->Iterations(3)

SM_BENCH(BM_Rebuild_Map);
SM_BENCH(BM_Ours_PayloadMass);
SM_BENCH(BM_Ours_PayloadPointVelocities);
SM_BENCH(BM_LeadingBox_Mass);
SM_BENCH(BM_FixedPoint_Mass);
SM_BENCH(BM_LeadingBox_Velocities);
SM_BENCH(BM_FixedPoint_Velocities);

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "--samples=", 10) == 0) g_samples = std::atoll(argv[i] + 10);
  }
  return safetymap::bench::run_with_ratios(argc, argv,
                                           {{"Ours_PayloadMass", "Rebuild_Map"},
                                            {"Ours_PayloadPointVelocities", "Rebuild_Map"},
                                            {"LeadingBox_Mass", "FixedPoint_Mass"},
                                            {"LeadingBox_Velocities", "FixedPoint_Velocities"}});
}
