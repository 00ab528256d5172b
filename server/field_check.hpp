#pragma once
// The generic input check of every request: a double or float must be finite (no request
// field gives NaN or infinity a meaning) and a string at most --max-name-bytes long, except
// the URDF text, which has its own limits. Errors name the field path, e.g. "payload.com_m.x"
// or "configurations[2].joint_positions_rad[5]".
//
// Which fields to visit is worked out once per message type from its descriptor (the numeric
// and string fields, and the message fields that can hold one), so that a check walks only
// those, with no per-field strings unless a check fails.
#include <cstddef>
#include <memory>
#include <unordered_map>
#include <vector>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

namespace safetymap::server {

class FieldCheck {
 public:
  /// Plans every message type reachable from `roots`' files; other types are planned on use.
  FieldCheck(std::size_t max_name_bytes,
             const std::vector<const google::protobuf::FileDescriptor*>& roots);
  ~FieldCheck();
  FieldCheck(const FieldCheck&) = delete;
  FieldCheck& operator=(const FieldCheck&) = delete;

  /// Throws InvalidInput (a non-finite number) or LimitExceeded (a long string).
  void check(const google::protobuf::Message& message) const;

  /// The fields visited in messages of type `type`, in field-number order (for tests).
  std::vector<const google::protobuf::FieldDescriptor*> visited_fields(
      const google::protobuf::Descriptor* type) const;

 private:
  struct Plan;
  struct PathStep;
  const Plan& plan_for(const google::protobuf::Descriptor* type) const;
  static void build(
      const google::protobuf::Descriptor* type,
      std::unordered_map<const google::protobuf::Descriptor*, std::unique_ptr<Plan>>& plans);
  void walk(const google::protobuf::Message& message, const Plan& plan,
            std::vector<PathStep>& path) const;

  std::size_t max_name_bytes_;
  std::unordered_map<const google::protobuf::Descriptor*, std::unique_ptr<Plan>>
      plans_;  // read-only after construction
};

}  // namespace safetymap::server
