// The whole arm's cost per state (issue #26): engine::speed_limit_at, the check of one state
// behind StreamSpeedLimit, on the shipped PUMA 560 with the paper's payload and the chest as
// region, with capsules on links 2 to 6 (10 capsule ends, each along its own motion with the
// whole arm's reflected mass) against the same setup on the tip alone. The ratio printed at the
// end is the tip-only time over the whole arm's, both from the same run (ratio_reporter.hpp).
#include <benchmark/benchmark.h>

#include <array>
#include <cmath>
#include <optional>

#include "bench/ratio_reporter.hpp"
#include "core/model/urdf_loader.hpp"
#include "engine/robot_source.hpp"
#include "engine/trajectory.hpp"

namespace safetymap::bench {
namespace {

Model puma(bool capsules) {
  UrdfOptions options;
  if (capsules) {
    options.links.capsules = {{"link2", 0.1, std::nullopt},
                              {"link3", 0.08, std::array<Vec3, 2>{Vec3::Zero(), Vec3(0, 0, 0.4)}},
                              {"link4", 0.06, std::array<Vec3, 2>{Vec3::Zero(), Vec3(0, 0, 0.1)}},
                              {"link5", 0.05, std::array<Vec3, 2>{Vec3::Zero(), Vec3(0, 0, 0.1)}},
                              {"link6", 0.05, std::array<Vec3, 2>{Vec3::Zero(), Vec3(0, 0, 0.1)}}};
  }
  return load_urdf_file(engine::shipped_robot_path("puma560"), options);
}

// 64 states along a smooth path, cycled (the stream's states change every call).
void speed_limit_per_state(benchmark::State& state, bool capsules) {
  const Model model = puma(capsules);
  engine::TrajectoryRequest setup;
  setup.payload =
      Payload{2.0, Vec3(0.05, 0.01, 0.015), Mat3::Zero(), {}, std::nullopt, std::nullopt};
  setup.iso.regions = {"chest"};
  const engine::SpeedLimitPlan plan = engine::plan_speed_limit(model, setup);
  Workspace ws(model);
  engine::StateSpeedLimit out;
  std::vector<VecX> qs, qds;
  for (int k = 0; k < 64; ++k) {
    VecX q(6), qd(6);
    for (int i = 0; i < 6; ++i) {
      q[i] = 0.3 * std::sin(0.1 * k + i);
      qd[i] = 0.8 * std::cos(0.1 * k + 0.5 * i);
    }
    qs.push_back(q);
    qds.push_back(qd);
  }
  std::size_t k = 0;
  for (auto _ : state) {
    engine::speed_limit_at(model, ws, setup, plan, qs[k], qds[k], out);
    benchmark::DoNotOptimize(out.scaling);
    k = (k + 1) % qs.size();
  }
  state.counters["points"] = static_cast<double>(plan.point_names.size());
}

void BM_SpeedLimitPerState_Ours_WholeArm(benchmark::State& state) {
  speed_limit_per_state(state, true);
}
void BM_SpeedLimitPerState_TipOnly_WholeArm(benchmark::State& state) {
  speed_limit_per_state(state, false);
}
BENCHMARK(BM_SpeedLimitPerState_Ours_WholeArm)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_SpeedLimitPerState_TipOnly_WholeArm)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace safetymap::bench

int main(int argc, char** argv) {
  return safetymap::bench::run_with_ratios(argc, argv, {{"Ours_WholeArm", "TipOnly_WholeArm"}});
}
