// The storage growth shared by the dense online filters (EkfSlam,
// DenseGaussian): a square covariance buffer whose active block grows by
// doubling, so once the state has grown no step allocates.
// Thread-safety: a pure function of its arguments.
#ifndef FULLSLAM_SRC_EKF_GROW_COVARIANCE_H_
#define FULLSLAM_SRC_EKF_GROW_COVARIANCE_H_

#include <algorithm>

#include <Eigen/Core>

namespace fullslam::internal {

// Grows P (capacity × capacity) to hold `dim` when it cannot, keeping its
// top-left `active` × `active` block; returns the capacity (unchanged when
// it already fits): at least dim, twice the old one and 16.
inline int GrowCovariance(int dim, int active, Eigen::MatrixXd* P) {
  const auto capacity = static_cast<int>(P->rows());
  if (dim <= capacity) return capacity;
  const int grown = std::max({dim, 2 * capacity, 16});
  Eigen::MatrixXd bigger = Eigen::MatrixXd::Zero(grown, grown);
  const int kept = std::min(active, capacity);
  bigger.topLeftCorner(kept, kept) = P->topLeftCorner(kept, kept);
  P->swap(bigger);
  return grown;
}

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_EKF_GROW_COVARIANCE_H_
