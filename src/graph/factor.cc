#include <cmath>
#include <limits>
#include <vector>

#include "fullslam/common/check.h"
#include "fullslam/geometry/range_bearing.h"
#include "fullslam/graph/custom_factor.h"
#include "fullslam/graph/factor_errors.h"

namespace fullslam {

Eigen::Vector3d BetweenPose2Error(const Pose2& x_i,
                                  const Pose2& x_j,
                                  const Pose2& z,
                                  Eigen::Matrix3d* J_e_xi,
                                  Eigen::Matrix3d* J_e_xj) {
  const bool want = J_e_xi != nullptr || J_e_xj != nullptr;
  Eigen::Matrix3d J_d_xi, J_d_xj;
  const Pose2 d = x_i.Between(x_j, want ? &J_d_xi : nullptr, want ? &J_d_xj : nullptr);
  // E = z⁻¹ ⊕ d, so ∂E/∂d = diag(R_zᵀ, 1). θ_E is not re-wrapped by the
  // product: wrap(θ_d − θ_z) is the g2o error angle.
  const double c = std::cos(z.theta()), s = std::sin(z.theta());
  const double dx = d.x() - z.x(), dy = d.y() - z.y();
  const Eigen::Vector3d e(c * dx + s * dy, -s * dx + c * dy, WrapAngle(d.theta() - z.theta()));
  if (want) {
    Eigen::Matrix3d J_e_d;
    J_e_d << c, s, 0,  //
        -s, c, 0,      //
        0, 0, 1;
    if (J_e_xi != nullptr) *J_e_xi = J_e_d * J_d_xi;
    if (J_e_xj != nullptr) *J_e_xj = J_e_d * J_d_xj;
  }
  return e;
}

Vector6d BetweenPose3Error(
    const Pose3& x_i, const Pose3& x_j, const Pose3& z, Matrix6d* J_e_xi, Matrix6d* J_e_xj) {
  const Eigen::Quaterniond q_i_inv = x_i.rotation().conjugate();
  const Eigen::Quaterniond q_d = q_i_inv * x_j.rotation();
  const Eigen::Vector3d t_d = q_i_inv * (x_j.translation() - x_i.translation());
  const Eigen::Quaterniond q_z_inv = z.rotation().conjugate();
  Eigen::Quaterniond q_e = q_z_inv * q_d;
  const Eigen::Vector3d t_e = q_z_inv * (t_d - z.translation());
  if (q_e.w() < 0.0) q_e.coeffs() = -q_e.coeffs();
  Vector6d e;
  e.head<3>() = t_e;
  e.tail<3>() = q_e.vec();
  if (J_e_xi != nullptr || J_e_xj != nullptr) {
    const Eigen::Matrix3d R_z_t = q_z_inv.toRotationMatrix();
    const Eigen::Matrix3d R_zi_t = R_z_t * q_i_inv.toRotationMatrix();  // R_zᵀ R_iᵀ
    const Eigen::Matrix3d dvec = 0.5 * (q_e.w() * Eigen::Matrix3d::Identity() + Skew(q_e.vec()));
    if (J_e_xj != nullptr) {
      J_e_xj->setZero();
      J_e_xj->topLeftCorner<3, 3>() = R_zi_t;
      J_e_xj->bottomRightCorner<3, 3>() = dvec;
    }
    if (J_e_xi != nullptr) {
      J_e_xi->setZero();
      J_e_xi->topLeftCorner<3, 3>() = -R_zi_t;
      J_e_xi->topRightCorner<3, 3>() = R_z_t * Skew(t_d);
      J_e_xi->bottomRightCorner<3, 3>() = -dvec * q_d.toRotationMatrix().transpose();
    }
  }
  return e;
}

Eigen::Vector2d PosePoint2Error(const Pose2& x,
                                const Eigen::Vector2d& l,
                                const Eigen::Vector2d& z,
                                Eigen::Matrix<double, 2, 3>* J_e_x,
                                Eigen::Matrix2d* J_e_l) {
  return x.TransformTo(l, J_e_x, J_e_l) - z;
}

Eigen::Vector3d PosePoint3Error(const Pose3& x,
                                const Eigen::Vector3d& l,
                                const Pose3& offset,
                                const Eigen::Vector3d& z,
                                Eigen::Matrix<double, 3, 6>* J_e_x,
                                Eigen::Matrix3d* J_e_l) {
  const Pose3 sensor = x * offset;
  const Eigen::Matrix3d R_s_t = sensor.rotation_matrix().transpose();
  const Eigen::Vector3d p = R_s_t * (l - sensor.translation());
  if (J_e_x != nullptr) {
    const Eigen::Matrix3d R_o_t = offset.rotation_matrix().transpose();
    J_e_x->leftCols<3>() = -R_s_t;
    J_e_x->rightCols<3>() = Skew(p) * R_o_t + R_o_t * Skew(offset.translation());
  }
  if (J_e_l != nullptr) *J_e_l = R_s_t;
  return p - z;
}

Eigen::Vector2d RangeBearingError(const Pose2& x,
                                  const Eigen::Vector2d& l,
                                  const Eigen::Vector2d& z,
                                  Eigen::Matrix<double, 2, 3>* J_e_x,
                                  Eigen::Matrix2d* J_e_l) {
  const Eigen::Vector2d h = ObserveRangeBearing(x, l, J_e_x, J_e_l);
  return {h.x() - z.x(), WrapAngle(h.y() - z.y())};
}

namespace {

// A custom factor's whitened residual at the graph's values.
Eigen::VectorXd CustomResidual(const Factor& f, const Graph& graph) {
  std::vector<const double*> values;
  values.reserve(static_cast<std::size_t>(f.num_keys()));
  for (int slot = 0; slot < f.num_keys(); ++slot) {
    values.push_back(graph.variable(f.key(slot)).value.data());
  }
  Eigen::VectorXd r(f.custom->residual_dim());
  if (!f.custom->Evaluate(values.data(), r.data(), nullptr)) {
    r.setConstant(std::numeric_limits<double>::quiet_NaN());
  }
  return r;
}

}  // namespace

Eigen::VectorXd FactorError(const Factor& f, const Graph& graph) {
  if (f.type == FactorType::kCustom) return CustomResidual(f, graph);
  const Variable& a = graph.variable(f.keys[0]);
  switch (f.type) {
    case FactorType::kPrior:
      switch (f.prior_type) {
        case VariableType::kPose2:
          return BetweenPose2Error(
              Pose2(), a.AsPose2(), Pose2(f.measurement[0], f.measurement[1], f.measurement[2]));
        case VariableType::kPose3: {
          Variable zv = Variable::Uninitialized(0, VariableType::kPose3);
          zv.value = f.measurement;
          return BetweenPose3Error(Pose3(), a.AsPose3(), zv.AsPose3());
        }
        case VariableType::kPoint2:
          return a.AsPoint2() - Eigen::Vector2d(f.measurement[0], f.measurement[1]);
        case VariableType::kPoint3:
          return a.AsPoint3() -
                 Eigen::Vector3d(f.measurement[0], f.measurement[1], f.measurement[2]);
      }
      break;
    case FactorType::kBetweenPose2:
      return BetweenPose2Error(a.AsPose2(),
                               graph.variable(f.keys[1]).AsPose2(),
                               Pose2(f.measurement[0], f.measurement[1], f.measurement[2]));
    case FactorType::kBetweenPose3: {
      Variable zv = Variable::Uninitialized(0, VariableType::kPose3);
      zv.value = f.measurement;
      return BetweenPose3Error(a.AsPose3(), graph.variable(f.keys[1]).AsPose3(), zv.AsPose3());
    }
    case FactorType::kPosePoint2:
      return PosePoint2Error(a.AsPose2(),
                             graph.variable(f.keys[1]).AsPoint2(),
                             Eigen::Vector2d(f.measurement[0], f.measurement[1]));
    case FactorType::kPosePoint3: {
      auto it = graph.se3_offsets().find(f.offset_id);
      FULLSLAM_CHECK(it != graph.se3_offsets().end()) << "offset " << f.offset_id;
      return PosePoint3Error(a.AsPose3(),
                             graph.variable(f.keys[1]).AsPoint3(),
                             it->second,
                             Eigen::Vector3d(f.measurement[0], f.measurement[1], f.measurement[2]));
    }
    case FactorType::kBetweenPoint2:
      return graph.variable(f.keys[1]).AsPoint2() - a.AsPoint2() -
             Eigen::Vector2d(f.measurement[0], f.measurement[1]);
    case FactorType::kRangeBearing2:
      return RangeBearingError(a.AsPose2(),
                               graph.variable(f.keys[1]).AsPoint2(),
                               Eigen::Vector2d(f.measurement[0], f.measurement[1]));
    case FactorType::kCustom:
      break;
  }
  FULLSLAM_CHECK(false) << "unhandled factor type";
  return {};
}

double FactorChi2(const Factor& factor, const Graph& graph) {
  const Eigen::VectorXd e = FactorError(factor, graph);
  if (factor.type == FactorType::kCustom) return e.squaredNorm();
  return e.dot(factor.Information() * e);
}

double TotalChi2(const Graph& graph) {
  double chi2 = 0.0;
  for (const auto& f : graph.factors()) {
    if (!f.enabled) continue;
    bool ready = true;
    for (int slot = 0; slot < f.num_keys(); ++slot) {
      const Variable* v = graph.FindVariable(f.key(slot));
      ready = ready && v != nullptr && v->has_estimate;
    }
    if (ready) chi2 += FactorChi2(f, graph);
  }
  return chi2;
}

}  // namespace fullslam
