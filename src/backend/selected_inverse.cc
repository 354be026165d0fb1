#include "backend/selected_inverse.h"

#include <algorithm>
#include <vector>

namespace fullslam::internal {

bool SelectedInverse::Compute(const Eigen::SparseMatrix<double>& H) {
  return Factorize(H) && SelectAll();
}

bool SelectedInverse::Factorize(const Eigen::SparseMatrix<double>& H) {
  selected_ = false;
  Z_.resize(0, 0);
  ldlt_ = std::make_shared<Ldlt>(H);
  const Ldlt& ldlt = *ldlt_;
  if (ldlt.info() != Eigen::Success) return false;
  const Eigen::VectorXd D = ldlt.vectorD();
  if (!(D.minCoeff() > 0.0)) return false;
  n_ = H.rows();
  permutation_ = ldlt.permutationP().indices();
  // L strictly below the diagonal, column by column.
  L_ = ldlt.matrixL();
  L_.makeCompressed();
  select_cost_ = l_nonzeros_ = 0.0;
  for (Eigen::Index j = 0; j < n_; ++j) {
    double below = 0.0;
    for (Eigen::SparseMatrix<double>::InnerIterator it(L_, j); it; ++it) {
      if (it.row() > j) below += 1.0;
    }
    select_cost_ += below * below;
    l_nonzeros_ += below;
  }
  return true;
}

bool SelectedInverse::SelectAll() {
  const Eigen::Index n = n_;
  const Eigen::VectorXd D = ldlt_->vectorD();
  const Eigen::SparseMatrix<double>& L = L_;
  // Z on the pattern of L plus the diagonal (the diagonal first in each column).
  std::vector<Eigen::Triplet<double>> pattern;
  pattern.reserve(static_cast<std::size_t>(L.nonZeros() + n));
  for (Eigen::Index j = 0; j < n; ++j) {
    pattern.emplace_back(j, j, 0.0);
    for (Eigen::SparseMatrix<double>::InnerIterator it(L, j); it; ++it) {
      if (it.row() > j) pattern.emplace_back(it.row(), j, 0.0);
    }
  }
  Z_.resize(n, n);
  Z_.setFromTriplets(pattern.begin(), pattern.end());
  Z_.makeCompressed();
  const int* outer = Z_.outerIndexPtr();
  const int* inner = Z_.innerIndexPtr();
  double* value = Z_.valuePtr();
  // Position of (r, c), r ≥ c, in Z's storage (binary search of column c).
  auto at = [&](Eigen::Index r, Eigen::Index c) -> double* {
    if (r < c) std::swap(r, c);
    const int* begin = inner + outer[c];
    const int* end = inner + outer[c + 1];
    const int* p = std::lower_bound(begin, end, static_cast<int>(r));
    return p != end && *p == r ? value + (p - inner) : nullptr;
  };
  // Takahashi, columns from the last: with s(j) the rows below j in L(:, j),
  //   Z(i, j) = −Σ_{k∈s(j)} L(k, j) Z(i, k)   (i ∈ s(j)),
  //   Z(j, j) = 1/D(j) − Σ_{k∈s(j)} L(k, j) Z(k, j);
  // s(j) is a clique of the filled pattern, so every Z(i, k) is stored.
  std::vector<Eigen::Index> rows;
  std::vector<double> l;
  for (Eigen::Index j = n - 1; j >= 0; --j) {
    rows.clear();
    l.clear();
    for (Eigen::SparseMatrix<double>::InnerIterator it(L, j); it; ++it) {
      // Structural zeros too: Z must be computed on all of L's pattern, or a
      // stored entry would keep its initial 0.
      if (it.row() > j) {
        rows.push_back(it.row());
        l.push_back(it.value());
      }
    }
    for (std::size_t a = 0; a < rows.size(); ++a) {
      double sum = 0.0;
      for (std::size_t b = 0; b < rows.size(); ++b) {
        const double* z = at(rows[a], rows[b]);
        if (z == nullptr) return false;  // Not a clique: cannot happen for a Cholesky pattern.
        sum += l[b] * *z;
      }
      *at(rows[a], j) = -sum;
    }
    double diagonal = 1.0 / D[j];
    for (std::size_t b = 0; b < rows.size(); ++b) diagonal -= l[b] * *at(rows[b], j);
    *at(j, j) = diagonal;
  }
  L_ = Eigen::SparseMatrix<double>();  // Z holds its pattern now.
  selected_ = true;
  return true;
}

Eigen::VectorXd SelectedInverse::Column(Eigen::Index c) const {
  Eigen::VectorXd e = Eigen::VectorXd::Zero(n_);
  e[c] = 1.0;
  return ldlt_->solve(e);
}

std::optional<double> SelectedInverse::Get(Eigen::Index r, Eigen::Index c) const {
  if (!selected_) return std::nullopt;
  Eigen::Index pr = permutation_[r], pc = permutation_[c];
  if (pr < pc) std::swap(pr, pc);
  const int* begin = Z_.innerIndexPtr() + Z_.outerIndexPtr()[pc];
  const int* end = Z_.innerIndexPtr() + Z_.outerIndexPtr()[pc + 1];
  const int* p = std::lower_bound(begin, end, static_cast<int>(pr));
  if (p == end || *p != pr) return std::nullopt;
  return Z_.valuePtr()[p - Z_.innerIndexPtr()];
}

}  // namespace fullslam::internal
