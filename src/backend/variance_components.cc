#include "backend/variance_components.h"

#include <algorithm>
#include <array>
#include <random>
#include <string>
#include <unordered_map>
#include <unordered_set>

#include <Eigen/Cholesky>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include "fullslam/backend/optimizer.h"
#include "fullslam/graph/factor_errors.h"

namespace fullslam::internal {
namespace {

using SparseMatrix = Eigen::SparseMatrix<double>;

// The column of each free variable (touched by an enabled factor, not held
// by the gauge or fixed) in the stacked Jacobian.
Result<std::unordered_map<Key, int>> FreeColumns(const Graph& graph, int* size) {
  std::unordered_set<Key> touched;
  for (const Factor& f : graph.factors()) {
    if (!f.enabled) continue;
    for (int slot = 0; slot < f.num_keys(); ++slot) touched.insert(f.key(slot));
  }
  const std::vector<Key> gauge_list = ChooseGauge(graph, {});
  const std::unordered_set<Key> gauge(gauge_list.begin(), gauge_list.end());
  std::unordered_map<Key, int> column;
  *size = 0;
  for (const Variable& v : graph.variables()) {
    if (touched.count(v.id) == 0 || gauge.count(v.id) != 0 || v.fixed) continue;
    if (v.type != VariableType::kPose2 && v.type != VariableType::kPoint2) {
      return Status::InvalidArgument(std::string("variance components: a ") + ToString(v.type) +
                                     " variable is not covered");
    }
    column[v.id] = *size;
    *size += TangentSize(v.type);
  }
  return column;
}

// ∂e/∂(each key's tangent) of the factor at the graph's values.
Status FactorJacobians(const Factor& f, const Graph& graph, std::vector<Eigen::MatrixXd>* J) {
  J->clear();
  const auto& m = f.measurement;
  auto pose = [&](int slot) {
    return graph.variable(f.keys[static_cast<std::size_t>(slot)]).AsPose2();
  };
  auto point = [&](int slot) {
    return graph.variable(f.keys[static_cast<std::size_t>(slot)]).AsPoint2();
  };
  switch (f.type) {
    case FactorType::kBetweenPose2: {
      Eigen::Matrix3d J_i, J_j;
      BetweenPose2Error(pose(0), pose(1), Pose2(m[0], m[1], m[2]), &J_i, &J_j);
      *J = {J_i, J_j};
      return Status::Ok();
    }
    case FactorType::kRangeBearing2:
    case FactorType::kPosePoint2: {
      Eigen::Matrix<double, 2, 3> J_x;
      Eigen::Matrix2d J_l;
      const Eigen::Vector2d z(m[0], m[1]);
      if (f.type == FactorType::kRangeBearing2) {
        RangeBearingError(pose(0), point(1), z, &J_x, &J_l);
      } else {
        PosePoint2Error(pose(0), point(1), z, &J_x, &J_l);
      }
      *J = {J_x, J_l};
      return Status::Ok();
    }
    case FactorType::kBetweenPoint2:
      *J = {-Eigen::Matrix2d::Identity(), Eigen::Matrix2d::Identity()};
      return Status::Ok();
    case FactorType::kPrior:
      if (f.prior_type == VariableType::kPoint2) {
        *J = {Eigen::Matrix2d::Identity()};
        return Status::Ok();
      }
      if (f.prior_type == VariableType::kPose2) {
        Eigen::Matrix3d J_x;
        BetweenPose2Error(Pose2(), pose(0), Pose2(m[0], m[1], m[2]), nullptr, &J_x);
        *J = {J_x};
        return Status::Ok();
      }
      break;
    default:
      break;
  }
  return Status::InvalidArgument(std::string("variance components: a ") + ToString(f.type) +
                                 " factor is not covered");
}

// U with UᵀU = Ω (the transpose of Ω's lower Cholesky factor).
Eigen::MatrixXd Whitener(const Factor& f) {
  const Eigen::MatrixXd omega = f.Information();
  return Eigen::LLT<Eigen::MatrixXd>(omega).matrixL().transpose();
}

// The whitened stacked Jacobian A and the first row of each enabled factor
// (-1 for a disabled one).
Result<SparseMatrix> WhitenedJacobian(const Graph& graph, std::vector<int>* first_row) {
  int columns = 0;
  auto column = FreeColumns(graph, &columns);
  if (!column.ok()) return column.status();
  std::vector<Eigen::Triplet<double>> triplets;
  first_row->assign(graph.factors().size(), -1);
  int rows = 0;
  std::vector<Eigen::MatrixXd> J;
  for (std::size_t k = 0; k < graph.factors().size(); ++k) {
    const Factor& f = graph.factors()[k];
    if (!f.enabled) continue;
    if (Status s = FactorJacobians(f, graph, &J); !s.ok()) return s;
    const Eigen::MatrixXd U = Whitener(f);
    (*first_row)[k] = rows;
    for (int slot = 0; slot < f.num_keys(); ++slot) {
      const auto c = column->find(f.key(slot));
      if (c == column->end()) continue;
      const Eigen::MatrixXd block = U * J[static_cast<std::size_t>(slot)];
      for (int i = 0; i < block.rows(); ++i) {
        for (int j = 0; j < block.cols(); ++j) {
          if (block(i, j) != 0.0) triplets.emplace_back(rows + i, c->second + j, block(i, j));
        }
      }
    }
    rows += f.dim;
  }
  SparseMatrix A(rows, columns);
  A.setFromTriplets(triplets.begin(), triplets.end());
  return A;
}

// Q_c's block of one factor: U (∂Σ/∂v_c) Uᵀ.
struct ComponentQ {
  int row = 0;  // First row of the factor.
  int channel = 0;
  Eigen::MatrixXd Q;
};

std::vector<ComponentQ> ChannelQs(const Graph& graph,
                                  const std::vector<ChannelBlock>& blocks,
                                  const std::vector<int>& first_row) {
  std::vector<ComponentQ> out;
  for (const ChannelBlock& b : blocks) {
    if (first_row[b.factor] < 0) continue;
    const Eigen::MatrixXd U = Whitener(graph.factors()[b.factor]);
    out.push_back({first_row[b.factor], b.channel, U * b.derivative * U.transpose()});
  }
  return out;
}

}  // namespace

Result<VarianceInformation> VarianceComponentInformation(const Graph& graph,
                                                         const std::vector<ChannelBlock>& blocks,
                                                         int probes,
                                                         std::uint64_t seed) {
  std::vector<int> first_row;
  auto A = WhitenedJacobian(graph, &first_row);
  if (!A.ok()) return A.status();
  const SparseMatrix N = SparseMatrix(A->transpose() * *A);
  Eigen::SimplicialLDLT<SparseMatrix, Eigen::Lower, Eigen::AMDOrdering<int>> ldlt(N);
  if (ldlt.info() != Eigen::Success) {
    return Status::SolverFailure("variance components: the information is not positive definite");
  }
  const std::vector<ComponentQ> qs = ChannelQs(graph, blocks, first_row);
  std::array<bool, kVarianceChannels> present{};
  for (const ComponentQ& q : qs) present[static_cast<std::size_t>(q.channel)] = true;
  auto apply_r = [&](const Eigen::VectorXd& z) -> Eigen::VectorXd {
    return z - *A * ldlt.solve(A->transpose() * z);
  };
  auto apply_q = [&](int channel, const Eigen::VectorXd& z) {
    Eigen::VectorXd out = Eigen::VectorXd::Zero(z.size());
    for (const ComponentQ& q : qs) {
      if (q.channel != channel) continue;
      const auto d = q.Q.rows();
      out.segment(q.row, d) += q.Q * z.segment(q.row, d);
    }
    return out;
  };
  std::mt19937_64 rng(seed);
  VarianceInformation sum = VarianceInformation::Zero();
  for (int p = 0; p < probes; ++p) {
    Eigen::VectorXd z(A->rows());
    for (Eigen::Index i = 0; i < z.size(); ++i) z[i] = (rng() & 1U) != 0 ? 1.0 : -1.0;
    const Eigen::VectorXd b = apply_r(z);
    std::array<Eigen::VectorXd, kVarianceChannels> a, qb;
    for (int c = 0; c < kVarianceChannels; ++c) {
      const auto i = static_cast<std::size_t>(c);
      a[i] = present[i] ? apply_r(apply_q(c, z)) : Eigen::VectorXd::Zero(z.size());
      qb[i] = apply_q(c, b);
    }
    for (int c = 0; c < kVarianceChannels; ++c) {
      for (int d = 0; d < kVarianceChannels; ++d) {
        sum(c, d) += qb[static_cast<std::size_t>(c)].dot(a[static_cast<std::size_t>(d)]);
      }
    }
  }
  const VarianceInformation I = 0.5 * sum / double(std::max(probes, 1));
  return VarianceInformation(0.5 * (I + I.transpose()));
}

}  // namespace fullslam::internal
