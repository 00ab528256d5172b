// The physics embedded in a 1 kHz control loop, no server: for each state (q, qd) of a joint
// motion, the tip's speed and direction, the exact reflected mass along that direction, the
// ISO/TS 15066 permitted speed for one body region and the velocity scaling factor that keeps
// the tip within it. Everything is allocated before the loop; the loop counts the heap
// allocations it makes (glibc's malloc is interposed below) and prints the count.
//
//   control_loop ROBOT.urdf [--states N] [--region NAME] [--quasi-static] [--no-pacing]
//
// Assumptions printed with the results: the tip is the point that may strike, no payload, the
// region's force limit (no contact area), the motion is a sine sweep of every joint at half its
// velocity limit around a bent pose.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <numbers>
#include <string>
#include <thread>

#include "core/biomech/iso_ts_15066.hpp"
#include "core/dynamics/dynamics.hpp"
#include "core/model/urdf_loader.hpp"

namespace {

std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};

void count_allocation() {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1);
}

}  // namespace

// Every heap allocation in this program goes through these (operator new calls malloc).
extern "C" {
void* __libc_malloc(std::size_t size);
void* __libc_calloc(std::size_t count, std::size_t size);
void* __libc_realloc(void* pointer, std::size_t size);
void* malloc(std::size_t size) noexcept {
  count_allocation();
  return __libc_malloc(size);
}
void* calloc(std::size_t count, std::size_t size) noexcept {
  count_allocation();
  return __libc_calloc(count, size);
}
void* realloc(void* pointer, std::size_t size) noexcept {
  count_allocation();
  return __libc_realloc(pointer, size);
}
}

namespace {

struct Options {
  std::string urdf;
  int states = 500;
  std::string region = "hand_fingers";
  safetymap::ContactType contact = safetymap::ContactType::kTransient;
  bool pacing = true;
};

[[noreturn]] void usage(const std::string& problem) {
  std::fprintf(stderr,
               "control_loop: %s\nusage: control_loop ROBOT.urdf [--states N] [--region NAME] "
               "[--quasi-static] [--no-pacing]\n",
               problem.c_str());
  std::exit(2);
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const bool has_value = i + 1 < argc;
    if (arg == "--states" && has_value) {
      o.states = std::atoi(argv[++i]);
      if (o.states < 1) usage("--states: '" + std::string(argv[i]) + "' must be an integer >= 1");
    } else if (arg == "--region" && has_value) {
      o.region = argv[++i];
    } else if (arg == "--quasi-static") {
      o.contact = safetymap::ContactType::kQuasiStatic;
    } else if (arg == "--no-pacing") {
      o.pacing = false;
    } else if (!arg.starts_with("--") && o.urdf.empty()) {
      o.urdf = arg;
    } else {
      usage("unknown or incomplete argument '" + arg + "'");
    }
  }
  if (o.urdf.empty()) usage("give the robot's URDF file");
  return o;
}

}  // namespace

int main(int argc, char** argv) try {
  using namespace safetymap;
  const Options options = parse(argc, argv);
  const BodyRegion& region = body_region(options.region);  // throws listing the valid names

  const Model model = load_urdf_file(options.urdf);
  model.check_velocity_limits();
  for (const std::string& warning : model.warnings()) std::printf("model: %s\n", warning.c_str());
  const int n = model.dof();
  const VecX lower = model.lower_limits();
  const VecX upper = model.upper_limits();
  const VecX qd_max = model.velocity_limits();

  // The motion: q_i(t) = c_i + a_i sin(w t) with a_i w = qd_max_i / 2, around a bent pose c.
  constexpr double kPeriodS = 1e-3;
  const double w = 2.0 * std::numbers::pi * 0.5;
  VecX centre(n), amplitude(n);
  for (int i = 0; i < n; ++i) {
    amplitude[i] = 0.5 * qd_max[i] / w;
    const double mid = std::isfinite(lower[i] + upper[i]) ? 0.5 * (lower[i] + upper[i]) : 0.0;
    const double bent = mid + (i % 2 == 0 ? 0.4 : -0.6);
    centre[i] = std::clamp(bent, lower[i] + amplitude[i], upper[i] - amplitude[i]);
  }

  Workspace ws(model);
  VecX q(n), qd(n);
  double min_scaling = 1.0, min_scaling_t = 0.0, max_speed = 0.0, max_mass = 0.0;
  double slowest_cycle_s = 0.0, total_compute_s = 0.0;
  int overruns = 0;

  std::printf("robot %s: %d joints, %s -> %s\n", model.name().c_str(), n, model.base_link().c_str(),
              model.tip_link().c_str());
  std::printf(
      "assumed: the tip may strike region %s (%s contact, force limit, no contact area); "
      "no payload; every joint sweeps at half its velocity limit\n",
      std::string(region.name).c_str(),
      options.contact == ContactType::kTransient ? "transient" : "quasi-static");

  {  // the counter sees an allocation (else its zero below would prove nothing)
    g_allocations = 0;
    g_counting = true;
    const VecX probe = VecX::Zero(64);
    g_counting = false;
    if (g_allocations.load() == 0 || probe.size() != 64) {
      std::fprintf(stderr, "control_loop: the allocation counter does not see malloc\n");
      return 1;
    }
  }
  g_allocations = 0;
  g_counting = true;
  auto next = std::chrono::steady_clock::now();
  for (int k = 0; k < options.states; ++k) {
    const auto start = std::chrono::steady_clock::now();
    const double t = k * kPeriodS;
    for (int i = 0; i < n; ++i) {
      q[i] = centre[i] + amplitude[i] * std::sin(w * t);
      qd[i] = amplitude[i] * w * std::cos(w * t);
    }
    compute_dynamics(model, ws, q);
    const Vec3 v = ws.J_WE.topRows<3>() * qd;
    const double speed = v.norm();
    double scaling = 1.0;
    if (speed > 1e-9) {
      const ReflectedMass mass = reflected_mass(ws.K_pseudo, v / speed);
      const SafeVelocity safe = safe_velocity(mass.mass_kg, region.name, options.contact);
      scaling = safe.permitted ? std::min(1.0, safe.v_max_m_per_s / speed) : 0.0;
      max_mass = std::max(max_mass, mass.reachable ? mass.mass_kg : 0.0);
    }
    max_speed = std::max(max_speed, speed);
    if (scaling < min_scaling) {
      min_scaling = scaling;
      min_scaling_t = t;
    }
    const double compute_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    total_compute_s += compute_s;
    slowest_cycle_s = std::max(slowest_cycle_s, compute_s);
    if (compute_s > kPeriodS) ++overruns;
    if (options.pacing) {
      next += std::chrono::microseconds(1000);
      std::this_thread::sleep_until(next);
    }
  }
  g_counting = false;
  const long allocations = g_allocations.load();

  std::printf("states: %d at %.0f Hz%s\n", options.states, 1.0 / kPeriodS,
              options.pacing ? "" : " (not paced)");
  std::printf("compute per state: mean %.1f us, slowest %.1f us, %d over the period\n",
              1e6 * total_compute_s / options.states, 1e6 * slowest_cycle_s, overruns);
  std::printf("largest tip speed %.4f m/s, largest reflected mass %.4f kg\n", max_speed, max_mass);
  std::printf("velocity scaling factor: %.6f (smallest, at t = %.3f s)\n", min_scaling,
              min_scaling_t);
  std::printf("heap allocations in the loop: %ld\n", allocations);
  return allocations == 0 ? 0 : 1;
} catch (const std::exception& error) {
  std::fprintf(stderr, "control_loop: %s\n", error.what());
  return 1;
}
