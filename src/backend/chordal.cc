// InitializeChordal (initialization.h): rotations by linear least squares
// (2D headings unwrapped against the odometry tree, as LAGO; 3D the chordal
// relaxation then a projection onto SO(3)), then translations by linear
// least squares. Eigen's sparse LDLᵀ solves the normal equations; the
// problems are small (one or nine unknowns per pose for the rotations,
// two or three for the translations).
#include <cmath>
#include <unordered_map>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/SparseCholesky>

#include "backend/propagate.h"
#include "fullslam/backend/initialization.h"
#include "fullslam/geometry/angle.h"

namespace fullslam {
namespace {

// Σ (A x − b)ᵀ W (A x − b) over blocks of rows; variables of `dim` entries
// each, some held at given values.
class LinearLeastSquares {
 public:
  LinearLeastSquares(int dim, std::vector<char> fixed, std::vector<Eigen::VectorXd> values)
      : dim_(dim), fixed_(std::move(fixed)), values_(std::move(values)) {
    free_index_.assign(fixed_.size(), -1);
    for (std::size_t i = 0; i < fixed_.size(); ++i) {
      if (!fixed_[i]) free_index_[i] = num_free_++;
    }
    g_ = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(num_free_) * dim_);
  }

  // Rows Σ_k A_k x_{v_k} = b with weight W.
  void Add(const std::vector<std::pair<std::size_t, Eigen::MatrixXd>>& terms,
           Eigen::VectorXd b,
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
      g_.segment(static_cast<Eigen::Index>(ri) * dim_, dim_) += Ai->transpose() * W * b;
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
  bool Solve(std::vector<Eigen::VectorXd>* out) const {
    const auto n = static_cast<Eigen::Index>(num_free_) * dim_;
    *out = values_;
    if (n == 0) return true;
    Eigen::SparseMatrix<double> H(n, n);
    H.setFromTriplets(triplets_.begin(), triplets_.end());
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt(H);
    if (ldlt.info() != Eigen::Success) return false;
    const Eigen::VectorXd x = ldlt.solve(g_);
    if (ldlt.info() != Eigen::Success || !x.allFinite()) return false;
    for (std::size_t i = 0; i < fixed_.size(); ++i) {
      if (!fixed_[i]) {
        (*out)[i] = x.segment(static_cast<Eigen::Index>(free_index_[i]) * dim_, dim_);
      }
    }
    return true;
  }

 private:
  int dim_;
  std::vector<char> fixed_;
  std::vector<Eigen::VectorXd> values_;
  std::vector<int> free_index_;
  int num_free_ = 0;
  std::vector<Eigen::Triplet<double>> triplets_;
  Eigen::VectorXd g_;
};

Eigen::Matrix3d ProjectToRotation(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

// A positive weight from an information block (its mean diagonal).
double ScalarWeight(const Eigen::MatrixXd& block) {
  const double w = block.trace() / static_cast<double>(block.rows());
  return w > 0.0 ? w : 1.0;
}

}  // namespace

Status InitializeChordal(Graph* graph, const std::vector<Key>& roots) {
  // Headings for unwrapping, values for parts the roots do not reach, and
  // every pose a part grows from: the odometry-first spanning tree.
  std::vector<Key> all_roots;
  InitializeSpanningTree(graph, roots, false, &all_roots);
  auto& variables = graph->mutable_variables();
  std::vector<std::size_t> poses;
  std::unordered_map<Key, std::size_t> pose_index;
  bool is_3d = false, is_2d = false;
  for (std::size_t i = 0; i < variables.size(); ++i) {
    if (!IsPose(variables[i].type)) continue;
    pose_index.emplace(variables[i].id, poses.size());
    poses.push_back(i);
    (variables[i].type == VariableType::kPose3 ? is_3d : is_2d) = true;
  }
  if (poses.empty()) return Status::Ok();
  if (is_2d && is_3d) return Status::InvalidArgument("chordal: the graph mixes 2D and 3D poses");
  std::vector<char> fixed(poses.size(), 0);
  for (Key r : all_roots) {
    auto it = pose_index.find(r);
    if (it != pose_index.end()) fixed[it->second] = 1;
  }
  for (std::size_t p = 0; p < poses.size(); ++p) fixed[p] = fixed[p] || variables[poses[p]].fixed;
  struct Edge {
    std::size_t a, b;  // Pose indices.
    const Factor* f;
  };
  std::vector<Edge> edges;
  for (const Factor& f : graph->factors()) {
    if (!f.enabled) continue;
    if (f.type != FactorType::kBetweenPose2 && f.type != FactorType::kBetweenPose3) continue;
    edges.push_back({pose_index.at(f.keys[0]), pose_index.at(f.keys[1]), &f});
  }
  const std::size_t n = poses.size();
  if (is_2d) {
    // Headings: θ_b − θ_a = z_θ + 2πk, k from the tree's headings.
    std::vector<Eigen::VectorXd> theta(n, Eigen::VectorXd(1));
    for (std::size_t p = 0; p < n; ++p) theta[p][0] = variables[poses[p]].value[2];
    LinearLeastSquares rotations(1, fixed, theta);
    const Eigen::MatrixXd minus = -Eigen::MatrixXd::Identity(1, 1);
    const Eigen::MatrixXd plus = Eigen::MatrixXd::Identity(1, 1);
    for (const Edge& e : edges) {
      const double z = e.f->measurement[2];
      const double k = std::round((theta[e.b][0] - theta[e.a][0] - z) / (2 * kPi));
      rotations.Add(
          {{e.a, minus}, {e.b, plus}},
          Eigen::VectorXd::Constant(1, z + 2 * kPi * k),
          Eigen::MatrixXd::Constant(1, 1, ScalarWeight(e.f->information.block(2, 2, 1, 1))));
    }
    if (!rotations.Solve(&theta)) return Status::SolverFailure("chordal: singular heading system");
    // Translations: t_b − t_a = R(θ_a) z_t, weighted by R Ω_t Rᵀ.
    std::vector<Eigen::VectorXd> t(n, Eigen::VectorXd(2));
    for (std::size_t p = 0; p < n; ++p) {
      t[p] << variables[poses[p]].value[0], variables[poses[p]].value[1];
    }
    LinearLeastSquares translations(2, fixed, t);
    const Eigen::MatrixXd I2 = Eigen::Matrix2d::Identity();
    for (const Edge& e : edges) {
      const Eigen::Matrix2d R = Eigen::Rotation2Dd(theta[e.a][0]).toRotationMatrix();
      const Eigen::Vector2d z(e.f->measurement[0], e.f->measurement[1]);
      const Eigen::Matrix2d W = R * e.f->information.topLeftCorner<2, 2>() * R.transpose();
      translations.Add({{e.a, -I2}, {e.b, I2}}, R * z, W);
    }
    if (!translations.Solve(&t))
      return Status::SolverFailure("chordal: singular translation system");
    for (std::size_t p = 0; p < n; ++p) {
      if (!fixed[p]) variables[poses[p]].SetPose2(Pose2(t[p][0], t[p][1], theta[p][0]));
    }
  } else {
    // Rotations: vec(R_b) − (Zᵀ ⊗ I) vec(R_a) = 0 (column-major vec).
    std::vector<Eigen::VectorXd> r(n, Eigen::VectorXd(9));
    for (std::size_t p = 0; p < n; ++p) {
      const Eigen::Matrix3d R = variables[poses[p]].AsPose3().rotation().toRotationMatrix();
      r[p] = Eigen::Map<const Eigen::VectorXd>(R.data(), 9);
    }
    LinearLeastSquares rotations(9, fixed, r);
    const Eigen::MatrixXd I9 = Eigen::MatrixXd::Identity(9, 9);
    for (const Edge& e : edges) {
      const Eigen::Quaterniond q(
          e.f->measurement[6], e.f->measurement[3], e.f->measurement[4], e.f->measurement[5]);
      const Eigen::Matrix3d Z = q.normalized().toRotationMatrix();
      Eigen::MatrixXd K = Eigen::MatrixXd::Zero(9, 9);  // Zᵀ ⊗ I₃.
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j)
          K.block<3, 3>(3 * i, 3 * j) = Z(j, i) * Eigen::Matrix3d::Identity();
      }
      // The rotation block of g2o's (t, q.vec) error is in half-angle units.
      const double w = ScalarWeight(e.f->information.block(3, 3, 3, 3)) / 4.0;
      rotations.Add({{e.a, -K}, {e.b, I9}}, Eigen::VectorXd::Zero(9), w * I9);
    }
    if (!rotations.Solve(&r)) return Status::SolverFailure("chordal: singular rotation system");
    std::vector<Eigen::Matrix3d> R(n);
    for (std::size_t p = 0; p < n; ++p) {
      R[p] = fixed[p] ? variables[poses[p]].AsPose3().rotation().toRotationMatrix()
                      : ProjectToRotation(Eigen::Map<const Eigen::Matrix3d>(r[p].data()));
    }
    std::vector<Eigen::VectorXd> t(n, Eigen::VectorXd(3));
    for (std::size_t p = 0; p < n; ++p) {
      t[p] = Eigen::Vector3d(
          variables[poses[p]].value[0], variables[poses[p]].value[1], variables[poses[p]].value[2]);
    }
    LinearLeastSquares translations(3, fixed, t);
    const Eigen::MatrixXd I3 = Eigen::Matrix3d::Identity();
    for (const Edge& e : edges) {
      const Eigen::Vector3d z(e.f->measurement[0], e.f->measurement[1], e.f->measurement[2]);
      const Eigen::Matrix3d W =
          R[e.a] * e.f->information.topLeftCorner<3, 3>() * R[e.a].transpose();
      translations.Add({{e.a, -I3}, {e.b, I3}}, R[e.a] * z, W);
    }
    if (!translations.Solve(&t))
      return Status::SolverFailure("chordal: singular translation system");
    for (std::size_t p = 0; p < n; ++p) {
      if (!fixed[p]) {
        variables[poses[p]].SetPose3(Pose3(Eigen::Quaterniond(R[p]), Eigen::Vector3d(t[p])));
      }
    }
  }
  // Landmarks from their first observation by a pose, at the new poses.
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
  return Status::Ok();
}

}  // namespace fullslam
