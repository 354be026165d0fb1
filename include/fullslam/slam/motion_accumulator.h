// fullslam/slam/motion_accumulator.h
//
// The motion since the last pose, composed: the one place the online
// pipelines (OnlineSlam, LaserSlam) turn ODOM and VEL records into the
// increment and covariance of one pose–pose factor. Composition a ⊕ b
// propagates Σ ← J_a Σ J_aᵀ + J_b Σ_b J_bᵀ; a VEL record is the unicycle
// increment with J diag(σ²v, σ²ω) Jᵀ.
// Thread-safety: a value type; one per pipeline.
#ifndef FULLSLAM_SLAM_MOTION_ACCUMULATOR_H_
#define FULLSLAM_SLAM_MOTION_ACCUMULATOR_H_

#include <Eigen/Core>

#include "fullslam/geometry/pose2.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam {

class MotionAccumulator {
 public:
  // Adds a motion record (ODOM or VEL; others are ignored, returning false).
  bool Add(const LogRecord& record);
  void Add(double time_s, const Pose2& increment, const Eigen::Matrix3d& covariance);
  bool pending() const { return pending_; }
  const Pose2& increment() const { return increment_; }
  const Eigen::Matrix3d& covariance() const { return covariance_; }
  double time_s() const { return time_s_; }
  void set_time_s(double t) { time_s_ = t; }
  // The information of the composed motion, floored as a variance-free
  // model (standing still) needs: (Σ + 1e-12 I)⁻¹.
  Eigen::Matrix3d Information() const;
  void Clear() { pending_ = false; }

 private:
  bool pending_ = false;
  Pose2 increment_;
  Eigen::Matrix3d covariance_ = Eigen::Matrix3d::Zero();
  double time_s_ = 0.0;
};

}  // namespace fullslam

#endif  // FULLSLAM_SLAM_MOTION_ACCUMULATOR_H_
