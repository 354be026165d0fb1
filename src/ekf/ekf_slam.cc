#include "fullslam/ekf/ekf_slam.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Cholesky>

#include "ekf/grow_covariance.h"

namespace fullslam {

EkfSlam::EkfSlam(const Pose2& start, const Eigen::Matrix3d& start_covariance, Options options)
    : options_(std::move(options)), scan_pose_(start) {
  if (options_.model == nullptr) options_.model = RangeBearingModel();
  Reserve(3 + 2 * 64);
  x_.head<3>() = start.ToVector();
  P_.topLeftCorner<3, 3>() = start_covariance;
  previous_predicted_position_ = start.translation();
}

void EkfSlam::Reserve(int dim) {
  const auto capacity = static_cast<int>(P_.rows());
  const int grown = internal::GrowCovariance(dim, dim_, &P_);
  if (grown == capacity) return;
  x_.conservativeResize(grown);
  first_landmarks_.conservativeResize(grown);
  work_.resize(grown, 2);
}

void EkfSlam::PredictOdometry(const Pose2& increment, const Eigen::Matrix3d& Q) {
  Pose2::Jacobian F, G;
  const Pose2 predicted = Pose2::FromVector(options_.model->Move(x_.head<3>(), increment, &F, &G));
  if (options_.fej) {
    // Φ from the propagated positions t̂_{k+1|k} − t̂_{k|k−1} (Huang et al. 2010, eq. 31).
    options_.model->FirstEstimatesMotionJacobian(
        previous_predicted_position_, predicted.ToVector(), &F);
  }
  previous_predicted_position_ = predicted.translation();
  x_.head<3>() = predicted.ToVector();
  const int n = dim_ - 3;
  const Eigen::Matrix3d P_RR = P_.topLeftCorner<3, 3>();
  const Eigen::Matrix3d P_RR_new = F * P_RR * F.transpose() + G * Q * G.transpose();
  P_.topLeftCorner<3, 3>() = 0.5 * (P_RR_new + P_RR_new.transpose());  // Exactly symmetric.
  if (n > 0) {
    // P_MR ← P_MR Fᵀ (P_RM is its transpose, not stored): O(n).
    P_.block(3, 0, n, 3) = P_.block(3, 0, n, 3) * F.transpose();
  }
}

void EkfSlam::BeginScan() { scan_pose_ = pose(); }

void EkfSlam::MeasurementJacobians(int landmark,
                                   Eigen::Matrix<double, 2, 3>* H_R,
                                   Eigen::Matrix2d* H_L) const {
  const int l = 3 + 2 * landmark;
  if (options_.fej) {
    options_.model->Observe(scan_pose_.ToVector(), first_landmarks_.segment<2>(l), H_R, H_L);
  } else {
    options_.model->Observe(x_.head<3>(), x_.segment<2>(l), H_R, H_L);
  }
}

EkfSlam::Innovation EkfSlam::ComputeInnovation(int landmark,
                                               const Eigen::Vector2d& z,
                                               const Eigen::Matrix2d& R) const {
  const int l = 3 + 2 * landmark;
  Innovation out;
  const Eigen::Vector2d h = options_.model->Observe(x_.head<3>(), x_.segment<2>(l));
  out.nu = options_.model->MeasurementDifference(z, h);
  Eigen::Matrix<double, 2, 3> H_R;
  Eigen::Matrix2d H_L;
  MeasurementJacobians(landmark, &H_R, &H_L);
  const Eigen::Matrix2d cross = H_R * P_.block<2, 3>(l, 0).transpose() * H_L.transpose();
  out.S = H_R * P_.topLeftCorner<3, 3>() * H_R.transpose() + cross + cross.transpose() +
          H_L * P_.block<2, 2>(l, l) * H_L.transpose() + R;
  out.mahalanobis2 = out.nu.dot(out.S.ldlt().solve(out.nu));
  return out;
}

void EkfSlam::ComputeJointInnovation(const std::vector<int>& landmarks,
                                     const std::vector<Eigen::Vector2d>& z,
                                     const std::vector<Eigen::Matrix2d>& R,
                                     Eigen::VectorXd* nu,
                                     Eigen::MatrixXd* S) const {
  const auto m = static_cast<int>(landmarks.size());
  nu->resize(2 * m);
  S->resize(2 * m, 2 * m);
  std::vector<Eigen::Matrix<double, 2, 3>> H_R(static_cast<std::size_t>(m));
  std::vector<Eigen::Matrix2d> H_L(static_cast<std::size_t>(m));
  for (int a = 0; a < m; ++a) {
    const auto ua = static_cast<std::size_t>(a);
    const int l = 3 + 2 * landmarks[ua];
    const Eigen::Vector2d h = options_.model->Observe(x_.head<3>(), x_.segment<2>(l));
    nu->segment<2>(2 * a) = options_.model->MeasurementDifference(z[ua], h);
    MeasurementJacobians(landmarks[ua], &H_R[ua], &H_L[ua]);
  }
  // S_ab = H_a P H_bᵀ from the robot and the two landmarks' blocks: O(m²).
  for (int a = 0; a < m; ++a) {
    const auto ua = static_cast<std::size_t>(a);
    const int la = 3 + 2 * landmarks[ua];
    for (int b = 0; b <= a; ++b) {
      const auto ub = static_cast<std::size_t>(b);
      const int lb = 3 + 2 * landmarks[ub];
      const Eigen::Matrix2d block =
          H_R[ua] * P_.topLeftCorner<3, 3>() * H_R[ub].transpose() +
          H_R[ua] * P_.block<2, 3>(lb, 0).transpose() * H_L[ub].transpose() +
          H_L[ua] * P_.block<2, 3>(la, 0) * H_R[ub].transpose() +
          H_L[ua] * LandmarkBlock(la, lb) * H_L[ub].transpose();
      S->block<2, 2>(2 * a, 2 * b) = block;
      S->block<2, 2>(2 * b, 2 * a) = block.transpose();
    }
    S->block<2, 2>(2 * a, 2 * a) += R[ua];
  }
}

Eigen::Matrix2d EkfSlam::LandmarkBlock(int la, int lb) const {
  if (la >= lb) return P_.block<2, 2>(la, lb);
  return P_.block<2, 2>(lb, la).transpose();
}

void EkfSlam::CrossColumns(int l,
                           const Eigen::Matrix<double, 2, 3>& H_R,
                           const Eigen::Matrix2d& H_L,
                           Eigen::Ref<Eigen::MatrixXd> W) const {
  // The robot's columns are stored whole (block column 0). Landmark l's
  // column is stored from its diagonal block down; above it, P(i, l) =
  // P(l, i) is read from l's rows (two doubles per column: one cache line).
  W.noalias() = P_.block(0, 0, dim_, 3) * H_R.transpose();
  W.bottomRows(dim_ - l).noalias() += P_.block(l, l, dim_ - l, 2) * H_L.transpose();
  W.topRows(l).noalias() += P_.block(l, 0, 2, l).transpose() * H_L.transpose();
}

void EkfSlam::SymmetricDowndate(const Eigen::Ref<const Eigen::MatrixXd>& U) {
  // Column j of P loses Σ_k U(:,k) U(j,k), from the first row of j's block
  // down (the stored part). Inside a diagonal block element (i, j) and
  // (j, i) see the same products in the same order, so those blocks stay
  // exactly symmetric. Up to four columns of U per pass (one fused,
  // vectorised expression), so a correction of one or two landmarks streams
  // the stored half of P once, of a scan of m landmarks ⌈m/2⌉ times.
  const auto k = U.cols();
  for (int j = 0; j < dim_; ++j) {
    const int top = BlockStart(j);
    auto column = P_.col(j).segment(top, dim_ - top);
    const auto u = U.middleRows(top, dim_ - top);
    Eigen::Index c = 0;
    for (; c + 3 < k; c += 4) {
      column -= u.col(c) * U(j, c) + u.col(c + 1) * U(j, c + 1) + u.col(c + 2) * U(j, c + 2) +
                u.col(c + 3) * U(j, c + 3);
    }
    if (c + 1 < k) {
      column -= u.col(c) * U(j, c) + u.col(c + 1) * U(j, c + 1);
      c += 2;
    }
    if (c < k) column -= u.col(c) * U(j, c);
  }
}

EkfSlam::Innovation EkfSlam::Update(int landmark,
                                    const Eigen::Vector2d& z,
                                    const Eigen::Matrix2d& R) {
  const Innovation innovation = ComputeInnovation(landmark, z, R);
  const int l = 3 + 2 * landmark;
  Eigen::Matrix<double, 2, 3> H_R;
  Eigen::Matrix2d H_L;
  MeasurementJacobians(landmark, &H_R, &H_L);
  // W = P Hᵀ from the R and L columns only: O(n).
  auto W = work_.topRows(dim_);
  CrossColumns(l, H_R, H_L, W);
  const Eigen::LLT<Eigen::Matrix2d> llt(innovation.S);
  // x ← x + W S⁻¹ ν.
  const Eigen::Vector2d s_nu = llt.solve(innovation.nu);
  x_.head(dim_).noalias() += W * s_nu;
  x_.head<3>() = options_.model->Normalize(x_.head<3>());
  // U = W C⁻ᵀ (S = C Cᵀ), in place: P ← P − U Uᵀ = P − W S⁻¹ Wᵀ.
  llt.matrixU().solveInPlace<Eigen::OnTheRight>(W);
  SymmetricDowndate(W);
  return innovation;
}

void EkfSlam::UpdateBatch(const std::vector<int>& landmarks,
                          const std::vector<Eigen::Vector2d>& z,
                          const std::vector<Eigen::Matrix2d>& R) {
  const auto m = static_cast<int>(landmarks.size());
  if (m == 0) return;
  Eigen::VectorXd nu;
  Eigen::MatrixXd S;
  ComputeJointInnovation(landmarks, z, R, &nu, &S);
  if (work_batch_.rows() < P_.rows() || work_batch_.cols() < 2 * m) {
    work_batch_.resize(P_.rows(), std::max<Eigen::Index>(2 * m, work_batch_.cols()));
  }
  auto W = work_batch_.block(0, 0, dim_, 2 * m);
  for (int a = 0; a < m; ++a) {
    const int l = 3 + 2 * landmarks[static_cast<std::size_t>(a)];
    Eigen::Matrix<double, 2, 3> H_R;
    Eigen::Matrix2d H_L;
    MeasurementJacobians(landmarks[static_cast<std::size_t>(a)], &H_R, &H_L);
    CrossColumns(l, H_R, H_L, W.middleCols<2>(2 * a));
  }
  const Eigen::LLT<Eigen::MatrixXd> llt(S);
  x_.head(dim_).noalias() += W * llt.solve(nu);
  x_.head<3>() = options_.model->Normalize(x_.head<3>());
  // U = W C⁻ᵀ in place (U Cᵀ = W), then P ← P − U Uᵀ.
  llt.matrixU().solveInPlace<Eigen::OnTheRight>(W);
  SymmetricDowndate(W);
}

int EkfSlam::AddLandmark(const Eigen::Vector2d& z, const Eigen::Matrix2d& R) {
  Eigen::Matrix<double, 2, 3> G_R;
  Eigen::Matrix2d G_z;
  const Eigen::Vector2d l = options_.model->Insert(x_.head<3>(), z, &G_R, &G_z);
  Reserve(dim_ + 2);
  const int at = dim_;
  x_.segment<2>(at) = l;
  first_landmarks_.segment<2>(at) = l;
  // P_Lx = G_R P_Rx (2 × dim): O(n).
  P_.block(at, 0, 2, dim_) = G_R * P_.block(0, 0, dim_, 3).transpose();
  const Eigen::Matrix2d P_LL =
      G_R * P_.topLeftCorner<3, 3>() * G_R.transpose() + G_z * R * G_z.transpose();
  P_.block<2, 2>(at, at) = 0.5 * (P_LL + P_LL.transpose());
  dim_ += 2;
  return (at - 3) / 2;
}

void EkfSlam::RemoveLandmark(int index) {
  const int l = 3 + 2 * index;
  const int tail = dim_ - l - 2;
  for (int j = l; j < l + tail; ++j) P_.col(j).head(dim_) = P_.col(j + 2).head(dim_);
  for (int j = 0; j < dim_ - 2; ++j) {
    for (int i = l; i < l + tail; ++i) P_(i, j) = P_(i + 2, j);
  }
  for (int i = l; i < l + tail; ++i) {
    x_[i] = x_[i + 2];
    first_landmarks_[i] = first_landmarks_[i + 2];
  }
  dim_ -= 2;
}

Eigen::MatrixXd EkfSlam::JointLandmarkCovariance(const std::vector<int>& landmarks) const {
  const auto k = static_cast<Eigen::Index>(landmarks.size());
  Eigen::MatrixXd out(2 * k, 2 * k);
  for (Eigen::Index a = 0; a < k; ++a) {
    for (Eigen::Index b = 0; b < k; ++b) {
      out.block<2, 2>(2 * a, 2 * b) = LandmarkBlock(3 + 2 * landmarks[static_cast<std::size_t>(a)],
                                                    3 + 2 * landmarks[static_cast<std::size_t>(b)]);
    }
  }
  return out;
}

bool EkfSlam::IsFinite() const {
  if (!x_.head(dim_).allFinite()) return false;
  if (!P_.block(0, 0, dim_, 3).allFinite()) return false;
  // A new landmark's rows: insertion writes them, not the robot's.
  if (dim_ > 3 && !P_.block(dim_ - 2, 0, 2, dim_).allFinite()) return false;
  return P_.diagonal().head(dim_).allFinite();
}

double EkfSlam::Asymmetry() const {
  const Eigen::Matrix3d R = P_.topLeftCorner<3, 3>();
  double most = (R - R.transpose()).cwiseAbs().maxCoeff();
  for (int l = 3; l < dim_; l += 2) most = std::max(most, std::abs(P_(l, l + 1) - P_(l + 1, l)));
  return most;
}

}  // namespace fullslam
