#include "backend/cost_functions.h"

#include <memory>
#include <vector>

#include <ceres/sized_cost_function.h>
#include <Eigen/Cholesky>

#include "backend/manifolds.h"
#include "fullslam/common/check.h"
#include "fullslam/graph/custom_factor.h"
#include "fullslam/graph/factor_errors.h"

namespace fullslam::internal {
namespace {

template <int R, int C>
using RowMajorMap = Eigen::Map<Eigen::Matrix<double, R, C, Eigen::RowMajor>>;

Pose3 Pose3FromArray(const double* p) {
  return Pose3(Eigen::Quaterniond(p[6], p[3], p[4], p[5]), Eigen::Vector3d(p[0], p[1], p[2]));
}

// Writes U · J_tangent into an ambient 7-column Pose3 Jacobian.
template <int R>
void LiftPose3Jacobian(const Eigen::Matrix<double, R, 6>& J_tangent,
                       const double* pose,
                       double* out) {
  RowMajorMap<R, 7> J(out);
  J.template leftCols<3>() = J_tangent.template leftCols<3>();
  J.template rightCols<4>() = J_tangent.template rightCols<3>() * QuaternionLiftJacobian(pose + 3);
}

// EDGE_SE2 (factor_errors.h: BetweenPose2Error).
class BetweenPose2Cost final : public ceres::SizedCostFunction<3, 3, 3> {
 public:
  BetweenPose2Cost(const Pose2& z, const Eigen::Matrix3d& sqrt_information)
      : z_(z), u_(sqrt_information) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    const Pose2 x_i(p[0][0], p[0][1], p[0][2]);
    const Pose2 x_j(p[1][0], p[1][1], p[1][2]);
    Eigen::Matrix3d J_i, J_j;
    const bool want = jacobians != nullptr;
    const Eigen::Vector3d e =
        BetweenPose2Error(x_i, x_j, z_, want ? &J_i : nullptr, want ? &J_j : nullptr);
    Eigen::Map<Eigen::Vector3d>{residuals} = u_ * e;
    if (want) {
      if (jacobians[0] != nullptr) RowMajorMap<3, 3>{jacobians[0]} = u_ * J_i;
      if (jacobians[1] != nullptr) RowMajorMap<3, 3>{jacobians[1]} = u_ * J_j;
    }
    return true;
  }

 private:
  Pose2 z_;
  Eigen::Matrix3d u_;
};

// EDGE_SE3:QUAT (factor_errors.h: BetweenPose3Error).
class BetweenPose3Cost final : public ceres::SizedCostFunction<6, 7, 7> {
 public:
  BetweenPose3Cost(const Pose3& z, const Matrix6d& sqrt_information)
      : z_(z), u_(sqrt_information) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    Matrix6d J_i, J_j;
    const bool want = jacobians != nullptr;
    const Vector6d e = BetweenPose3Error(Pose3FromArray(p[0]),
                                         Pose3FromArray(p[1]),
                                         z_,
                                         want ? &J_i : nullptr,
                                         want ? &J_j : nullptr);
    Eigen::Map<Vector6d>{residuals} = u_ * e;
    if (want) {
      if (jacobians[0] != nullptr) LiftPose3Jacobian<6>(u_ * J_i, p[0], jacobians[0]);
      if (jacobians[1] != nullptr) LiftPose3Jacobian<6>(u_ * J_j, p[1], jacobians[1]);
    }
    return true;
  }

 private:
  Pose3 z_;
  Matrix6d u_;
};

// EDGE_SE2_XY and range–bearing share a shape: pose (3) and point (2).
template <bool kRangeBearing>
class PosePoint2Cost final : public ceres::SizedCostFunction<2, 3, 2> {
 public:
  PosePoint2Cost(const Eigen::Vector2d& z, const Eigen::Matrix2d& sqrt_information)
      : z_(z), u_(sqrt_information) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    const Pose2 x(p[0][0], p[0][1], p[0][2]);
    const Eigen::Vector2d l(p[1][0], p[1][1]);
    Eigen::Matrix<double, 2, 3> J_x;
    Eigen::Matrix2d J_l;
    const bool want = jacobians != nullptr;
    const Eigen::Vector2d e =
        kRangeBearing ? RangeBearingError(x, l, z_, want ? &J_x : nullptr, want ? &J_l : nullptr)
                      : PosePoint2Error(x, l, z_, want ? &J_x : nullptr, want ? &J_l : nullptr);
    Eigen::Map<Eigen::Vector2d>{residuals} = u_ * e;
    if (want) {
      if (jacobians[0] != nullptr) RowMajorMap<2, 3>{jacobians[0]} = u_ * J_x;
      if (jacobians[1] != nullptr) RowMajorMap<2, 2>{jacobians[1]} = u_ * J_l;
    }
    return true;
  }

 private:
  Eigen::Vector2d z_;
  Eigen::Matrix2d u_;
};

// EDGE_SE3_TRACKXYZ (factor_errors.h: PosePoint3Error).
class PosePoint3Cost final : public ceres::SizedCostFunction<3, 7, 3> {
 public:
  PosePoint3Cost(const Eigen::Vector3d& z,
                 const Pose3& offset,
                 const Eigen::Matrix3d& sqrt_information)
      : z_(z), offset_(offset), u_(sqrt_information) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    Eigen::Matrix<double, 3, 6> J_x;
    Eigen::Matrix3d J_l;
    const bool want = jacobians != nullptr;
    const Eigen::Vector3d e = PosePoint3Error(Pose3FromArray(p[0]),
                                              Eigen::Vector3d(p[1][0], p[1][1], p[1][2]),
                                              offset_,
                                              z_,
                                              want ? &J_x : nullptr,
                                              want ? &J_l : nullptr);
    Eigen::Map<Eigen::Vector3d>{residuals} = u_ * e;
    if (want) {
      if (jacobians[0] != nullptr) LiftPose3Jacobian<3>(u_ * J_x, p[0], jacobians[0]);
      if (jacobians[1] != nullptr) RowMajorMap<3, 3>{jacobians[1]} = u_ * J_l;
    }
    return true;
  }

 private:
  Eigen::Vector3d z_;
  Pose3 offset_;
  Eigen::Matrix3d u_;
};

// Priors: poses e = toVector(z⁻¹ ⊕ x) (a between factor from the identity),
// points e = x − z.
class PriorPose2Cost final : public ceres::SizedCostFunction<3, 3> {
 public:
  PriorPose2Cost(const Pose2& z, const Eigen::Matrix3d& u) : z_(z), u_(u) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    Eigen::Matrix3d J;
    const bool want = jacobians != nullptr && jacobians[0] != nullptr;
    const Eigen::Vector3d e = BetweenPose2Error(
        Pose2(), Pose2(p[0][0], p[0][1], p[0][2]), z_, nullptr, want ? &J : nullptr);
    Eigen::Map<Eigen::Vector3d>{residuals} = u_ * e;
    if (want) RowMajorMap<3, 3>{jacobians[0]} = u_ * J;
    return true;
  }

 private:
  Pose2 z_;
  Eigen::Matrix3d u_;
};

class PriorPose3Cost final : public ceres::SizedCostFunction<6, 7> {
 public:
  PriorPose3Cost(const Pose3& z, const Matrix6d& u) : z_(z), u_(u) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    Matrix6d J;
    const bool want = jacobians != nullptr && jacobians[0] != nullptr;
    const Vector6d e =
        BetweenPose3Error(Pose3(), Pose3FromArray(p[0]), z_, nullptr, want ? &J : nullptr);
    Eigen::Map<Vector6d>{residuals} = u_ * e;
    if (want) LiftPose3Jacobian<6>(u_ * J, p[0], jacobians[0]);
    return true;
  }

 private:
  Pose3 z_;
  Matrix6d u_;
};

template <int N>
class PriorPointCost final : public ceres::SizedCostFunction<N, N> {
 public:
  PriorPointCost(const Eigen::Matrix<double, N, 1>& z, const Eigen::Matrix<double, N, N>& u)
      : z_(z), u_(u) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Eigen::Matrix<double, N, 1>> x(p[0]);
    Eigen::Map<Eigen::Matrix<double, N, 1>>{residuals} = u_ * (x - z_);
    if (jacobians != nullptr && jacobians[0] != nullptr) RowMajorMap<N, N>{jacobians[0]} = u_;
    return true;
  }

 private:
  Eigen::Matrix<double, N, 1> z_;
  Eigen::Matrix<double, N, N> u_;
};

// e = (pⱼ − pᵢ) − z: linear, Jacobians −U and U.
class BetweenPoint2Cost final : public ceres::SizedCostFunction<2, 2, 2> {
 public:
  BetweenPoint2Cost(const Eigen::Vector2d& z, const Eigen::Matrix2d& u) : z_(z), u_(u) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Eigen::Vector2d> a(p[0]), b(p[1]);
    Eigen::Map<Eigen::Vector2d>{residuals} = u_ * (b - a - z_);
    if (jacobians != nullptr && jacobians[0] != nullptr) RowMajorMap<2, 2>{jacobians[0]} = -u_;
    if (jacobians != nullptr && jacobians[1] != nullptr) RowMajorMap<2, 2>{jacobians[1]} = u_;
    return true;
  }

 private:
  Eigen::Vector2d z_;
  Eigen::Matrix2d u_;
};

// A user's CustomFactor (custom_factor.h): its tangent Jacobians lifted to
// the ambient parameters Ceres differentiates by (Pose3: δθ through the
// quaternion's left inverse, manifolds.h; the rest are the identity).
class CustomCost final : public ceres::CostFunction {
 public:
  explicit CustomCost(std::shared_ptr<const CustomFactor> custom) : custom_(std::move(custom)) {
    set_num_residuals(custom_->residual_dim());
    for (VariableType type : custom_->types()) {
      mutable_parameter_block_sizes()->push_back(AmbientSize(type));
    }
  }
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    const auto& types = custom_->types();
    const int m = custom_->residual_dim();
    if (jacobians == nullptr) return custom_->Evaluate(p, residuals, nullptr);
    std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> tangent(
        types.size());
    std::vector<double*> out(types.size(), nullptr);
    for (std::size_t k = 0; k < types.size(); ++k) {
      if (jacobians[k] == nullptr) continue;
      tangent[k].setZero(m, TangentSize(types[k]));
      out[k] = tangent[k].data();
    }
    if (!custom_->Evaluate(p, residuals, out.data())) return false;
    for (std::size_t k = 0; k < types.size(); ++k) {
      if (jacobians[k] == nullptr) continue;
      const int ambient = AmbientSize(types[k]);
      Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> J(
          jacobians[k], m, ambient);
      if (types[k] == VariableType::kPose3) {
        J.leftCols(3) = tangent[k].leftCols(3);
        J.rightCols(4) = tangent[k].rightCols(3) * QuaternionLiftJacobian(p[k] + 3);
      } else {
        J = tangent[k];
      }
    }
    return true;
  }

 private:
  std::shared_ptr<const CustomFactor> custom_;
};

}  // namespace

Eigen::MatrixXd SqrtInformation(const Factor& factor) {
  // Ω = L Lᵀ (Eigen's LLT) so U = Lᵀ gives UᵀU = Ω: the transpose, not L
  // itself (REFERENCE.md: the stock Ceres examples get this wrong).
  const Eigen::MatrixXd information = factor.Information();
  Eigen::LLT<Eigen::MatrixXd> llt(information);
  FULLSLAM_CHECK(llt.info() == Eigen::Success) << "information not positive definite";
  return llt.matrixU();
}

std::unique_ptr<ceres::CostFunction> MakeCostFunction(const Factor& f, const Graph& graph) {
  if (f.type == FactorType::kCustom) return std::make_unique<CustomCost>(f.custom);
  const Eigen::MatrixXd u = SqrtInformation(f);
  const double* z = f.measurement.data();
  switch (f.type) {
    case FactorType::kBetweenPose2:
      return std::make_unique<BetweenPose2Cost>(Pose2(z[0], z[1], z[2]), u);
    case FactorType::kBetweenPose3:
      return std::make_unique<BetweenPose3Cost>(Pose3FromArray(z), u);
    case FactorType::kPosePoint2:
      return std::make_unique<PosePoint2Cost<false>>(Eigen::Vector2d(z[0], z[1]), u);
    case FactorType::kRangeBearing2:
      return std::make_unique<PosePoint2Cost<true>>(Eigen::Vector2d(z[0], z[1]), u);
    case FactorType::kBetweenPoint2:
      return std::make_unique<BetweenPoint2Cost>(Eigen::Vector2d(z[0], z[1]), u);
    case FactorType::kPosePoint3:
      return std::make_unique<PosePoint3Cost>(
          Eigen::Vector3d(z[0], z[1], z[2]), graph.se3_offsets().at(f.offset_id), u);
    case FactorType::kPrior:
      switch (f.prior_type) {
        case VariableType::kPose2:
          return std::make_unique<PriorPose2Cost>(Pose2(z[0], z[1], z[2]), u);
        case VariableType::kPose3:
          return std::make_unique<PriorPose3Cost>(Pose3FromArray(z), u);
        case VariableType::kPoint2:
          return std::make_unique<PriorPointCost<2>>(Eigen::Vector2d(z[0], z[1]), u);
        case VariableType::kPoint3:
          return std::make_unique<PriorPointCost<3>>(Eigen::Vector3d(z[0], z[1], z[2]), u);
      }
      break;
    case FactorType::kCustom:
      break;
  }
  FULLSLAM_CHECK(false) << "unhandled factor type";
  return nullptr;
}

}  // namespace fullslam::internal
