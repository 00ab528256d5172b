#include "server/field_check.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "core/common/error.hpp"
#include "server/status.hpp"

namespace safetymap::server {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

namespace {

// The string fields with limits of their own: the URDF (--max-urdf-bytes and the URDF limits)
// and an unread mesh's reason (rpc::kMaxUnreadReasonBytes, it quotes file paths).
bool exempt(const FieldDescriptor* field) {
  return field->full_name() == "safetymap.v1.RegisterRobotRequest.urdf" ||
         field->full_name() == "safetymap.v1.UnreadMesh.reason";
}

bool checked_scalar(const FieldDescriptor* field) {
  switch (field->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
    case FieldDescriptor::CPPTYPE_FLOAT:
      return true;
    case FieldDescriptor::CPPTYPE_STRING:
      return !exempt(field);
    default:
      return false;
  }
}

}  // namespace

// The fields of one message type that can hold something to check; `child` is the plan of a
// message field's type.
struct FieldCheck::Plan {
  struct Entry {
    const FieldDescriptor* field;
    const Plan* child = nullptr;
  };
  std::vector<Entry> entries;
  bool holds_checked = false;  // some field, here or below, is checked
};

struct FieldCheck::PathStep {
  const FieldDescriptor* field;
  int index;  // -1 for a singular field
};

FieldCheck::FieldCheck(std::size_t max_name_bytes,
                       const std::vector<const google::protobuf::FileDescriptor*>& roots)
    : max_name_bytes_(max_name_bytes) {
  for (const google::protobuf::FileDescriptor* file : roots) {
    for (int i = 0; i < file->message_type_count(); ++i) build(file->message_type(i), plans_);
  }
}

FieldCheck::~FieldCheck() = default;

// Plans `type` and every type reachable from it (cycles allowed) into `plans`.
void FieldCheck::build(const Descriptor* type,
                       std::unordered_map<const Descriptor*, std::unique_ptr<Plan>>& plans) {
  if (plans.count(type)) return;
  std::vector<const Descriptor*> added, pending = {type};
  while (!pending.empty()) {
    const Descriptor* d = pending.back();
    pending.pop_back();
    if (!plans.emplace(d, std::make_unique<Plan>()).second) continue;
    added.push_back(d);
    for (int i = 0; i < d->nested_type_count(); ++i) pending.push_back(d->nested_type(i));
    for (int i = 0; i < d->field_count(); ++i) {
      if (d->field(i)->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE)
        pending.push_back(d->field(i)->message_type());
    }
  }
  // Which of the new types hold a checked field, directly or through message fields: iterate
  // to a fixed point, since message types may refer to each other.
  for (bool changed = true; changed;) {
    changed = false;
    for (const Descriptor* d : added) {
      Plan& plan = *plans.at(d);
      if (plan.holds_checked) continue;
      for (int i = 0; i < d->field_count() && !plan.holds_checked; ++i) {
        const FieldDescriptor* f = d->field(i);
        plan.holds_checked = f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE
                                 ? plans.at(f->message_type())->holds_checked
                                 : checked_scalar(f);
      }
      changed = changed || plan.holds_checked;
    }
  }
  for (const Descriptor* d : added) {
    Plan& plan = *plans.at(d);
    for (int i = 0; i < d->field_count(); ++i) {
      const FieldDescriptor* f = d->field(i);
      if (f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
        const Plan* child = plans.at(f->message_type()).get();
        if (child->holds_checked) plan.entries.push_back({f, child});
      } else if (checked_scalar(f)) {
        plan.entries.push_back({f, nullptr});
      }
    }
    // Field-number order, as Reflection::ListFields gives: the first bad field is reported.
    std::sort(plan.entries.begin(), plan.entries.end(),
              [](const Plan::Entry& a, const Plan::Entry& b) {
                return a.field->number() < b.field->number();
              });
  }
}

const FieldCheck::Plan& FieldCheck::plan_for(const Descriptor* type) const {
  if (const auto it = plans_.find(type); it != plans_.end()) return *it->second;
  // A type outside the planned files: plan it for this call only (plans_ stays read-only).
  thread_local std::unordered_map<const Descriptor*, std::unique_ptr<Plan>> extra;
  build(type, extra);
  return *extra.at(type);
}

std::vector<const FieldDescriptor*> FieldCheck::visited_fields(const Descriptor* type) const {
  std::vector<const FieldDescriptor*> out;
  for (const Plan::Entry& e : plan_for(type).entries) out.push_back(e.field);
  return out;
}

void FieldCheck::check(const Message& message) const {
  const Plan& plan = plan_for(message.GetDescriptor());
  if (plan.entries.empty()) return;
  thread_local std::vector<PathStep> path;  // kept between checks: no allocation per check
  path.clear();
  walk(message, plan, path);
}

void FieldCheck::walk(const Message& m, const Plan& plan, std::vector<PathStep>& path) const {
  const Reflection* r = m.GetReflection();
  // The field path of the value at hand, e.g. "configurations[0].joint_positions_rad[3]".
  const auto name = [&path](const FieldDescriptor* f, int index) {
    std::string out;
    auto add = [&out](const FieldDescriptor* field, int i) {
      if (!out.empty()) out += '.';
      out += field->name();
      if (i >= 0) out += "[" + std::to_string(i) + "]";
    };
    for (const PathStep& step : path) add(step.field, step.index);
    add(f, index);
    return out;
  };
  for (const Plan::Entry& e : plan.entries) {
    const FieldDescriptor* f = e.field;
    const bool repeated = f->is_repeated();
    if (!repeated && e.child && !r->HasField(m, f)) continue;
    const int count = repeated ? r->FieldSize(m, f) : 1;
    for (int i = 0; i < count; ++i) {
      const int index = repeated ? i : -1;
      switch (f->cpp_type()) {
        case FieldDescriptor::CPPTYPE_DOUBLE:
        case FieldDescriptor::CPPTYPE_FLOAT: {
          double v = 0;
          if (f->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE) {
            v = repeated ? r->GetRepeatedDouble(m, f, i) : r->GetDouble(m, f);
          } else {
            v = repeated ? r->GetRepeatedFloat(m, f, i) : r->GetFloat(m, f);
          }
          if (!std::isfinite(v))
            throw InvalidInput(name(f, index) + " = " + format_number(v) + " must be finite");
          break;
        }
        case FieldDescriptor::CPPTYPE_STRING: {
          std::string scratch;
          const std::string& v = repeated ? r->GetRepeatedStringReference(m, f, i, &scratch)
                                          : r->GetStringReference(m, f, &scratch);
          if (v.size() > max_name_bytes_) {
            throw LimitExceeded(name(f, index) + ": " + std::to_string(v.size()) +
                                " bytes, more than the limit " + std::to_string(max_name_bytes_) +
                                " (--max-name-bytes)");
          }
          break;
        }
        case FieldDescriptor::CPPTYPE_MESSAGE:
          path.push_back({f, index});
          walk(repeated ? r->GetRepeatedMessage(m, f, i) : r->GetMessage(m, f), *e.child, path);
          path.pop_back();
          break;
        default:
          break;
      }
    }
  }
}

}  // namespace safetymap::server
