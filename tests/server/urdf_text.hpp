#pragma once
// URDF text made by tests: chains of any length, deep nesting and padding, for the limits and
// hostile-input tests (big inputs are made here rather than stored).
#include <string>

namespace safetymap::testing {

/// One link with a valid inertial.
inline std::string urdf_link(const std::string& name, const std::string& inside = "") {
  return "<link name='" + name + "'>" + inside +
         "<inertial><origin xyz='0.1 0 0'/><mass value='1'/><inertia ixx='0.01' ixy='0' ixz='0' "
         "iyy='0.01' iyz='0' izz='0.01'/></inertial></link>";
}

/// A joint of `type` between two links, 0.2 m apart.
inline std::string urdf_joint(const std::string& name, const std::string& parent,
                              const std::string& child, const std::string& type = "revolute") {
  return "<joint name='" + name + "' type='" + type + "'><parent link='" + parent +
         "'/><child link='" + child +
         "'/><origin xyz='0.2 0 0'/><axis xyz='0 0 1'/><limit lower='-3' upper='3' effort='1' "
         "velocity='1'/></joint>";
}

/// A serial chain of `links` links l0..l<links-1> joined by joints j1..j<links-1>; `extra` is
/// appended inside <robot>.
inline std::string chain_urdf(int links, const std::string& type = "revolute",
                              const std::string& extra = "") {
  std::string text = "<robot name='chain'>" + urdf_link("l0");
  for (int i = 1; i < links; ++i) {
    const std::string link = "l" + std::to_string(i);
    text += urdf_link(link) +
            urdf_joint("j" + std::to_string(i), "l" + std::to_string(i - 1), link, type);
  }
  return text + extra + "</robot>";
}

/// `levels` nested elements <n><n>...</n></n> (depth levels below where they are put).
inline std::string nested_elements(int levels) {
  std::string text;
  text.reserve(static_cast<std::size_t>(levels) * 7);
  for (int i = 0; i < levels; ++i) text += "<n>";
  for (int i = 0; i < levels; ++i) text += "</n>";
  return text;
}

/// A two-joint chain padded with an XML comment to exactly `bytes` bytes (at least ~900).
inline std::string padded_urdf(std::size_t bytes) {
  const std::string head = "<robot name='padded'>";
  const std::string body =
      urdf_link("l0") + urdf_link("l1") + urdf_joint("j1", "l0", "l1") + "</robot>";
  const std::size_t fill = bytes - head.size() - body.size() - 7;  // "<!--" + "-->"
  return head + "<!--" + std::string(fill, 'x') + "-->" + body;
}

}  // namespace safetymap::testing
