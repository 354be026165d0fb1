// InitializeChordal (initialization.h): rotations by linear least squares
// (2D headings unwrapped against the odometry tree, as LAGO; 3D the chordal
// relaxation then a projection onto SO(3)), then translations by linear
// least squares. Eigen's sparse LDLᵀ solves the normal equations; the
// problems are small (one unknown per pose for the 2D headings, three with
// three right-hand sides for the 3D rotations, two or three for the
// translations).
#include <cmath>
#include <functional>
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

// Σ tr((A X − B)ᵀ W (A X − B)) over blocks of rows; variables X of `dim`
// rows and m columns each (m right-hand sides sharing one matrix: the 3D
// rotation rows), some held at given values.
class LinearLeastSquares {
 public:
  LinearLeastSquares(int dim, std::vector<char> fixed, std::vector<Eigen::MatrixXd> values)
      : dim_(dim), fixed_(std::move(fixed)), values_(std::move(values)) {
    free_index_.assign(fixed_.size(), -1);
    for (std::size_t i = 0; i < fixed_.size(); ++i) {
      if (!fixed_[i]) free_index_[i] = num_free_++;
    }
    const Eigen::Index columns = values_.empty() ? 1 : values_.front().cols();
    g_ = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(num_free_) * dim_, columns);
  }

  // Rows Σ_k A_k X_k = B with weight W.
  void Add(const std::vector<std::pair<std::size_t, Eigen::MatrixXd>>& terms,
           Eigen::MatrixXd b,
           const Eigen::MatrixXd& W) {
    std::vector<std::pair<int, const Eigen::MatrixXd*>> free;
    for (const auto& [v, A] : terms) {
      if (fixed_[v]) {
        b -= A * values_[v];
      } else {
        free.emplace_back(free_index_[v], &A);
      }
    }
    for (const auto& [ri, Ai] : free) {
      g_.middleRows(static_cast<Eigen::Index>(ri) * dim_, dim_) += Ai->transpose() * W * b;
      for (const auto& [ci, Aj] : free) {
        const Eigen::MatrixXd block = Ai->transpose() * W * *Aj;
        for (int r = 0; r < dim_; ++r) {
          for (int c = 0; c < dim_; ++c) {
            if (block(r, c) != 0.0)
              triplets_.emplace_back(ri * dim_ + r, ci * dim_ + c, block(r, c));
          }
        }
      }
    }
  }

  // The solution per variable (fixed ones keep their values); false when
  // the system is singular (a part without a fixed variable).
  bool Solve(std::vector<Eigen::MatrixXd>* out) const {
    const auto n = static_cast<Eigen::Index>(num_free_) * dim_;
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
        (*out)[i] = x.middleRows(static_cast<Eigen::Index>(free_index_[i]) * dim_, dim_);
      }
    }
    return true;
  }

 private:
  int dim_;
  std::vector<char> fixed_;
  std::vector<Eigen::MatrixXd> values_;
  std::vector<int> free_index_;
  int num_free_ = 0;
  std::vector<Eigen::Triplet<double>> triplets_;
  Eigen::MatrixXd g_;
};

Eigen::Matrix3d ProjectToRotation(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

double ChiSquare99(int dof) { return boost::math::quantile(boost::math::chi_squared(dof), 0.99); }

// A positive weight from an information block (its mean diagonal).
double ScalarWeight(const Eigen::MatrixXd& block) {
  const double w = block.trace() / static_cast<double>(block.rows());
  return w > 0.0 ? w : 1.0;
}

// One edge's rows of a linear problem: Σ_k A_k x_k ≈ b with weight W.
struct EdgeRows {
  std::vector<std::pair<std::size_t, Eigen::MatrixXd>> terms;
  Eigen::MatrixXd b;  // One column per right-hand side.
  Eigen::MatrixXd W;
  bool loop = false;  // A loop closure (odometry is always trusted).
};

double EdgeChi2(const EdgeRows& e, const std::vector<Eigen::MatrixXd>& x) {
  Eigen::MatrixXd r = -e.b;
  for (const auto& [v, A] : e.terms) r += A * x[v];
  return (r.transpose() * e.W * r).trace();
}

// Solves the weighted linear least squares over `edges`; with a `schedule`, the
// loop closures' weights follow graduated non-convexity with the truncated
// least-squares cost (outliers.h), bound `cbar2`: on a linear problem every
// round is solved exactly, so GNC's convex start is reached from anywhere.
bool SolveEdges(int dim,
                const std::vector<char>& fixed,
                const std::vector<Eigen::MatrixXd>& values,
                const std::vector<EdgeRows>& edges,
                const GncSchedule* schedule,
                double cbar2,
                std::vector<Eigen::MatrixXd>* out,
                const std::function<Eigen::MatrixXd(const Eigen::MatrixXd&)>& project = {}) {
  std::vector<double> weight(edges.size(), 1.0);
  auto solve = [&] {
    LinearLeastSquares problem(dim, fixed, values);
    for (std::size_t k = 0; k < edges.size(); ++k) {
      if (weight[k] > 0.0) problem.Add(edges[k].terms, edges[k].b, weight[k] * edges[k].W);
    }
    return problem.Solve(out);
  };
  // Residuals are taken at the projected solution (3D: on SO(3); the
  // relaxation alone can shrink rotations towards 0 and hide outliers).
  std::vector<Eigen::MatrixXd> at;
  auto evaluate_at = [&] {
    at = *out;
    if (project) {
      for (auto& v : at) v = project(v);
    }
  };
  if (!solve()) return false;
  if (schedule == nullptr) return true;
  evaluate_at();
  double max_ratio = 0.0;
  for (const EdgeRows& e : edges) {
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
  const std::vector<char>& fixed = c.fixed;
  const GncSchedule* gnc = c.gnc;
  const auto& edges = c.edges;
  const std::size_t n = poses.size();
  // Headings: θ_b − θ_a = z_θ + 2πk, k from the tree's headings.
  std::vector<Eigen::MatrixXd> theta(n, Eigen::MatrixXd(1, 1));
  for (std::size_t p = 0; p < n; ++p) theta[p](0, 0) = variables[poses[p]].value[2];
  const Eigen::MatrixXd minus = -Eigen::MatrixXd::Identity(1, 1);
  const Eigen::MatrixXd plus = Eigen::MatrixXd::Identity(1, 1);
  std::vector<EdgeRows> rows;
  for (const ChordalPoses::Edge& e : edges) {
    const double z = e.f->measurement[2];
    const double k = std::round((theta[e.b](0, 0) - theta[e.a](0, 0) - z) / (2 * kPi));
    rows.push_back(
        {{{e.a, minus}, {e.b, plus}},
         Eigen::MatrixXd::Constant(1, 1, z + 2 * kPi * k),
         Eigen::MatrixXd::Constant(1, 1, ScalarWeight(e.f->information.block(2, 2, 1, 1))),
         e.f->IsLoopClosure()});
  }
  if (!SolveEdges(1, fixed, theta, rows, gnc, ChiSquare99(1), &theta)) {
    return Status::SolverFailure("chordal: singular heading system");
  }
  // Translations: t_b − t_a = R(θ_a) z_t, weighted by R Ω_t Rᵀ.
  std::vector<Eigen::MatrixXd> t(n, Eigen::MatrixXd(2, 1));
  for (std::size_t p = 0; p < n; ++p) {
    t[p] << variables[poses[p]].value[0], variables[poses[p]].value[1];
  }
  const Eigen::MatrixXd identity2 = Eigen::Matrix2d::Identity();
  std::vector<EdgeRows> translation_rows;
  for (const ChordalPoses::Edge& e : edges) {
    const Eigen::Matrix2d R = Eigen::Rotation2Dd(theta[e.a](0, 0)).toRotationMatrix();
    const Eigen::Vector2d z(e.f->measurement[0], e.f->measurement[1]);
    const Eigen::Matrix2d W = R * e.f->information.topLeftCorner<2, 2>() * R.transpose();
    translation_rows.push_back(
        {{{e.a, -identity2}, {e.b, identity2}}, R * z, W, e.f->IsLoopClosure()});
  }
  if (!SolveEdges(2, fixed, t, translation_rows, gnc, ChiSquare99(2), &t))
    return Status::SolverFailure("chordal: singular translation system");
  for (std::size_t p = 0; p < n; ++p) {
    if (!fixed[p]) {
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
  const std::vector<char>& fixed = c.fixed;
  const GncSchedule* gnc = c.gnc;
  const auto& edges = c.edges;
  const std::size_t n = poses.size();
  // Rotations: R_b = R_a Z row by row — row k of R_b (as a column, r_bk)
  // equals Zᵀ r_ak: one 3-unknown-per-pose system with the three rows as
  // its right-hand sides (the chordal relaxation of ‖R_b − R_a Z‖²_F with
  // a scalar weight is exactly that, I₃ ⊗ one matrix). Each pose's
  // unknown is Rᵀ (its columns are R's rows).
  std::vector<Eigen::MatrixXd> r(n, Eigen::MatrixXd(3, 3));
  for (std::size_t p = 0; p < n; ++p) {
    r[p] = variables[poses[p]].AsPose3().rotation().toRotationMatrix().transpose();
  }
  const Eigen::MatrixXd identity3 = Eigen::Matrix3d::Identity();
  std::vector<EdgeRows> rotation_rows;
  for (const ChordalPoses::Edge& e : edges) {
    const Eigen::Quaterniond q(
        e.f->measurement[6], e.f->measurement[3], e.f->measurement[4], e.f->measurement[5]);
    const Eigen::Matrix3d Z = q.normalized().toRotationMatrix();
    // The rotation block of g2o's (t, q.vec) error is in half-angle units.
    const double w = ScalarWeight(e.f->information.block(3, 3, 3, 3)) / 4.0;
    // ‖R_b − R_a Z‖²_F ≈ 2‖δθ‖²: half of it weighs like a 3-dof χ².
    rotation_rows.push_back({{{e.a, -Eigen::MatrixXd(Z.transpose())}, {e.b, identity3}},
                             Eigen::MatrixXd::Zero(3, 3),
                             0.5 * w * identity3,
                             e.f->IsLoopClosure()});
  }
  auto to_rotation = [](const Eigen::MatrixXd& v) {
    return Eigen::MatrixXd(ProjectToRotation(Eigen::Matrix3d(v.transpose())).transpose());
  };
  if (!SolveEdges(3, fixed, r, rotation_rows, gnc, ChiSquare99(3), &r, to_rotation))
    return Status::SolverFailure("chordal: singular rotation system");
  std::vector<Eigen::Matrix3d> R(n);
  for (std::size_t p = 0; p < n; ++p) {
    R[p] = fixed[p] ? variables[poses[p]].AsPose3().rotation().toRotationMatrix()
                    : ProjectToRotation(Eigen::Matrix3d(r[p].transpose()));
  }
  std::vector<Eigen::MatrixXd> t(n, Eigen::MatrixXd(3, 1));
  for (std::size_t p = 0; p < n; ++p) {
    t[p] = Eigen::Vector3d(
        variables[poses[p]].value[0], variables[poses[p]].value[1], variables[poses[p]].value[2]);
  }
  std::vector<EdgeRows> translation_rows;
  for (const ChordalPoses::Edge& e : edges) {
    const Eigen::Vector3d z(e.f->measurement[0], e.f->measurement[1], e.f->measurement[2]);
    const Eigen::Matrix3d W = R[e.a] * e.f->information.topLeftCorner<3, 3>() * R[e.a].transpose();
    translation_rows.push_back(
        {{{e.a, -identity3}, {e.b, identity3}}, R[e.a] * z, W, e.f->IsLoopClosure()});
  }
  if (!SolveEdges(3, fixed, t, translation_rows, gnc, ChiSquare99(3), &t))
    return Status::SolverFailure("chordal: singular translation system");
  for (std::size_t p = 0; p < n; ++p) {
    if (!fixed[p]) {
      variables[poses[p]].SetPose3(Pose3(Eigen::Quaterniond(R[p]), Eigen::Vector3d(t[p].col(0))));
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
