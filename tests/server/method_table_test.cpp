// The RPC method table in process: every method of safetymap.v1.SafetyMap's descriptor has a
// role and a metric series, a service with a method the role table lacks (or without one the
// table names) fails the startup check with a message naming it, and each request type leads
// to its method.
#include <gmock/gmock.h>
#include <google/protobuf/descriptor.pb.h>

#include "rpc/methods.hpp"
#include "server/auth.hpp"
#include "server/http_api.hpp"
#include "server/metrics.hpp"

namespace safetymap::server {
namespace {

namespace pb = ::safetymap::v1;
using ::testing::HasSubstr;

// A stand-in service "test.v1.SafetyMap" with the real service's methods less `drop`, plus
// `extra` (each taking and returning test.v1.Empty), built into `pool`.
const google::protobuf::ServiceDescriptor& test_service(google::protobuf::DescriptorPool& pool,
                                                        const std::string& extra,
                                                        const std::string& drop) {
  google::protobuf::FileDescriptorProto file;
  file.set_name("test/v1/service.proto");
  file.set_package("test.v1");
  file.set_syntax("proto3");
  file.add_message_type()->set_name("Empty");
  google::protobuf::ServiceDescriptorProto* service = file.add_service();
  service->set_name("SafetyMap");
  const auto add_method = [service](const std::string& name) {
    google::protobuf::MethodDescriptorProto* method = service->add_method();
    method->set_name(name);
    method->set_input_type(".test.v1.Empty");
    method->set_output_type(".test.v1.Empty");
  };
  const google::protobuf::ServiceDescriptor& real = rpc::service_descriptor();
  for (int i = 0; i < real.method_count(); ++i) {
    if (real.method(i)->name() != drop) add_method(real.method(i)->name());
  }
  if (!extra.empty()) add_method(extra);
  const google::protobuf::FileDescriptor* built = pool.BuildFile(file);
  EXPECT_NE(built, nullptr);
  return *built->service(0);
}

std::string role_check_error(const google::protobuf::ServiceDescriptor& service) {
  try {
    check_role_table(service);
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
  EXPECT_EQ(role_check_error(service), "");
  // The writers (docs/security.md); every other method reads.
  for (const char* admin : {"RegisterRobot", "DeleteRobot", "BuildMap"}) {
    EXPECT_EQ(table_role(admin), Role::kAdmin) << admin;
  }
  EXPECT_EQ(table_role("QueryPoint"), Role::kReader);
  EXPECT_EQ(table_role("NoSuchMethod"), std::nullopt);
  EXPECT_EQ(required_role("NoSuchMethod"), Role::kAdmin);  // closed by default
}

TEST(MethodTable, AMethodWithoutARoleFailsTheCheckByName) {
  google::protobuf::DescriptorPool pool;
  const std::string error = role_check_error(test_service(pool, "Frobnicate", ""));
  EXPECT_EQ(error, "test.v1.SafetyMap.Frobnicate has no role in the role table (server/auth.cpp)");
}

TEST(MethodTable, ARoleForAMethodTheServiceLacksFailsTheCheckByName) {
  google::protobuf::DescriptorPool pool;
  const std::string error = role_check_error(test_service(pool, "", "QueryPoint"));
  EXPECT_EQ(error,
            "the role table (server/auth.cpp) names QueryPoint, which test.v1.SafetyMap does not "
            "have");
}

std::string json_api_check_error(const google::protobuf::ServiceDescriptor& service) {
  try {
    check_json_api_table(service);
  } catch (const std::logic_error& e) {
    return e.what();
  }
  return "";
}

TEST(MethodTable, EveryMethodOfTheServiceIsServedByTheJsonApi) {
  const google::protobuf::ServiceDescriptor& service = rpc::service_descriptor();
  EXPECT_EQ(json_api_check_error(service), "");
  EXPECT_EQ(json_api_methods().size(), static_cast<std::size_t>(service.method_count()));
  google::protobuf::DescriptorPool pool;
  EXPECT_EQ(json_api_check_error(test_service(pool, "Frobnicate", "")),
            "test.v1.SafetyMap.Frobnicate is not served by the JSON API (server/http_api.cpp)");
  google::protobuf::DescriptorPool other;
  EXPECT_EQ(json_api_check_error(test_service(other, "", "GetMap")),
            "the JSON API (server/http_api.cpp) serves GetMap, which test.v1.SafetyMap does not "
            "have");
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
