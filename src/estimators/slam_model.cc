#include "fullslam/estimators/slam_model.h"

#include "fullslam/geometry/angle.h"
#include "fullslam/geometry/range_bearing.h"

namespace fullslam {
namespace {

class RangeBearing final : public SlamModel {
 public:
  const char* name() const override { return "range-bearing"; }
  Eigen::Vector3d Move(const Eigen::Vector3d& x,
                       const Pose2& u,
                       Eigen::Matrix3d* F,
                       Eigen::Matrix3d* G) const override {
    return Pose2::FromVector(x).Compose(u, F, G).ToVector();
  }
  void FirstEstimatesMotionJacobian(const Eigen::Vector2d& previous_position,
                                    const Eigen::Vector3d& predicted,
                                    Eigen::Matrix3d* F) const override {
    // Huang et al. 2010, eq. 31: Φ from t̂_{k+1|k} − t̂_{k|k−1}.
    (*F)(0, 2) = -(predicted.y() - previous_position.y());
    (*F)(1, 2) = predicted.x() - previous_position.x();
  }
  Eigen::Vector2d Observe(const Eigen::Vector3d& x,
                          const Eigen::Vector2d& l,
                          RobotJacobian* H_R,
                          Eigen::Matrix2d* H_L) const override {
    return ObserveRangeBearing(Pose2::FromVector(x), l, H_R, H_L);
  }
  Eigen::Vector2d Insert(const Eigen::Vector3d& x,
                         const Eigen::Vector2d& z,
                         RobotJacobian* G_R,
                         Eigen::Matrix2d* G_z) const override {
    return InverseRangeBearing(Pose2::FromVector(x), z, G_R, G_z);
  }
  Eigen::Vector2d MeasurementDifference(const Eigen::Vector2d& z,
                                        const Eigen::Vector2d& h) const override {
    return {z.x() - h.x(), WrapAngle(z.y() - h.y())};
  }
  Eigen::Vector3d StateDifference(const Eigen::Vector3d& a,
                                  const Eigen::Vector3d& b) const override {
    return {a.x() - b.x(), a.y() - b.y(), WrapAngle(a.z() - b.z())};
  }
  Eigen::Vector3d Normalize(const Eigen::Vector3d& x) const override {
    return {x.x(), x.y(), WrapAngle(x.z())};
  }
};

class Linear final : public SlamModel {
 public:
  const char* name() const override { return "linear"; }
  Eigen::Vector3d Move(const Eigen::Vector3d& x,
                       const Pose2& u,
                       Eigen::Matrix3d* F,
                       Eigen::Matrix3d* G) const override {
    if (F != nullptr) F->setIdentity();
    if (G != nullptr) G->setIdentity();
    return x + u.ToVector();
  }
  void FirstEstimatesMotionJacobian(const Eigen::Vector2d&,
                                    const Eigen::Vector3d&,
                                    Eigen::Matrix3d*) const override {}
  Eigen::Vector2d Observe(const Eigen::Vector3d& x,
                          const Eigen::Vector2d& l,
                          RobotJacobian* H_R,
                          Eigen::Matrix2d* H_L) const override {
    if (H_R != nullptr) *H_R << -1, 0, 0, 0, -1, 0;
    if (H_L != nullptr) H_L->setIdentity();
    return l - x.head<2>();
  }
  Eigen::Vector2d Insert(const Eigen::Vector3d& x,
                         const Eigen::Vector2d& z,
                         RobotJacobian* G_R,
                         Eigen::Matrix2d* G_z) const override {
    if (G_R != nullptr) *G_R << 1, 0, 0, 0, 1, 0;
    if (G_z != nullptr) G_z->setIdentity();
    return x.head<2>() + z;
  }
  Eigen::Vector2d MeasurementDifference(const Eigen::Vector2d& z,
                                        const Eigen::Vector2d& h) const override {
    return z - h;
  }
  Eigen::Vector3d StateDifference(const Eigen::Vector3d& a,
                                  const Eigen::Vector3d& b) const override {
    return a - b;
  }
  Eigen::Vector3d Normalize(const Eigen::Vector3d& x) const override { return x; }
};

}  // namespace

std::shared_ptr<const SlamModel> RangeBearingModel() {
  static const auto model = std::make_shared<const RangeBearing>();
  return model;
}

std::shared_ptr<const SlamModel> LinearModel() {
  static const auto model = std::make_shared<const Linear>();
  return model;
}

}  // namespace fullslam
