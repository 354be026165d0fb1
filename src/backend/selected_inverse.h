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
  // Factorises H (only its lower triangle is read); false when H is not
  // positive definite.
  bool Compute(const Eigen::SparseMatrix<double>& H);
  // (H⁻¹)(r, c); nullopt when (r, c) is outside the computed pattern.
  std::optional<double> Get(Eigen::Index r, Eigen::Index c) const;
  // Column c of H⁻¹, whole (one solve).
  Eigen::VectorXd Column(Eigen::Index c) const;

 private:
  using Ldlt =
      Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::AMDOrdering<int>>;
  std::shared_ptr<Ldlt> ldlt_;
  Eigen::SparseMatrix<double> Z_;  // Lower triangle of P H⁻¹ Pᵀ, on L's pattern.
  Eigen::VectorXi permutation_;    // Original index → permuted index.
};

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_BACKEND_SELECTED_INVERSE_H_
