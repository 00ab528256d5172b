// The view converters (rpc/convert_view.hpp) in process: every option of GetMapRequest.view
// reaches the engine's request, unknown enum values are named with their value, and every field
// of an engine view reaches its proto field unchanged.
#include "rpc/convert_view.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "core/common/error.hpp"

namespace safetymap::rpc {
namespace {

using ::testing::HasSubstr;

std::string refusal(const pb::GetMapRequest& request) {
  try {
    view_from_proto(request);
  } catch (const InvalidInput& e) {
    return e.what();
  }
  return "accepted";
}

TEST(ConvertView, EveryOptionReachesTheEngineRequest) {
  pb::GetMapRequest request;
  request.add_directions(4);
  request.add_directions(1);
  request.add_regions("chest");
  request.set_contact(pb::CONTACT_TYPE_QUASI_STATIC);
  pb::MapViewOptions* v = request.mutable_view();
  v->set_figure(pb::VIEW_FIGURE_SAFE_VELOCITY);
  v->set_statistic(pb::VIEW_STATISTIC_P95);
  v->set_axis(pb::MAP_AXIS_Y);
  v->set_layer(-3);
  v->set_extreme(pb::VIEW_EXTREME_MIN);
  engine::MapViewRequest out = view_from_proto(request);
  EXPECT_EQ(out.figure, engine::ViewFigure::kSafeVelocity);
  EXPECT_EQ(out.statistic, engine::ViewStatistic::kP95);
  EXPECT_EQ(out.axis, 1);
  EXPECT_EQ(out.layer, -3);
  EXPECT_EQ(out.extreme, engine::ViewExtreme::kMin);
  EXPECT_EQ(out.directions, (std::vector<int>{4, 1}));
  EXPECT_EQ(out.iso.regions, (std::vector<std::string>{"chest"}));
  EXPECT_EQ(out.iso.contact, ContactType::kQuasiStatic);

  const std::pair<pb::ViewFigure, engine::ViewFigure> figures[] = {
      {pb::VIEW_FIGURE_REFLECTED_MASS, engine::ViewFigure::kReflectedMass},
      {pb::VIEW_FIGURE_OMEGA_ZERO, engine::ViewFigure::kOmegaZero},
      {pb::VIEW_FIGURE_OMEGA_FREE, engine::ViewFigure::kOmegaFree},
      {pb::VIEW_FIGURE_FRACTION_FASTER, engine::ViewFigure::kFractionFaster}};
  for (const auto& [wire, engine] : figures) {
    v->set_figure(wire);
    EXPECT_EQ(view_from_proto(request).figure, engine);
  }
  const std::pair<pb::ViewStatistic, engine::ViewStatistic> statistics[] = {
      {pb::VIEW_STATISTIC_MIN, engine::ViewStatistic::kMin},
      {pb::VIEW_STATISTIC_P05, engine::ViewStatistic::kP05},
      {pb::VIEW_STATISTIC_MEDIAN, engine::ViewStatistic::kMedian},
      {pb::VIEW_STATISTIC_MAX, engine::ViewStatistic::kMax}};
  for (const auto& [wire, engine] : statistics) {
    v->set_statistic(wire);
    EXPECT_EQ(view_from_proto(request).statistic, engine);
  }
  v->clear_statistic();
  v->clear_axis();
  v->clear_layer();
  v->clear_extreme();
  out = view_from_proto(request);
  EXPECT_FALSE(out.statistic.has_value());
  EXPECT_EQ(out.axis, 2);
  EXPECT_FALSE(out.layer.has_value());
  EXPECT_EQ(out.extreme, engine::ViewExtreme::kWorst);
  v->set_axis(pb::MAP_AXIS_X);
  EXPECT_EQ(view_from_proto(request).axis, 0);
  v->set_extreme(pb::VIEW_EXTREME_MAX);
  EXPECT_EQ(view_from_proto(request).extreme, engine::ViewExtreme::kMax);
}

TEST(ConvertView, UnknownValuesAndCuboidsAreNamed) {
  pb::GetMapRequest request;
  request.mutable_view();
  EXPECT_THAT(refusal(request), HasSubstr("view.figure: required"));
  request.mutable_view()->set_figure(static_cast<pb::ViewFigure>(17));
  EXPECT_THAT(refusal(request), HasSubstr("view.figure = 17 is not one of"));
  request.mutable_view()->set_figure(pb::VIEW_FIGURE_OMEGA_FREE);
  request.set_contact(static_cast<pb::ContactType>(8));
  EXPECT_THAT(refusal(request), HasSubstr("contact: unknown value 8"));
  request.clear_contact();
  request.add_cuboids(2);
  EXPECT_THAT(refusal(request), HasSubstr("cuboids: a view covers every cuboid"));
}

TEST(ConvertView, EveryFieldOfAViewReachesItsProtoField) {
  engine::MapView view;
  view.grid.origin_m = Vec3(-0.5, 0.25, 1.5);
  view.grid.cuboid_side_m = 0.05;
  view.grid.axis = 0;
  view.grid.column_axis = 1;
  view.grid.row_axis = 2;
  view.grid.first_column = -7;
  view.grid.first_row = 3;
  view.grid.first_layer = -2;
  view.grid.columns = 2;
  view.grid.rows = 1;
  view.grid.layers = 9;
  view.values = {1.25, std::nan("")};
  view.cuboid_ids = {41, -1};
  view.directions = {5, -1};
  pb::MapView out;
  to_proto(view, &out);
  EXPECT_EQ(out.origin_m().x(), -0.5);
  EXPECT_EQ(out.origin_m().y(), 0.25);
  EXPECT_EQ(out.origin_m().z(), 1.5);
  EXPECT_EQ(out.cuboid_side_m(), 0.05);
  EXPECT_EQ(out.axis(), pb::MAP_AXIS_X);
  EXPECT_EQ(out.column_axis(), pb::MAP_AXIS_Y);
  EXPECT_EQ(out.row_axis(), pb::MAP_AXIS_Z);
  EXPECT_EQ(out.first_column(), -7);
  EXPECT_EQ(out.first_row(), 3);
  EXPECT_EQ(out.first_layer(), -2);
  EXPECT_EQ(out.columns(), 2);
  EXPECT_EQ(out.rows(), 1);
  EXPECT_EQ(out.layers(), 9);
  ASSERT_EQ(out.values_size(), 2);
  EXPECT_EQ(out.values(0), 1.25);
  EXPECT_TRUE(std::isnan(out.values(1)));
  EXPECT_EQ(out.cuboid_ids(0), 41);
  EXPECT_EQ(out.cuboid_ids(1), -1);
  EXPECT_EQ(out.directions(0), 5);
  EXPECT_EQ(out.directions(1), -1);
}

}  // namespace
}  // namespace safetymap::rpc
