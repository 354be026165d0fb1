// fullslam/geometry/range_bearing.h
//
// The range–bearing sensor model (docs/design.md, "Conventions") and its inverse, with analytic
// Jacobians in the Pose2 tangent (pose2.h):
//   h(x, l) = (‖l − t‖, wrap(atan2(l_y − y, l_x − x) − θ))
//   g(x, z) = t + r (cos(θ + φ), sin(θ + φ))         (map insertion)
// A landmark on top of the robot (‖l − t‖ = 0) has no bearing: the bearing
// row of the Jacobian is zero there.
// Thread-safety: pure functions; safe to call concurrently.
#ifndef FULLSLAM_GEOMETRY_RANGE_BEARING_H_
#define FULLSLAM_GEOMETRY_RANGE_BEARING_H_

#include <Eigen/Core>

#include "fullslam/geometry/pose2.h"

namespace fullslam {

// z = h(x, l). J_z_x: 2×3, J_z_l: 2×2.
Eigen::Vector2d ObserveRangeBearing(const Pose2& x,
                                    const Eigen::Vector2d& l,
                                    Eigen::Matrix<double, 2, 3>* J_z_x = nullptr,
                                    Eigen::Matrix2d* J_z_l = nullptr);

// l = g(x, z). J_l_x: 2×3, J_l_z: 2×2.
Eigen::Vector2d InverseRangeBearing(const Pose2& x,
                                    const Eigen::Vector2d& z,
                                    Eigen::Matrix<double, 2, 3>* J_l_x = nullptr,
                                    Eigen::Matrix2d* J_l_z = nullptr);

}  // namespace fullslam

#endif  // FULLSLAM_GEOMETRY_RANGE_BEARING_H_
