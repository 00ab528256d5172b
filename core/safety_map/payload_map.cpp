#include "core/safety_map/payload_map.hpp"

#include <algorithm>
#include <cmath>
#include <exception>
#include <memory>
#include <mutex>
#include <thread>

#include "core/common/error.hpp"
#include "core/velocity/velocity.hpp"

namespace safetymap {
namespace {

// Runs fn on `threads` threads (the caller is one of them); rethrows the first exception.
template <class Fn>
void run_parallel(int threads, Fn& fn) {
  std::exception_ptr error;
  std::mutex error_mutex;
  auto guarded = [&] {
    try {
      fn();
    } catch (...) {
      std::lock_guard lock(error_mutex);
      if (!error) error = std::current_exception();
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(guarded);
  guarded();
  for (std::thread& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

bool cancelled(const PayloadMapOptions& options) {
  return options.cancel && options.cancel->load();
}

// The cuboid ids asked for (all when none are), each checked.
std::vector<int> chosen_cuboids(const SafetyMap& map, const std::vector<int>& asked) {
  std::vector<int> cuboids = asked;
  if (cuboids.empty()) {
    for (std::size_t c = 0; c < map.cuboids.size(); ++c) cuboids.push_back(static_cast<int>(c));
  }
  for (int c : cuboids) {
    if (c < 0 || c >= static_cast<int>(map.cuboids.size())) {
      throw InvalidInput("cuboid " + std::to_string(c) + " does not exist; the map has " +
                         std::to_string(map.cuboids.size()) + " cuboids (0 to " +
                         std::to_string(static_cast<int>(map.cuboids.size()) - 1) + ")");
    }
  }
  return cuboids;
}

// The direction indices asked for (all when none are), each checked.
std::vector<int> chosen_directions(const SafetyMap& map, const std::vector<int>& asked) {
  const int D = map.num_directions();
  std::vector<int> directions = asked;
  if (directions.empty()) {
    for (int d = 0; d < D; ++d) directions.push_back(d);
  }
  for (int d : directions) {
    if (d < 0 || d >= D) {
      throw InvalidInput("direction " + std::to_string(d) + " does not exist; the map has " +
                         std::to_string(D) + " directions");
    }
  }
  return directions;
}

// Every velocity LP is symmetric under qd -> -qd, so along -u it has the optimum it has along
// u (with -qd*), and the lever arm of -qd* along -u is that of qd* along u. Entry j is an
// earlier direction exactly opposite to direction j (-1 if none): its velocities are reused
// (the default directions +-x, +-y, +-z halve the linear programs).
std::vector<int> mirrored_directions(const std::vector<Vec3>& u_of) {
  const int Ds = static_cast<int>(u_of.size());
  std::vector<int> mirror_of(static_cast<std::size_t>(Ds), -1);
  for (int j = 0; j < Ds; ++j) {
    for (int i = 0; i < j && mirror_of[static_cast<std::size_t>(j)] < 0; ++i) {
      if (u_of[static_cast<std::size_t>(i)] == -u_of[static_cast<std::size_t>(j)] &&
          mirror_of[static_cast<std::size_t>(i)] < 0) {
        mirror_of[static_cast<std::size_t>(j)] = i;
      }
    }
  }
  return mirror_of;
}

// What apply_payload evaluates, and where each sample's figures go: sample k's figures are row
// slot_of[k] of `stride` columns, column j * P + p for chosen direction j and point p.
struct PayloadPlan {
  std::vector<int> cuboids, directions;
  std::vector<Vec3> u_of;               // the chosen directions
  std::vector<int> mirror_of;           // mirrored_directions(u_of)
  std::vector<PointOfInterest> points;  // the tip, every point of interest, the leading point
  const PayloadShape* shape = nullptr;  // the payload's, when it has one
  int leading = -1;                     // index of the leading point in `points`, or -1
  bool any_contact = false;             // some point carries a contact (its region is compared)
  int P = 0, Ds = 0;
  std::size_t stride = 0;
  bool reference_is_tip = true;
  // The samples of the chosen cuboids, cuboid by cuboid (cuboid ci: first_of_cuboid[ci] to
  // first_of_cuboid[ci + 1]). slot_of[k] is sample k's first position in that order, so that the
  // summaries read each cuboid's rows contiguously; -1 when sample k is not chosen. `order` holds
  // the chosen samples once each, ascending: the evaluation visits them in storage order, so
  // that the sample arrays are read as a stream (a cuboid's samples are scattered over the map).
  std::vector<std::int32_t> samples;
  std::vector<std::size_t> first_of_cuboid;
  std::vector<std::int32_t> slot_of;
  std::vector<std::int32_t> order;

  // The tip's kinematics are needed for the lever arm at a point of interest, and for the tip
  // figures when the map's stored ones are not the tip's.
  bool tip_needed() const { return P > 1 || !reference_is_tip; }
};

void lay_out_samples(const SafetyMap& map, PayloadPlan& plan) {
  plan.slot_of.assign(static_cast<std::size_t>(map.size()), -1);
  for (int c : plan.cuboids) {
    plan.first_of_cuboid.push_back(plan.samples.size());
    for (std::int32_t k : map.cuboids[static_cast<std::size_t>(c)].samples) {
      std::int32_t& slot = plan.slot_of[static_cast<std::size_t>(k)];
      if (slot < 0) slot = static_cast<std::int32_t>(plan.samples.size());
      plan.samples.push_back(k);
    }
  }
  plan.first_of_cuboid.push_back(plan.samples.size());
  plan.order.reserve(plan.samples.size());
  for (std::size_t k = 0; k < plan.slot_of.size(); ++k) {
    if (plan.slot_of[k] >= 0) plan.order.push_back(static_cast<std::int32_t>(k));
  }
}

PayloadPlan make_plan(const SafetyMap& map, const Payload& payload,
                      const PayloadMapOptions& options) {
  PayloadPlan plan;
  plan.cuboids = chosen_cuboids(map, options.cuboids);
  plan.directions = chosen_directions(map, options.directions);
  plan.points = payload_points(payload);
  if (payload.shape) {
    plan.shape = &*payload.shape;
    plan.leading = static_cast<int>(plan.points.size()) - 1;
  }
  plan.P = static_cast<int>(plan.points.size());
  plan.any_contact = std::any_of(plan.points.begin(), plan.points.end(),
                                 [](const PointOfInterest& p) { return p.contact.has_value(); });
  plan.Ds = static_cast<int>(plan.directions.size());
  lay_out_samples(map, plan);
  plan.reference_is_tip = map.params.p_ER.isZero(0.0);
  plan.stride = static_cast<std::size_t>(plan.Ds * plan.P);
  for (int d : plan.directions)
    plan.u_of.push_back(map.params.directions[static_cast<std::size_t>(d)]);
  plan.mirror_of = mirrored_directions(plan.u_of);
  return plan;
}

// The per-sample figures (PayloadPlan: row slot_of[k]). Left uninitialised: every row that is
// read is written first, and a call cancelled early does not pay for touching memory it never
// uses.
struct SampleFigures {
  std::unique_ptr<double[]> mass, zero, free, lever;
};

SampleFigures allocate_figures(const PayloadPlan& plan, bool velocities) {
  const std::size_t figures = plan.samples.size() * plan.stride;
  SampleFigures f;
  f.mass = std::make_unique_for_overwrite<double[]>(figures);
  if (velocities) {
    f.zero = std::make_unique_for_overwrite<double[]>(figures);
    f.free = std::make_unique_for_overwrite<double[]>(figures);
    f.lever = std::make_unique_for_overwrite<double[]>(figures);
  }
  return f;
}

// One thread's tools for the evaluation, made once and reused for every sample (no allocation
// per sample).
struct SampleEvaluator {
  SampleEvaluator(const Model& model, const ExactPayloadUpdatePair& pair_prototype, int P)
      : pair(pair_prototype),
        ws(model),
        J_points(static_cast<std::size_t>(P), Mat6X(6, model.dof())) {}

  ExactPayloadUpdatePair pair;
  Workspace ws;
  VelocitySolver solver;
  std::vector<Mat6X> J_points;  // point Jacobians of the points of interest (entry 0 unused)
  VelocityResult tip;           // the tip's omega_free optimum, for the lever arm
};

// Reflected masses of the samples order[begin..end): two samples per pass of the pair update; a
// last single sample takes both lanes (each lane is bit for bit the single update, so both rows
// get its values).
void evaluate_masses(const SafetyMap& map, const PayloadPlan& plan, std::size_t begin,
                     std::size_t end, ExactPayloadUpdatePair& pair, double* mass) {
  for (std::size_t i = begin; i < end; i += 2) {
    const std::size_t k0 = static_cast<std::size_t>(plan.order[i]);
    const std::size_t k1 = static_cast<std::size_t>(plan.order[i + 1 < end ? i + 1 : i]);
    const Mat3& R0 = map.X_WE[k0].R;
    const Mat3& R1 = map.X_WE[k1].R;
    pair.prepare(map.K_pseudo[k0], R0, map.K_pseudo[k1], R1);
    double* row0 = mass + static_cast<std::size_t>(plan.slot_of[k0]) * plan.stride;
    double* row1 = mass + static_cast<std::size_t>(plan.slot_of[k1]) * plan.stride;
    for (int p = 0; p < plan.P; ++p) {
      if (p == plan.leading) continue;
      const Vec3& p_EP = plan.points[static_cast<std::size_t>(p)].p_EP;
      const std::array<Mat3, 2> K_pseudo_PP = pair.point_block(R0 * p_EP, R1 * p_EP);
      for (int j = 0; j < plan.Ds; ++j) {
        const Vec3& u = plan.u_of[static_cast<std::size_t>(j)];
        row0[j * plan.P + p] = pair.mass_along(0, K_pseudo_PP[0], u).mass_kg;
        row1[j * plan.P + p] = pair.mass_along(1, K_pseudo_PP[1], u).mass_kg;
      }
    }
    if (plan.leading < 0) continue;
    for (int j = 0; j < plan.Ds; ++j) {  // the leading point differs per sample and direction
      const Vec3& u = plan.u_of[static_cast<std::size_t>(j)];
      const Vec3 p0 = leading_point(*plan.shape, R0, u), p1 = leading_point(*plan.shape, R1, u);
      const std::array<Mat3, 2> K_pseudo_PP = pair.point_block(R0 * p0, R1 * p1);
      row0[j * plan.P + plan.leading] = pair.mass_along(0, K_pseudo_PP[0], u).mass_kg;
      row1[j * plan.P + plan.leading] = pair.mass_along(1, K_pseudo_PP[1], u).mass_kg;
    }
  }
}

// Direction j of a sample (figures from `at`, stored tip figures at `stored`) takes the
// velocities of its mirror direction (figures from `from`).
void copy_mirrored_velocities(const SafetyMap& map, const PayloadPlan& plan, std::size_t at,
                              std::size_t from, std::size_t stored, SampleFigures& f) {
  for (int p = 0; p < plan.P; ++p) {
    f.zero[at + static_cast<std::size_t>(p)] = f.zero[from + static_cast<std::size_t>(p)];
    f.free[at + static_cast<std::size_t>(p)] = f.free[from + static_cast<std::size_t>(p)];
    f.lever[at + static_cast<std::size_t>(p)] = f.lever[from + static_cast<std::size_t>(p)];
  }
  if (plan.reference_is_tip) {  // the stored tip figures of this direction itself
    f.zero[at] = map.omega_zero_mps[stored];
    f.free[at] = map.omega_free_mps[stored];
    f.lever[at] = f.free[at];
    for (int p = 1; p < plan.P; ++p) f.zero[at + static_cast<std::size_t>(p)] = f.zero[at];
  }
}

// The velocities of direction u at every point of a sample (figures from `at`, stored tip
// figures at `stored`), by linear programs where the map's stored figures do not give them.
void solve_velocities(const SafetyMap& map, const PayloadPlan& plan, const VecX& qd_max,
                      const Vec3& u, std::size_t at, std::size_t stored, SampleEvaluator& e,
                      SampleFigures& f) {
  if (plan.tip_needed()) e.tip = e.solver.omega_free(e.ws.J_WE, qd_max, u);
  f.zero[at] = plan.reference_is_tip ? map.omega_zero_mps[stored]
                                     : e.solver.omega_zero(e.ws.J_WE, qd_max, u).velocity_mps;
  f.free[at] = plan.reference_is_tip ? map.omega_free_mps[stored] : e.tip.velocity_mps;
  f.lever[at] = f.free[at];
  for (int p = 1; p < plan.P; ++p) {
    if (p == plan.leading) continue;  // leading_point_velocities
    const Mat6X& J_WP = e.J_points[static_cast<std::size_t>(p)];
    f.zero[at + static_cast<std::size_t>(p)] = f.zero[at];
    f.free[at + static_cast<std::size_t>(p)] = e.solver.omega_free(J_WP, qd_max, u).velocity_mps;
    f.lever[at + static_cast<std::size_t>(p)] = lever_arm(J_WP, e.tip, u).velocity_mps;
  }
}

// The velocities of the leading point along u (found from the stored tip orientation R_WE, as the
// masses are). No mirror applies: along -u another point of the shape leads. `tip_solved` says
// whether e.tip already holds the tip's omega_free optimum along u.
void leading_point_velocities(const PayloadPlan& plan, const VecX& qd_max, const Mat3& R_WE,
                              const Vec3& u, std::size_t at, bool tip_solved, SampleEvaluator& e,
                              SampleFigures& f) {
  const auto L = static_cast<std::size_t>(plan.leading);
  point_jacobian(e.ws, leading_point(*plan.shape, R_WE, u), e.J_points[L]);
  if (!tip_solved) e.tip = e.solver.omega_free(e.ws.J_WE, qd_max, u);
  f.zero[at + L] = f.zero[at];
  f.free[at + L] = e.solver.omega_free(e.J_points[L], qd_max, u).velocity_mps;
  f.lever[at + L] = lever_arm(e.J_points[L], e.tip, u).velocity_mps;
}

// Velocities of sample k at every chosen direction and point. They are kinematic: the payload
// changes none of them, only where the point is. With omega = 0 every point of the tip body moves
// as fast as the tip (docs/physics.md section 6), and when the map's reference point is the tip
// its stored figures are the tip's; only omega_free at each point of interest and the tip optimum
// for the lever arm need a linear program.
void evaluate_velocities(const Model& model, const SafetyMap& map, const PayloadPlan& plan,
                         const VecX& qd_max, std::size_t k, SampleEvaluator& e, SampleFigures& f) {
  const std::size_t row = static_cast<std::size_t>(plan.slot_of[k]) * plan.stride;
  if (plan.tip_needed()) {
    forward_kinematics(model, e.ws, map.configuration(static_cast<std::int64_t>(k)));
    tip_jacobian(model, e.ws);
    for (int p = 1; p < plan.P; ++p) {
      if (p == plan.leading) continue;
      point_jacobian(e.ws, plan.points[static_cast<std::size_t>(p)].p_EP,
                     e.J_points[static_cast<std::size_t>(p)]);
    }
  }
  const std::size_t D = static_cast<std::size_t>(map.num_directions());
  for (int j = 0; j < plan.Ds; ++j) {
    const std::size_t stored =
        k * D + static_cast<std::size_t>(plan.directions[static_cast<std::size_t>(j)]);
    const std::size_t at = row + static_cast<std::size_t>(j * plan.P);
    const Vec3& u = plan.u_of[static_cast<std::size_t>(j)];
    const int mirror = plan.mirror_of[static_cast<std::size_t>(j)];
    if (mirror >= 0) {
      copy_mirrored_velocities(map, plan, at, row + static_cast<std::size_t>(mirror * plan.P),
                               stored, f);
    } else {
      solve_velocities(map, plan, qd_max, u, at, stored, e, f);
    }
    if (plan.leading >= 0) {
      leading_point_velocities(plan, qd_max, map.X_WE[k].R, u, at, mirror < 0 && plan.tip_needed(),
                               e, f);
    }
  }
}

// What the evaluation counts, as proof of the work done.
struct EvaluationCounts {
  std::uint64_t mass_matrix_evaluations = 0;
  std::uint64_t velocity_linear_programs = 0;
};

// Phase 1: every chosen sample, in storage order, in chunks shared among the threads.
EvaluationCounts evaluate_samples(const Model& model, const SafetyMap& map, const PayloadPlan& plan,
                                  const ExactPayloadUpdatePair& pair_prototype, const VecX& qd_max,
                                  const PayloadMapOptions& options, int threads,
                                  SampleFigures& figures) {
  const std::size_t S = plan.order.size();
  std::atomic<std::size_t> next{0};
  std::atomic<std::uint64_t> mass_matrix_evaluations{0}, velocity_linear_programs{0};
  auto evaluate = [&] {
    SampleEvaluator e(model, pair_prototype, plan.P);
    constexpr std::size_t kChunk = 512;  // even: samples go in pairs
    for (std::size_t begin = next.fetch_add(kChunk); begin < S; begin = next.fetch_add(kChunk)) {
      if (cancelled(options)) break;
      const std::size_t end = std::min(S, begin + kChunk);
      evaluate_masses(map, plan, begin, end, e.pair, figures.mass.get());
      if (!options.velocities) continue;
      for (std::size_t i = begin; i < end; ++i) {
        if (cancelled(options)) break;  // many points make one sample's linear programs long
        evaluate_velocities(model, map, plan, qd_max, static_cast<std::size_t>(plan.order[i]), e,
                            figures);
      }
    }
    mass_matrix_evaluations += e.ws.mass_matrix_evaluations;
    velocity_linear_programs += e.solver.linear_programs_solved();
  };
  run_parallel(std::min<int>(threads, static_cast<int>(S / 1024 + 1)), evaluate);
  return {mass_matrix_evaluations.load(), velocity_linear_programs.load()};
}

// One summarising thread's buffers, reused for every cuboid.
struct SummaryBuffers {
  std::vector<double> robot_velocity, masses, sorted, v;
};

// Column (direction j, point p) of the rows of plan.samples[lo..hi) into out (capacity reused).
void gather_column(const PayloadPlan& plan, const std::unique_ptr<double[]>& from, std::size_t lo,
                   std::size_t hi, int j, int p, std::vector<double>& out) {
  out.resize(hi - lo);
  const std::size_t column = static_cast<std::size_t>(j * plan.P + p);
  for (std::size_t s = lo; s < hi; ++s) {
    const auto slot = plan.slot_of[static_cast<std::size_t>(plan.samples[s])];
    out[s - lo] = from[static_cast<std::size_t>(slot) * plan.stride + column];
  }
}

// Point p in direction j of the cuboid whose samples are plan.samples[lo..hi). Without
// velocities, b.robot_velocity holds the stored payload-free ones when a series is needed.
PointSummary summarize_point(const PayloadPlan& plan, const SampleFigures& f,
                             const PayloadMapOptions& options, std::size_t lo, std::size_t hi,
                             int j, int p, SummaryBuffers& b) {
  const PointOfInterest& point = plan.points[static_cast<std::size_t>(p)];
  const bool compare = !options.iso.regions.empty() || point.contact.has_value();
  const bool need_series = compare || options.keep_samples;
  PointSummary ps;
  ps.name = point.name;
  gather_column(plan, f.mass, lo, hi, j, p, b.masses);
  if (need_series) {
    b.sorted = b.masses;
    ps.reflected_mass_kg = summarize(b.sorted);
  } else {
    ps.reflected_mass_kg = summarize(b.masses);  // reorders: not needed afterwards
  }
  if (options.velocities) {
    ps.has_velocities = true;
    gather_column(plan, f.zero, lo, hi, j, p, b.v);
    ps.omega_zero_mps = summarize(b.v);
    gather_column(plan, f.free, lo, hi, j, p, b.robot_velocity);
    b.v = b.robot_velocity;
    ps.omega_free_mps = summarize(b.v);
    gather_column(plan, f.lever, lo, hi, j, p, b.v);
    ps.lever_arm_mps = summarize(b.v);
  }
  if (compare) ps.regions = iso_summaries(b.masses, b.robot_velocity, options.iso, point.contact);
  if (options.keep_samples) {
    ps.sample_mass_kg = b.masses;
    ps.sample_velocity_mps = b.robot_velocity;
  }
  return ps;
}

// The cells of chosen cuboid ci, one per chosen direction, into cells (cuboid-major). False
// when cancelled (a large cuboid's summaries take seconds).
bool summarize_cuboid(const SafetyMap& map, const PayloadPlan& plan, const SampleFigures& f,
                      const PayloadMapOptions& options, std::size_t ci, SummaryBuffers& b,
                      std::vector<PayloadCell>& cells) {
  const bool need_series = !options.iso.regions.empty() || plan.any_contact || options.keep_samples;
  const std::size_t D = static_cast<std::size_t>(map.num_directions());
  const std::size_t lo = plan.first_of_cuboid[ci], hi = plan.first_of_cuboid[ci + 1];
  for (int j = 0; j < plan.Ds; ++j) {
    PayloadCell& cell = cells[ci * static_cast<std::size_t>(plan.Ds) + static_cast<std::size_t>(j)];
    cell.cuboid = plan.cuboids[ci];
    cell.direction = plan.directions[static_cast<std::size_t>(j)];
    cell.count = static_cast<std::int64_t>(hi - lo);
    if (!options.velocities && need_series) {  // the stored payload-free velocities
      b.robot_velocity.clear();
      for (std::size_t s = lo; s < hi; ++s) {
        b.robot_velocity.push_back(
            map.omega_free_mps[static_cast<std::size_t>(plan.samples[s]) * D +
                               static_cast<std::size_t>(cell.direction)]);
      }
    }
    for (int p = 0; p < plan.P; ++p) {
      if (cancelled(options)) return false;
      cell.points.push_back(summarize_point(plan, f, options, lo, hi, j, p, b));
    }
  }
  return true;
}

// Phase 2: the summaries, cuboid by cuboid, shared among the threads.
std::vector<PayloadCell> summarize_cells(const SafetyMap& map, const PayloadPlan& plan,
                                         const SampleFigures& figures,
                                         const PayloadMapOptions& options, int threads) {
  std::vector<PayloadCell> cells(plan.cuboids.size() * static_cast<std::size_t>(plan.Ds));
  std::atomic<std::size_t> next_cuboid{0};
  auto summarize_cuboids = [&] {
    SummaryBuffers buffers;
    for (std::size_t ci = next_cuboid++; ci < plan.cuboids.size(); ci = next_cuboid++) {
      if (cancelled(options)) break;
      if (!summarize_cuboid(map, plan, figures, options, ci, buffers, cells)) return;
    }
  };
  run_parallel(std::min<int>(threads, static_cast<int>(plan.samples.size() / 4096 + 1)),
               summarize_cuboids);
  return cells;
}

}  // namespace

std::vector<RegionSummary> iso_summaries(const std::vector<double>& mass_kg,
                                         const std::vector<double>& velocity_mps,
                                         const IsoOptions& iso,
                                         const std::optional<PressureContact>& point_contact) {
  std::vector<RegionSummary> out;
  std::vector<double> safe, allowed;
  for (const std::string& name : compared_regions(iso.regions, point_contact)) {
    RegionSummary r;
    r.region = body_region(name).name;
    // The binding limit does not depend on the mass (v_max is proportional to the force).
    const SafeVelocity at_unit_mass = point_safe_velocity(1.0, name, iso.contact, point_contact);
    r.permitted = at_unit_mass.permitted;
    r.binding = at_unit_mass.binding;
    r.limit_force_n = at_unit_mass.force_limit_n;
    r.pressure_force_n = at_unit_mass.pressure_force_n;
    if (at_unit_mass.pressure_force_n) r.contact = point_contact;
    if (point_contact && !r.contact) r.note = at_unit_mass.note;  // the contact lies elsewhere
    safe.clear();
    allowed.clear();
    std::int64_t faster = 0;
    for (std::size_t k = 0; k < mass_kg.size(); ++k) {
      const SafeVelocity s = safe_velocity(mass_kg[k], name, iso.contact, r.contact);
      safe.push_back(s.v_max_m_per_s);
      allowed.push_back(std::min(velocity_mps[k], s.v_max_m_per_s));
      faster += velocity_mps[k] > s.v_max_m_per_s;
    }
    r.fraction_faster =
        mass_kg.empty() ? 0.0 : static_cast<double>(faster) / static_cast<double>(mass_kg.size());
    r.safe_velocity_mps = summarize(safe);
    r.allowed_velocity_mps = summarize(allowed);
    out.push_back(std::move(r));
  }
  return out;
}

std::vector<RegionSummary> map_iso_summaries(const SafetyMap& map, int cuboid, int direction,
                                             const IsoOptions& iso) {
  const int D = map.num_directions();
  std::vector<double> mass, velocity;
  for (std::int32_t k : map.cuboids.at(static_cast<std::size_t>(cuboid)).samples) {
    mass.push_back(map.reflected_mass_kg[static_cast<std::size_t>(k) * D + direction]);
    velocity.push_back(map.omega_free_mps[static_cast<std::size_t>(k) * D + direction]);
  }
  return iso_summaries(mass, velocity, iso);
}

std::vector<PointOfInterest> payload_points(const Payload& payload) {
  std::vector<PointOfInterest> points = {{"tip", Vec3::Zero()}};
  points.insert(points.end(), payload.points.begin(), payload.points.end());
  if (payload.shape) {
    points.push_back({std::string(kLeadingPointName), Vec3::Zero(), payload.leading_contact});
  }
  return points;
}

PayloadMapResult apply_payload(const Model& model, const SafetyMap& map, const Payload& payload,
                               const PayloadMapOptions& options) {
  return apply_payload(model, map, ValidatedPayload(payload), options);
}

PayloadMapResult apply_payload(const Model& model, const SafetyMap& map,
                               const ValidatedPayload& validated,
                               const PayloadMapOptions& options) {
  const Payload& payload = validated.payload;
  const ExactPayloadUpdatePair pair_prototype(validated);
  for (const std::string& name : options.iso.regions) body_region(name);  // validates names
  if (map.dof != model.dof()) {
    throw InvalidInput("the map has " + std::to_string(map.dof) + " joints but the robot has " +
                       std::to_string(model.dof()));
  }
  const PayloadPlan plan = make_plan(map, payload, options);
  SampleFigures figures = allocate_figures(plan, options.velocities);
  const int threads = options.threads > 0
                          ? options.threads
                          : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const VecX qd_max = model.velocity_limits();
  const EvaluationCounts counts =
      evaluate_samples(model, map, plan, pair_prototype, qd_max, options, threads, figures);
  if (cancelled(options)) throw Cancelled();

  PayloadMapResult result;
  result.mass_matrix_evaluations = counts.mass_matrix_evaluations;
  result.velocity_linear_programs = counts.velocity_linear_programs;
  result.cells = summarize_cells(map, plan, figures, options, threads);
  if (cancelled(options)) throw Cancelled();
  return result;
}

}  // namespace safetymap
