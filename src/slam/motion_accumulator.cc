#include "fullslam/slam/motion_accumulator.h"

#include <Eigen/Dense>

#include "fullslam/geometry/pose2.h"

namespace fullslam {

bool MotionAccumulator::Add(const LogRecord& record) {
  if (const auto* o = std::get_if<OdometryRecord>(&record)) {
    Add(o->time_s, o->increment, o->covariance);
    return true;
  }
  if (const auto* v = std::get_if<VelocityRecord>(&record)) {
    Eigen::Matrix<double, 3, 2> J;
    const Pose2 increment = UnicycleIncrement(v->v, v->omega, v->dt_s, &J);
    Add(v->time_s,
        increment,
        J * Eigen::Vector2d(v->var_v, v->var_omega).asDiagonal() * J.transpose());
    return true;
  }
  return false;
}

void MotionAccumulator::Add(double time_s,
                            const Pose2& increment,
                            const Eigen::Matrix3d& covariance) {
  if (!pending_) {
    increment_ = increment;
    covariance_ = covariance;
  } else {
    Pose2::Jacobian J_a, J_b;
    increment_ = increment_.Compose(increment, &J_a, &J_b);
    covariance_ = J_a * covariance_ * J_a.transpose() + J_b * covariance * J_b.transpose();
  }
  pending_ = true;
  time_s_ = time_s;
}

Eigen::Matrix3d MotionAccumulator::Information() const {
  return (covariance_ + 1e-12 * Eigen::Matrix3d::Identity()).inverse();
}

}  // namespace fullslam
