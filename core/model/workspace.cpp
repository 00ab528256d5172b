#include "core/model/workspace.hpp"

#include <stdexcept>
#include <string>

namespace safetymap {

Workspace::Workspace(const Model& model) {
  const int n = model.dof();
  X_WB.resize(static_cast<std::size_t>(n));
  p_WJ.setZero(3, n);
  a_WJ.setZero(3, n);
  J_WE.setZero(6, n);
  M.setZero(n, n);
  L.setZero(n, n);
  Yt.setZero(n, 6);
  F.setZero(6, n);
}

void check_workspace(const Model& model, const Workspace& ws) {
  const Eigen::Index n = model.dof();
  if (static_cast<Eigen::Index>(ws.X_WB.size()) != n || ws.p_WJ.cols() != n ||
      ws.a_WJ.cols() != n || ws.J_WE.cols() != n || ws.M.rows() != n || ws.M.cols() != n ||
      ws.L.rows() != n || ws.L.cols() != n || ws.Yt.rows() != n || ws.F.cols() != n) {
    throw std::logic_error("workspace sized for " + std::to_string(ws.X_WB.size()) +
                           " joints used with model '" + model.name() + "' of " +
                           std::to_string(n) + " joints (make one Workspace per model)");
  }
}

}  // namespace safetymap
