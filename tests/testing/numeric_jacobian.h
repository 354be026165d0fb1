// Numeric Jacobians for the tests: central differences along x ⊞ ±h·eᵢ,
// tolerances that scale with √ε (docs/design.md, "Code style and checks", Tests).
#ifndef FULLSLAM_TESTS_TESTING_NUMERIC_JACOBIAN_H_
#define FULLSLAM_TESTS_TESTING_NUMERIC_JACOBIAN_H_

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>
#include <Eigen/Core>

namespace fullslam::testing {

// A step of ε^(1/3) balances truncation and rounding for central differences.
inline double NumericStep() { return std::cbrt(std::numeric_limits<double>::epsilon()); }
// Agreement expected between analytic and central-difference Jacobians.
inline double JacobianTolerance() {
  return 1e3 * std::sqrt(std::numeric_limits<double>::epsilon());
}

// J(:, i) = (f(+h eᵢ) − f(−h eᵢ)) / 2h for f: tangent perturbation → error.
template <typename F>
Eigen::MatrixXd NumericJacobian(F&& f, int tangent_dim) {
  const double h = NumericStep();
  const Eigen::VectorXd f0 = f(Eigen::VectorXd::Zero(tangent_dim));
  Eigen::MatrixXd J(f0.size(), tangent_dim);
  for (int i = 0; i < tangent_dim; ++i) {
    Eigen::VectorXd d = Eigen::VectorXd::Zero(tangent_dim);
    d[i] = h;
    const Eigen::VectorXd plus = f(d);
    d[i] = -h;
    const Eigen::VectorXd minus = f(d);
    J.col(i) = (plus - minus) / (2 * h);
  }
  return J;
}

// Relative (to max(1, ‖expected‖∞)) element-wise comparison.
inline ::testing::AssertionResult MatricesNear(const Eigen::MatrixXd& actual,
                                               const Eigen::MatrixXd& expected,
                                               double tolerance) {
  if (actual.rows() != expected.rows() || actual.cols() != expected.cols()) {
    return ::testing::AssertionFailure() << "size " << actual.rows() << "x" << actual.cols()
                                         << " vs " << expected.rows() << "x" << expected.cols();
  }
  const double scale = std::max(1.0, expected.cwiseAbs().maxCoeff());
  const double error = (actual - expected).cwiseAbs().maxCoeff();
  if (error <= tolerance * scale) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << "max difference " << error << " > " << tolerance * scale << "\nactual:\n"
         << actual << "\nexpected:\n"
         << expected;
}

// Deterministic random numbers for the tests (fixed seeds only).
class TestRng {
 public:
  explicit TestRng(unsigned seed = 1) : engine_(seed) {}
  double Uniform(double lo, double hi) {
    return std::uniform_real_distribution<double>(lo, hi)(engine_);
  }

 private:
  std::mt19937 engine_;
};

}  // namespace fullslam::testing

#endif  // FULLSLAM_TESTS_TESTING_NUMERIC_JACOBIAN_H_
