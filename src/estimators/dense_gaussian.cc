#include "fullslam/estimators/dense_gaussian.h"

#include <algorithm>

#include <Eigen/Cholesky>

#include "ekf/grow_covariance.h"

namespace fullslam {

DenseGaussian::DenseGaussian(const Eigen::Vector3d& robot, const Eigen::Matrix3d& P_RR) {
  Reserve(3 + 2 * 64);
  x_.head<3>() = robot;
  P_.topLeftCorner<3, 3>() = P_RR;
}

void DenseGaussian::Reserve(int dim) {
  const int capacity = this->capacity();
  const int grown = internal::GrowCovariance(dim, dim_, &P_);
  if (grown != capacity) x_.conservativeResize(grown);
}

void DenseGaussian::TransformRobot(const Eigen::Matrix3d& F, const Eigen::Matrix3d& P_RR_new) {
  P_.topLeftCorner<3, 3>() = 0.5 * (P_RR_new + P_RR_new.transpose());  // Exactly symmetric.
  const int n = dim_ - 3;
  if (n > 0) {
    // P_RM ← F P_RM and its mirror P_MR: O(n).
    P_.block(0, 3, 3, n) = F * P_.block(0, 3, 3, n);
    P_.block(3, 0, n, 3) = P_.block(0, 3, 3, n).transpose();
  }
}

int DenseGaussian::Append(const Eigen::Vector2d& l,
                          const Eigen::Matrix<double, 2, 3>& J,
                          const Eigen::Matrix2d& P_LL) {
  Reserve(dim_ + 2);
  const int at = dim_;
  x_.segment<2>(at) = l;
  // P_Lx = J P_Rx (2 × dim): O(n).
  P_.block(at, 0, 2, dim_) = J * P_.block(0, 0, 3, dim_);
  P_.block(0, at, dim_, 2) = P_.block(at, 0, 2, dim_).transpose();
  P_.block<2, 2>(at, at) = 0.5 * (P_LL + P_LL.transpose());
  dim_ += 2;
  return (at - 3) / 2;
}

void DenseGaussian::SymmetricDowndate(const Eigen::Ref<const Eigen::MatrixXd>& U) {
  // Column j of P loses Σ_k U(:,k) U(j,k). Element (i, j) and (j, i) see the
  // same products in the same order, so P stays exactly symmetric.
  // Two columns of U per pass over P (one fused, vectorised expression), so
  // a single correction streams P once.
  const auto k = U.cols();
  for (int j = 0; j < dim_; ++j) {
    auto column = P_.col(j).head(dim_);
    Eigen::Index c = 0;
    for (; c + 1 < k; c += 2) column -= U.col(c) * U(j, c) + U.col(c + 1) * U(j, c + 1);
    if (c < k) column -= U.col(c) * U(j, c);
  }
}

void DenseGaussian::Remove(int index) {
  const int l = 3 + 2 * index;
  const int tail = dim_ - l - 2;
  for (int j = l; j < l + tail; ++j) P_.col(j).head(dim_) = P_.col(j + 2).head(dim_);
  for (int j = 0; j < dim_ - 2; ++j) {
    for (int i = l; i < l + tail; ++i) P_(i, j) = P_(i + 2, j);
  }
  for (int i = l; i < l + tail; ++i) x_[i] = x_[i + 2];
  dim_ -= 2;
}

std::vector<int> DenseGaussian::Indices(const std::vector<int>& landmarks, bool with_robot) const {
  std::vector<int> indices;
  indices.reserve(2 * landmarks.size() + 3);
  if (with_robot) indices.insert(indices.end(), {0, 1, 2});
  for (int j : landmarks) indices.insert(indices.end(), {3 + 2 * j, 4 + 2 * j});
  return indices;
}

Eigen::MatrixXd DenseGaussian::Gather(const std::vector<int>& indices) const {
  const auto k = static_cast<Eigen::Index>(indices.size());
  Eigen::MatrixXd out(k, k);
  for (Eigen::Index a = 0; a < k; ++a) {
    for (Eigen::Index b = 0; b < k; ++b) {
      out(a, b) = P_(indices[static_cast<std::size_t>(a)], indices[static_cast<std::size_t>(b)]);
    }
  }
  return out;
}

Eigen::Matrix2d DenseGaussian::ProjectedCovariance(int landmark,
                                                   const Eigen::Matrix<double, 2, 3>& H_R,
                                                   const Eigen::Matrix2d& H_L) const {
  const int l = 3 + 2 * landmark;
  const Eigen::Matrix2d cross = H_R * P_.block<3, 2>(0, l) * H_L.transpose();
  return H_R * P_.topLeftCorner<3, 3>() * H_R.transpose() + cross + cross.transpose() +
         H_L * P_.block<2, 2>(l, l) * H_L.transpose();
}

Eigen::MatrixXd DenseGaussian::ProjectedCovariance(
    const std::vector<int>& landmarks,
    const std::vector<Eigen::Matrix<double, 2, 3>>& H_R,
    const std::vector<Eigen::Matrix2d>& H_L) const {
  const auto m = static_cast<Eigen::Index>(landmarks.size());
  Eigen::MatrixXd S(2 * m, 2 * m);
  // S_ab from the robot and the two landmarks' blocks.
  for (Eigen::Index a = 0; a < m; ++a) {
    const auto ua = static_cast<std::size_t>(a);
    const int la = 3 + 2 * landmarks[ua];
    for (Eigen::Index b = 0; b <= a; ++b) {
      const auto ub = static_cast<std::size_t>(b);
      const int lb = 3 + 2 * landmarks[ub];
      const Eigen::Matrix2d block = H_R[ua] * P_.topLeftCorner<3, 3>() * H_R[ub].transpose() +
                                    H_R[ua] * P_.block<3, 2>(0, lb) * H_L[ub].transpose() +
                                    H_L[ua] * P_.block<2, 3>(la, 0) * H_R[ub].transpose() +
                                    H_L[ua] * P_.block<2, 2>(la, lb) * H_L[ub].transpose();
      S.block<2, 2>(2 * a, 2 * b) = block;
      S.block<2, 2>(2 * b, 2 * a) = block.transpose();
    }
  }
  return S;
}

bool DenseGaussian::IsFinite() const {
  if (!x_.head(dim_).allFinite()) return false;
  if (!P_.topLeftCorner(3, dim_).allFinite()) return false;
  // A new landmark's rows: insertion writes them, not the robot's.
  if (dim_ > 3 && !P_.block(dim_ - 2, 0, 2, dim_).allFinite()) return false;
  return P_.diagonal().head(dim_).allFinite();
}

double DenseGaussian::Asymmetry() const {
  const auto P = P_.topLeftCorner(dim_, dim_);
  return (P - P.transpose()).cwiseAbs().maxCoeff();
}

OnlineEstimator::Innovation LinearizedInnovation(const DenseGaussian& g,
                                                 const SlamModel& model,
                                                 int landmark,
                                                 const Eigen::Vector2d& z,
                                                 const Eigen::Matrix2d& R,
                                                 const Eigen::Matrix<double, 2, 3>& H_R,
                                                 const Eigen::Matrix2d& H_L) {
  OnlineEstimator::Innovation out;
  const Eigen::Vector2d h = model.Observe(g.x().head<3>(), g.x().segment<2>(3 + 2 * landmark));
  out.nu = model.MeasurementDifference(z, h);
  out.S = g.ProjectedCovariance(landmark, H_R, H_L) + R;
  out.mahalanobis2 = out.nu.dot(out.S.ldlt().solve(out.nu));
  return out;
}

void LinearizedJointInnovation(const DenseGaussian& g,
                               const SlamModel& model,
                               const std::vector<int>& landmarks,
                               const std::vector<Eigen::Vector2d>& z,
                               const std::vector<Eigen::Matrix2d>& R,
                               const std::vector<Eigen::Matrix<double, 2, 3>>& H_R,
                               const std::vector<Eigen::Matrix2d>& H_L,
                               Eigen::VectorXd* nu,
                               Eigen::MatrixXd* S) {
  const auto m = static_cast<Eigen::Index>(landmarks.size());
  nu->resize(2 * m);
  for (Eigen::Index a = 0; a < m; ++a) {
    const auto ua = static_cast<std::size_t>(a);
    const Eigen::Vector2d h =
        model.Observe(g.x().head<3>(), g.x().segment<2>(3 + 2 * landmarks[ua]));
    nu->segment<2>(2 * a) = model.MeasurementDifference(z[ua], h);
  }
  *S = g.ProjectedCovariance(landmarks, H_R, H_L);
  for (Eigen::Index a = 0; a < m; ++a)
    S->block<2, 2>(2 * a, 2 * a) += R[static_cast<std::size_t>(a)];
}

}  // namespace fullslam
