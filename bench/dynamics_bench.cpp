// Per configuration: FK + Jacobian, CRBA and K_pseudo = J M^-1 J^T, ours against Orocos KDL in the
// same run (KDL: ChainJntToJacSolver, ChainDynParam::JntToMass, Eigen LLT for K_pseudo).
#include <benchmark/benchmark.h>

#include <Eigen/Cholesky>
#include <fstream>
#include <kdl/chaindynparam.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>
#include <kdl_parser/kdl_parser.hpp>
#include <map>
#include <memory>
#include <random>
#include <sstream>

#include "bench/ratio_reporter.hpp"
#include "core/dynamics/dynamics.hpp"
#include "core/model/urdf_loader.hpp"

namespace {

using namespace safetymap;

struct Robot {
  std::string urdf;
  Model model;
  KDL::Chain chain;
  std::vector<VecX> qs;
};

Robot& robot(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Robot>> cache;
  auto& slot = cache[name];
  if (!slot) {
    std::ifstream file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/" + name + ".urdf");
    std::stringstream text;
    text << file.rdbuf();
    Model model = load_urdf_string(text.str());
    KDL::Tree tree;
    kdl_parser::treeFromString(text.str(), tree);
    KDL::Chain chain;
    tree.getChain(model.base_link(), model.tip_link(), chain);
    std::mt19937 rng(1);
    std::vector<VecX> qs;
    for (int k = 0; k < 256; ++k) {
      VecX q(model.dof());
      for (int i = 0; i < model.dof(); ++i) {
        q[i] = std::uniform_real_distribution<double>(model.dof_at(i).lower,
                                                      model.dof_at(i).upper)(rng);
      }
      qs.push_back(q);
    }
    slot = std::make_unique<Robot>(Robot{text.str(), std::move(model), chain, std::move(qs)});
  }
  return *slot;
}

void BM_Ours_FkJacobian(benchmark::State& state, const char* name) {
  Robot& r = robot(name);
  Workspace ws(r.model);
  std::size_t k = 0;
  for (auto _ : state) {
    forward_kinematics(r.model, ws, r.qs[k++ & 255]);
    tip_jacobian(r.model, ws);
    benchmark::DoNotOptimize(ws.J_WE.data());
  }
}

void BM_Ours_Crba(benchmark::State& state, const char* name) {
  Robot& r = robot(name);
  Workspace ws(r.model);
  std::size_t k = 0;
  for (auto _ : state) {
    forward_kinematics(r.model, ws, r.qs[k++ & 255]);
    mass_matrix(r.model, ws);
    benchmark::DoNotOptimize(ws.M.data());
  }
}

void BM_Ours_X(benchmark::State& state, const char* name) {
  Robot& r = robot(name);
  Workspace ws(r.model);
  std::size_t k = 0;
  for (auto _ : state) {
    compute_dynamics(r.model, ws, r.qs[k++ & 255]);
    benchmark::DoNotOptimize(ws.K_pseudo.data());
  }
}

void BM_Kdl_FkJacobian(benchmark::State& state, const char* name) {
  Robot& r = robot(name);
  KDL::ChainFkSolverPos_recursive fk(r.chain);
  KDL::ChainJntToJacSolver jac(r.chain);
  KDL::JntArray q(r.chain.getNrOfJoints());
  KDL::Frame F;
  KDL::Jacobian J(r.chain.getNrOfJoints());
  std::size_t k = 0;
  for (auto _ : state) {
    q.data = r.qs[k++ & 255];
    fk.JntToCart(q, F);
    jac.JntToJac(q, J);
    benchmark::DoNotOptimize(J.data.data());
  }
}

void BM_Kdl_Crba(benchmark::State& state, const char* name) {
  Robot& r = robot(name);
  KDL::ChainDynParam dyn(r.chain, KDL::Vector(0, 0, -9.81));
  KDL::JntArray q(r.chain.getNrOfJoints());
  KDL::JntSpaceInertiaMatrix H(r.chain.getNrOfJoints());
  std::size_t k = 0;
  for (auto _ : state) {
    q.data = r.qs[k++ & 255];
    dyn.JntToMass(q, H);
    benchmark::DoNotOptimize(H.data.data());
  }
}

void BM_Kdl_X(benchmark::State& state, const char* name) {
  Robot& r = robot(name);
  const unsigned n = r.chain.getNrOfJoints();
  KDL::ChainJntToJacSolver jac(r.chain);
  KDL::ChainDynParam dyn(r.chain, KDL::Vector(0, 0, -9.81));
  KDL::JntArray q(n);
  KDL::Jacobian J(n);
  KDL::JntSpaceInertiaMatrix H(n);
  Eigen::LLT<Eigen::MatrixXd> llt(n);
  Eigen::MatrixXd Y(n, 6);
  Mat6 K_pseudo;
  std::size_t k = 0;
  for (auto _ : state) {
    q.data = r.qs[k++ & 255];
    jac.JntToJac(q, J);
    dyn.JntToMass(q, H);
    llt.compute(H.data);
    Y = llt.matrixL().solve(J.data.transpose());
    K_pseudo.noalias() = Y.transpose() * Y;
    benchmark::DoNotOptimize(K_pseudo.data());
  }
}

#define SM_BENCH(fn)                                       \
  BENCHMARK_CAPTURE(fn, puma560, "puma560")->MinTime(0.3); \
  BENCHMARK_CAPTURE(fn, panda, "panda")->MinTime(0.3)

SM_BENCH(BM_Ours_FkJacobian);
SM_BENCH(BM_Kdl_FkJacobian);
SM_BENCH(BM_Ours_Crba);
SM_BENCH(BM_Kdl_Crba);
SM_BENCH(BM_Ours_X);
SM_BENCH(BM_Kdl_X);

}  // namespace

int main(int argc, char** argv) {
  return safetymap::bench::run_with_ratios(
      argc, argv,
      {{"Ours_FkJacobian", "Kdl_FkJacobian"}, {"Ours_Crba", "Kdl_Crba"}, {"Ours_X", "Kdl_X"}});
}
