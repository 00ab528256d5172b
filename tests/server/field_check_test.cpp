// The generic request check (server/field_check.hpp), in process: every double, float and
// string field that any safetymap.v1 message declares is checked, found from the schema here
// independently of the checker's own plan, and named by its path in the error.
#include "server/field_check.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <google/protobuf/dynamic_message.h>

#include "core/common/error.hpp"
#include "safetymap/v1/safetymap.pb.h"
#include "server/status.hpp"

namespace safetymap::testing {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;

constexpr std::size_t kMaxNameBytes = 16;
constexpr int kMaxDepth = 6;  // deep enough for every path of the schema, guards cycles

namespace pb = ::safetymap::v1;

const google::protobuf::FileDescriptor* schema() {
  return pb::QueryPointRequest::descriptor()->file();
}

// One field to reach from a message's root: the field and the repeated index to use (-1
// singular). A repeated field is reached at index 1, so that its path shows "[1]".
struct Step {
  const FieldDescriptor* field;
  int index;
};

// Every path from `type` to a double, float or string field (depth-first, in field order).
void leaf_paths(const Descriptor* type, std::vector<Step>& prefix,
                std::vector<std::vector<Step>>& out) {
  if (static_cast<int>(prefix.size()) >= kMaxDepth) return;
  for (int i = 0; i < type->field_count(); ++i) {
    const FieldDescriptor* f = type->field(i);
    prefix.push_back({f, f->is_repeated() ? 1 : -1});
    switch (f->cpp_type()) {
      case FieldDescriptor::CPPTYPE_DOUBLE:
      case FieldDescriptor::CPPTYPE_FLOAT:
      case FieldDescriptor::CPPTYPE_STRING:
        out.push_back(prefix);
        break;
      case FieldDescriptor::CPPTYPE_MESSAGE:
        leaf_paths(f->message_type(), prefix, out);
        break;
      default:
        break;
    }
    prefix.pop_back();
  }
}

std::string path_name(const std::vector<Step>& path) {
  std::string name;
  for (const Step& s : path) {
    name += (name.empty() ? "" : ".") + s.field->name();
    if (s.index >= 0) name += "[" + std::to_string(s.index) + "]";
  }
  return name;
}

// Sets the leaf at `path` (creating the messages on the way, two elements per repeated field);
// `set` writes the leaf value into (message, field, index).
void set_leaf(Message& root, const std::vector<Step>& path,
              const std::function<void(Message&, const FieldDescriptor*, int)>& set) {
  Message* current = &root;
  for (std::size_t k = 0; k < path.size(); ++k) {
    const Step& s = path[k];
    const auto* r = current->GetReflection();
    const bool leaf = k + 1 == path.size();
    if (s.index < 0) {
      if (leaf) {
        set(*current, s.field, -1);
      } else {
        current = r->MutableMessage(current, s.field);
      }
      continue;
    }
    while (r->FieldSize(*current, s.field) <= s.index) {
      switch (s.field->cpp_type()) {
        case FieldDescriptor::CPPTYPE_DOUBLE:
          r->AddDouble(current, s.field, 1.0);
          break;
        case FieldDescriptor::CPPTYPE_FLOAT:
          r->AddFloat(current, s.field, 1.0f);
          break;
        case FieldDescriptor::CPPTYPE_STRING:
          r->AddString(current, s.field, "ok");
          break;
        case FieldDescriptor::CPPTYPE_MESSAGE:
          r->AddMessage(current, s.field);
          break;
        default:
          break;
      }
    }
    if (leaf) {
      set(*current, s.field, s.index);
    } else {
      current = r->MutableRepeatedMessage(current, s.field, s.index);
    }
  }
}

void set_number(Message& m, const FieldDescriptor* f, int index, double v) {
  const auto* r = m.GetReflection();
  if (f->cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE) {
    index < 0 ? r->SetDouble(&m, f, v) : r->SetRepeatedDouble(&m, f, index, v);
  } else {
    const auto x = static_cast<float>(v);
    index < 0 ? r->SetFloat(&m, f, x) : r->SetRepeatedFloat(&m, f, index, x);
  }
}

void set_string(Message& m, const FieldDescriptor* f, int index, const std::string& v) {
  const auto* r = m.GetReflection();
  index < 0 ? r->SetString(&m, f, v) : r->SetRepeatedString(&m, f, index, v);
}

// The URDF and an unread mesh's reason have limits of their own.
bool is_urdf(const FieldDescriptor* f) {
  return f->full_name() == "safetymap.v1.RegisterRobotRequest.urdf" ||
         f->full_name() == "safetymap.v1.UnreadMesh.reason";
}

class FieldCheckTest : public ::testing::Test {
 protected:
  server::FieldCheck check_{kMaxNameBytes, {schema()}};
};

TEST_F(FieldCheckTest, EveryNumberOfEveryMessageMustBeFinite) {
  const double inf = std::numeric_limits<double>::infinity();
  int checked = 0;
  for (int t = 0; t < schema()->message_type_count(); ++t) {
    const Descriptor* type = schema()->message_type(t);
    std::vector<Step> prefix;
    std::vector<std::vector<Step>> paths;
    leaf_paths(type, prefix, paths);
    for (const auto& path : paths) {
      if (path.back().field->cpp_type() == FieldDescriptor::CPPTYPE_STRING) continue;
      const std::string name = path_name(path);
      for (const auto& [value, text] :
           {std::pair{std::nan(""), "nan"}, {inf, "inf"}, {-inf, "-inf"}}) {
        SCOPED_TRACE(type->name() + " " + name + " = " + text);
        std::unique_ptr<Message> m(
            google::protobuf::MessageFactory::generated_factory()->GetPrototype(type)->New());
        set_leaf(*m, path, [v = value](Message& at, const FieldDescriptor* f, int i) {
          set_number(at, f, i, v);
        });
        try {
          check_.check(*m);
          ADD_FAILURE() << "not refused";
        } catch (const InvalidInput& e) {
          EXPECT_EQ(std::string(e.what()), name + " = " + text + " must be finite");
        }
        // The same message with a finite value passes.
        set_leaf(*m, path,
                 [](Message& at, const FieldDescriptor* f, int i) { set_number(at, f, i, -2.5); });
        EXPECT_NO_THROW(check_.check(*m));
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 300);  // every request and reply type of safetymap.v1
}

TEST_F(FieldCheckTest, EveryStringButTheUrdfHasTheNameLimit) {
  int checked = 0;
  for (int t = 0; t < schema()->message_type_count(); ++t) {
    const Descriptor* type = schema()->message_type(t);
    std::vector<Step> prefix;
    std::vector<std::vector<Step>> paths;
    leaf_paths(type, prefix, paths);
    for (const auto& path : paths) {
      if (path.back().field->cpp_type() != FieldDescriptor::CPPTYPE_STRING) continue;
      const std::string name = path_name(path);
      SCOPED_TRACE(type->name() + " " + name);
      std::unique_ptr<Message> m(
          google::protobuf::MessageFactory::generated_factory()->GetPrototype(type)->New());
      const std::string long_text(kMaxNameBytes + 1, 'n');
      set_leaf(*m, path, [&](Message& at, const FieldDescriptor* f, int i) {
        set_string(at, f, i, long_text);
      });
      if (is_urdf(path.back().field)) {
        EXPECT_NO_THROW(check_.check(*m));  // the URDF has limits of its own
        continue;
      }
      try {
        check_.check(*m);
        ADD_FAILURE() << "not refused";
      } catch (const server::LimitExceeded& e) {
        EXPECT_EQ(std::string(e.what()),
                  name + ": 17 bytes, more than the limit 16 (--max-name-bytes)");
      }
      set_leaf(*m, path, [&](Message& at, const FieldDescriptor* f, int i) {
        set_string(at, f, i, std::string(kMaxNameBytes, 'n'));
      });
      EXPECT_NO_THROW(check_.check(*m));
      ++checked;
    }
  }
  EXPECT_GT(checked, 20);
}

TEST_F(FieldCheckTest, TheFirstBadFieldInFieldNumberOrderIsNamed) {
  // configurations = 2, direction = 3, payload = 5; direction and payload are set first.
  pb::QueryPointRequest request;
  request.set_robot("puma560");
  request.mutable_payload()->set_mass_kg(std::nan(""));
  request.mutable_direction()->set_x(std::nan(""));
  request.add_configurations()->add_joint_positions_rad(0.5);
  request.add_configurations()->add_joint_positions_rad(-std::numeric_limits<double>::infinity());
  try {
    check_.check(request);
    FAIL() << "not refused";
  } catch (const InvalidInput& e) {
    EXPECT_EQ(std::string(e.what()),
              "configurations[1].joint_positions_rad[0] = -inf must be finite");
  }
}

TEST_F(FieldCheckTest, MessagesWithoutNumbersOrStringsAreNotWalked) {
  EXPECT_TRUE(check_.visited_fields(pb::ListRobotsRequest::descriptor()).empty());
  const auto fields = check_.visited_fields(pb::Vec3::descriptor());
  ASSERT_EQ(fields.size(), 3u);
  EXPECT_EQ(fields[0]->name(), "x");
}

}  // namespace
}  // namespace safetymap::testing
