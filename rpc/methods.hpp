#pragma once
// The methods of safetymap.v1.SafetyMap as the generated service descriptor lists them: the one
// source of RPC names for the server's reactors, roles, metrics and health status.
#include <google/protobuf/descriptor.h>

#include "safetymap/v1/safetymap.pb.h"

namespace safetymap::rpc {

/// safetymap.v1.SafetyMap's descriptor, from the generated pool.
const google::protobuf::ServiceDescriptor& service_descriptor();

/// The method of `service` that takes `request`. Throws std::logic_error naming the message
/// when no method or more than one takes it.
const google::protobuf::MethodDescriptor& method_taking(
    const google::protobuf::ServiceDescriptor& service,
    const google::protobuf::Descriptor& request);

/// The SafetyMap method whose request is a `Request` (looked up once).
template <typename Request>
const google::protobuf::MethodDescriptor& method_of() {
  static const google::protobuf::MethodDescriptor& method =
      method_taking(service_descriptor(), *Request::descriptor());
  return method;
}

}  // namespace safetymap::rpc
