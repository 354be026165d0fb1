// The selected inverse against a dense inverse, on every entry of H's
// pattern (which the selected inverse must hold).
#include "backend/selected_inverse.h"

#include <random>

#include <gtest/gtest.h>
#include <Eigen/Dense>

namespace fullslam::internal {
namespace {

// An entry stored in H with the value 0 (a Jacobian block that happens to
// vanish, as on M3500) is on L's pattern: its inverse entry must still be
// computed, not left at 0. Every off-pattern entry comes from Column().
TEST(SelectedInverse, StoredZerosAreComputedAndColumnsFillTheRest) {
  Eigen::MatrixXd dense(4, 4);
  dense << 4, 0, 1, 0,  //
      0, 3, 1, 0,       //
      1, 1, 5, 1,       //
      0, 0, 1, 2;
  std::vector<Eigen::Triplet<double>> entries;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) entries.emplace_back(r, c, dense(r, c));  // (0,1) stored as 0.
  }
  entries.emplace_back(3, 3, 2.0);
  entries.emplace_back(2, 3, 1.0);
  entries.emplace_back(3, 2, 1.0);
  Eigen::SparseMatrix<double> H(4, 4);
  H.setFromTriplets(entries.begin(), entries.end());
  SelectedInverse inverse;
  ASSERT_TRUE(inverse.Compute(H));
  const Eigen::MatrixXd reference = dense.inverse();
  const auto z = inverse.Get(0, 1);
  ASSERT_TRUE(z.has_value());
  EXPECT_NEAR(*z, reference(0, 1), 1e-14);
  EXPECT_NE(*z, 0.0);
  for (int c = 0; c < 4; ++c) EXPECT_LT((inverse.Column(c) - reference.col(c)).norm(), 1e-14);
}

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
