#include "fullslam/estimators/ukf_slam.h"

#include <Eigen/Cholesky>

#include "estimators/unscented.h"

namespace fullslam {
namespace {

internal::UnscentedParameters Parameters(const UkfSlam::Options& o) {
  return {o.alpha, o.beta, o.kappa};
}

// ν = z − z̄ per pair and S = P_zz + diag(R).
void Innovations(const SlamModel& model,
                 const Eigen::VectorXd& predicted_z,
                 const Eigen::MatrixXd& P_zz,
                 const std::vector<Eigen::Vector2d>& z,
                 const std::vector<Eigen::Matrix2d>& R,
                 Eigen::VectorXd* nu,
                 Eigen::MatrixXd* S) {
  const auto m = static_cast<Eigen::Index>(z.size());
  nu->resize(2 * m);
  *S = P_zz;
  for (Eigen::Index a = 0; a < m; ++a) {
    const auto ua = static_cast<std::size_t>(a);
    nu->segment<2>(2 * a) = model.MeasurementDifference(z[ua], predicted_z.segment<2>(2 * a));
    S->block<2, 2>(2 * a, 2 * a) += R[ua];
  }
}

}  // namespace

UkfSlam::UkfSlam(const Pose2& start, const Eigen::Matrix3d& start_covariance, Options options)
    : options_(std::move(options)), state_(start.ToVector(), start_covariance) {
  if (options_.model == nullptr) options_.model = RangeBearingModel();
}

void UkfSlam::PredictOdometry(const Pose2& increment, const Eigen::Matrix3d& Q) {
  const SlamModel& model = *options_.model;
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(6);
  mean.head<3>() = state_.x().head<3>();
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(6, 6);
  const Eigen::Matrix3d P_RR = state_.P().topLeftCorner<3, 3>();
  cov.topLeftCorner<3, 3>() = P_RR;
  cov.bottomRightCorner<3, 3>() = Q;
  const internal::SigmaPoints s = internal::MakeSigmaPoints(mean, cov, Parameters(options_));
  const auto count = s.points.cols();
  // The propagated points, as differences from the centre's (angles wrapped).
  const Eigen::Vector3d centre = model.Move(mean.head<3>(), increment);
  Eigen::Matrix3Xd d(3, count);
  for (Eigen::Index i = 0; i < count; ++i) {
    const Pose2 noisy = Pose2::FromVector(increment.ToVector() + s.points.col(i).tail<3>());
    d.col(i) = model.StateDifference(model.Move(s.points.col(i).head<3>(), noisy), centre);
  }
  const Eigen::Vector3d shift = d * s.wm;
  d.colwise() -= shift;
  const Eigen::Matrix3d P_new = d * s.wc.asDiagonal() * d.transpose();
  // C = cov(R, R'): the regression F̃ = Cᵀ P_RR⁻¹ carries P_RM.
  const Eigen::Matrix3d C = s.deviations.topRows<3>() * s.wc.asDiagonal() * d.transpose();
  const Eigen::Matrix3d F = P_RR.ldlt().solve(C).transpose();
  state_.x().head<3>() = model.Normalize(centre + shift);
  state_.TransformRobot(F, P_new);
}

UkfSlam::Predicted UkfSlam::PredictMeasurements(const std::vector<int>& landmarks) const {
  const SlamModel& model = *options_.model;
  const auto m = static_cast<Eigen::Index>(landmarks.size());
  Predicted out;
  out.indices = state_.Indices(landmarks, true);
  const auto d = static_cast<Eigen::Index>(out.indices.size());
  Eigen::VectorXd mean(d);
  for (Eigen::Index k = 0; k < d; ++k)
    mean[k] = state_.x()[out.indices[static_cast<std::size_t>(k)]];
  const internal::SigmaPoints s =
      internal::MakeSigmaPoints(mean, state_.Gather(out.indices), Parameters(options_));
  const auto count = s.points.cols();
  Eigen::VectorXd centre(2 * m);
  for (Eigen::Index a = 0; a < m; ++a) {
    centre.segment<2>(2 * a) = model.Observe(mean.head<3>(), mean.segment<2>(3 + 2 * a));
  }
  Eigen::MatrixXd dz(2 * m, count);
  for (Eigen::Index i = 0; i < count; ++i) {
    const auto point = s.points.col(i);
    for (Eigen::Index a = 0; a < m; ++a) {
      dz.block<2, 1>(2 * a, i) = model.MeasurementDifference(
          model.Observe(point.head<3>(), point.segment<2>(3 + 2 * a)), centre.segment<2>(2 * a));
    }
  }
  const Eigen::VectorXd shift = dz * s.wm;
  dz.colwise() -= shift;
  out.z = centre + shift;
  out.P_zz = dz * s.wc.asDiagonal() * dz.transpose();
  out.P_az = s.deviations * s.wc.asDiagonal() * dz.transpose();
  return out;
}

UkfSlam::Innovation UkfSlam::ComputeInnovation(int landmark,
                                               const Eigen::Vector2d& z,
                                               const Eigen::Matrix2d& R) const {
  const Predicted p = PredictMeasurements({landmark});
  Innovation out;
  out.nu = options_.model->MeasurementDifference(z, p.z.head<2>());
  out.S = p.P_zz + R;
  out.mahalanobis2 = out.nu.dot(out.S.ldlt().solve(out.nu));
  return out;
}

void UkfSlam::ComputeJointInnovation(const std::vector<int>& landmarks,
                                     const std::vector<Eigen::Vector2d>& z,
                                     const std::vector<Eigen::Matrix2d>& R,
                                     Eigen::VectorXd* nu,
                                     Eigen::MatrixXd* S) const {
  const Predicted p = PredictMeasurements(landmarks);
  Innovations(*options_.model, p.z, p.P_zz, z, R, nu, S);
}

void UkfSlam::UpdateBatch(const std::vector<int>& landmarks,
                          const std::vector<Eigen::Vector2d>& z,
                          const std::vector<Eigen::Matrix2d>& R) {
  if (landmarks.empty()) return;
  const Predicted p = PredictMeasurements(landmarks);
  Eigen::VectorXd nu;
  Eigen::MatrixXd S;
  Innovations(*options_.model, p.z, p.P_zz, z, R, &nu, &S);
  const int dim = state_.dim();
  // P_xz = P_xa P_aa⁻¹ P_az: O(n · |a| · 2m).
  const Eigen::MatrixXd regression = state_.Gather(p.indices).ldlt().solve(p.P_az);
  Eigen::MatrixXd P_xa(dim, static_cast<Eigen::Index>(p.indices.size()));
  for (std::size_t k = 0; k < p.indices.size(); ++k) {
    P_xa.col(static_cast<Eigen::Index>(k)) = state_.P().col(p.indices[k]).head(dim);
  }
  Eigen::MatrixXd W = P_xa * regression;
  const Eigen::LLT<Eigen::MatrixXd> llt(S);
  state_.x().head(dim).noalias() += W * llt.solve(nu);
  state_.x().head<3>() = options_.model->Normalize(state_.x().head<3>());
  llt.matrixU().solveInPlace<Eigen::OnTheRight>(W);
  state_.SymmetricDowndate(W);
}

int UkfSlam::AddLandmark(const Eigen::Vector2d& z, const Eigen::Matrix2d& R) {
  const SlamModel& model = *options_.model;
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(5);
  mean.head<3>() = state_.x().head<3>();
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(5, 5);
  const Eigen::Matrix3d P_RR = state_.P().topLeftCorner<3, 3>();
  cov.topLeftCorner<3, 3>() = P_RR;
  cov.bottomRightCorner<2, 2>() = R;
  const internal::SigmaPoints s = internal::MakeSigmaPoints(mean, cov, Parameters(options_));
  const auto count = s.points.cols();
  Eigen::Matrix2Xd l(2, count);
  for (Eigen::Index i = 0; i < count; ++i) {
    l.col(i) = model.Insert(s.points.col(i).head<3>(), z + s.points.col(i).tail<2>());
  }
  const Eigen::Vector2d mean_l = l * s.wm;
  l.colwise() -= mean_l;
  const Eigen::Matrix2d P_LL = l * s.wc.asDiagonal() * l.transpose();
  const Eigen::Matrix<double, 3, 2> C =
      s.deviations.topRows<3>() * s.wc.asDiagonal() * l.transpose();
  const Eigen::Matrix<double, 2, 3> J = P_RR.ldlt().solve(C).transpose();
  return state_.Append(mean_l, J, P_LL);
}

}  // namespace fullslam
