// fullslam/estimators/dense_gaussian.h
//
// A Gaussian N(x, P) over the SLAM state [R, L₁ … Lₙ] (R = (x, y, θ),
// Lᵢ = (x, y)) stored densely and whole (EkfSlam keeps its own, half-stored
// P for speed) — the state of the UKF, the information and the recovered
// covariance of the EIF, the SEIF's exact recovery. What it promises:
//  - storage grows by doubling, so once the state has grown no step
//    allocates on the heap; the active block is dim() × dim();
//  - TransformRobot (a motion: P_RR replaced, P_RM ← F P_RM) and Append (a
//    landmark with P_Lx = J P_Rx) are O(n);
//  - SymmetricDowndate (P ← P − U Uᵀ) is one pass over P, O(n² k) for k
//    columns of U, and keeps P exactly symmetric: (i, j) and (j, i) see the
//    same products in the same order;
//  - Remove is O(n²).
// Thread-safety: none; const methods are safe concurrently while no thread
// modifies it.
#ifndef FULLSLAM_ESTIMATORS_DENSE_GAUSSIAN_H_
#define FULLSLAM_ESTIMATORS_DENSE_GAUSSIAN_H_

#include <vector>

#include <Eigen/Core>

#include "fullslam/estimators/online_estimator.h"
#include "fullslam/estimators/slam_model.h"

namespace fullslam {

class DenseGaussian {
 public:
  DenseGaussian(const Eigen::Vector3d& robot, const Eigen::Matrix3d& P_RR);

  int dim() const { return dim_; }
  int num_landmarks() const { return (dim_ - 3) / 2; }
  // Storage of capacity × capacity (x: capacity); only the first dim() rows
  // and columns are the state.
  Eigen::VectorXd& x() { return x_; }
  const Eigen::VectorXd& x() const { return x_; }
  Eigen::MatrixXd& P() { return P_; }
  const Eigen::MatrixXd& P() const { return P_; }
  int capacity() const { return static_cast<int>(P_.rows()); }
  // Makes room for a state of `dim` (capacity at least doubles when it grows).
  void Reserve(int dim);

  // A motion: P_RR ← P_RR_new (symmetrised), P_RM ← F P_RM and its mirror.
  void TransformRobot(const Eigen::Matrix3d& F, const Eigen::Matrix3d& P_RR_new);
  // Appends landmark l with P_Lx = J P_Rx and P_LL (symmetrised); returns its index.
  int Append(const Eigen::Vector2d& l,
             const Eigen::Matrix<double, 2, 3>& J,
             const Eigen::Matrix2d& P_LL);
  // P ← P − U Uᵀ over the active block (U: dim() rows).
  void SymmetricDowndate(const Eigen::Ref<const Eigen::MatrixXd>& U);
  // Removes landmark `index`; the later ones shift down by one.
  void Remove(int index);

  // The state indices of [R (optional), L_j for j in `landmarks`], in order.
  std::vector<int> Indices(const std::vector<int>& landmarks, bool with_robot) const;
  // P restricted to `indices` (rows and columns).
  Eigen::MatrixXd Gather(const std::vector<int>& indices) const;

  // H P Hᵀ for H = [H_R at the robot, H_L at `landmark`] (2×2, no noise).
  Eigen::Matrix2d ProjectedCovariance(int landmark,
                                      const Eigen::Matrix<double, 2, 3>& H_R,
                                      const Eigen::Matrix2d& H_L) const;
  // The same for several observations, S_ab = H_a P H_bᵀ (2m × 2m): O(m²).
  Eigen::MatrixXd ProjectedCovariance(const std::vector<int>& landmarks,
                                      const std::vector<Eigen::Matrix<double, 2, 3>>& H_R,
                                      const std::vector<Eigen::Matrix2d>& H_L) const;

  // True when x, the robot's rows of P, the newest landmark's rows and P's
  // diagonal are finite: O(n). Every step writes the robot's rows
  // (prediction) or the diagonal (a downdate carries any non-finite entry of
  // U onto it; insertion writes the new landmark's rows and diagonal), so a
  // non-finite step is caught without an O(n²) scan of P.
  bool IsFinite() const;
  // Largest |P(i,j) − P(j,i)|, for tests.
  double Asymmetry() const;

 private:
  int dim_ = 3;
  Eigen::VectorXd x_;
  Eigen::MatrixXd P_;
};

// The innovation of z against `landmark` under N(x, P): ν = z ⊟ h(x̂), S =
// H P Hᵀ + R with the given Jacobians.
OnlineEstimator::Innovation LinearizedInnovation(const DenseGaussian& g,
                                                 const SlamModel& model,
                                                 int landmark,
                                                 const Eigen::Vector2d& z,
                                                 const Eigen::Matrix2d& R,
                                                 const Eigen::Matrix<double, 2, 3>& H_R,
                                                 const Eigen::Matrix2d& H_L);
// The same for several pairs: ν stacked and S (2m × 2m).
void LinearizedJointInnovation(const DenseGaussian& g,
                               const SlamModel& model,
                               const std::vector<int>& landmarks,
                               const std::vector<Eigen::Vector2d>& z,
                               const std::vector<Eigen::Matrix2d>& R,
                               const std::vector<Eigen::Matrix<double, 2, 3>>& H_R,
                               const std::vector<Eigen::Matrix2d>& H_L,
                               Eigen::VectorXd* nu,
                               Eigen::MatrixXd* S);

}  // namespace fullslam

#endif  // FULLSLAM_ESTIMATORS_DENSE_GAUSSIAN_H_
