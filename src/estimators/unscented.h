// The scaled unscented transform (Julier & Uhlmann 2004; Wan & van der
// Merwe 2000): 2d + 1 sigma points of N(m, C) in d dimensions and their
// weights. Internal to the estimators (UkfSlam).
#ifndef FULLSLAM_SRC_ESTIMATORS_UNSCENTED_H_
#define FULLSLAM_SRC_ESTIMATORS_UNSCENTED_H_

#include <Eigen/Core>

namespace fullslam::internal {

struct UnscentedParameters {
  double alpha = 1.0;
  double beta = 2.0;
  double kappa = 0.0;
};

struct SigmaPoints {
  Eigen::MatrixXd points;      // d × (2d + 1): m, then m ± √(d + λ) Lᵢ.
  Eigen::MatrixXd deviations;  // points − m, exactly (no angle wrapping).
  Eigen::VectorXd wm, wc;      // Mean and covariance weights.
};

// Sigma points of N(mean, cov). cov must be positive semi-definite; its
// square root is a Cholesky factor, or from the eigen-decomposition when the
// factorisation fails (a semi-definite cov).
SigmaPoints MakeSigmaPoints(const Eigen::VectorXd& mean,
                            const Eigen::MatrixXd& cov,
                            const UnscentedParameters& parameters);

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_ESTIMATORS_UNSCENTED_H_
