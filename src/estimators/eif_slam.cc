#include "fullslam/estimators/eif_slam.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

namespace fullslam {

EifSlam::EifSlam(const Pose2& start, const Eigen::Matrix3d& start_covariance, Options options)
    : options_(std::move(options)),
      information_(start_covariance.ldlt().solve(start.ToVector()), start_covariance.inverse()),
      recovered_(start.ToVector(), start_covariance) {
  if (options_.model == nullptr) options_.model = RangeBearingModel();
}

Eigen::MatrixXd EifSlam::information_matrix() const {
  return information_.P().topLeftCorner(information_.dim(), information_.dim());
}

Eigen::VectorXd EifSlam::information_vector() const {
  return information_.x().head(information_.dim());
}

void EifSlam::PredictOdometry(const Pose2& increment, const Eigen::Matrix3d& Q) {
  Eigen::Matrix3d F, G;
  const Eigen::Vector3d predicted =
      options_.model->Move(recovered_.x().head<3>(), increment, &F, &G);
  const Eigen::Matrix3d Q_state = G * Q * G.transpose();
  const int dim = information_.dim();
  // Ψ = A⁻ᵀ Ω A⁻¹: the robot's rows and columns only.
  const Eigen::Matrix3d F_inv_t = F.inverse().transpose();
  const Eigen::Matrix3d psi_rr =
      F_inv_t * information_.P().topLeftCorner<3, 3>() * F_inv_t.transpose();
  information_.TransformRobot(F_inv_t, psi_rr);
  // Ω' = Ψ − Ψ_R M Ψ_Rᵀ, M = Q̃ (I + Ψ_RR Q̃)⁻¹ (symmetric PSD): with
  // M = V Λ Vᵀ, the downdate's U = Ψ_R V Λ^½.
  Eigen::Matrix3d M = Q_state * (Eigen::Matrix3d::Identity() + psi_rr * Q_state).inverse();
  M = 0.5 * (M + M.transpose());
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(M);
  const Eigen::MatrixXd U = information_.P().block(0, 0, dim, 3) * eig.eigenvectors() *
                            eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
  information_.SymmetricDowndate(U);
  // The mean moves with the model; the covariance by A P Aᵀ + Q̃ (= Ω'⁻¹).
  const Eigen::Matrix3d P_RR = recovered_.P().topLeftCorner<3, 3>();
  recovered_.x().head<3>() = predicted;
  recovered_.TransformRobot(F, F * P_RR * F.transpose() + Q_state);
  information_.x().head(dim).noalias() =
      information_.P().topLeftCorner(dim, dim) * recovered_.x().head(dim);
}

EifSlam::Innovation EifSlam::ComputeInnovation(int landmark,
                                               const Eigen::Vector2d& z,
                                               const Eigen::Matrix2d& R) const {
  Eigen::Matrix<double, 2, 3> H_R;
  Eigen::Matrix2d H_L;
  options_.model->Observe(
      recovered_.x().head<3>(), recovered_.x().segment<2>(3 + 2 * landmark), &H_R, &H_L);
  return LinearizedInnovation(recovered_, *options_.model, landmark, z, R, H_R, H_L);
}

void EifSlam::ComputeJointInnovation(const std::vector<int>& landmarks,
                                     const std::vector<Eigen::Vector2d>& z,
                                     const std::vector<Eigen::Matrix2d>& R,
                                     Eigen::VectorXd* nu,
                                     Eigen::MatrixXd* S) const {
  std::vector<Eigen::Matrix<double, 2, 3>> H_R(landmarks.size());
  std::vector<Eigen::Matrix2d> H_L(landmarks.size());
  for (std::size_t a = 0; a < landmarks.size(); ++a) {
    options_.model->Observe(recovered_.x().head<3>(),
                            recovered_.x().segment<2>(3 + 2 * landmarks[a]),
                            &H_R[a],
                            &H_L[a]);
  }
  LinearizedJointInnovation(recovered_, *options_.model, landmarks, z, R, H_R, H_L, nu, S);
}

void EifSlam::AddObservationInformation(int landmark,
                                        const Eigen::Vector2d& nu,
                                        const Eigen::Matrix2d& R,
                                        const Eigen::Matrix<double, 2, 3>& H_R,
                                        const Eigen::Matrix2d& H_L) {
  const int l = 3 + 2 * landmark;
  const Eigen::Matrix2d R_inv = R.inverse();
  Eigen::MatrixXd& omega = information_.P();
  omega.topLeftCorner<3, 3>() += H_R.transpose() * R_inv * H_R;
  const Eigen::Matrix<double, 3, 2> RL = H_R.transpose() * R_inv * H_L;
  omega.block<3, 2>(0, l) += RL;
  omega.block<2, 3>(l, 0) += RL.transpose();
  omega.block<2, 2>(l, l) += H_L.transpose() * R_inv * H_L;
  const Eigen::Vector2d target =
      nu + H_R * recovered_.x().head<3>() + H_L * recovered_.x().segment<2>(l);
  information_.x().head<3>() += H_R.transpose() * R_inv * target;
  information_.x().segment<2>(l) += H_L.transpose() * R_inv * target;
}

void EifSlam::UpdateBatch(const std::vector<int>& landmarks,
                          const std::vector<Eigen::Vector2d>& z,
                          const std::vector<Eigen::Matrix2d>& R) {
  if (landmarks.empty()) return;
  const SlamModel& model = *options_.model;
  // Every pair linearised at the same (prior) mean, as the EKF's batch update.
  for (std::size_t a = 0; a < landmarks.size(); ++a) {
    const int l = 3 + 2 * landmarks[a];
    Eigen::Matrix<double, 2, 3> H_R;
    Eigen::Matrix2d H_L;
    const Eigen::Vector2d h =
        model.Observe(recovered_.x().head<3>(), recovered_.x().segment<2>(l), &H_R, &H_L);
    AddObservationInformation(landmarks[a], model.MeasurementDifference(z[a], h), R[a], H_R, H_L);
  }
  Recover();
}

void EifSlam::Recover() {
  const int dim = information_.dim();
  const auto omega = information_.P().topLeftCorner(dim, dim);
  const Eigen::LLT<Eigen::MatrixXd> llt(omega);
  recovered_.x().head(dim) = llt.solve(information_.x().head(dim));
  recovered_.P().topLeftCorner(dim, dim) = llt.solve(Eigen::MatrixXd::Identity(dim, dim));
  const Eigen::Vector3d robot = recovered_.x().head<3>();
  const Eigen::Vector3d wrapped = options_.model->Normalize(robot);
  if (wrapped != robot) {
    // ξ = Ω μ must hold for the wrapped mean.
    recovered_.x().head<3>() = wrapped;
    information_.x().head(dim).noalias() += omega.leftCols<3>() * (wrapped - robot);
  }
}

int EifSlam::AddLandmark(const Eigen::Vector2d& z, const Eigen::Matrix2d& R) {
  const SlamModel& model = *options_.model;
  Eigen::Matrix<double, 2, 3> G_R, H_R;
  Eigen::Matrix2d G_z, H_L;
  const Eigen::Vector3d robot = recovered_.x().head<3>();
  const Eigen::Vector2d l = model.Insert(robot, z, &G_R, &G_z);
  model.Observe(robot, l, &H_R, &H_L);
  // No information about the landmark yet, then its observation's (ν = 0:
  // l is where z puts it).
  const int index = information_.Append(
      Eigen::Vector2d::Zero(), Eigen::Matrix<double, 2, 3>::Zero(), Eigen::Matrix2d::Zero());
  const Eigen::Matrix3d P_RR = recovered_.P().topLeftCorner<3, 3>();
  recovered_.Append(l, G_R, G_R * P_RR * G_R.transpose() + G_z * R * G_z.transpose());
  AddObservationInformation(index, Eigen::Vector2d::Zero(), R, H_R, H_L);
  return index;
}

void EifSlam::RemoveLandmark(int index) {
  // Marginalise: Ω ← Ω − Ω_·l Ω_ll⁻¹ Ω_l·, ξ ← ξ − Ω_·l Ω_ll⁻¹ ξ_l.
  const int l = 3 + 2 * index;
  const int dim = information_.dim();
  const Eigen::LLT<Eigen::Matrix2d> llt(information_.P().block<2, 2>(l, l));
  const Eigen::Vector2d xi_l = llt.solve(information_.x().segment<2>(l));
  Eigen::MatrixXd U = information_.P().block(0, l, dim, 2);
  information_.x().head(dim).noalias() -= U * xi_l;
  llt.matrixU().solveInPlace<Eigen::OnTheRight>(U);
  information_.SymmetricDowndate(U);
  information_.Remove(index);
  recovered_.Remove(index);
}

}  // namespace fullslam
