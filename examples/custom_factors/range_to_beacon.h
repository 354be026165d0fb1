// RangeToBeacon: a range-only sighting of a radio beacon at a known place,
// r = (‖t − b‖ − z) / σ on one Pose2, with its analytic Jacobian — a factor
// fullslam does not ship, written against its public CustomFactor
// interface (fullslam/graph/custom_factor.h). Used by
// examples/loop_closing and by the outside consumer project
// (examples/consumer/range_only.cc).
#ifndef FULLSLAM_EXAMPLES_CUSTOM_FACTORS_RANGE_TO_BEACON_H_
#define FULLSLAM_EXAMPLES_CUSTOM_FACTORS_RANGE_TO_BEACON_H_

#include <utility>

#include <Eigen/Core>

#include <fullslam/graph/custom_factor.h>

namespace fullslam::examples {

class RangeToBeacon final : public CustomFactor {
 public:
  RangeToBeacon(Key pose, Eigen::Vector2d beacon, double range, double sigma)
      : CustomFactor({pose}, {VariableType::kPose2}, 1),
        beacon_(std::move(beacon)),
        range_(range),
        sigma_(sigma) {}

  bool Evaluate(const double* const* values,
                double* residual,
                double* const* jacobians) const override {
    const Eigen::Vector2d d = Eigen::Vector2d(values[0][0], values[0][1]) - beacon_;
    const double distance = d.norm();
    if (!(distance > 1e-9)) return false;  // At the beacon: no direction.
    residual[0] = (distance - range_) / sigma_;
    if (jacobians != nullptr && jacobians[0] != nullptr) {
      jacobians[0][0] = d.x() / distance / sigma_;  // ∂r/∂x
      jacobians[0][1] = d.y() / distance / sigma_;  // ∂r/∂y
      jacobians[0][2] = 0.0;                        // ∂r/∂θ
    }
    return true;
  }

 private:
  Eigen::Vector2d beacon_;
  double range_, sigma_;
};

}  // namespace fullslam::examples

#endif  // FULLSLAM_EXAMPLES_CUSTOM_FACTORS_RANGE_TO_BEACON_H_
