#include "estimators/unscented.h"

#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

namespace fullslam::internal {

SigmaPoints MakeSigmaPoints(const Eigen::VectorXd& mean,
                            const Eigen::MatrixXd& cov,
                            const UnscentedParameters& parameters) {
  const auto d = mean.size();
  const auto n = static_cast<double>(d);
  const double lambda = parameters.alpha * parameters.alpha * (n + parameters.kappa) - n;
  Eigen::MatrixXd root;
  const Eigen::LLT<Eigen::MatrixXd> llt(cov);
  if (llt.info() == Eigen::Success) {
    root = llt.matrixL();
  } else {
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
    root = eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
  }
  root *= std::sqrt(n + lambda);
  SigmaPoints s;
  s.deviations = Eigen::MatrixXd::Zero(d, 2 * d + 1);
  s.deviations.middleCols(1, d) = root;
  s.deviations.rightCols(d) = -root;
  s.points = s.deviations.colwise() + mean;
  s.wm = Eigen::VectorXd::Constant(2 * d + 1, 0.5 / (n + lambda));
  s.wc = s.wm;
  s.wm[0] = lambda / (n + lambda);
  s.wc[0] = s.wm[0] + 1.0 - parameters.alpha * parameters.alpha + parameters.beta;
  return s;
}

}  // namespace fullslam::internal
