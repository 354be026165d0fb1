// What a g2o line may hold, as one rule set for the reader (graph_reader.cc)
// and the writer (graph_writer.cc): the writer refuses, before writing a
// line, any graph whose file its own reader would refuse.
#ifndef FULLSLAM_SRC_IO_GRAPH_RULES_H_
#define FULLSLAM_SRC_IO_GRAPH_RULES_H_

#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "fullslam/graph/graph.h"

namespace fullslam::internal {

// PARAMS_SE3OFFSET ids (Factor::offset_id is an int): small, non-negative.
constexpr Key kMaxSe3OffsetId = 1000000;
inline bool IsValidSe3OffsetId(Key id) { return id >= 0 && id <= kMaxSe3OffsetId; }

// An information (or covariance) matrix the solver can use: finite,
// symmetric positive definite (Cholesky succeeds) with a positive diagonal.
template <typename Matrix>
bool IsPositiveDefinite(const Matrix& m) {
  if (!m.allFinite()) return false;
  Eigen::LLT<Eigen::MatrixXd> llt(m);
  return llt.info() == Eigen::Success && m.diagonal().minCoeff() > 0.0;
}

// A quaternion the reader can normalise: a finite, non-zero norm.
inline bool IsUsableQuaternionNorm(double norm) { return norm > 1e-12 && std::isfinite(norm); }

// An edge of two same-kind variables from one to itself constrains nothing
// (its error is a constant). Pose–point edges may share an id before the
// reader moves point ids to their own space, so they are not self-edges.
inline bool IsSelfEdge(const Factor& f) {
  const bool same_kind = f.type == FactorType::kBetweenPose2 ||
                         f.type == FactorType::kBetweenPose3 ||
                         f.type == FactorType::kBetweenPoint2;
  return same_kind && f.keys[0] == f.keys[1];
}

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_IO_GRAPH_RULES_H_
