#include "fullslam/geometry/range_bearing.h"

#include <cmath>

namespace fullslam {

Eigen::Vector2d ObserveRangeBearing(const Pose2& x,
                                    const Eigen::Vector2d& l,
                                    Eigen::Matrix<double, 2, 3>* J_z_x,
                                    Eigen::Matrix2d* J_z_l) {
  const Eigen::Vector2d d = l - x.translation();
  const double r2 = d.squaredNorm();
  const double r = std::sqrt(r2);
  if (J_z_x != nullptr || J_z_l != nullptr) {
    // ∂‖d‖/∂l = dᵀ/‖d‖, ∂atan2(d)/∂l = (−d_y, d_x)/‖d‖²; ∂/∂t is the negative.
    Eigen::Matrix2d J_l = Eigen::Matrix2d::Zero();
    if (r > 0.0) {
      J_l << d.x() / r, d.y() / r,  //
          -d.y() / r2, d.x() / r2;
    }
    if (J_z_l != nullptr) *J_z_l = J_l;
    if (J_z_x != nullptr) {
      J_z_x->leftCols<2>() = -J_l;
      J_z_x->col(2) = Eigen::Vector2d(0.0, -1.0);
    }
  }
  return {r, WrapAngle(std::atan2(d.y(), d.x()) - x.theta())};
}

Eigen::Vector2d InverseRangeBearing(const Pose2& x,
                                    const Eigen::Vector2d& z,
                                    Eigen::Matrix<double, 2, 3>* J_l_x,
                                    Eigen::Matrix2d* J_l_z) {
  const double angle = x.theta() + z.y();
  const double c = std::cos(angle), s = std::sin(angle);
  if (J_l_x != nullptr) {
    *J_l_x << 1, 0, -z.x() * s,  //
        0, 1, z.x() * c;
  }
  if (J_l_z != nullptr) {
    *J_l_z << c, -z.x() * s,  //
        s, z.x() * c;
  }
  return {x.x() + z.x() * c, x.y() + z.x() * s};
}

}  // namespace fullslam
