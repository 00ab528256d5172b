#include "core/kinematics/kinematics.hpp"

namespace safetymap {

// [[gnu::flatten]]: Eigen's fixed-size products are inlined (at -O2 many stay calls); the same
// operations in the same order.
[[gnu::flatten]] void forward_kinematics(const Model& model, Workspace& ws,
                                         const Eigen::Ref<const VecX>& q) {
  model.check_configuration(q);
  check_workspace(model, ws);
  Pose X_WB;  // starts at the base
  for (int i = 0; i < model.dof(); ++i) {
    const Dof& d = model.dof_at(i);
    X_WB = X_WB * d.X_parent_joint;
    const Vec3 a_W = X_WB.R * d.axis;
    ws.p_WJ.col(i) = X_WB.p;
    ws.a_WJ.col(i) = a_W;
    if (d.type == JointType::kRevolute) {
      X_WB.R = X_WB.R * Eigen::AngleAxisd(q[i], d.axis).toRotationMatrix();
    } else {
      X_WB.p += a_W * q[i];
    }
    ws.X_WB[static_cast<std::size_t>(i)] = X_WB;
  }
  ws.X_WE = X_WB * model.X_last_tip();
}

void tip_jacobian(const Model& model, Workspace& ws) {
  check_workspace(model, ws);
  const Vec3& p_WE = ws.X_WE.p;
  for (int i = 0; i < model.dof(); ++i) {
    const Vec3 a_W = ws.a_WJ.col(i);
    if (model.dof_at(i).type == JointType::kRevolute) {
      ws.J_WE.col(i).head<3>() = a_W.cross(p_WE - ws.p_WJ.col(i));
      ws.J_WE.col(i).tail<3>() = a_W;
    } else {
      ws.J_WE.col(i).head<3>() = a_W;
      ws.J_WE.col(i).tail<3>().setZero();
    }
  }
}

Mat6 twist_shift(const Vec3& r_W) {
  Mat6 T = Mat6::Identity();
  T.topRightCorner<3, 3>() = -hat(r_W);
  return T;
}

[[gnu::flatten]] void point_jacobian(const Workspace& ws, const Vec3& p_EP, Mat6X& J_WP) {
  // Sized from ws itself: J_WP is resized to ws.J_WE's columns, so no model can mismatch.
  const Vec3 r_W = ws.X_WE.R * p_EP;
  J_WP.resize(6, ws.J_WE.cols());
  // v_P = v_E + w x r = v_E - r x w
  J_WP.topRows<3>() = ws.J_WE.topRows<3>();
  J_WP.topRows<3>().noalias() -= hat(r_W) * ws.J_WE.bottomRows<3>();
  J_WP.bottomRows<3>() = ws.J_WE.bottomRows<3>();
}

}  // namespace safetymap
