#include "core/safety_map/payload_map.hpp"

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

}  // namespace

std::vector<RegionSummary> iso_summaries(const std::vector<double>& mass_kg,
                                         const std::vector<double>& velocity_mps,
                                         const IsoOptions& iso) {
  std::vector<RegionSummary> out;
  std::vector<double> safe, allowed;
  for (const std::string& name : iso.regions) {
    RegionSummary r;
    r.region = body_region(name).name;
    safe.clear();
    allowed.clear();
    std::int64_t faster = 0;
    for (std::size_t k = 0; k < mass_kg.size(); ++k) {
      const SafeVelocity s = safe_velocity(mass_kg[k], name, iso.contact);
      r.permitted = s.permitted;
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

PayloadMapResult apply_payload(const Model& model, const SafetyMap& map, const Payload& payload,
                               const PayloadMapOptions& options) {
  const ExactPayloadUpdatePair pair_prototype(payload);  // validates the payload
  for (const std::string& name : options.iso.regions) body_region(name);  // validates names
  if (map.dof != model.dof()) {
    throw InvalidInput("the map has " + std::to_string(map.dof) + " joints but the robot has " +
                       std::to_string(model.dof()));
  }
  const int D = map.num_directions();
  std::vector<int> cuboids = options.cuboids, directions = options.directions;
  if (cuboids.empty()) {
    for (std::size_t c = 0; c < map.cuboids.size(); ++c) cuboids.push_back(static_cast<int>(c));
  }
  if (directions.empty()) {
    for (int d = 0; d < D; ++d) directions.push_back(d);
  }
  for (int c : cuboids) {
    if (c < 0 || c >= static_cast<int>(map.cuboids.size())) {
      throw InvalidInput("cuboid " + std::to_string(c) + " does not exist; the map has " +
                         std::to_string(map.cuboids.size()) + " cuboids (0 to " +
                         std::to_string(static_cast<int>(map.cuboids.size()) - 1) + ")");
    }
  }
  for (int d : directions) {
    if (d < 0 || d >= D) {
      throw InvalidInput("direction " + std::to_string(d) + " does not exist; the map has " +
                         std::to_string(D) + " directions");
    }
  }

  // Points: the tip, then every point of interest.
  std::vector<PointOfInterest> points{{"tip", Vec3::Zero()}};
  points.insert(points.end(), payload.points.begin(), payload.points.end());
  const int P = static_cast<int>(points.size());
  const int Ds = static_cast<int>(directions.size());

  // The samples of the chosen cuboids, cuboid by cuboid. slot_of[k] is sample k's row in the
  // per-sample results: its first position in that order, so that the summaries read each
  // cuboid's rows contiguously; -1 when sample k is not chosen. The evaluation visits the chosen
  // samples in storage order instead, so that the sample arrays are read as a stream (a cuboid's
  // samples are scattered over the whole map).
  std::vector<std::int32_t> samples;
  std::vector<std::size_t> first_of_cuboid;
  std::vector<std::int32_t> slot_of(static_cast<std::size_t>(map.size()), -1);
  for (int c : cuboids) {
    first_of_cuboid.push_back(samples.size());
    for (std::int32_t k : map.cuboids[static_cast<std::size_t>(c)].samples) {
      std::int32_t& slot = slot_of[static_cast<std::size_t>(k)];
      if (slot < 0) slot = static_cast<std::int32_t>(samples.size());
      samples.push_back(k);
    }
  }
  first_of_cuboid.push_back(samples.size());
  std::vector<std::int32_t> order;  // the chosen samples once each, ascending
  order.reserve(samples.size());
  for (std::size_t k = 0; k < slot_of.size(); ++k) {
    if (slot_of[k] >= 0) order.push_back(static_cast<std::int32_t>(k));
  }
  const std::size_t S = order.size();
  const bool reference_is_tip = map.params.p_ER.isZero(0.0);
  const std::size_t stride = static_cast<std::size_t>(Ds * P);
  // Left uninitialised: every row that is read is written first, and a call cancelled early
  // does not pay for touching memory it never uses.
  const std::size_t figures = samples.size() * stride;
  const auto mass = std::make_unique_for_overwrite<double[]>(figures);
  std::unique_ptr<double[]> zero, free, lever;
  if (options.velocities) {
    zero = std::make_unique_for_overwrite<double[]>(figures);
    free = std::make_unique_for_overwrite<double[]>(figures);
    lever = std::make_unique_for_overwrite<double[]>(figures);
  }
  std::vector<Vec3> u_of(static_cast<std::size_t>(Ds));  // the chosen directions
  for (int j = 0; j < Ds; ++j) {
    u_of[static_cast<std::size_t>(j)] = map.params.directions[static_cast<std::size_t>(directions[static_cast<std::size_t>(j)])];
  }
  // Every velocity LP is symmetric under qd -> -qd, so along -u it has the optimum it has along
  // u (with -qd*), and the lever arm of -qd* along -u is that of qd* along u. mirror_of[j] is an
  // earlier chosen direction exactly opposite to direction j (-1 if none): its velocities are
  // reused (the default directions +-x, +-y, +-z halve the linear programs).
  std::vector<int> mirror_of(static_cast<std::size_t>(Ds), -1);
  for (int j = 0; j < Ds; ++j) {
    for (int i = 0; i < j && mirror_of[static_cast<std::size_t>(j)] < 0; ++i) {
      if (u_of[static_cast<std::size_t>(i)] == -u_of[static_cast<std::size_t>(j)] &&
          mirror_of[static_cast<std::size_t>(i)] < 0) {
        mirror_of[static_cast<std::size_t>(j)] = i;
      }
    }
  }
  const int threads = options.threads > 0
                          ? options.threads
                          : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  auto cancelled = [&] { return options.cancel && options.cancel->load(); };

  // Phase 1: every chosen sample, in storage order.
  std::atomic<std::size_t> next{0};
  std::atomic<std::uint64_t> mass_matrix_evaluations{0};
  const VecX qd_max = model.velocity_limits();
  auto evaluate = [&] {
    ExactPayloadUpdatePair pair = pair_prototype;
    Workspace ws(model);
    VelocitySolver solver;
    std::vector<Mat6X> J_points(static_cast<std::size_t>(P), Mat6X(6, model.dof()));
    VelocityResult tip;
    const bool tip_needed = P > 1 || !reference_is_tip;
    constexpr std::size_t kChunk = 512;  // even: samples go in pairs
    for (std::size_t begin = next.fetch_add(kChunk); begin < S; begin = next.fetch_add(kChunk)) {
      if (cancelled()) break;
      const std::size_t end = std::min(S, begin + kChunk);
      // Reflected masses: two samples per pass of the pair update; a last single sample takes
      // both lanes (each lane is bit for bit the single update, so both rows get its values).
      for (std::size_t i = begin; i < end; i += 2) {
        const std::size_t k0 = static_cast<std::size_t>(order[i]);
        const std::size_t k1 = static_cast<std::size_t>(order[i + 1 < end ? i + 1 : i]);
        const Mat3& R0 = map.X_WE[k0].R;
        const Mat3& R1 = map.X_WE[k1].R;
        pair.prepare(map.X[k0], R0, map.X[k1], R1);
        double* row0 = mass.get() + static_cast<std::size_t>(slot_of[k0]) * stride;
        double* row1 = mass.get() + static_cast<std::size_t>(slot_of[k1]) * stride;
        for (int p = 0; p < P; ++p) {
          const Vec3& p_EP = points[static_cast<std::size_t>(p)].p_EP;
          const std::array<Mat3, 2> X_PP = pair.point_block(R0 * p_EP, R1 * p_EP);
          for (int j = 0; j < Ds; ++j) {
            const Vec3& u = u_of[static_cast<std::size_t>(j)];
            row0[j * P + p] = pair.mass_along(0, X_PP[0], u).mass_kg;
            row1[j * P + p] = pair.mass_along(1, X_PP[1], u).mass_kg;
          }
        }
      }
      if (!options.velocities) continue;
      for (std::size_t i = begin; i < end; ++i) {
        if (cancelled()) break;  // many points make one sample's linear programs long
        const std::size_t k = static_cast<std::size_t>(order[i]);
        const std::size_t row = static_cast<std::size_t>(slot_of[k]) * stride;
        // Velocities are kinematic: the payload changes none of them, only where the point is.
        // With omega = 0 every point of the tip body moves as fast as the tip (docs/physics.md
        // section 6), and when the map's reference point is the tip its stored figures are the
        // tip's; only omega_free at each point of interest and the tip optimum for the lever arm
        // need a linear program.
        if (tip_needed) {
          forward_kinematics(model, ws, map.configuration(static_cast<std::int64_t>(k)));
          tip_jacobian(model, ws);
          for (int p = 1; p < P; ++p) {
            point_jacobian(ws, points[static_cast<std::size_t>(p)].p_EP, J_points[static_cast<std::size_t>(p)]);
          }
        }
        for (int j = 0; j < Ds; ++j) {
          const int d = directions[static_cast<std::size_t>(j)];
          const Vec3& u = u_of[static_cast<std::size_t>(j)];
          const std::size_t stored = k * static_cast<std::size_t>(D) + static_cast<std::size_t>(d);
          const std::size_t at = row + static_cast<std::size_t>(j * P);
          if (const int mirror = mirror_of[static_cast<std::size_t>(j)]; mirror >= 0) {
            const std::size_t from = row + static_cast<std::size_t>(mirror * P);
            for (int p = 0; p < P; ++p) {
              zero[at + static_cast<std::size_t>(p)] = zero[from + static_cast<std::size_t>(p)];
              free[at + static_cast<std::size_t>(p)] = free[from + static_cast<std::size_t>(p)];
              lever[at + static_cast<std::size_t>(p)] = lever[from + static_cast<std::size_t>(p)];
            }
            if (reference_is_tip) {  // the stored tip figures of this direction itself
              zero[at] = map.omega_zero_mps[stored];
              free[at] = map.omega_free_mps[stored];
              lever[at] = free[at];
              for (int p = 1; p < P; ++p) zero[at + static_cast<std::size_t>(p)] = zero[at];
            }
            continue;
          }
          if (tip_needed) tip = solver.omega_free(ws.J_WE, qd_max, u);
          zero[at] = reference_is_tip ? map.omega_zero_mps[stored]
                                      : solver.omega_zero(ws.J_WE, qd_max, u).velocity_mps;
          free[at] = reference_is_tip ? map.omega_free_mps[stored] : tip.velocity_mps;
          lever[at] = free[at];
          for (int p = 1; p < P; ++p) {
            const Mat6X& J_WP = J_points[static_cast<std::size_t>(p)];
            zero[at + static_cast<std::size_t>(p)] = zero[at];
            free[at + static_cast<std::size_t>(p)] = solver.omega_free(J_WP, qd_max, u).velocity_mps;
            lever[at + static_cast<std::size_t>(p)] = lever_arm(J_WP, tip, u).velocity_mps;
          }
        }
      }
    }
    mass_matrix_evaluations += ws.mass_matrix_evaluations;
  };
  run_parallel(std::min<int>(threads, static_cast<int>(S / 1024 + 1)), evaluate);
  if (cancelled()) throw Cancelled();

  // Phase 2: the summaries, cuboid by cuboid.
  PayloadMapResult result;
  result.mass_matrix_evaluations = mass_matrix_evaluations.load();
  result.cells.resize(cuboids.size() * static_cast<std::size_t>(Ds));
  const bool need_series = !options.iso.regions.empty() || options.keep_samples;
  std::atomic<std::size_t> next_cuboid{0};
  auto summarize_cuboids = [&] {
    std::vector<double> robot_velocity, masses, sorted, v;
    for (std::size_t ci = next_cuboid++; ci < cuboids.size(); ci = next_cuboid++) {
      if (cancelled()) break;
      const std::size_t lo = first_of_cuboid[ci], hi = first_of_cuboid[ci + 1];
      // Column (direction j, point p) of this cuboid's rows into out (capacity reused).
      auto gather = [&](const std::unique_ptr<double[]>& from, int j, int p,
                        std::vector<double>& out) {
        out.resize(hi - lo);
        const std::size_t column = static_cast<std::size_t>(j * P + p);
        for (std::size_t s = lo; s < hi; ++s) {
          out[s - lo] = from[static_cast<std::size_t>(slot_of[static_cast<std::size_t>(samples[s])]) * stride + column];
        }
      };
      for (int j = 0; j < Ds; ++j) {
        PayloadCell& cell = result.cells[ci * static_cast<std::size_t>(Ds) + static_cast<std::size_t>(j)];
        cell.cuboid = cuboids[ci];
        cell.direction = directions[static_cast<std::size_t>(j)];
        cell.count = static_cast<std::int64_t>(hi - lo);
        if (!options.velocities && need_series) {  // the stored payload-free velocities
          robot_velocity.clear();
          for (std::size_t s = lo; s < hi; ++s) {
            robot_velocity.push_back(map.omega_free_mps[static_cast<std::size_t>(samples[s]) * D + cell.direction]);
          }
        }
        for (int p = 0; p < P; ++p) {
          if (cancelled()) return;  // a large cuboid's summaries take seconds
          PointSummary ps;
          ps.name = points[static_cast<std::size_t>(p)].name;
          gather(mass, j, p, masses);
          if (need_series) {
            sorted = masses;
            ps.reflected_mass_kg = summarize(sorted);
          } else {
            ps.reflected_mass_kg = summarize(masses);  // reorders: not needed afterwards
          }
          if (options.velocities) {
            ps.has_velocities = true;
            gather(zero, j, p, v);
            ps.omega_zero_mps = summarize(v);
            gather(free, j, p, robot_velocity);
            v = robot_velocity;
            ps.omega_free_mps = summarize(v);
            gather(lever, j, p, v);
            ps.lever_arm_mps = summarize(v);
          }
          if (!options.iso.regions.empty()) ps.regions = iso_summaries(masses, robot_velocity, options.iso);
          if (options.keep_samples) {
            ps.sample_mass_kg = masses;
            ps.sample_velocity_mps = robot_velocity;
          }
          cell.points.push_back(std::move(ps));
        }
      }
    }
  };
  run_parallel(std::min<int>(threads, static_cast<int>(samples.size() / 4096 + 1)), summarize_cuboids);
  if (cancelled()) throw Cancelled();
  return result;
}

}  // namespace safetymap
