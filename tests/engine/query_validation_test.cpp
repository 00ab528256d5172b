// engine::validate_query checks the payload once and returns its warnings (validate_payload's),
// so that QueryPoint and `local query` report them without validating the payload again.
#include <gtest/gtest.h>

#include <string>

#include "core/common/error.hpp"
#include "core/model/urdf_loader.hpp"
#include "core/payload/payload.hpp"
#include "engine/query.hpp"
#include "tests/support/error_of.hpp"

namespace safetymap {
namespace {

Model puma() {
  return load_urdf_file(std::string(SAFETYMAP_SOURCE_DIR) + "/robots/puma560.urdf");
}

// A payload with both of validate_payload's warnings: moments that break the triangle inequality
// and a shape.
Payload warned_payload() {
  Payload payload;
  payload.mass_kg = 2;
  payload.p_ECm = Vec3(0.05, 0.01, 0.015);
  payload.I_Cm_E = Vec3(0.1, 0.1, 0.5).asDiagonal();
  payload.shape =
      PayloadShape{BoxShape{Vec3(0.02, 0, 0.08), Vec3(0.04, 0.03, 0.06), Mat3::Identity()}};
  return payload;
}

TEST(QueryValidation, ReturnsThePayloadsWarningsInOrder) {
  engine::QueryRequest request;
  request.u = Vec3::UnitY();
  request.payload = warned_payload();
  const std::vector<std::string> warnings = engine::validate_query(puma(), request);
  ASSERT_EQ(warnings.size(), 2u);
  EXPECT_EQ(warnings, validate_payload(*request.payload));
  EXPECT_NE(warnings[0].find("payload.inertia_kgm2 violates the triangle inequality"),
            std::string::npos);
  EXPECT_NE(warnings[1].find("payload.shape: its leading point"), std::string::npos);
}

TEST(QueryValidation, NoPayloadNoWarnings) {
  engine::QueryRequest request;
  request.u = Vec3::UnitY();
  EXPECT_TRUE(engine::validate_query(puma(), request).empty());
}

TEST(QueryValidation, ABadPayloadIsRefusedNamingTheField) {
  engine::QueryRequest request;
  request.u = Vec3::UnitY();
  request.payload = warned_payload();
  request.payload->mass_kg = -1;
  EXPECT_EQ(testing::error_of([&] { (void)engine::validate_query(puma(), request); }),
            "payload.mass_kg = -1 must be positive and finite");
}

}  // namespace
}  // namespace safetymap
