#pragma once
// Calls any SafetyMap method with a request message (BuildMap is read to its end), optionally
// with a bearer token, for tests that go over many methods.
#include <string>

#include "server_harness.hpp"

namespace safetymap::testing {

/// The status of one call of the method that takes `request`; `token` (if any) is sent as
/// `authorization: Bearer <token>`.
inline grpc::Status call(pb::SafetyMap::Stub& stub, const google::protobuf::Message& request,
                         const std::string& token = "") {
  auto c = context(60);
  if (!token.empty()) c->AddMetadata("authorization", "Bearer " + token);
  if (const auto* r = dynamic_cast<const pb::RegisterRobotRequest*>(&request)) {
    pb::RegisterRobotResponse out;
    return stub.RegisterRobot(c.get(), *r, &out);
  }
  if (const auto* r = dynamic_cast<const pb::ListRobotsRequest*>(&request)) {
    pb::ListRobotsResponse out;
    return stub.ListRobots(c.get(), *r, &out);
  }
  if (const auto* r = dynamic_cast<const pb::GetRobotRequest*>(&request)) {
    pb::GetRobotResponse out;
    return stub.GetRobot(c.get(), *r, &out);
  }
  if (const auto* r = dynamic_cast<const pb::DeleteRobotRequest*>(&request)) {
    pb::DeleteRobotResponse out;
    return stub.DeleteRobot(c.get(), *r, &out);
  }
  if (const auto* r = dynamic_cast<const pb::ListMapsRequest*>(&request)) {
    pb::ListMapsResponse out;
    return stub.ListMaps(c.get(), *r, &out);
  }
  if (const auto* r = dynamic_cast<const pb::ListBodyRegionsRequest*>(&request)) {
    pb::ListBodyRegionsResponse out;
    return stub.ListBodyRegions(c.get(), *r, &out);
  }
  if (const auto* r = dynamic_cast<const pb::GetMapRequest*>(&request)) {
    pb::GetMapResponse out;
    return stub.GetMap(c.get(), *r, &out);
  }
  if (const auto* r = dynamic_cast<const pb::UpdatePayloadRequest*>(&request)) {
    pb::UpdatePayloadResponse out;
    return stub.UpdatePayload(c.get(), *r, &out);
  }
  if (const auto* r = dynamic_cast<const pb::QueryPointRequest*>(&request)) {
    pb::QueryPointResponse out;
    return stub.QueryPoint(c.get(), *r, &out);
  }
  if (const auto* r = dynamic_cast<const pb::CheckTrajectoryRequest*>(&request)) {
    pb::CheckTrajectoryResponse out;
    return stub.CheckTrajectory(c.get(), *r, &out);
  }
  if (const auto* r = dynamic_cast<const pb::SpeedLimitRequest*>(&request)) {
    auto stream = stub.StreamSpeedLimit(c.get());
    stream->Write(*r);
    stream->WritesDone();
    pb::SpeedLimitResponse message;
    while (stream->Read(&message)) {
    }
    return stream->Finish();
  }
  if (const auto* r = dynamic_cast<const pb::BuildMapRequest*>(&request)) {
    auto reader = stub.BuildMap(c.get(), *r);
    pb::BuildMapResponse message;
    while (reader->Read(&message)) {
    }
    return reader->Finish();
  }
  if (const auto* r = dynamic_cast<const pb::ExportSamplesRequest*>(&request)) {
    auto reader = stub.ExportSamples(c.get(), *r);
    pb::ExportSamplesResponse message;
    while (reader->Read(&message)) {
    }
    return reader->Finish();
  }
  ADD_FAILURE() << "no method takes " << request.GetTypeName();
  return {grpc::StatusCode::UNIMPLEMENTED, "no such method"};
}

}  // namespace safetymap::testing
