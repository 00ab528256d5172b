// Per configuration: the payload update laws (from the cached K_pseudo) against recomputation from
// scratch (CRBA and K_pseudo of the model with the payload fixed to the tip), in the same run.
#include <benchmark/benchmark.h>

#include <map>
#include <memory>
#include <random>

#include "bench/ratio_reporter.hpp"
#include "core/common/error.hpp"
#include "core/model/urdf_loader.hpp"
#include "core/payload/payload.hpp"

namespace {

using namespace safetymap;

struct Case {
  Model model;
  Model loaded;
  Payload payload;
  std::vector<VecX> qs;
  std::vector<Mat6> K_pseudo;  // cached payload-free K_pseudo per configuration
  std::vector<Mat3> R_WE;      // cached tip orientation
};

Case& fixture(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Case>> cache;
  auto& slot = cache[name];
  if (!slot) {
    Model model = load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/" + name + ".urdf");
    Payload payload;  // the paper's payload
    payload.mass_kg = 2.0;
    payload.p_ECm = Vec3(0.05, 0.01, 0.015);
    payload.I_Cm_E = Vec3(0.2, 0.3, 0.4).asDiagonal();
    Model loaded = attach_payload(model, payload);
    std::mt19937 rng(3);
    Workspace ws(model);
    std::vector<VecX> qs;
    std::vector<Mat6> K_pseudo;
    std::vector<Mat3> R;
    for (int k = 0; k < 256; ++k) {
      VecX q(model.dof());
      for (int i = 0; i < model.dof(); ++i) {
        q[i] = std::uniform_real_distribution<double>(model.dof_at(i).lower,
                                                      model.dof_at(i).upper)(rng);
      }
      compute_dynamics(model, ws, q);
      qs.push_back(q);
      K_pseudo.push_back(ws.K_pseudo);
      R.push_back(ws.X_WE.R);
    }
    slot =
        std::make_unique<Case>(Case{std::move(model), std::move(loaded), payload, qs, K_pseudo, R});
  }
  return *slot;
}

void BM_Ours_Exact(benchmark::State& state, const char* name) {
  Case& c = fixture(name);
  std::size_t k = 0;
  for (auto _ : state) {
    const std::size_t i = k++ & 255;
    const Mat6 K_pseudo_star =
        exact_update(c.K_pseudo[i], payload_spatial_inertia(c.payload, c.R_WE[i]));
    benchmark::DoNotOptimize(reflected_mass(K_pseudo_star, Vec3::UnitX()).mass_kg);
  }
}

void BM_Ours_Factored(benchmark::State& state, const char* name) {
  Case& c = fixture(name);
  ExactPayloadUpdate update(c.payload);
  std::size_t k = 0;
  for (auto _ : state) {
    const std::size_t i = k++ & 255;
    update.prepare(c.K_pseudo[i], c.R_WE[i]);
    benchmark::DoNotOptimize(update.mass(Vec3::UnitX()).mass_kg);
  }
}

// Two configurations per pass (ExactPayloadUpdatePair), timed per configuration: every other
// iteration prepares the next pair and takes both masses.
void BM_Ours_FactoredPair(benchmark::State& state, const char* name) {
  Case& c = fixture(name);
  ExactPayloadUpdatePair update(c.payload);
  std::size_t k = 0;
  for (auto _ : state) {
    const std::size_t i = k++ & 255;
    if ((i & 1) == 0) {
      update.prepare(c.K_pseudo[i], c.R_WE[i], c.K_pseudo[i + 1], c.R_WE[i + 1]);
      const std::array<ReflectedMass, 2> m = update.mass(Vec3::UnitX());
      benchmark::DoNotOptimize(m[0].mass_kg);
      benchmark::DoNotOptimize(m[1].mass_kg);
    }
  }
}

void BM_Ours_Schur(benchmark::State& state, const char* name) {
  Case& c = fixture(name);
  std::size_t k = 0;
  for (auto _ : state) {
    const std::size_t i = k++ & 255;
    try {
      const Mat3 K_pseudo_vv = schur_update_vv(c.K_pseudo[i], c.model.dof(), c.payload, c.R_WE[i]);
      benchmark::DoNotOptimize(K_pseudo_vv.data());
    } catch (const NotApplicable&) {
    }
  }
}

void BM_Scratch_Exact(benchmark::State& state, const char* name) {
  Case& c = fixture(name);
  Workspace ws(c.loaded);
  std::size_t k = 0;
  for (auto _ : state) {
    compute_dynamics(c.loaded, ws, c.qs[k++ & 255]);
    benchmark::DoNotOptimize(reflected_mass(ws.K_pseudo, Vec3::UnitX()).mass_kg);
  }
}

#define SM_BENCH(fn)                                       \
  BENCHMARK_CAPTURE(fn, puma560, "puma560")->MinTime(0.3); \
  BENCHMARK_CAPTURE(fn, panda, "panda")->MinTime(0.3)

SM_BENCH(BM_Ours_Exact);
SM_BENCH(BM_Ours_Schur);
SM_BENCH(BM_Ours_Factored);
SM_BENCH(BM_Ours_FactoredPair);
SM_BENCH(BM_Scratch_Exact);

}  // namespace

int main(int argc, char** argv) {
  return safetymap::bench::run_with_ratios(argc, argv,
                                           {{"Ours_Exact", "Scratch_Exact"},
                                            {"Ours_Factored", "Scratch_Exact"},
                                            {"Ours_FactoredPair", "Scratch_Exact"},
                                            {"Ours_Schur", "Scratch_Exact"}});
}
