// Selected entries of the inverse of a sparse symmetric positive definite
// matrix (Takahashi, Fagan & Chin 1973): from H = P⁻¹ L D Lᵀ P⁻ᵀ, the entries
// of H⁻¹ on the pattern of L — which holds every entry of H itself, so every
// block of two variables that share a factor — at about the cost of the
// factorisation, not of one solve per column. Entries off that pattern
// (two variables far apart in the graph) come from a solve per column with
// the same factorisation. The engine's one path to marginal covariances
// (problem.h): Optimizer/Mapper marginals and GNC's verification.
#ifndef FULLSLAM_SRC_BACKEND_SELECTED_INVERSE_H_
#define FULLSLAM_SRC_BACKEND_SELECTED_INVERSE_H_

#include <memory>
#include <optional>

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

namespace fullslam::internal {

class SelectedInverse {
 public:
  // Factorises H (only its lower triangle is read) and computes the
  // selected inverse; false when H is not positive definite.
  bool Compute(const Eigen::SparseMatrix<double>& H);
  // The factorisation alone: Get answers nullopt (every entry by Column)
  // until SelectAll. For callers that need few columns, where the selected
  // inverse would cost more than their solves.
  bool Factorize(const Eigen::SparseMatrix<double>& H);
  // The selected inverse after Factorize; false when the pattern is not a
  // Cholesky pattern (cannot happen).
  bool SelectAll();
  // Estimated multiply-adds of SelectAll (Σ over columns of L of the
  // squared count below the diagonal) and of one Column (the two
  // triangular solves), after Factorize: to choose between them.
  double SelectCost() const { return select_cost_; }
  double ColumnCost() const { return 2.0 * l_nonzeros_ + static_cast<double>(n_); }
  // (H⁻¹)(r, c); nullopt when (r, c) is outside the computed pattern.
  std::optional<double> Get(Eigen::Index r, Eigen::Index c) const;
  // Column c of H⁻¹, whole (one solve).
  Eigen::VectorXd Column(Eigen::Index c) const;

 private:
  using Ldlt =
      Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::AMDOrdering<int>>;
  std::shared_ptr<Ldlt> ldlt_;
  Eigen::SparseMatrix<double> L_;  // Strictly lower factor (Factorize; freed by SelectAll).
  Eigen::Index n_ = 0;
  bool selected_ = false;
  double select_cost_ = 0.0, l_nonzeros_ = 0.0;
  Eigen::SparseMatrix<double> Z_;  // Lower triangle of P H⁻¹ Pᵀ, on L's pattern.
  Eigen::VectorXi permutation_;    // Original index → permuted index.
};

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_BACKEND_SELECTED_INVERSE_H_
