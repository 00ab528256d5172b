#pragma once
// The warnings a loaded model carries (Robot.warnings over the API), as the CLI prints them:
// "warning: ..." lines on stderr, local and remote alike, and once after them, where an inertia
// is flagged as physically impossible, the paragraph that says why that is expected (the dashboard
// shows the same words beside its list: web/js/dom.js, INERTIA_NOTE).
#include <ostream>
#include <string>
#include <string_view>

namespace safetymap::client {

inline constexpr std::string_view kInertiaNote =
    "About the inertia warnings: these parameters are kept and used exactly as given. Inertial "
    "parameters identified from measured joint torques often break the triangle inequality, and "
    "the published PUMA 560 set shipped with the service (Corke and Armstrong-Helouvry, ICRA "
    "1994, through the Robotics Toolbox model mdl_puma560) does so for two links, so these "
    "warnings are expected for it. Register with --strict to refuse such a model.";

/// Every warning of `warnings` (a range of std::string), then the inertia note once if needed.
template <typename Strings>
void print_model_warnings(const Strings& warnings, std::ostream& err) {
  bool inertia = false;
  for (const std::string& w : warnings) {
    err << "warning: " << w << "\n";
    inertia = inertia || w.find("physically impossible") != std::string::npos;
  }
  if (inertia) err << kInertiaNote << "\n";  // its own line, no "note:" of a reply
}

}  // namespace safetymap::client
