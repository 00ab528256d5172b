// Payload update laws against recomputation from scratch (a new model with the payload fixed to
// the tip, then CRBA and K_pseudo again), on shipped robots and random chains with fixed seeds.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cstdio>

#include "core/common/error.hpp"
#include "core/model/urdf_loader.hpp"
#include "core/payload/payload.hpp"
#include "tests/support/random_robot.hpp"

namespace safetymap {
namespace {

using ::testing::HasSubstr;

using testing::random_configuration;

Payload random_payload(testing::RandomRobotGenerator& gen) {
  Payload p;
  p.mass_kg = gen.uniform(0.1, 5.0);
  p.p_ECm = Vec3(gen.uniform(-0.2, 0.2), gen.uniform(-0.2, 0.2), gen.uniform(-0.2, 0.2));
  p.I_Cm_E = gen.chance(0.25) ? Mat3::Zero() : gen.random_inertia(gen.uniform(0.001, 0.5));
  p.points.push_back(
      {"poi", Vec3(gen.uniform(-0.3, 0.3), gen.uniform(-0.3, 0.3), gen.uniform(-0.3, 0.3))});
  return p;
}

Payload paper_payload() {
  Payload p;
  p.mass_kg = 2.0;
  p.p_ECm = Vec3(0.05, 0.01, 0.015);
  p.I_Cm_E = Vec3(0.2, 0.3, 0.4).asDiagonal();
  p.points.push_back({"poi", Vec3(0.1, 0.0, 0.1)});
  return p;
}

struct Checked {
  int cases = 0;
  int schur_cases = 0;
  double worst_schur_ratio = 0.0;  // max relative error / cond(K_pseudo)
};

// Relative tolerance of 1e-10 on reflected masses; masses above 1e6 x the smallest direction
// (near-singular) are compared on their inverse, which is what the product consumes.
void check_against_scratch(const Model& model, const VecX& q, const Payload& payload,
                           Checked& checked) {
  Workspace ws(model);
  compute_dynamics(model, ws, q);
  const Model loaded = attach_payload(model, payload);
  Workspace ref(loaded);
  compute_dynamics(loaded, ref, q);
  const Mat6 C = payload_spatial_inertia(payload, ws.X_WE.R);
  const Mat6 K_pseudo_star = exact_update(ws.K_pseudo, C);
  EXPECT_LT((K_pseudo_star - ref.K_pseudo).norm(), 1e-10 * ref.K_pseudo.norm());
  ExactPayloadUpdate factored(payload);
  factored.prepare(ws.K_pseudo, ws.X_WE.R);
  EXPECT_LT((factored.K_pseudo_star() - ref.K_pseudo).norm(), 1e-10 * ref.K_pseudo.norm());
  const Vec3 directions[] = {Vec3::UnitX(), -Vec3::UnitY(), Vec3::UnitZ(),
                             Vec3(1, -2, 0.5).normalized()};
  for (const Vec3& u : directions) {
    const ReflectedMass reference = reflected_mass(ref.K_pseudo, u);
    const MethodMass exact = payload_tip_mass(ws.K_pseudo, K_pseudo_star, model.dof(), payload,
                                              ws.X_WE.R, u, UpdateMethod::kExact);
    if (!reference.reachable) continue;
    EXPECT_NEAR(exact.method_mass.mass_kg, reference.mass_kg, 1e-10 * reference.mass_kg);
    EXPECT_NEAR(factored.mass(u).mass_kg, reference.mass_kg, 1e-10 * reference.mass_kg);
    EXPECT_NEAR(factored.mass_along(factored.point_block(), u).mass_kg, reference.mass_kg,
                1e-10 * reference.mass_kg);
    for (const PointOfInterest& poi : payload.points) {
      const Vec3 r_W = ws.X_WE.R * poi.p_EP;
      const ReflectedMass at_poi =
          reflected_mass(shift_pseudo_kinetic_energy(K_pseudo_star, r_W), u);
      const ReflectedMass ref_poi =
          reflected_mass(shift_pseudo_kinetic_energy(ref.K_pseudo, r_W), u);
      if (ref_poi.reachable) {
        EXPECT_NEAR(at_poi.mass_kg, ref_poi.mass_kg, 1e-10 * ref_poi.mass_kg);
        EXPECT_NEAR(factored.mass(u, r_W).mass_kg, ref_poi.mass_kg, 1e-10 * ref_poi.mass_kg);
        EXPECT_NEAR(factored.mass_along(factored.point_block(r_W), u).mass_kg, ref_poi.mass_kg,
                    1e-10 * ref_poi.mass_kg);
      }
    }
    if (model.dof() >= 6) {
      try {
        const MethodMass schur = payload_tip_mass(ws.K_pseudo, K_pseudo_star, model.dof(), payload,
                                                  ws.X_WE.R, u, UpdateMethod::kSchur);
        // Schur goes through Lambda = K_pseudo^-1, so its round-off grows with cond(K_pseudo):
        // tolerance 1e-10 relative for a well-conditioned K_pseudo, plus 1e-15 cond(K_pseudo)
        // (measured: <= 5e-17 cond).
        const Eigen::SelfAdjointEigenSolver<Mat6> eig(ws.K_pseudo);
        const double cond = eig.eigenvalues().maxCoeff() / eig.eigenvalues().minCoeff();
        const double rel =
            std::abs(schur.method_mass.mass_kg - reference.mass_kg) / reference.mass_kg;
        checked.worst_schur_ratio = std::max(checked.worst_schur_ratio, rel / cond);
        EXPECT_LT(rel, 1e-10 + 1e-15 * cond) << "cond(K_pseudo) = " << cond;
        ++checked.schur_cases;
      } catch (const NotApplicable&) {
      }
    } else {
      EXPECT_THROW(payload_tip_mass(ws.K_pseudo, K_pseudo_star, model.dof(), payload, ws.X_WE.R, u,
                                    UpdateMethod::kSchur),
                   NotApplicable);
    }
    // Approximations: the reported error is the measured difference from recomputation.
    for (UpdateMethod method : {UpdateMethod::kPointMass, UpdateMethod::kRotationLocked}) {
      if (method == UpdateMethod::kRotationLocked && model.dof() < 6) continue;
      try {
        const MethodMass approx = payload_tip_mass(ws.K_pseudo, K_pseudo_star, model.dof(), payload,
                                                   ws.X_WE.R, u, method);
        if (!approx.method_mass.reachable) continue;
        const double measured =
            (approx.method_mass.mass_kg - reference.mass_kg) / reference.mass_kg;
        EXPECT_NEAR(approx.relative_error, measured, 1e-9 * (1 + std::abs(measured)));
      } catch (const NotApplicable&) {
      }
    }
    ++checked.cases;
  }
}

// A random chain of `dof` joints (with off-path bodies), loaded to its tip.
Model random_chain_model(testing::RandomRobotGenerator& gen, int dof) {
  testing::RandomRobotOptions options;
  options.dof = dof;
  return testing::load_random_robot(gen.make(options));
}

TEST(Payload, UpdateLawsMatchRecomputationOnRandomChains) {
  testing::RandomRobotGenerator gen(314159);
  Checked checked;
  for (int trial = 0; trial < 70; ++trial) {
    const Model model = random_chain_model(gen, 2 + trial % 7);
    for (int k = 0; k < 4; ++k) {
      check_against_scratch(model, random_configuration(model, gen), random_payload(gen), checked);
    }
  }
  std::printf("schur: worst relative error / cond(K_pseudo) = %.3g\n", checked.worst_schur_ratio);
  EXPECT_GT(checked.cases, 800);
  EXPECT_GT(checked.schur_cases, 150);
}

TEST(Payload, UpdateLawsMatchRecomputationOnShippedRobots) {
  testing::RandomRobotGenerator gen(2718);
  Checked checked;
  for (const char* name : {"puma560", "panda", "ur5e"}) {
    const Model model =
        load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/" + name + ".urdf");
    for (int k = 0; k < 30; ++k) {
      check_against_scratch(model, random_configuration(model, gen),
                            k == 0 ? paper_payload() : random_payload(gen), checked);
    }
  }
  EXPECT_GT(checked.schur_cases, 200);
}

// ExactPayloadUpdatePair (two configurations in one pass of two-lane vector code) gives bit for
// bit what ExactPayloadUpdate gives for each configuration: masses at the tip and at points
// (each configuration its own offset), point blocks; on random chains of 2 to 8 joints (singular
// K_pseudo included) with random payloads (point masses too).
TEST(Payload, PairUpdateIsBitIdenticalToSingleUpdates) {
  testing::RandomRobotGenerator gen(4711);
  for (int trial = 0; trial < 40; ++trial) {
    const Model model = random_chain_model(gen, 2 + trial % 7);
    const Payload payload = random_payload(gen);
    Workspace ws0(model), ws1(model);
    compute_dynamics(model, ws0, random_configuration(model, gen));
    compute_dynamics(model, ws1, random_configuration(model, gen));
    ExactPayloadUpdate single0(payload), single1(payload);
    ExactPayloadUpdatePair pair(payload);
    single0.prepare(ws0.K_pseudo, ws0.X_WE.R);
    single1.prepare(ws1.K_pseudo, ws1.X_WE.R);
    pair.prepare(ws0.K_pseudo, ws0.X_WE.R, ws1.K_pseudo, ws1.X_WE.R);
    const Vec3 r0 = ws0.X_WE.R * payload.points[0].p_EP, r1 = ws1.X_WE.R * payload.points[0].p_EP;
    const std::array<Mat3, 2> tip = pair.point_block(), at_point = pair.point_block(r0, r1);
    EXPECT_EQ(tip[0], single0.point_block());
    EXPECT_EQ(tip[1], single1.point_block());
    EXPECT_EQ(at_point[0], single0.point_block(r0));
    EXPECT_EQ(at_point[1], single1.point_block(r1));
    for (const Vec3& u : {Vec3(Vec3::UnitX()), Vec3(Vec3(1, -2, 0.5).normalized())}) {
      const std::array<ReflectedMass, 2> m_tip = pair.mass(u), m_point = pair.mass(u, r0, r1);
      EXPECT_EQ(m_tip[0].mass_kg, single0.mass(u).mass_kg);
      EXPECT_EQ(m_tip[1].mass_kg, single1.mass(u).mass_kg);
      EXPECT_EQ(m_point[0].mass_kg, single0.mass(u, r0).mass_kg);
      EXPECT_EQ(m_point[1].mass_kg, single1.mass(u, r1).mass_kg);
      EXPECT_EQ(pair.mass_along(1, at_point[1], u).mass_kg,
                single1.mass_along(single1.point_block(r1), u).mass_kg);
    }
  }
}

TEST(Payload, PointMassLimitIsExactForACentredPointMass) {
  testing::RandomRobotGenerator gen(8);
  const testing::RandomRobot robot = gen.make({});
  const Model model = testing::load_random_robot(robot);
  Workspace ws(model);
  compute_dynamics(model, ws, random_configuration(model, gen));
  Payload point;
  point.mass_kg = 1.7;
  const Mat6 K_pseudo_star = exact_update(ws.K_pseudo, payload_spatial_inertia(point, ws.X_WE.R));
  const MethodMass m = payload_tip_mass(ws.K_pseudo, K_pseudo_star, model.dof(), point, ws.X_WE.R,
                                        Vec3::UnitX(), UpdateMethod::kPointMass);
  EXPECT_NEAR(m.relative_error, 0.0, 1e-12);
}

TEST(Payload, ReflectedMassDependsOnThePoint) {
  // docs/physics.md section 9, item 1: with a payload the reflected mass differs between points
  // of one rigid body (the paper's eq. 10 would make them equal).
  const Model model = load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf");
  Workspace ws(model);
  VecX q(6);
  q << 0.3, 0.8, -1.2, 0.4, 0.9, 0.2;
  compute_dynamics(model, ws, q);
  const Payload payload = paper_payload();
  const Mat6 K_pseudo_star = exact_update(ws.K_pseudo, payload_spatial_inertia(payload, ws.X_WE.R));
  const double at_tip = reflected_mass(K_pseudo_star, Vec3::UnitX()).mass_kg;
  const double at_poi =
      reflected_mass(shift_pseudo_kinetic_energy(K_pseudo_star, ws.X_WE.R * Vec3(0.0, 0.0, 0.2)),
                     Vec3::UnitX())
          .mass_kg;
  EXPECT_GT(std::abs(at_poi - at_tip) / at_tip, 0.01);
}

TEST(Payload, SchurRefusesWhereLambdaDoesNotExist) {
  testing::RandomRobotGenerator gen(1);
  const Model model = random_chain_model(gen, 4);
  Workspace ws(model);
  compute_dynamics(model, ws, VecX::Zero(4));
  try {
    schur_update_vv(ws.K_pseudo, model.dof(), paper_payload(), ws.X_WE.R);
    FAIL();
  } catch (const NotApplicable& e) {
    EXPECT_STREQ(
        e.what(),
        "schur needs Lambda = K_pseudo^-1, which does not exist for a robot with 4 joints (n < "
        "6); use exact");
  }
  // A PUMA at the wrist singularity (q5 = 0) has a singular K_pseudo.
  const Model puma = load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf");
  Workspace wp(puma);
  VecX q(6);
  q << 0, 0.5, -0.5, 0, 0, 0;
  compute_dynamics(puma, wp, q);
  try {
    rotation_locked_update_vv(wp.K_pseudo, 6, 2.0);
    FAIL();
  } catch (const NotApplicable& e) {
    EXPECT_THAT(e.what(), HasSubstr("K_pseudo is singular at this configuration"));
  }
  // The exact law still works there.
  EXPECT_TRUE(
      exact_update(wp.K_pseudo, payload_spatial_inertia(paper_payload(), wp.X_WE.R)).allFinite());
}

TEST(Payload, ValidationNamesTheField) {
  auto error = [](const Payload& p) {
    try {
      validate_payload(p);
    } catch (const InvalidInput& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  Payload p = paper_payload();
  EXPECT_EQ(error(p), "no error");
  p.mass_kg = 0.0;
  EXPECT_EQ(error(p), "payload.mass_kg = 0 must be positive and finite");
  p.mass_kg = -3.0;
  EXPECT_EQ(error(p), "payload.mass_kg = -3 must be positive and finite");
  p.mass_kg = NAN;
  EXPECT_EQ(error(p), "payload.mass_kg = nan must be positive and finite");
  p = paper_payload();
  p.p_ECm.y() = INFINITY;
  EXPECT_EQ(error(p), "payload.com_m has a non-finite value");
  p = paper_payload();
  p.I_Cm_E = inertia_from_components(0.1, 0.1, 0.1, 0.5, 0, 0);
  EXPECT_THAT(error(p), HasSubstr("payload.inertia_kgm2 is not positive semi-definite"));
  p.I_Cm_E(0, 1) = 0.01;
  EXPECT_EQ(error(p), "payload.inertia_kgm2 is not symmetric");
  p = paper_payload();
  p.points.push_back({"edge", Vec3(NAN, 0, 0)});
  EXPECT_EQ(error(p), "payload.points[1] ('edge') has a non-finite coordinate");
  p = paper_payload();
  p.I_Cm_E = Vec3(0.1, 0.1, 0.5).asDiagonal();
  EXPECT_THAT(validate_payload(p)[0], HasSubstr("violates the triangle inequality"));
  p.I_Cm_E.setZero();  // a point mass is valid
  EXPECT_TRUE(validate_payload(p).empty());
  EXPECT_THROW(parse_update_method("magic"), InvalidInput);
  EXPECT_EQ(parse_update_method("rotation_locked"), UpdateMethod::kRotationLocked);
}

}  // namespace
}  // namespace safetymap
