// The selected inverse against a dense inverse, on every entry of H's
// pattern (which the selected inverse must hold).
#include "backend/selected_inverse.h"

#include <random>

#include <gtest/gtest.h>
#include <Eigen/Dense>

namespace fullslam::internal {
namespace {

TEST(SelectedInverse, MatchesTheDenseInverseOnThePatternOfH) {
  for (int n : {1, 7, 60, 300}) {
    std::mt19937 rng(static_cast<unsigned>(n));
    std::uniform_int_distribution<int> pick(0, n - 1);
    std::uniform_real_distribution<double> weight(0.1, 2.0);
    // A graph Laplacian (a chain plus random long edges) plus a diagonal:
    // the shape of a pose graph's information matrix.
    Eigen::MatrixXd dense = Eigen::MatrixXd::Zero(n, n);
    auto edge = [&](int a, int b) {
      if (a == b) return;
      const double w = weight(rng);
      dense(a, a) += w;
      dense(b, b) += w;
      dense(a, b) -= w;
      dense(b, a) -= w;
    };
    for (int i = 1; i < n; ++i) edge(i - 1, i);
    for (int k = 0; k < n / 5; ++k) edge(pick(rng), pick(rng));
    dense.diagonal().array() += 0.05;
    const Eigen::SparseMatrix<double> H = dense.sparseView();
    SelectedInverse inverse;
    ASSERT_TRUE(inverse.Compute(H));
    const Eigen::MatrixXd reference = dense.inverse();
    for (int c = 0; c < n; ++c) {
      for (int r = 0; r < n; ++r) {
        if (dense(r, c) == 0.0) continue;
        const auto z = inverse.Get(r, c);
        ASSERT_TRUE(z.has_value()) << "(" << r << ", " << c << ") of n = " << n;
        EXPECT_NEAR(*z, reference(r, c), 1e-9 * reference.cwiseAbs().maxCoeff());
      }
    }
  }
}

TEST(SelectedInverse, RefusesAMatrixThatIsNotPositiveDefinite) {
  Eigen::MatrixXd dense(2, 2);
  dense << 1, 2, 2, 1;
  SelectedInverse inverse;
  EXPECT_FALSE(inverse.Compute(dense.sparseView()));
}

}  // namespace
}  // namespace fullslam::internal
