#include "core/safety_map/safety_map.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <map>
#include <mutex>
#include <thread>

#include "core/common/error.hpp"
#include "core/velocity/velocity.hpp"

namespace safetymap {
namespace {

std::uint64_t splitmix64(std::uint64_t& state) {
  std::uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

std::string vec_text(const Vec3& v) {
  return "(" + format_number(v.x()) + ", " + format_number(v.y()) + ", " + format_number(v.z()) +
         ")";
}

// Where the percentile at fraction lies: between order statistics lower and lower + 1 of n
// values, at weight (linear interpolation).
struct Rank {
  std::size_t lower;
  double weight;
};

Rank rank_of(double fraction, std::size_t n) {
  const double position = fraction * static_cast<double>(n - 1);
  const std::size_t lower = static_cast<std::size_t>(std::floor(position));
  return {lower, position - static_cast<double>(lower)};
}

// a = order statistic r.lower, b() = the next one (evaluated only when needed).
template <class Next>
double interpolate(const Rank& r, std::size_t n, double a, Next b) {
  if (r.weight == 0.0 || r.lower + 1 >= n) return a;
  const double next = b();
  return a == next ? a : a + r.weight * (next - a);
}

}  // namespace

const char* to_string(BuildPhase phase) {
  switch (phase) {
    case BuildPhase::kSampling:
      return "sampling";
    case BuildPhase::kRefining:
      return "refining";
  }
  return "unknown";
}

std::vector<Vec3> MapParams::default_directions() {
  return {Vec3::UnitX(),  -Vec3::UnitX(), Vec3::UnitY(),
          -Vec3::UnitY(), Vec3::UnitZ(),  -Vec3::UnitZ()};
}

MapParams validated(const MapParams& params, const MapLimits& limits) {
  MapParams out = params;
  if (!std::isfinite(params.cuboid_side_m) || params.cuboid_side_m <= 0.0) {
    throw InvalidInput("cuboid_side_m = " + format_number(params.cuboid_side_m) +
                       " must be positive and finite");
  }
  if (params.samples < 1 || params.samples > limits.max_samples) {
    throw InvalidInput("samples = " + std::to_string(params.samples) + " must be between 1 and " +
                       "the limit max_samples = " + std::to_string(limits.max_samples));
  }
  if (params.directions.empty()) throw InvalidInput("directions: at least one is needed");
  if (static_cast<int>(params.directions.size()) > limits.max_directions) {
    throw InvalidInput(
        "directions: " + std::to_string(params.directions.size()) +
        " given, more than the limit max_directions = " + std::to_string(limits.max_directions));
  }
  for (std::size_t d = 0; d < params.directions.size(); ++d) {
    const std::string field = "directions[" + std::to_string(d) + "]";
    out.directions[d] = unit_direction(params.directions[d], field.c_str());
  }
  if (!params.p_ER.allFinite()) {
    throw InvalidInput("reference_point_m = " + vec_text(params.p_ER) + " is not finite");
  }
  if (params.p_ER.cwiseAbs().maxCoeff() > kMaxLengthM) {
    throw InvalidInput("reference_point_m = " + vec_text(params.p_ER) + " is more than " +
                       format_number(kMaxLengthM) + " m from the tip");
  }
  if (params.bounds) {
    const Eigen::AlignedBox3d& b = *params.bounds;
    if (!b.min().allFinite() || !b.max().allFinite() ||
        (b.min().array() >= b.max().array()).any()) {
      throw InvalidInput("bounds: min " + vec_text(b.min()) + " must be finite and below max " +
                         vec_text(b.max()));
    }
  }
  return out;
}

Stats summarize(std::vector<double>& values) {
  if (values.empty()) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    return {nan, nan, nan, nan, nan};
  }
  // Selection, not a full sort: the median first, then p05 among the values below it and p95
  // among those above (the same order statistics as three selections over all values).
  const std::size_t n = values.size();
  const auto first = values.begin();
  const auto at = [&](std::size_t i) { return first + static_cast<std::ptrdiff_t>(i); };
  const Rank m = rank_of(0.5, n), lo = rank_of(0.05, n), hi = rank_of(0.95, n);
  std::nth_element(first, at(m.lower), values.end());
  const double a_m = values[m.lower];
  const auto next_m = [&] { return *std::min_element(at(m.lower + 1), values.end()); };
  const double median = interpolate(m, n, a_m, next_m);

  double p05;
  if (lo.lower < m.lower) {
    std::nth_element(first, at(lo.lower), at(m.lower));
    p05 = interpolate(lo, n, values[lo.lower], [&] {
      return lo.lower + 1 < m.lower ? *std::min_element(at(lo.lower + 1), at(m.lower)) : a_m;
    });
  } else {
    p05 = interpolate(lo, n, a_m, next_m);
  }
  const double min = *std::min_element(first, at(lo.lower + 1));  // all below are <= p05's

  double p95;
  if (hi.lower > m.lower) {
    std::nth_element(at(m.lower + 1), at(hi.lower), values.end());
    p95 = interpolate(hi, n, values[hi.lower],
                      [&] { return *std::min_element(at(hi.lower + 1), values.end()); });
  } else {
    p95 = interpolate(hi, n, a_m, next_m);
  }
  const double max = *std::max_element(at(hi.lower), values.end());
  return {min, p05, median, p95, max};
}

void sample_configuration(const Model& model, std::uint64_t seed, std::int64_t k, VecX& q) {
  std::uint64_t state = seed ^ (0xD1B54A32D192ED03ULL * static_cast<std::uint64_t>(k + 1));
  for (int i = 0; i < model.dof(); ++i) {
    const double unit = static_cast<double>(splitmix64(state) >> 11) * 0x1.0p-53;  // [0, 1)
    const Dof& d = model.dof_at(i);
    q[i] = d.lower + unit * (d.upper - d.lower);
  }
}

void index_and_summarize(SafetyMap& map) {
  const Vec3 origin = map.params.bounds ? Vec3(map.params.bounds->min()) : Vec3::Zero();
  const double side = map.params.cuboid_side_m;
  auto less = [](const Eigen::Vector3i& a, const Eigen::Vector3i& b) {
    return std::lexicographical_compare(a.data(), a.data() + 3, b.data(), b.data() + 3);
  };
  std::map<Eigen::Vector3i, std::vector<std::int32_t>, decltype(less)> bins(less);
  for (std::int64_t k = 0; k < map.size(); ++k) {
    const Vec3 p = map.X_WE[static_cast<std::size_t>(k)].apply(map.params.p_ER);
    const Eigen::Array3d cell = ((p - origin) / side).array().floor();
    if (!(cell.abs() < 2147483647.0).all()) {  // also NaN; the int cast below would be undefined
      throw InvalidInput("cuboid_side_m = " + format_number(side) + ": sample " +
                         std::to_string(k) + " at " + vec_text(p) +
                         " m is more than 2^31 cuboids from the origin " + vec_text(origin) +
                         "; choose a larger side or nearer bounds");
    }
    bins[cell.cast<int>().matrix()].push_back(static_cast<std::int32_t>(k));
  }
  map.cuboids.clear();
  map.cuboid.assign(static_cast<std::size_t>(map.size()), -1);
  for (auto& [index, samples] : bins) {
    Cuboid c;
    c.index = index;
    const Vec3 low = origin + side * index.cast<double>();
    c.bounds = Eigen::AlignedBox3d(low, low + Vec3::Constant(side));
    for (std::int32_t k : samples)
      map.cuboid[static_cast<std::size_t>(k)] = static_cast<std::int32_t>(map.cuboids.size());
    c.samples = std::move(samples);
    map.cuboids.push_back(std::move(c));
  }
  const int D = map.num_directions();
  map.summaries.assign(map.cuboids.size() * static_cast<std::size_t>(D), {});
  std::vector<double> mass, zero, free;
  for (std::size_t c = 0; c < map.cuboids.size(); ++c) {
    for (int d = 0; d < D; ++d) {
      mass.clear();
      zero.clear();
      free.clear();
      for (std::int32_t k : map.cuboids[c].samples) {
        const std::size_t at = static_cast<std::size_t>(k) * D + d;
        mass.push_back(map.reflected_mass_kg[at]);
        zero.push_back(map.omega_zero_mps[at]);
        free.push_back(map.omega_free_mps[at]);
      }
      DirectionSummary& s = map.summaries[c * D + d];
      s.count = static_cast<std::int64_t>(mass.size());
      s.reflected_mass_kg = summarize(mass);
      s.omega_zero_mps = summarize(zero);
      s.omega_free_mps = summarize(free);
    }
  }
}

namespace {

// The drawn samples are computed in chunks of this many, shared among the threads.
constexpr std::int64_t kSampleChunk = 256;

bool cancel_requested(const BuildControl& control) {
  return control.cancel && control.cancel->load();
}

// Room for every drawn sample (slot k for sample k); the samples outside the bounds are dropped
// afterwards.
SafetyMap allocate_drawn(const MapParams& params, int n) {
  const std::int64_t N = params.samples;
  const int D = static_cast<int>(params.directions.size());
  SafetyMap all;
  all.params = params;
  all.dof = n;
  all.drawn = N;
  all.q.resize(static_cast<std::size_t>(N * n));
  all.K_pseudo.resize(static_cast<std::size_t>(N));
  all.X_WE.resize(static_cast<std::size_t>(N));
  all.reflected_mass_kg.resize(static_cast<std::size_t>(N * D));
  all.omega_zero_mps.resize(static_cast<std::size_t>(N * D));
  all.omega_free_mps.resize(static_cast<std::size_t>(N * D));
  return all;
}

// One sampling thread's tools, made once and reused for every sample.
struct SampleWorkspace {
  explicit SampleWorkspace(const Model& model) : ws(model), q(model.dof()), J_WR(6, model.dof()) {}

  Workspace ws;
  VelocitySolver solver;
  VecX q;
  Mat6X J_WR;  // point Jacobian of the reference point
};

// A velocity LP that did not solve makes the sample, and so the map, fail.
void require_solved(const VelocityResult& result, std::int64_t k) {
  if (result.status == VelocityStatus::kInvalidInput ||
      result.status == VelocityStatus::kNumericalFailure) {
    throw NotApplicable("sample " + std::to_string(k) + ": " + result.message);
  }
}

// Sample k into slot k of all: configuration, tip pose, K_pseudo and, at the reference point along
// every direction, the reflected mass and the maximum velocities. False (nothing stored) when
// the reference point lies outside the bounds.
bool compute_sample(const Model& model, const VecX& qd_max, std::int64_t k, SampleWorkspace& w,
                    SafetyMap& all) {
  const MapParams& params = all.params;
  const int n = all.dof;
  const int D = static_cast<int>(params.directions.size());
  Workspace& ws = w.ws;
  sample_configuration(model, params.seed, k, w.q);
  forward_kinematics(model, ws, w.q);
  if (params.bounds && !params.bounds->contains(ws.X_WE.apply(params.p_ER))) return false;
  tip_jacobian(model, ws);
  mass_matrix(model, ws);
  pseudo_kinetic_energy(model, ws);
  std::copy(w.q.data(), w.q.data() + n, all.q.data() + k * n);
  all.K_pseudo[static_cast<std::size_t>(k)] = ws.K_pseudo;
  all.X_WE[static_cast<std::size_t>(k)] = ws.X_WE;
  const Vec3 r_W = ws.X_WE.R * params.p_ER;
  const Mat6 K_pseudo_R = shift_pseudo_kinetic_energy(ws.K_pseudo, r_W);
  point_jacobian(ws, params.p_ER, w.J_WR);
  for (int d = 0; d < D; ++d) {
    const Vec3& u = params.directions[static_cast<std::size_t>(d)];
    const std::size_t at = static_cast<std::size_t>(k * D + d);
    all.reflected_mass_kg[at] = reflected_mass(K_pseudo_R, u).mass_kg;
    const VelocityResult zero = w.solver.omega_zero(w.J_WR, qd_max, u);
    const VelocityResult free = w.solver.omega_free(w.J_WR, qd_max, u);
    require_solved(zero, k);
    require_solved(free, k);
    all.omega_zero_mps[at] = zero.velocity_mps;
    all.omega_free_mps[at] = free.velocity_mps;
  }
  return true;
}

// The shared state of the sampling threads: the next chunk, the chunks done, the first error.
struct SamplingRun {
  explicit SamplingRun(std::int64_t samples)
      : chunks((samples + kSampleChunk - 1) / kSampleChunk) {}

  void fail(std::exception_ptr e) {
    std::lock_guard lock(error_mutex);
    if (!error) error = e;
    failed = true;
  }

  const std::int64_t chunks;
  std::atomic<std::int64_t> next_chunk{0}, done{0};
  std::atomic<bool> failed{false};
  std::exception_ptr error;
  std::mutex error_mutex;
};

// Runs worker on control.threads threads (every core when 0; at most one per chunk). With a
// progress callback the calling thread reports progress while the pool works. Rethrows the first
// error, then Cancelled if the build was cancelled.
template <class Worker>
void run_sampling(const BuildControl& control, SamplingRun& run, Worker& worker) {
  int threads = control.threads > 0
                    ? control.threads
                    : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  threads = static_cast<int>(std::min<std::int64_t>(threads, run.chunks));
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  if (control.progress) {
    // One worker runs beside the reporting thread, instead of on it.
    std::thread last(worker);
    while (run.done.load() < run.chunks && !run.failed && !cancel_requested(control)) {
      control.progress(BuildPhase::kSampling,
                       static_cast<double>(run.done.load()) / static_cast<double>(run.chunks));
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    last.join();
  } else {
    worker();
  }
  for (std::thread& t : pool) t.join();
  if (run.error) std::rethrow_exception(run.error);
  if (cancel_requested(control)) throw Cancelled();
  if (control.progress) control.progress(BuildPhase::kSampling, 1.0);
}

// The samples inside the bounds, in draw order.
SafetyMap keep_inside(const SafetyMap& all, const std::vector<char>& inside) {
  const int n = all.dof;
  const int D = all.num_directions();
  SafetyMap map;
  map.params = all.params;
  map.dof = n;
  map.drawn = all.drawn;
  for (std::int64_t k = 0; k < all.drawn; ++k) {
    if (!inside[static_cast<std::size_t>(k)]) continue;
    map.q.insert(map.q.end(), all.q.begin() + k * n, all.q.begin() + (k + 1) * n);
    map.K_pseudo.push_back(all.K_pseudo[static_cast<std::size_t>(k)]);
    map.X_WE.push_back(all.X_WE[static_cast<std::size_t>(k)]);
    for (auto [to, from] : {std::pair{&map.reflected_mass_kg, &all.reflected_mass_kg},
                            std::pair{&map.omega_zero_mps, &all.omega_zero_mps},
                            std::pair{&map.omega_free_mps, &all.omega_free_mps}}) {
      to->insert(to->end(), from->begin() + k * D, from->begin() + (k + 1) * D);
    }
  }
  return map;
}

}  // namespace

SafetyMap build_map(const Model& model, const MapParams& params_in, const BuildControl& control) {
  const MapParams params = validated(params_in);
  const std::int64_t N = params.samples;
  SafetyMap all = allocate_drawn(params, model.dof());
  std::vector<char> inside(static_cast<std::size_t>(N), 1);
  SamplingRun run(N);
  const VecX qd_max = model.velocity_limits();
  auto worker = [&] {
    SampleWorkspace w(model);
    try {
      for (std::int64_t c = run.next_chunk++; c < run.chunks; c = run.next_chunk++) {
        if (run.failed || cancel_requested(control)) return;
        for (std::int64_t k = c * kSampleChunk; k < std::min(N, (c + 1) * kSampleChunk); ++k) {
          if (!compute_sample(model, qd_max, k, w, all)) inside[static_cast<std::size_t>(k)] = 0;
        }
        ++run.done;
      }
    } catch (...) {
      run.fail(std::current_exception());
    }
  };
  run_sampling(control, run, worker);
  SafetyMap map = keep_inside(all, inside);
  index_and_summarize(map);
  return map;
}

}  // namespace safetymap
