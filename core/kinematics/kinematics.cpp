#include "core/kinematics/kinematics.hpp"

#include <cmath>

namespace safetymap {

// [[gnu::flatten]]: Eigen's fixed-size products are inlined (at -O2 many stay calls). A revolute
// joint about a coordinate axis (+-x, y or z of its frame, as most URDFs write them) turns two
// columns of R_WB and keeps the third, and its world axis is that column: the same rotation as
// the general axis-angle product, without multiplying by its zeros and ones.
[[gnu::flatten]] void forward_kinematics(const Model& model, Workspace& ws,
                                         const Eigen::Ref<const VecX>& q) {
  model.check_configuration(q);
  check_workspace(model, ws);
  Pose X_WB;  // starts at the base
  for (int i = 0; i < model.dof(); ++i) {
    const Dof& d = model.dof_at(i);
    X_WB = X_WB * d.X_parent_joint;
    const int axis = model.coordinate_axis(i);
    const int k = axis > 0 ? axis - 1 : -axis - 1;  // -1: not a coordinate axis
    const double sign = axis < 0 ? -1.0 : 1.0;
    const Vec3 a_W = k >= 0 ? Vec3(sign * X_WB.R.col(k)) : Vec3(X_WB.R * d.axis);
    ws.p_WJ.col(i) = X_WB.p;
    ws.a_WJ.col(i) = a_W;
    if (d.type == JointType::kRevolute) {
      if (k >= 0) {
        const double c = std::cos(q[i]), s = sign * std::sin(q[i]);
        const int k1 = (k + 1) % 3, k2 = (k + 2) % 3;
        const Vec3 r1 = X_WB.R.col(k1), r2 = X_WB.R.col(k2);
        X_WB.R.col(k1) = c * r1 + s * r2;
        X_WB.R.col(k2) = c * r2 - s * r1;
      } else {
        X_WB.R = X_WB.R * Eigen::AngleAxisd(q[i], d.axis).toRotationMatrix();
      }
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
