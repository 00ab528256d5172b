#pragma once
// Randomised serial chains as URDF text, for property tests against independent references.
#include <cmath>
#include <random>
#include <sstream>
#include <string>

#include <Eigen/Geometry>

#include "core/model/model.hpp"
#include "core/model/urdf_loader.hpp"

namespace safetymap::testing {

struct RandomRobotOptions {
  int dof = 6;
  bool allow_prismatic = true;
  bool allow_fixed = true;     // fixed joints (with massive links) inside the chain
  bool allow_off_path = true;  // bodies hanging off the chain (fixed or held revolute joints)
  bool axis_aligned_only = false;
};

struct RandomRobot {
  std::string urdf;
  std::string tip_link = "tip";
  bool has_off_path = false;
};

class RandomRobotGenerator {
 public:
  explicit RandomRobotGenerator(unsigned seed) : rng_(seed) {}

  double uniform(double lo, double hi) {
    return std::uniform_real_distribution<double>(lo, hi)(rng_);
  }
  bool chance(double p) { return uniform(0.0, 1.0) < p; }
  std::mt19937& rng() { return rng_; }

  Eigen::Vector3d random_unit() {
    std::normal_distribution<double> normal;
    Eigen::Vector3d v(normal(rng_), normal(rng_), normal(rng_));
    return v.normalized();
  }

  RandomRobot make(const RandomRobotOptions& options) {
    RandomRobot robot;
    std::ostringstream x;
    x.precision(17);
    x << "<robot name='random'>\n<link name='base'/>\n";
    std::string parent = "base";
    int counter = 0;
    for (int i = 0; i < options.dof; ++i) {
      if (options.allow_fixed && chance(0.25)) {
        const std::string link = "fixed_link" + std::to_string(counter++);
        x << "<joint name='fixed" << counter << "' type='fixed'><parent link='" << parent
          << "'/><child link='" << link << "'/>" << origin() << "</joint>\n";
        x << "<link name='" << link << "'>" << inertial() << "</link>\n";
        parent = link;
      }
      const std::string link = "link" + std::to_string(i + 1);
      const double r = uniform(0.0, 1.0);
      const char* type = options.allow_prismatic && r < 0.2 ? "prismatic"
                         : r < 0.3                          ? "continuous"
                                                            : "revolute";
      const Eigen::Vector3d axis = axis_for(options);
      x << "<joint name='joint" << i + 1 << "' type='" << type << "'><parent link='" << parent
        << "'/><child link='" << link << "'/>" << origin() << "<axis xyz='" << axis.x() << " "
        << axis.y() << " " << axis.z() << "'/>";
      if (std::string(type) == "prismatic") {
        x << "<limit lower='-0.5' upper='0.5' effort='100' velocity='" << uniform(0.3, 1.5)
          << "'/>";
      } else {
        x << "<limit lower='" << -uniform(1.0, 3.0) << "' upper='" << uniform(1.0, 3.0)
          << "' effort='100' velocity='" << uniform(0.5, 3.0) << "'/>";
      }
      x << "</joint>\n<link name='" << link << "'>" << inertial() << "</link>\n";
      if (options.allow_off_path && chance(0.3)) {
        robot.has_off_path = true;
        const std::string side = "side" + std::to_string(counter++);
        const bool movable = chance(0.5);
        x << "<joint name='side_joint" << counter << "' type='" << (movable ? "revolute" : "fixed")
          << "'><parent link='" << link << "'/><child link='" << side << "'/>" << origin();
        if (movable) {
          const Eigen::Vector3d a = random_unit();
          x << "<axis xyz='" << a.x() << " " << a.y() << " " << a.z()
            << "'/><limit lower='-1' upper='1' effort='1' velocity='1'/>";
        }
        x << "</joint>\n<link name='" << side << "'>" << inertial() << "</link>\n";
      }
      parent = link;
    }
    x << "<joint name='tip_joint' type='fixed'><parent link='" << parent << "'/><child link='tip'/>"
      << origin() << "</joint>\n<link name='tip'/>\n</robot>\n";
    robot.urdf = x.str();
    return robot;
  }

  // A random physically valid rotational inertia about the centre of mass.
  Eigen::Matrix3d random_inertia(double scale) {
    const double a = uniform(0.2, 1.0), b = uniform(0.2, 1.0), c = uniform(0.2, 1.0);
    // Principal moments of a solid cuboid always satisfy the triangle inequality.
    Eigen::Vector3d moments(b * b + c * c, a * a + c * c, a * a + b * b);
    moments *= scale;
    Eigen::Quaterniond q(uniform(-1, 1), uniform(-1, 1), uniform(-1, 1), uniform(-1, 1));
    const Eigen::Matrix3d Rq = q.normalized().toRotationMatrix();
    return Rq * moments.asDiagonal() * Rq.transpose();
  }

 private:
  Eigen::Vector3d axis_for(const RandomRobotOptions& options) {
    if (options.axis_aligned_only || chance(0.3)) {
      Eigen::Vector3d a = Eigen::Vector3d::Zero();
      a[std::uniform_int_distribution<int>(0, 2)(rng_)] = chance(0.5) ? 1.0 : -1.0;
      return a;
    }
    return random_unit();
  }

  std::string origin() {
    std::ostringstream o;
    o.precision(17);
    o << "<origin xyz='" << uniform(-0.3, 0.3) << " " << uniform(-0.3, 0.3) << " "
      << uniform(-0.3, 0.3) << "' rpy='" << uniform(-M_PI, M_PI) << " " << uniform(-1.5, 1.5) << " "
      << uniform(-M_PI, M_PI) << "'/>";
    return o.str();
  }

  std::string inertial() {
    const double mass = uniform(0.3, 5.0);
    const Eigen::Matrix3d I = random_inertia(mass / 12.0 * 0.1);
    std::ostringstream o;
    o.precision(17);
    o << "<inertial><origin xyz='" << uniform(-0.1, 0.1) << " " << uniform(-0.1, 0.1) << " "
      << uniform(-0.1, 0.1) << "' rpy='" << uniform(-M_PI, M_PI) << " " << uniform(-1.5, 1.5) << " "
      << uniform(-M_PI, M_PI) << "'/><mass value='" << mass << "'/><inertia ixx='" << I(0, 0)
      << "' ixy='" << I(0, 1) << "' ixz='" << I(0, 2) << "' iyy='" << I(1, 1) << "' iyz='"
      << I(1, 2) << "' izz='" << I(2, 2) << "'/></inertial>";
    return o.str();
  }

  std::mt19937 rng_;
};

/// The model of a random robot, from its base to its tip.
inline Model load_random_robot(const RandomRobot& robot) {
  UrdfOptions load;
  load.tip_link = robot.tip_link;
  return load_urdf_string(robot.urdf, load);
}

/// A configuration drawn uniformly within the model's joint limits.
inline VecX random_configuration(const Model& model, RandomRobotGenerator& gen) {
  VecX q(model.dof());
  for (int i = 0; i < model.dof(); ++i)
    q[i] = gen.uniform(model.dof_at(i).lower, model.dof_at(i).upper);
  return q;
}

}  // namespace safetymap::testing
