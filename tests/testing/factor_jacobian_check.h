// ExpectJacobiansMatchNumeric(factor, graph): the back end's Ceres cost
// function for `factor`, evaluated at the graph's values, has Jacobians
// that, taken through each block's PlusJacobian, match central differences
// of its residual along x ⊞ ±h·eᵢ (as GTSAM's EXPECT_CORRECT_FACTOR_JACOBIANS
// or Ceres's GradientChecker). Needs the private backend headers.
#ifndef FULLSLAM_TESTS_TESTING_FACTOR_JACOBIAN_CHECK_H_
#define FULLSLAM_TESTS_TESTING_FACTOR_JACOBIAN_CHECK_H_

#include <memory>
#include <vector>

#include <gtest/gtest.h>

#include "backend/cost_functions.h"
#include "backend/manifolds.h"
#include "testing/numeric_jacobian.h"

namespace fullslam::testing {

inline ::testing::AssertionResult JacobiansMatchNumeric(const Factor& factor, const Graph& graph) {
  auto cost = internal::MakeCostFunction(factor, graph);
  std::vector<std::vector<double>> values;
  std::vector<std::unique_ptr<ceres::Manifold>> manifolds;
  for (int slot = 0; slot < factor.num_keys(); ++slot) {
    const Variable& v = graph.variable(factor.keys[static_cast<std::size_t>(slot)]);
    values.emplace_back(v.value.begin(), v.value.begin() + AmbientSize(v.type));
    if (v.type == VariableType::kPose2) {
      manifolds.push_back(std::make_unique<internal::Pose2Manifold>());
    } else if (v.type == VariableType::kPose3) {
      manifolds.push_back(std::make_unique<internal::Pose3Manifold>());
    } else {
      manifolds.push_back(
          std::make_unique<ceres::EuclideanManifold<ceres::DYNAMIC>>(AmbientSize(v.type)));
    }
  }
  const int residuals = cost->num_residuals();
  auto evaluate = [&](const std::vector<std::vector<double>>& x,
                      Eigen::VectorXd* r,
                      std::vector<Eigen::MatrixXd>* jacobians) {
    std::vector<const double*> params;
    for (const auto& block : x) params.push_back(block.data());
    r->resize(residuals);
    std::vector<std::vector<double>> storage;
    std::vector<double*> jac_ptrs;
    if (jacobians != nullptr) {
      for (const auto& block : x)
        storage.emplace_back(static_cast<std::size_t>(residuals) * block.size());
      for (auto& s : storage) jac_ptrs.push_back(s.data());
    }
    cost->Evaluate(params.data(), r->data(), jacobians != nullptr ? jac_ptrs.data() : nullptr);
    if (jacobians != nullptr) {
      for (std::size_t k = 0; k < x.size(); ++k) {
        jacobians->push_back(
            Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
                storage[k].data(), residuals, static_cast<Eigen::Index>(x[k].size())));
      }
    }
  };
  Eigen::VectorXd r0;
  std::vector<Eigen::MatrixXd> ambient;
  evaluate(values, &r0, &ambient);
  for (std::size_t k = 0; k < values.size(); ++k) {
    const int tangent = manifolds[k]->TangentSize();
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> plus(
        manifolds[k]->AmbientSize(), tangent);
    manifolds[k]->PlusJacobian(values[k].data(), plus.data());
    const Eigen::MatrixXd analytic = ambient[k] * plus;
    const Eigen::MatrixXd numeric = NumericJacobian(
        [&](const Eigen::VectorXd& delta) {
          auto x = values;
          manifolds[k]->Plus(values[k].data(), delta.data(), x[k].data());
          Eigen::VectorXd r;
          evaluate(x, &r, nullptr);
          return r;
        },
        tangent);
    auto result = MatricesNear(analytic, numeric, JacobianTolerance());
    if (!result) return result << "\n(" << ToString(factor.type) << ", block " << k << ")";
  }
  return ::testing::AssertionSuccess();
}

}  // namespace fullslam::testing

#endif  // FULLSLAM_TESTS_TESTING_FACTOR_JACOBIAN_CHECK_H_
