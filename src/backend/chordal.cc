// InitializeChordal (initialization.h): rotations by linear least squares
// (2D headings unwrapped against the odometry tree, as LAGO; 3D the chordal
// relaxation then a projection onto SO(3)), then translations by linear
// least squares. Eigen's sparse LDLᵀ solves the normal equations; the
// problems are small (one unknown per pose for the 2D headings, three with
// three right-hand sides for the 3D rotations, two or three for the
// translations).
#include <algorithm>
#include <cmath>
#include <unordered_map>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/SparseCholesky>
#include <boost/math/distributions/chi_squared.hpp>

#include "backend/outliers.h"
#include "backend/propagate.h"
#include "fullslam/backend/initialization.h"
#include "fullslam/geometry/angle.h"

namespace fullslam {
namespace {

// Every chordal system has one shape: per edge, rows x_b − M x_a ≈ z with
// weight W, over variables of D unknowns and R right-hand sides (2D
// headings: D = R = 1, M = 1; translations: M = I; 3D rotation rows: D = R
// = 3, M = Zᵀ). Fixed sizes throughout: no allocation per edge or product
// (an edge of dynamic matrices cost five, and the page faults of their
// memory were a fifth of a small dataset's whole run).
template <int D, int R>
struct EdgeRows {
  using Square = Eigen::Matrix<double, D, D>;
  using Value = Eigen::Matrix<double, D, R>;
  std::size_t a = 0, b = 0;  // The variables (pose indices).
  Square M;
  Value z;
  Square W;
  bool loop = false;  // A loop closure (odometry is always trusted).
};

// Σ tr(rᵀ W r), r = x_b − M x_a − z, over the edges; some variables held at
// given values.
template <int D, int R>
class LinearLeastSquares {
 public:
  using Edge = EdgeRows<D, R>;
  using Value = typename Edge::Value;
  using Square = typename Edge::Square;

  LinearLeastSquares(const std::vector<char>& fixed, const std::vector<Value>& values)
      : fixed_(fixed), values_(values) {
    free_index_.assign(fixed_.size(), -1);
    for (std::size_t i = 0; i < fixed_.size(); ++i) {
      if (!fixed_[i]) free_index_[i] = num_free_++;
    }
    g_ = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(num_free_) * D, R);
  }

  void Reserve(std::size_t edges) { triplets_.reserve(edges * 4 * D * D); }

  void Add(const Edge& e, double weight) {
    const Square W = weight * e.W;
    const Square minus_m = -e.M;
    // The held variables' parts move to the right-hand side.
    Value c = e.z;
    if (fixed_[e.a]) c -= minus_m * values_[e.a];
    if (fixed_[e.b]) c -= values_[e.b];
    const int a = fixed_[e.a] ? -1 : free_index_[e.a];
    const int b = fixed_[e.b] ? -1 : free_index_[e.b];
    const Square at_w = minus_m.transpose() * W;
    if (a >= 0) {
      g_.template middleRows<D>(static_cast<Eigen::Index>(a) * D) += at_w * c;
      AddBlock(a, a, at_w * minus_m);
      if (b >= 0) AddBlock(a, b, at_w);
    }
    if (b >= 0) {
      g_.template middleRows<D>(static_cast<Eigen::Index>(b) * D) += W * c;
      if (a >= 0) AddBlock(b, a, W * minus_m);
      AddBlock(b, b, W);
    }
  }

  // The solution per variable (fixed ones keep their values); false when
  // the system is singular (a part without a fixed variable).
  bool Solve(std::vector<Value>* out) const {
    const auto n = static_cast<Eigen::Index>(num_free_) * D;
    *out = values_;
    if (n == 0) return true;
    Eigen::SparseMatrix<double> H(n, n);
    H.setFromTriplets(triplets_.begin(), triplets_.end());
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(H);
    if (ldlt.info() != Eigen::Success) return false;
    const Eigen::MatrixXd x = ldlt.solve(g_);
    if (ldlt.info() != Eigen::Success || !x.allFinite()) return false;
    for (std::size_t i = 0; i < fixed_.size(); ++i) {
      if (!fixed_[i]) {
        (*out)[i] = x.template middleRows<D>(static_cast<Eigen::Index>(free_index_[i]) * D);
      }
    }
    return true;
  }

 private:
  void AddBlock(int row, int column, const Square& block) {
    for (int r = 0; r < D; ++r) {
      for (int c = 0; c < D; ++c) {
        if (block(r, c) != 0.0) triplets_.emplace_back(row * D + r, column * D + c, block(r, c));
      }
    }
  }

  const std::vector<char>& fixed_;
  // Read for the fixed variables only, so it may be the vector Solve writes.
  const std::vector<Value>& values_;
  std::vector<int> free_index_;
  int num_free_ = 0;
  std::vector<Eigen::Triplet<double>> triplets_;
  Eigen::MatrixXd g_;  // Aᵀ W z of every free variable, R columns.
};

Eigen::Matrix3d ProjectToRotation(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

double ChiSquare99(int dof) { return boost::math::quantile(boost::math::chi_squared(dof), 0.99); }

// A positive weight from an information block (its mean diagonal).
template <class Block>
double ScalarWeight(const Block& block) {
  const double w = block.trace() / static_cast<double>(block.rows());
  return w > 0.0 ? w : 1.0;
}

template <int D, int R>
double EdgeChi2(const EdgeRows<D, R>& e, const std::vector<typename EdgeRows<D, R>::Value>& x) {
  const typename EdgeRows<D, R>::Value r = x[e.b] - e.M * x[e.a] - e.z;
  const typename EdgeRows<D, R>::Value weighted = e.W * r;
  return r.cwiseProduct(weighted).sum();  // tr(rᵀ W r).
}

// Solves the weighted linear least squares over `edges`; with a `schedule`, the
// loop closures' weights follow graduated non-convexity with the truncated
// least-squares cost (outliers.h), bound `cbar2`: on a linear problem every
// round is solved exactly, so GNC's convex start is reached from anywhere.
template <int D, int R>
bool SolveEdges(const std::vector<char>& fixed,
                const std::vector<typename EdgeRows<D, R>::Value>& values,
                const std::vector<EdgeRows<D, R>>& edges,
                const GncSchedule* schedule,
                double cbar2,
                std::vector<typename EdgeRows<D, R>::Value>* out,
                bool project_rotations = false) {
  using Value = typename EdgeRows<D, R>::Value;
  std::vector<double> weight(edges.size(), 1.0);
  auto solve = [&] {
    LinearLeastSquares<D, R> problem(fixed, values);
    problem.Reserve(edges.size());
    for (std::size_t k = 0; k < edges.size(); ++k) {
      if (weight[k] > 0.0) problem.Add(edges[k], weight[k]);
    }
    return problem.Solve(out);
  };
  // Residuals are taken at the projected solution (3D: on SO(3); the
  // relaxation alone can shrink rotations towards 0 and hide outliers).
  std::vector<Value> at;
  auto evaluate_at = [&] {
    at = *out;
    if constexpr (D == 3 && R == 3) {
      if (project_rotations) {
        for (auto& v : at) v = ProjectToRotation(v.transpose()).transpose();
      }
    }
  };
  if (!solve()) return false;
  if (schedule == nullptr) return true;
  evaluate_at();
  double max_ratio = 0.0;
  for (const auto& e : edges) {
    if (e.loop) max_ratio = std::max(max_ratio, EdgeChi2(e, at) / cbar2);
  }
  internal::GncRound gnc(*schedule, max_ratio, /*trusted=*/false);
  while (gnc.Running()) {
    for (std::size_t k = 0; k < edges.size(); ++k) {
      if (edges[k].loop) weight[k] = gnc.Weight(weight[k], EdgeChi2(edges[k], at) / cbar2);
    }
    if (!solve()) return false;
    evaluate_at();
    if (gnc.Settled()) break;
  }
  return true;
}

// The poses' side of a chordal initialisation: which variables are poses,
// which of them stay where they are, and the between factors joining them.
struct ChordalPoses {
  std::vector<Variable>* variables;
  std::vector<std::size_t> poses;  // Variable index of each pose.
  std::vector<char> fixed;         // Per pose.
  struct Edge {
    std::size_t a, b;  // Pose indices.
    const Factor* f;
  };
  std::vector<Edge> edges;
  const GncSchedule* gnc;  // Null: not robust.
};

// 2D: headings (LAGO-style unwrapping against the tree), then translations.
Status ChordalPoses2d(const ChordalPoses& c) {
  std::vector<Variable>& variables = *c.variables;
  const std::vector<std::size_t>& poses = c.poses;
  const std::size_t n = poses.size();
  // Headings: θ_b − θ_a = z_θ + 2πk, k from the tree's headings.
  using Heading = EdgeRows<1, 1>;
  std::vector<Heading::Value> theta(n);
  for (std::size_t p = 0; p < n; ++p) theta[p](0, 0) = variables[poses[p]].value[2];
  std::vector<Heading> rows;
  rows.reserve(c.edges.size());
  for (const ChordalPoses::Edge& e : c.edges) {
    const double z = e.f->measurement[2];
    const double k = std::round((theta[e.b](0, 0) - theta[e.a](0, 0) - z) / (2 * kPi));
    rows.push_back({e.a,
                    e.b,
                    Heading::Square::Identity(),
                    Heading::Value::Constant(z + 2 * kPi * k),
                    Heading::Square::Constant(ScalarWeight(e.f->information.block<1, 1>(2, 2))),
                    e.f->IsLoopClosure()});
  }
  if (!SolveEdges(c.fixed, theta, rows, c.gnc, ChiSquare99(1), &theta)) {
    return Status::SolverFailure("chordal: singular heading system");
  }
  // Translations: t_b − t_a = R(θ_a) z_t, weighted by R Ω_t Rᵀ.
  using Translation = EdgeRows<2, 1>;
  std::vector<Translation::Value> t(n);
  for (std::size_t p = 0; p < n; ++p) {
    t[p] << variables[poses[p]].value[0], variables[poses[p]].value[1];
  }
  std::vector<Translation> translation_rows;
  translation_rows.reserve(c.edges.size());
  for (const ChordalPoses::Edge& e : c.edges) {
    const Eigen::Matrix2d R = Eigen::Rotation2Dd(theta[e.a](0, 0)).toRotationMatrix();
    const Eigen::Vector2d z(e.f->measurement[0], e.f->measurement[1]);
    const Eigen::Matrix2d W = R * e.f->information.topLeftCorner<2, 2>() * R.transpose();
    translation_rows.push_back(
        {e.a, e.b, Eigen::Matrix2d::Identity(), R * z, W, e.f->IsLoopClosure()});
  }
  if (!SolveEdges(c.fixed, t, translation_rows, c.gnc, ChiSquare99(2), &t)) {
    return Status::SolverFailure("chordal: singular translation system");
  }
  for (std::size_t p = 0; p < n; ++p) {
    if (!c.fixed[p]) {
      variables[poses[p]].SetPose2(Pose2(t[p](0, 0), t[p](1, 0), theta[p](0, 0)));
    }
  }
  return Status::Ok();
}

// 3D: the chordal relaxation of the rotations, projected onto SO(3), then
// translations.
Status ChordalPoses3d(const ChordalPoses& c) {
  std::vector<Variable>& variables = *c.variables;
  const std::vector<std::size_t>& poses = c.poses;
  const std::size_t n = poses.size();
  // Rotations: R_b = R_a Z row by row — row k of R_b (as a column, r_bk)
  // equals Zᵀ r_ak: one 3-unknown-per-pose system with the three rows as
  // its right-hand sides (the chordal relaxation of ‖R_b − R_a Z‖²_F with
  // a scalar weight is exactly that, I₃ ⊗ one matrix). Each pose's
  // unknown is Rᵀ (its columns are R's rows).
  using Rotation = EdgeRows<3, 3>;
  std::vector<Rotation::Value> r(n);
  for (std::size_t p = 0; p < n; ++p) {
    r[p] = variables[poses[p]].AsPose3().rotation().toRotationMatrix().transpose();
  }
  std::vector<Rotation> rotation_rows;
  rotation_rows.reserve(c.edges.size());
  for (const ChordalPoses::Edge& e : c.edges) {
    const Eigen::Quaterniond q(
        e.f->measurement[6], e.f->measurement[3], e.f->measurement[4], e.f->measurement[5]);
    const Eigen::Matrix3d Z = q.normalized().toRotationMatrix();
    // The rotation block of g2o's (t, q.vec) error is in half-angle units.
    const double w = ScalarWeight(e.f->information.block<3, 3>(3, 3)) / 4.0;
    // ‖R_b − R_a Z‖²_F ≈ 2‖δθ‖²: half of it weighs like a 3-dof χ².
    rotation_rows.push_back({e.a,
                             e.b,
                             Z.transpose(),
                             Eigen::Matrix3d::Zero(),
                             0.5 * w * Eigen::Matrix3d::Identity(),
                             e.f->IsLoopClosure()});
  }
  if (!SolveEdges(c.fixed, r, rotation_rows, c.gnc, ChiSquare99(3), &r, true)) {
    return Status::SolverFailure("chordal: singular rotation system");
  }
  std::vector<Eigen::Matrix3d> R(n);
  for (std::size_t p = 0; p < n; ++p) {
    R[p] = c.fixed[p] ? variables[poses[p]].AsPose3().rotation().toRotationMatrix()
                      : ProjectToRotation(r[p].transpose());
  }
  using Translation = EdgeRows<3, 1>;
  std::vector<Translation::Value> t(n);
  for (std::size_t p = 0; p < n; ++p) {
    t[p] = Eigen::Vector3d(
        variables[poses[p]].value[0], variables[poses[p]].value[1], variables[poses[p]].value[2]);
  }
  std::vector<Translation> translation_rows;
  translation_rows.reserve(c.edges.size());
  for (const ChordalPoses::Edge& e : c.edges) {
    const Eigen::Vector3d z(e.f->measurement[0], e.f->measurement[1], e.f->measurement[2]);
    const Eigen::Matrix3d W = R[e.a] * e.f->information.topLeftCorner<3, 3>() * R[e.a].transpose();
    translation_rows.push_back(
        {e.a, e.b, Eigen::Matrix3d::Identity(), R[e.a] * z, W, e.f->IsLoopClosure()});
  }
  if (!SolveEdges(c.fixed, t, translation_rows, c.gnc, ChiSquare99(3), &t)) {
    return Status::SolverFailure("chordal: singular translation system");
  }
  for (std::size_t p = 0; p < n; ++p) {
    if (!c.fixed[p]) {
      variables[poses[p]].SetPose3(Pose3(Eigen::Quaterniond(R[p]), Eigen::Vector3d(t[p])));
    }
  }
  return Status::Ok();
}

// Landmarks from their first observation by a pose, at the new poses.
void PlaceLandmarksFromPoses(Graph* graph) {
  auto& variables = graph->mutable_variables();
  std::vector<char> placed(variables.size(), 0);
  std::unordered_map<Key, std::size_t> index;
  for (std::size_t i = 0; i < variables.size(); ++i) index.emplace(variables[i].id, i);
  Graph& g = *graph;
  for (const Factor& f : g.factors()) {
    if (!f.enabled || f.num_keys() != 2 || f.type == FactorType::kBetweenPose2 ||
        f.type == FactorType::kBetweenPose3 || f.type == FactorType::kBetweenPoint2) {
      continue;
    }
    const std::size_t j = index.at(f.keys[1]);
    if (placed[j] || variables[j].fixed) continue;
    Variable moved = variables[j];
    if (internal::Propagate(f, g, variables[index.at(f.keys[0])], &moved)) {
      variables[j] = moved;
      placed[j] = 1;
    }
  }
}

}  // namespace

Status InitializeChordal(Graph* graph,
                         const std::vector<Key>& roots,
                         bool robust,
                         const GncSchedule& schedule) {
  // Headings for unwrapping, values for parts the roots do not reach, and
  // every pose a part grows from: the odometry-first spanning tree.
  std::vector<Key> all_roots;
  // Robust: over odometry first, so that false loops do not set the
  // headings the measured ones are unwrapped against.
  InitializeSpanningTree(graph, roots, robust, &all_roots);
  ChordalPoses c{&graph->mutable_variables(), {}, {}, {}, robust ? &schedule : nullptr};
  auto& variables = *c.variables;
  std::unordered_map<Key, std::size_t> pose_index;
  bool is_3d = false, is_2d = false;
  for (std::size_t i = 0; i < variables.size(); ++i) {
    if (!IsPose(variables[i].type)) continue;
    pose_index.emplace(variables[i].id, c.poses.size());
    c.poses.push_back(i);
    (variables[i].type == VariableType::kPose3 ? is_3d : is_2d) = true;
  }
  if (c.poses.empty()) return Status::Ok();
  if (is_2d && is_3d) return Status::InvalidArgument("chordal: the graph mixes 2D and 3D poses");
  c.fixed.assign(c.poses.size(), 0);
  for (Key r : all_roots) {
    auto it = pose_index.find(r);
    if (it != pose_index.end()) c.fixed[it->second] = 1;
  }
  for (std::size_t p = 0; p < c.poses.size(); ++p) {
    c.fixed[p] = c.fixed[p] || variables[c.poses[p]].fixed;
  }
  for (const Factor& f : graph->factors()) {
    if (!f.enabled) continue;
    if (f.type != FactorType::kBetweenPose2 && f.type != FactorType::kBetweenPose3) continue;
    c.edges.push_back({pose_index.at(f.keys[0]), pose_index.at(f.keys[1]), &f});
  }
  if (Status s = is_2d ? ChordalPoses2d(c) : ChordalPoses3d(c); !s.ok()) return s;
  PlaceLandmarksFromPoses(graph);
  return Status::Ok();
}

}  // namespace fullslam
