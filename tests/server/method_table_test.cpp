// The RPC method registry in process: every method of safetymap.v1.SafetyMap's descriptor has
// a row (role, pool, streaming kind, reply bound, handler) and a metric series, a service with
// a method the registry lacks (or without one it has, or of another streaming kind) fails the
// startup check with a message naming it, the JSON API serves every row, and each request type
// leads to its method.
#include <gmock/gmock.h>
#include <google/protobuf/descriptor.pb.h>
#include <google/protobuf/dynamic_message.h>
#include <google/protobuf/util/json_util.h>

#include "rpc/methods.hpp"
#include "server/auth.hpp"
#include "server/http_api.hpp"
#include "server/method_registry.hpp"
#include "server/metrics.hpp"

namespace safetymap::server {
namespace {

namespace pb = ::safetymap::v1;
using ::testing::HasSubstr;

// A stand-in service "test.v1.SafetyMap" with the real service's methods less `drop`, plus
// `extra` (each taking and returning test.v1.Empty, streaming as the real one does but for
// `unary`, made unary), built into `pool`.
const google::protobuf::ServiceDescriptor& test_service(google::protobuf::DescriptorPool& pool,
                                                        const std::string& extra,
                                                        const std::string& drop,
                                                        const std::string& unary = "") {
  google::protobuf::FileDescriptorProto file;
  file.set_name("test/v1/service.proto");
  file.set_package("test.v1");
  file.set_syntax("proto3");
  file.add_message_type()->set_name("Empty");
  google::protobuf::ServiceDescriptorProto* service = file.add_service();
  service->set_name("SafetyMap");
  const auto add_method = [service](const std::string& name, bool client_streaming,
                                    bool server_streaming) {
    google::protobuf::MethodDescriptorProto* method = service->add_method();
    method->set_name(name);
    method->set_input_type(".test.v1.Empty");
    method->set_output_type(".test.v1.Empty");
    method->set_client_streaming(client_streaming);
    method->set_server_streaming(server_streaming);
  };
  const google::protobuf::ServiceDescriptor& real = rpc::service_descriptor();
  for (int i = 0; i < real.method_count(); ++i) {
    const google::protobuf::MethodDescriptor& method = *real.method(i);
    if (method.name() == drop) continue;
    const bool streams = method.name() != unary;
    add_method(method.name(), streams && method.client_streaming(),
               streams && method.server_streaming());
  }
  if (!extra.empty()) add_method(extra, false, false);
  const google::protobuf::FileDescriptor* built = pool.BuildFile(file);
  EXPECT_NE(built, nullptr);
  return *built->service(0);
}

std::string registry_check_error(const google::protobuf::ServiceDescriptor& service) {
  try {
    check_method_registry(service);
  } catch (const std::logic_error& e) {
    return e.what();
  }
  return "";
}

TEST(MethodTable, EveryMethodOfTheServiceHasARole) {
  const google::protobuf::ServiceDescriptor& service = rpc::service_descriptor();
  ASSERT_EQ(service.full_name(), "safetymap.v1.SafetyMap");
  ASSERT_GT(service.method_count(), 0);
  for (int i = 0; i < service.method_count(); ++i) {
    EXPECT_TRUE(table_role(service.method(i)->name()).has_value()) << service.method(i)->name();
  }
  EXPECT_EQ(registry_check_error(service), "");
  // The writers (docs/security.md); every other method reads.
  for (const char* admin : {"RegisterRobot", "DeleteRobot", "BuildMap"}) {
    EXPECT_EQ(table_role(admin), Role::kAdmin) << admin;
  }
  EXPECT_EQ(table_role("QueryPoint"), Role::kReader);
  EXPECT_EQ(table_role("NoSuchMethod"), std::nullopt);
  EXPECT_EQ(required_role("NoSuchMethod"), Role::kAdmin);  // closed by default
}

TEST(MethodTable, AMethodWithoutARowFailsTheCheckByName) {
  google::protobuf::DescriptorPool pool;
  const std::string error = registry_check_error(test_service(pool, "Frobnicate", ""));
  EXPECT_EQ(error,
            "test.v1.SafetyMap.Frobnicate has no row in the method registry "
            "(server/method_registry.cpp)");
}

TEST(MethodTable, ARowForAMethodTheServiceLacksFailsTheCheckByName) {
  google::protobuf::DescriptorPool pool;
  const std::string error = registry_check_error(test_service(pool, "", "QueryPoint"));
  EXPECT_EQ(error,
            "the method registry (server/method_registry.cpp) has a row for QueryPoint, which "
            "test.v1.SafetyMap does not have");
}

TEST(MethodTable, ARowOfAnotherStreamingKindFailsTheCheckByName) {
  google::protobuf::DescriptorPool pool;
  const std::string error = registry_check_error(test_service(pool, "", "", "BuildMap"));
  EXPECT_EQ(error,
            "the method registry (server/method_registry.cpp) has BuildMap as a server stream, "
            "but test.v1.SafetyMap.BuildMap is unary");
}

// One row per method, in the descriptor's order; each row names its handler and reply bound,
// and the roles and pools come from it.
TEST(MethodTable, EachRowSaysWhereItsMethodRunsAndWhoMayCallIt) {
  const google::protobuf::ServiceDescriptor& service = rpc::service_descriptor();
  ASSERT_EQ(method_rows().size(), static_cast<std::size_t>(service.method_count()));
  for (int i = 0; i < service.method_count(); ++i) {
    const MethodRow& row = method_rows()[static_cast<std::size_t>(i)];
    EXPECT_EQ(row.name, service.method(i)->name());
    EXPECT_EQ(&method_row(row.name), &row);
    EXPECT_EQ(table_role(row.name), row.role) << row.name;
    EXPECT_FALSE(row.handler.empty()) << row.name;
    EXPECT_FALSE(row.reply_bound.empty()) << row.name;
    // ListBodyRegions answers core's constant table and never waits: it runs inline. Every other
    // method runs on a pool, with at most a small batch inline.
    if (row.name == "ListBodyRegions") {
      EXPECT_EQ(row.run_on, RunOn::kInline);
    } else {
      EXPECT_NE(row.run_on, RunOn::kInline) << row.name << ": only a small batch runs inline";
    }
    // Without an inline batch, no call leaves the row's pool.
    EXPECT_EQ(run_on_for(row, 0, true), row.inline_batch == 0 ? row.run_on : RunOn::kInline)
        << row.name;
  }
  EXPECT_EQ(find_method_row("NoSuchMethod"), nullptr);
  EXPECT_THROW(method_row("NoSuchMethod"), std::logic_error);
  // A QueryPoint batch up to kInlineBatch of a robot in memory runs inline, else on the pool.
  const MethodRow& query = method_row("QueryPoint");
  EXPECT_EQ(query.inline_batch, kInlineBatch);
  EXPECT_EQ(kInlineBatch, 8u);
  EXPECT_EQ(run_on_for(query, kInlineBatch, true), RunOn::kInline);
  EXPECT_EQ(run_on_for(query, kInlineBatch + 1, true), RunOn::kPool);
  EXPECT_EQ(run_on_for(query, 1, false), RunOn::kPool);
  EXPECT_EQ(query.reply_bound, "query_point_reply_size");
  // Whole-map work and builds on the heavy pool.
  for (const char* heavy : {"BuildMap", "GetMap", "UpdatePayload", "CheckTrajectory"})
    EXPECT_EQ(method_row(heavy).run_on, RunOn::kHeavyPool) << heavy;
  EXPECT_EQ(method_row("StreamSpeedLimit").streaming, Streaming::kBidi);
  EXPECT_EQ(method_row("ExportSamples").streaming, Streaming::kServerStream);
}

std::string json_api_check_error(std::span<const MethodRow> rows) {
  try {
    check_json_api_table(rows);
  } catch (const std::logic_error& e) {
    return e.what();
  }
  return "";
}

// The JSON API's table against the registry's rows (gRPC's reactors are the generated service's
// overrides; JsonApi.EveryMethodAnswersAsOverGrpc calls every method over both).
TEST(MethodTable, EveryRowOfTheRegistryIsServedByTheJsonApi) {
  const google::protobuf::ServiceDescriptor& service = rpc::service_descriptor();
  EXPECT_EQ(json_api_check_error(method_rows()), "");
  EXPECT_EQ(json_api_methods().size(), static_cast<std::size_t>(service.method_count()));
  std::vector<MethodRow> more(method_rows().begin(), method_rows().end());
  more.push_back(method_row("ListMaps"));
  more.back().name = "Frobnicate";
  EXPECT_EQ(json_api_check_error(more),
            "Frobnicate is not served by the JSON API (server/http_api.cpp)");
  std::vector<MethodRow> fewer;
  for (const MethodRow& row : method_rows())
    if (row.name != "GetMap") fewer.push_back(row);
  EXPECT_EQ(json_api_check_error(fewer),
            "the JSON API (server/http_api.cpp) serves GetMap, which has no row in the method "
            "registry (server/method_registry.cpp)");
}

// Google's API design guide's table (cloud.google.com/apis/design/errors).
TEST(MethodTable, GrpcCodesMapToHttpAsGooglesGuideHasIt) {
  using C = grpc::StatusCode;
  const std::vector<std::pair<C, int>> table = {
      {C::OK, 200},
      {C::INVALID_ARGUMENT, 400},
      {C::FAILED_PRECONDITION, 400},
      {C::OUT_OF_RANGE, 400},
      {C::UNAUTHENTICATED, 401},
      {C::PERMISSION_DENIED, 403},
      {C::NOT_FOUND, 404},
      {C::ABORTED, 409},
      {C::ALREADY_EXISTS, 409},
      {C::RESOURCE_EXHAUSTED, 429},
      {C::CANCELLED, 499},
      {C::DATA_LOSS, 500},
      {C::UNKNOWN, 500},
      {C::INTERNAL, 500},
      {C::UNIMPLEMENTED, 501},
      {C::UNAVAILABLE, 503},
      {C::DEADLINE_EXCEEDED, 504},
  };
  for (const auto& [code, http] : table) EXPECT_EQ(http_status_of(code), http) << code;
  EXPECT_EQ(json_error_body({C::NOT_FOUND, "robot 'a<b>' \"x\" not found"}),
            R"({"code":404,"status":"NOT_FOUND","message":"robot 'a<b>' \"x\" not found"})");
}

TEST(MethodTable, EveryMethodOfTheServiceHasAMetricSeries) {
  const google::protobuf::ServiceDescriptor& service = rpc::service_descriptor();
  const std::string text = Metrics().render(ScrapeInputs{});
  for (int i = 0; i < service.method_count(); ++i) {
    const std::string& name = service.method(i)->name();
    EXPECT_THAT(text, HasSubstr("safetymap_calls_total{method=\"" + name + "\",code=\"OK\"} 0\n"));
    EXPECT_THAT(text,
                HasSubstr("safetymap_call_duration_seconds_count{method=\"" + name + "\"} 0\n"));
  }
}

TEST(MethodTable, MetricsCountTheMethodsOfTheDescriptorTheyAreGiven) {
  google::protobuf::DescriptorPool pool;
  const google::protobuf::ServiceDescriptor& service = test_service(pool, "Frobnicate", "");
  Metrics metrics(service);
  metrics.method(*service.FindMethodByName("Frobnicate"))
      .record(grpc::StatusCode::NOT_FOUND, std::chrono::milliseconds(3));
  const std::string text = metrics.render(ScrapeInputs{});
  EXPECT_THAT(text,
              HasSubstr("safetymap_calls_total{method=\"Frobnicate\",code=\"NOT_FOUND\"} 1\n"));
  EXPECT_THAT(text, HasSubstr("safetymap_call_duration_seconds_count{method=\"Frobnicate\"} 1\n"));
  // A method of another service is refused by name.
  try {
    metrics.method(rpc::method_of<pb::QueryPointRequest>());
    ADD_FAILURE() << "a method of safetymap.v1.SafetyMap was accepted";
  } catch (const std::logic_error& e) {
    EXPECT_STREQ(e.what(),
                 "metrics: safetymap.v1.SafetyMap.QueryPoint is not a method of test.v1.SafetyMap");
  }
}

TEST(MethodTable, EachRequestLeadsToItsMethod) {
  EXPECT_EQ(rpc::method_of<pb::RegisterRobotRequest>().name(), "RegisterRobot");
  EXPECT_EQ(rpc::method_of<pb::BuildMapRequest>().name(), "BuildMap");
  EXPECT_EQ(rpc::method_of<pb::QueryPointRequest>().name(), "QueryPoint");
  try {
    rpc::method_taking(rpc::service_descriptor(), *pb::Vec3::descriptor());
    ADD_FAILURE() << "a method taking Vec3 was found";
  } catch (const std::logic_error& e) {
    EXPECT_STREQ(e.what(), "safetymap.v1.SafetyMap: no method takes safetymap.v1.Vec3");
  }
}

}  // namespace
}  // namespace safetymap::server

namespace safetymap::server {
namespace {

std::string printed_at_once(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.always_print_primitive_fields = true;
  std::string out;
  EXPECT_TRUE(google::protobuf::util::MessageToJsonString(message, &out, options).ok());
  return out;
}

pb::CheckTrajectoryResponse large_trajectory_reply(int samples) {
  pb::CheckTrajectoryResponse reply;
  for (const char* name : {"tip", "poi0"}) {
    pb::CheckedPoint& point = *reply.add_points();
    point.set_name(name);
    point.add_regions("chest");
  }
  for (int i = 0; i < samples; ++i) {
    pb::TrajectorySample& sample = *reply.add_samples();
    sample.set_segment(i / 10);
    sample.set_step(i % 10);
    sample.set_t_s(0.001 * i);
    for (int j = 0; j < 6; ++j) sample.add_joint_positions_rad(-0.0 + 0.1 * j * i);
    sample.add_joint_velocities_radps(-0.0);  // a negative zero stays -0
    sample.add_points()->set_speed_mps(0.25 * i);
    sample.add_points();  // every field at its default
  }
  reply.set_checked_samples(samples);
  reply.set_max_ratio(0.5);
  reply.add_warnings("a \"quoted\" \"points\":[] warning");
  reply.mutable_retimed()->set_converged(true);
  return reply;
}

// The JSON API prints replies element by element: the same bytes as protobuf printing the
// whole message, with a reservation that follows the largest element, not the whole reply.
TEST(ReplyJson, ElementByElementGivesTheBytesOfPrintingAtOnce) {
  pb::CheckTrajectoryResponse reply = large_trajectory_reply(2000);
  const std::string expected = printed_at_once(reply);
  std::size_t reserved = 0;
  const std::string json = reply_to_json(reply, [&](std::size_t bytes) { reserved += bytes; });
  EXPECT_EQ(json, expected);
  EXPECT_EQ(printed_at_once(reply), expected);  // the message is as it was
  // Text (8x) and one element's tree, not the whole reply's (112x).
  EXPECT_LT(reserved, 12 * reply.ByteSizeLong());
  EXPECT_GT(reserved, 8 * reply.ByteSizeLong());

  pb::QueryPointResponse query;
  for (int i = 0; i < 50; ++i) {
    pb::ConfigurationResult& result = *query.add_results();
    result.add_joint_positions_rad(0.1 * i);
  }
  query.add_warnings("w");
  EXPECT_EQ(reply_to_json(query, [](std::size_t) {}), printed_at_once(query));
  pb::ListRobotsResponse none;
  EXPECT_EQ(reply_to_json(none, [](std::size_t) {}), printed_at_once(none));
}

// An empty array of the same name elsewhere in the reply ({"inner":{"items":[]},"items":[...]}):
// printed at once, with the whole reply's tree reserved.
TEST(ReplyJson, AnArrayNameThatOccursTwiceIsPrintedAtOnce) {
  google::protobuf::FileDescriptorProto file;
  file.set_name("test/v1/arrays.proto");
  file.set_package("test.v1");
  file.set_syntax("proto3");
  const auto add_field = [](google::protobuf::DescriptorProto& message, const char* name,
                            int number, const char* type, bool repeated) {
    google::protobuf::FieldDescriptorProto& field = *message.add_field();
    field.set_name(name);
    field.set_json_name(name);
    field.set_number(number);
    field.set_label(repeated ? google::protobuf::FieldDescriptorProto::LABEL_REPEATED
                             : google::protobuf::FieldDescriptorProto::LABEL_OPTIONAL);
    if (type) {
      field.set_type(google::protobuf::FieldDescriptorProto::TYPE_MESSAGE);
      field.set_type_name(type);
    } else {
      field.set_type(google::protobuf::FieldDescriptorProto::TYPE_DOUBLE);
    }
  };
  google::protobuf::DescriptorProto& item = *file.add_message_type();
  item.set_name("Item");
  add_field(item, "x", 1, nullptr, false);
  google::protobuf::DescriptorProto& inner = *file.add_message_type();
  inner.set_name("Inner");
  add_field(inner, "items", 1, ".test.v1.Item", true);
  google::protobuf::DescriptorProto& outer = *file.add_message_type();
  outer.set_name("Outer");
  add_field(outer, "inner", 1, ".test.v1.Inner", false);
  add_field(outer, "items", 2, ".test.v1.Item", true);
  google::protobuf::DescriptorPool pool;
  ASSERT_NE(pool.BuildFile(file), nullptr);
  google::protobuf::DynamicMessageFactory factory(&pool);
  const google::protobuf::Descriptor& type = *pool.FindMessageTypeByName("test.v1.Outer");
  std::unique_ptr<google::protobuf::Message> reply(factory.GetPrototype(&type)->New());
  const google::protobuf::Reflection& reflection = *reply->GetReflection();
  reflection.MutableMessage(reply.get(), type.FindFieldByName("inner"));
  for (int i = 0; i < 3; ++i) {
    google::protobuf::Message& element =
        *reflection.AddMessage(reply.get(), type.FindFieldByName("items"));
    element.GetReflection()->SetDouble(&element, element.GetDescriptor()->FindFieldByName("x"),
                                       0.5 * i);
  }
  std::size_t reserved = 0;
  const std::string json = reply_to_json(*reply, [&](std::size_t bytes) { reserved += bytes; });
  EXPECT_EQ(json, R"({"inner":{"items":[]},"items":[{"x":0},{"x":0.5},{"x":1}]})");
  EXPECT_EQ(json, printed_at_once(*reply));
  EXPECT_GE(reserved, 112 * reply->ByteSizeLong());
}

// A refusal from `reserve` is the call's: it propagates.
TEST(ReplyJson, ARefusedReservationStopsThePrinting) {
  pb::CheckTrajectoryResponse reply = large_trajectory_reply(10);
  EXPECT_THROW(reply_to_json(reply, [](std::size_t) { throw std::runtime_error("no room"); }),
               std::runtime_error);
}

}  // namespace
}  // namespace safetymap::server
