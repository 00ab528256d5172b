// Per-solve time of the maximum-velocity LPs: our bounded simplex vs NLopt SLSQP on the same
// random problems, same run. A summary with the ratios is printed after the table.
//
// Fairness: SLSQP gets its optimizer object built once per problem set, the independent
// equality rows precomputed (not timed), and one optimize() call per solve (no restarts). Our
// time covers everything from the raw Jacobian: input checks, rows, QR, simplex, result.
#include <benchmark/benchmark.h>

#include <Eigen/SVD>
#include <cstdio>
#include <map>
#include <nlopt.hpp>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "core/velocity/velocity.hpp"

namespace safetymap {
namespace {

struct Problem {
  Mat6X J;
  Eigen::VectorXd qd_max;
  Vec3 u;
  Vec3 axis;
  MatX rows;  // independent equality rows for SLSQP, x = [v, qd / qd_max]
};

// Geometric Jacobian of a random revolute chain (links up to 0.4 m per axis).
Mat6X random_chain_jacobian(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> link(-0.4, 0.4);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<Vec3> p(n), z(n);
  Vec3 position = Vec3::Zero();
  for (int i = 0; i < n; ++i) {
    position += Vec3(link(rng), link(rng), link(rng));
    p[i] = position;
    z[i] = Vec3(normal(rng), normal(rng), normal(rng)).normalized();
  }
  const Vec3 p_E = position + Vec3(link(rng), link(rng), link(rng));
  Mat6X J(6, n);
  for (int i = 0; i < n; ++i) J.col(i) << z[i].cross(p_E - p[i]), z[i];
  return J;
}

std::vector<Problem> make_problems(OmegaConstraint omega, int n) {
  std::mt19937 rng(1000 + n);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> limit(0.5, 3.0);
  std::vector<Problem> problems(64);
  for (Problem& p : problems) {
    p.J = random_chain_jacobian(rng, n);
    p.qd_max.resize(n);
    for (int i = 0; i < n; ++i) p.qd_max[i] = limit(rng);
    p.u = Vec3(normal(rng), normal(rng), normal(rng)).normalized();
    p.axis = Vec3(normal(rng), normal(rng), normal(rng)).normalized();
    MatX rows = omega == OmegaConstraint::kZero ? MatX(p.J) : MatX(p.J.topRows<3>());
    if (omega == OmegaConstraint::kAxis) {  // angular velocity along the axis: none along e1, e2
      const Vec3 e1 = p.axis.unitOrthogonal();
      const Vec3 e2 = p.axis.cross(e1);
      rows.conservativeResize(5, Eigen::NoChange);
      rows.row(3) = e1.transpose() * p.J.bottomRows<3>();
      rows.row(4) = e2.transpose() * p.J.bottomRows<3>();
    }
    Eigen::VectorXd b = Eigen::VectorXd::Zero(rows.rows());
    b.head<3>() = p.u;
    MatX C(rows.rows(), n + 1);
    C << -b, rows * p.qd_max.asDiagonal();
    Eigen::JacobiSVD<MatX> svd(C, Eigen::ComputeFullV);
    svd.setThreshold(1e-10);
    p.rows = svd.matrixV().leftCols(svd.rank()).transpose();
  }
  return problems;
}

// closed_forms false: the simplex alone, on the same problems (docs/velocity.md, "Closed forms").
void BM_Ours(benchmark::State& state, OmegaConstraint omega, bool closed_forms) {
  const int n = static_cast<int>(state.range(0));
  const std::vector<Problem> problems = make_problems(omega, n);
  VelocitySolver solver;
  solver.use_closed_forms(closed_forms);
  std::size_t k = 0;
  double iterations = 0.0;
  for (auto _ : state) {
    const Problem& p = problems[k++ % problems.size()];
    const VelocityResult r = solver.solve(omega, p.J, p.qd_max, p.u, p.axis);
    benchmark::DoNotOptimize(r.velocity_mps);
    iterations += r.iterations;
  }
  state.counters["simplex_iters"] =
      benchmark::Counter(iterations, benchmark::Counter::kAvgIterations);
}

void BM_AllModes(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const std::vector<Problem> problems = make_problems(OmegaConstraint::kFree, n);
  VelocitySolver solver;
  std::size_t k = 0;
  for (auto _ : state) {
    const Problem& p = problems[k++ % problems.size()];
    const VelocityModes m = solver.all_modes(p.J, p.qd_max, p.u, p.axis);
    benchmark::DoNotOptimize(m.omega_free.velocity_mps);
  }
}

void BM_PseudoInverse(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const std::vector<Problem> problems = make_problems(OmegaConstraint::kFree, n);
  std::size_t k = 0;
  for (auto _ : state) {
    const Problem& p = problems[k++ % problems.size()];
    benchmark::DoNotOptimize(pseudo_inverse(p.J, p.qd_max, p.u).velocity_mps);
  }
}

void BM_WorstCase(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const std::vector<Problem> problems = make_problems(OmegaConstraint::kFree, n);
  std::size_t k = 0;
  for (auto _ : state) {
    const Problem& p = problems[k++ % problems.size()];
    benchmark::DoNotOptimize(worst_case_component(p.J, p.qd_max, p.u).velocity_mps);
  }
}

double objective(unsigned n, const double* x, double* grad, void*) {
  if (grad != nullptr) {
    for (unsigned j = 0; j < n; ++j) grad[j] = j == 0 ? 1.0 : 0.0;
  }
  return x[0];
}

void equalities(unsigned m, double* result, unsigned n, const double* x, double* grad, void* data) {
  const MatX& A = **static_cast<const MatX* const*>(data);
  for (unsigned i = 0; i < m; ++i) {
    result[i] = 0.0;
    for (unsigned j = 0; j < n; ++j) {
      result[i] += A(i, j) * x[j];
      if (grad != nullptr) grad[i * n + j] = A(i, j);
    }
  }
}

void BM_Slsqp(benchmark::State& state, OmegaConstraint omega) {
  const int n = static_cast<int>(state.range(0));
  const std::vector<Problem> problems = make_problems(omega, n);
  const MatX* current = &problems[0].rows;
  const auto m = static_cast<unsigned>(current->rows());
  nlopt::opt opt(nlopt::LD_SLSQP, n + 1);
  std::vector<double> lower(n + 1, -1.0), upper(n + 1, 1.0);
  lower[0] = 0.0;
  upper[0] = 1e3;
  opt.set_lower_bounds(lower);
  opt.set_upper_bounds(upper);
  opt.set_max_objective(objective, nullptr);
  opt.add_equality_mconstraint(equalities, &current, std::vector<double>(m, 1e-14));
  opt.set_xtol_rel(1e-14);
  opt.set_ftol_rel(1e-15);
  opt.set_maxeval(5000);
  std::vector<double> x(n + 1);
  std::size_t k = 0;
  int failures = 0;
  for (auto _ : state) {
    const Problem& p = problems[k++ % problems.size()];
    current = &p.rows;
    std::fill(x.begin(), x.end(), 0.0);
    double value = 0.0;
    try {
      opt.optimize(x, value);
    } catch (const std::exception&) {
      ++failures;
    }
    benchmark::DoNotOptimize(x[0]);
  }
  state.counters["failures"] = failures;
}

// Collects the per-solve times and prints ours vs SLSQP after the normal console table.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    // CPU time (robust to a loaded machine): the median over repetitions when there are
    // several (--benchmark_repetitions), else the single run.
    for (const Run& run : runs) {
      const bool median = run.run_type == Run::RT_Aggregate && run.aggregate_name == "median";
      if (!(median || run.run_type == Run::RT_Iteration)) continue;
      const std::string name = run.run_name.function_name + "/" + run.run_name.args;
      const double ns =
          run.GetAdjustedCPUTime() * 1e9 / benchmark::GetTimeUnitMultiplier(run.time_unit);
      if (median || !median_seen_.contains(name)) ns_[name] = ns;
      if (median) median_seen_.insert(name);
    }
    ConsoleReporter::ReportRuns(runs);
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    std::printf("\nCPU ns per solve                     ours   simplex     SLSQP   SLSQP / ours\n");
    for (const auto& [name, ours] : ns_) {
      if (name.rfind("ours/", 0) != 0) continue;
      const auto it = ns_.find("slsqp/" + name.substr(5));
      if (it == ns_.end()) continue;
      const auto simplex = ns_.find("simplex/" + name.substr(5));
      std::printf("%-32s %9.0f %9.0f %9.0f %12.0fx\n", name.substr(5).c_str(), ours,
                  simplex == ns_.end() ? 0.0 : simplex->second, it->second, it->second / ours);
    }
  }

 private:
  std::map<std::string, double> ns_;
  std::set<std::string> median_seen_;
};

}  // namespace
}  // namespace safetymap

int main(int argc, char** argv) {
  using safetymap::OmegaConstraint;
  for (int n : {6, 7}) {
    for (auto [name, omega] : {std::pair{"omega_zero", OmegaConstraint::kZero},
                               std::pair{"omega_free", OmegaConstraint::kFree},
                               std::pair{"omega_axis", OmegaConstraint::kAxis}}) {
      benchmark::RegisterBenchmark(("ours/" + std::string(name)).c_str(), safetymap::BM_Ours, omega,
                                   true)
          ->Arg(n);
      benchmark::RegisterBenchmark(("simplex/" + std::string(name)).c_str(), safetymap::BM_Ours,
                                   omega, false)
          ->Arg(n);
      benchmark::RegisterBenchmark(("slsqp/" + std::string(name)).c_str(), safetymap::BM_Slsqp,
                                   omega)
          ->Arg(n);
    }
    benchmark::RegisterBenchmark("ours/all_modes", safetymap::BM_AllModes)->Arg(n);
    benchmark::RegisterBenchmark("ours/pseudo_inverse", safetymap::BM_PseudoInverse)->Arg(n);
    benchmark::RegisterBenchmark("ours/worst_case", safetymap::BM_WorstCase)->Arg(n);
  }
  benchmark::Initialize(&argc, argv);
  safetymap::RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
