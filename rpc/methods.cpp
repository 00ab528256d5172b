#include "rpc/methods.hpp"

#include <stdexcept>
#include <string>

#include "safetymap/v1/safetymap.grpc.pb.h"

namespace safetymap::rpc {

const google::protobuf::ServiceDescriptor& service_descriptor() {
  static const google::protobuf::ServiceDescriptor* service =
      google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(
          ::safetymap::v1::SafetyMap::service_full_name());
  if (service == nullptr) {
    throw std::logic_error(std::string("service ") +
                           ::safetymap::v1::SafetyMap::service_full_name() +
                           " is not in the generated descriptor pool");
  }
  return *service;
}

const google::protobuf::MethodDescriptor& method_taking(
    const google::protobuf::ServiceDescriptor& service,
    const google::protobuf::Descriptor& request) {
  const google::protobuf::MethodDescriptor* found = nullptr;
  for (int i = 0; i < service.method_count(); ++i) {
    const google::protobuf::MethodDescriptor* method = service.method(i);
    if (method->input_type() != &request) continue;
    if (found != nullptr) {
      throw std::logic_error(service.full_name() + ": " + found->name() + " and " + method->name() +
                             " both take " + request.full_name());
    }
    found = method;
  }
  if (found == nullptr) {
    throw std::logic_error(service.full_name() + ": no method takes " + request.full_name());
  }
  return *found;
}

}  // namespace safetymap::rpc
