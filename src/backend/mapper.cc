#include "fullslam/backend/mapper.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <functional>
#include <string>
#include <unordered_set>

#include <ceres/ceres.h>

#include "backend/cost_functions.h"
#include "backend/manifolds.h"
#include "backend/solve.h"
#include "fullslam/geometry/range_bearing.h"
#include "fullslam/graph/factor_errors.h"

namespace fullslam {

Status Mapper::Options::Validate() const {
  if (solve_every < 0) {
    return Status::InvalidArgument("solve_every = " + std::to_string(solve_every) +
                                   " must be >= 0");
  }
  return solver.Validate();
}

struct Mapper::Impl {
  explicit Impl(Options o) : options(std::move(o)) {}

  Options options;
  Graph graph;
  // Parameter storage, parallel to graph.variables(): a deque so blocks
  // keep their addresses as variables are added. Equal to the graph's
  // values except during a solve.
  std::deque<std::array<double, 7>> values;
  std::vector<int> active;     // Per variable: enabled factors in the problem on it.
  std::vector<char> constant;  // Per variable: held constant in the problem.
  std::vector<char> removed;   // Per factor: RemoveFactor() was called.
  std::vector<ceres::ResidualBlockId> residual;  // Per factor; nullptr when out.
  // Declared before the problem so they outlive it.
  internal::Pose2Manifold pose2_manifold;
  internal::Pose3Manifold pose3_manifold;
  std::unique_ptr<ceres::Problem> problem;
  int poses_since_solve = 0;
  std::vector<Optimizer::Summary> solves;
  bool scheduled = false;

  std::size_t IndexOf(Key id) const {
    return static_cast<std::size_t>(graph.FindVariable(id) - graph.variables().data());
  }
  double* Block(std::size_t i) { return values[i].data(); }

  void NewProblem() {
    ceres::Problem::Options problem_options;
    problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_options.enable_fast_removal = true;
    problem = std::make_unique<ceres::Problem>(problem_options);
    active.assign(graph.variables().size(), 0);
    constant.assign(graph.variables().size(), 0);
    residual.assign(graph.factors().size(), nullptr);
    for (FactorId k = 0; k < graph.factors().size(); ++k) {
      if (graph.factors()[k].enabled) AddResidual(k);
    }
  }

  void AddResidual(FactorId k) {
    const Factor& f = graph.factors()[k];
    std::vector<double*> blocks;
    for (int slot = 0; slot < f.num_keys(); ++slot) {
      const std::size_t i = IndexOf(f.keys[static_cast<std::size_t>(slot)]);
      if (active[i]++ == 0) {
        const VariableType type = graph.variables()[i].type;
        if (type == VariableType::kPose2) {
          problem->AddParameterBlock(Block(i), 3, &pose2_manifold);
        } else if (type == VariableType::kPose3) {
          problem->AddParameterBlock(Block(i), 7, &pose3_manifold);
        } else {
          problem->AddParameterBlock(Block(i), AmbientSize(type));
        }
        constant[i] = 0;
      }
      blocks.push_back(Block(i));
    }
    residual[k] = problem->AddResidualBlock(
        internal::MakeCostFunction(f, graph).release(), internal::MakeLoss(f.robust), blocks);
  }

  // Takes factor k out of the problem, and any variable it leaves without
  // factors (a block without residuals would make covariances singular).
  void RemoveResidual(FactorId k) {
    problem->RemoveResidualBlock(residual[k]);
    residual[k] = nullptr;
    const Factor& f = graph.factors()[k];
    for (int slot = 0; slot < f.num_keys(); ++slot) {
      const std::size_t i = IndexOf(f.keys[static_cast<std::size_t>(slot)]);
      if (--active[i] == 0) problem->RemoveParameterBlock(Block(i));
    }
  }

  // Holds the gauge (optimizer.h) constant and frees everything else.
  std::vector<Key> UpdateGauge() {
    std::vector<Key> gauge = ChooseGauge(graph, options.solver.fixed);
    std::unordered_set<Key> hold(gauge.begin(), gauge.end());
    const auto& variables = graph.variables();
    for (std::size_t i = 0; i < variables.size(); ++i) {
      if (active[i] == 0) continue;
      const char want = hold.count(variables[i].id) != 0 ? 1 : 0;
      if (want == constant[i]) continue;
      if (want) {
        problem->SetParameterBlockConstant(Block(i));
      } else {
        problem->SetParameterBlockVariable(Block(i));
      }
      constant[i] = want;
    }
    return gauge;
  }

  void CopyValuesToGraph() {
    auto& variables = graph.mutable_variables();
    for (std::size_t i = 0; i < variables.size(); ++i) variables[i].value = values[i];
  }
  void CopyGraphToValues() {
    const auto& variables = graph.variables();
    for (std::size_t i = 0; i < variables.size(); ++i) values[i] = variables[i].value;
  }

  Optimizer::Summary Solve();
  Status AddVariable(const Variable& v);
  Result<FactorId> AddFactor(const Factor& f);
  Status CheckKnown(Key id, VariableType type) const;
  Status MaybeScheduledSolve(Key new_pose);
  Result<FactorId> AddIntroducing(const Factor& f,
                                  Key known,
                                  Key fresh,
                                  VariableType type,
                                  const std::function<Variable()>& place);
  Result<Eigen::MatrixXd> Covariance(const std::vector<Key>& ids, bool joint);
};

Optimizer::Summary Mapper::Impl::Solve() {
  const auto start = std::chrono::steady_clock::now();
  Optimizer::Summary summary;
  summary.minimizer = ToString(options.solver.minimizer);
  for (Key id : options.solver.fixed) {
    if (!graph.HasVariable(id)) {
      summary.termination = Termination::kInvalidGraph;
      summary.message = "fixed variable " + std::to_string(id) + " is not in the graph";
      solves.push_back(summary);
      return summary;
    }
  }
  if (!options.keep_problem || !problem) NewProblem();
  summary.gauge = UpdateGauge();
  summary.initial_chi2 = TotalChi2(graph);
  std::vector<double*> landmark_blocks, pose_blocks;
  const auto& variables = graph.variables();
  for (std::size_t i = 0; i < variables.size(); ++i) {
    if (active[i] == 0 || constant[i]) continue;
    ++summary.num_variables;
    (IsPose(variables[i].type) ? pose_blocks : landmark_blocks).push_back(Block(i));
  }
  summary.num_factors = static_cast<std::size_t>(problem->NumResidualBlocks());
  summary.num_residuals = static_cast<std::size_t>(problem->NumResiduals());
  const bool schur =
      internal::UseSchur(options.solver.linear_solver, pose_blocks.size(), landmark_blocks.size());
  const ceres::Solver::Options solver =
      internal::MakeSolverOptions(options.solver, schur, landmark_blocks, pose_blocks, &summary);
  if (summary.num_factors > 0 && summary.num_variables > 0) {
    internal::RunCeres(options.solver, solver, problem.get(), start, &summary);
  } else {
    summary.termination = Termination::kConverged;
    summary.message = "nothing to optimise";
  }
  bool finite = true;
  for (std::size_t i = 0; i < values.size() && finite; ++i) {
    for (int d = 0; d < AmbientSize(variables[i].type); ++d) {
      finite = finite && std::isfinite(values[i][static_cast<std::size_t>(d)]);
    }
  }
  if (!finite && summary.ok()) {
    summary.termination = Termination::kFailure;
    summary.message = "the solution has non-finite values";
  }
  if (summary.ok()) {
    std::vector<std::array<double, 7>> backup;
    backup.reserve(variables.size());
    for (const auto& v : variables) backup.push_back(v.value);
    CopyValuesToGraph();
    summary.final_chi2 = TotalChi2(graph);
    if (!std::isfinite(summary.final_chi2)) {
      auto& vars = graph.mutable_variables();
      for (std::size_t i = 0; i < vars.size(); ++i) vars[i].value = backup[i];
      summary.termination = Termination::kFailure;
      summary.message = "the final chi2 is not finite";
    }
  }
  if (!summary.ok()) {
    // Ceres wrote into the blocks; the graph still holds the last good
    // estimates: put them back.
    CopyGraphToValues();
    summary.final_chi2 = summary.initial_chi2;
  }
  summary.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  solves.push_back(summary);
  poses_since_solve = 0;
  return summary;
}

Status Mapper::Impl::AddVariable(const Variable& v) {
  if (!v.has_estimate) {
    return Status::InvalidArgument("variable " + std::to_string(v.id) + " has no estimate");
  }
  for (int d = 0; d < AmbientSize(v.type); ++d) {
    if (!std::isfinite(v.value[static_cast<std::size_t>(d)])) {
      return Status::InvalidArgument("variable " + std::to_string(v.id) +
                                     " has a non-finite value");
    }
  }
  if (v.type == VariableType::kPose3) {
    const double norm = Eigen::Vector4d(v.value[3], v.value[4], v.value[5], v.value[6]).norm();
    if (std::abs(norm - 1.0) > 1e-6) {
      return Status::InvalidArgument("variable " + std::to_string(v.id) +
                                     " has a quaternion of norm " + std::to_string(norm));
    }
  }
  if (Status s = graph.AddVariable(v); !s.ok()) return s;
  values.push_back(v.value);
  active.push_back(0);
  constant.push_back(0);
  return Status::Ok();
}

Result<FactorId> Mapper::Impl::AddFactor(const Factor& f) {
  std::vector<std::string> errors;
  graph.CheckFactor(f, "factor " + std::to_string(graph.factors().size()), &errors);
  if (!errors.empty()) return Status::InvalidArgument(errors.front());
  const FactorId k = graph.AddFactor(f);
  residual.push_back(nullptr);
  removed.push_back(0);
  if (f.enabled && problem) AddResidual(k);
  return k;
}

Status Mapper::Impl::CheckKnown(Key id, VariableType type) const {
  const Variable* v = graph.FindVariable(id);
  if (v == nullptr)
    return Status::InvalidArgument("variable " + std::to_string(id) + " is unknown");
  if (v->type != type) {
    return Status::InvalidArgument("variable " + std::to_string(id) + " is a " + ToString(v->type) +
                                   ", not a " + ToString(type));
  }
  return Status::Ok();
}

// Solves when solve_every poses have been added since the last solve,
// before the next pose goes in, so every pose's observations are included.
Status Mapper::Impl::MaybeScheduledSolve(Key new_pose) {
  scheduled = false;
  if (graph.HasVariable(new_pose)) {
    return Status::InvalidArgument("duplicate variable id " + std::to_string(new_pose));
  }
  if (options.solve_every > 0 && poses_since_solve >= options.solve_every) {
    Solve();
    scheduled = true;
  }
  return Status::Ok();
}

// Adds `f`, which may introduce variable `fresh` (of `type`, placed by
// `place` from the known one): the factor is checked against a placeholder
// first, so an error changes nothing; a new pose first runs a due solve, so
// it is placed from optimised estimates.
Result<FactorId> Mapper::Impl::AddIntroducing(const Factor& f,
                                              Key known,
                                              Key fresh,
                                              VariableType type,
                                              const std::function<Variable()>& place) {
  if (!graph.HasVariable(fresh)) {
    std::vector<std::string> errors;
    Graph probe;
    probe.AddVariable(graph.variable(known));
    probe.AddVariable(Variable::Uninitialized(fresh, type));
    probe.CheckFactor(f, "factor", &errors);
    if (!errors.empty()) return Status::InvalidArgument(errors.front());
    if (IsPose(type)) {
      if (Status s = MaybeScheduledSolve(fresh); !s.ok()) return s;
    }
    if (Status s = AddVariable(place()); !s.ok()) return s;
    if (IsPose(type)) ++poses_since_solve;
  }
  return AddFactor(f);
}

Result<Eigen::MatrixXd> Mapper::Impl::Covariance(const std::vector<Key>& ids, bool joint) {
  if (ids.empty()) return Status::InvalidArgument("no variables given");
  if (!options.keep_problem || !problem) NewProblem();
  UpdateGauge();
  std::vector<std::size_t> index;
  std::vector<int> dims;
  int total = 0;
  for (Key id : ids) {
    const Variable* v = graph.FindVariable(id);
    if (v == nullptr)
      return Status::InvalidArgument("variable " + std::to_string(id) + " is unknown");
    const std::size_t i = IndexOf(id);
    if (active[i] == 0) {
      return Status::InvalidArgument("variable " + std::to_string(id) +
                                     " is in no enabled factor: its covariance is not defined");
    }
    index.push_back(i);
    dims.push_back(TangentSize(v->type));
    total += dims.back();
  }
  std::vector<std::pair<const double*, const double*>> pairs;
  for (std::size_t a = 0; a < index.size(); ++a) {
    for (std::size_t b = a; b < (joint ? index.size() : a + 1); ++b) {
      const std::pair<const double*, const double*> pair(Block(index[a]), Block(index[b]));
      if (std::find(pairs.begin(), pairs.end(), pair) == pairs.end()) pairs.push_back(pair);
    }
  }
  ceres::Covariance::Options covariance_options;
  covariance_options.algorithm_type = ceres::SPARSE_QR;
  covariance_options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  covariance_options.num_threads = options.solver.num_threads;
  ceres::Covariance covariance(covariance_options);
  if (!covariance.Compute(pairs, problem.get())) {
    return Status::SolverFailure(
        "the covariance could not be computed: the problem is rank deficient (is every "
        "variable constrained and the gauge fixed?)");
  }
  // Joint: the full matrix, blocks in the order given; marginals: the
  // diagonal blocks side by side (rows = the largest tangent size).
  Eigen::MatrixXd out;
  if (joint) {
    out.setZero(total, total);
  } else {
    out.setZero(*std::max_element(dims.begin(), dims.end()), total);
  }
  std::vector<int> start(index.size(), 0);
  for (std::size_t a = 1; a < index.size(); ++a) start[a] = start[a - 1] + dims[a - 1];
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  for (std::size_t a = 0; a < index.size(); ++a) {
    for (std::size_t b = a; b < (joint ? index.size() : a + 1); ++b) {
      RowMajor block(dims[a], dims[b]);
      covariance.GetCovarianceBlockInTangentSpace(Block(index[a]), Block(index[b]), block.data());
      const int row = joint ? start[a] : 0;
      out.block(row, start[b], dims[a], dims[b]) = block;
      if (joint && a != b) out.block(start[b], start[a], dims[b], dims[a]) = block.transpose();
    }
  }
  return out;
}

// ---- Mapper.

Mapper::Mapper() : Mapper(Options()) {}
Mapper::Mapper(Options options) : impl_(std::make_unique<Impl>(std::move(options))) {}
Mapper::~Mapper() = default;
Mapper::Mapper(Mapper&&) noexcept = default;
Mapper& Mapper::operator=(Mapper&&) noexcept = default;

Result<Mapper> Mapper::FromGraph(const Graph& graph, Options options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  const ValidationReport report = graph.Validate();
  if (!report.ok()) return Status::InvalidGraph(report.ToString(5));
  Mapper mapper(std::move(options));
  for (const auto& v : graph.variables()) {
    if (Status s = mapper.AddVariable(v); !s.ok()) return s;
  }
  for (const auto& [id, offset] : graph.se3_offsets()) {
    mapper.impl_->graph.SetSe3Offset(id, offset);
  }
  for (const auto& f : graph.factors()) {
    if (Result<FactorId> r = mapper.AddFactor(f); !r.ok()) return r.status();
  }
  return mapper;
}

Status Mapper::AddPose(Key id, const Pose2& initial) {
  if (Status s = impl_->MaybeScheduledSolve(id); !s.ok()) return s;
  if (Status s = impl_->AddVariable(Variable::FromPose2(id, initial)); !s.ok()) return s;
  ++impl_->poses_since_solve;
  return Status::Ok();
}

Status Mapper::AddPose(Key id, const Pose3& initial) {
  if (Status s = impl_->MaybeScheduledSolve(id); !s.ok()) return s;
  if (Status s = impl_->AddVariable(Variable::FromPose3(id, initial)); !s.ok()) return s;
  ++impl_->poses_since_solve;
  return Status::Ok();
}

Status Mapper::AddPoint2(Key id, const Eigen::Vector2d& initial) {
  return impl_->AddVariable(Variable::FromPoint2(id, initial));
}

Status Mapper::AddPoint3(Key id, const Eigen::Vector3d& initial) {
  return impl_->AddVariable(Variable::FromPoint3(id, initial));
}

Status Mapper::AddVariable(const Variable& variable) {
  if (IsPose(variable.type)) {
    if (Status s = impl_->MaybeScheduledSolve(variable.id); !s.ok()) return s;
  }
  if (Status s = impl_->AddVariable(variable); !s.ok()) return s;
  if (IsPose(variable.type)) ++impl_->poses_since_solve;
  return Status::Ok();
}

Status Mapper::SetFixed(Key id, bool fixed) {
  Variable* v = impl_->graph.FindMutableVariable(id);
  if (v == nullptr)
    return Status::InvalidArgument("variable " + std::to_string(id) + " is unknown");
  v->fixed = fixed;
  return Status::Ok();
}

Result<FactorId> Mapper::AddFactor(const Factor& factor) { return impl_->AddFactor(factor); }

Result<FactorId> Mapper::AddOdometry(Key from,
                                     Key to,
                                     const Pose2& z,
                                     const Eigen::Matrix3d& information) {
  if (Status s = impl_->CheckKnown(from, VariableType::kPose2); !s.ok()) return s;
  return impl_->AddIntroducing(
      Factor::BetweenPose2(from, to, z, information), from, to, VariableType::kPose2, [&] {
        return Variable::FromPose2(to, impl_->graph.variable(from).AsPose2() * z);
      });
}

Result<FactorId> Mapper::AddOdometry(Key from,
                                     Key to,
                                     const Pose3& z,
                                     const Matrix6d& information) {
  if (Status s = impl_->CheckKnown(from, VariableType::kPose3); !s.ok()) return s;
  return impl_->AddIntroducing(
      Factor::BetweenPose3(from, to, z, information), from, to, VariableType::kPose3, [&] {
        return Variable::FromPose3(to, impl_->graph.variable(from).AsPose3() * z);
      });
}

Result<FactorId> Mapper::AddLoopClosure(
    Key from, Key to, const Pose2& z, const Eigen::Matrix3d& information, RobustLoss robust) {
  Factor f = Factor::BetweenPose2(from, to, z, information);
  f.robust = robust;
  return impl_->AddFactor(f);
}

Result<FactorId> Mapper::AddLoopClosure(
    Key from, Key to, const Pose3& z, const Matrix6d& information, RobustLoss robust) {
  Factor f = Factor::BetweenPose3(from, to, z, information);
  f.robust = robust;
  return impl_->AddFactor(f);
}

Result<FactorId> Mapper::AddRangeBearing(Key pose,
                                         Key point,
                                         double range,
                                         double bearing_rad,
                                         const Eigen::Matrix2d& information,
                                         RobustLoss robust) {
  if (Status s = impl_->CheckKnown(pose, VariableType::kPose2); !s.ok()) return s;
  Factor f = Factor::RangeBearing2(pose, point, range, bearing_rad, information);
  f.robust = robust;
  return impl_->AddIntroducing(f, pose, point, VariableType::kPoint2, [&] {
    return Variable::FromPoint2(point,
                                InverseRangeBearing(impl_->graph.variable(pose).AsPose2(),
                                                    Eigen::Vector2d(range, bearing_rad)));
  });
}

Status Mapper::SetFactorEnabled(FactorId id, bool enabled) {
  Impl& m = *impl_;
  if (id >= m.graph.factors().size()) {
    return Status::InvalidArgument("factor " + std::to_string(id) + " does not exist");
  }
  if (m.removed[id]) {
    return Status::InvalidArgument("factor " + std::to_string(id) + " was removed");
  }
  Factor& f = m.graph.mutable_factors()[id];
  if (f.enabled == enabled) return Status::Ok();
  f.enabled = enabled;
  if (m.problem) {
    if (enabled) {
      m.AddResidual(id);
    } else {
      m.RemoveResidual(id);
    }
  }
  return Status::Ok();
}

Status Mapper::RemoveFactor(FactorId id) {
  if (Status s = SetFactorEnabled(id, false); !s.ok()) return s;
  impl_->removed[id] = 1;
  return Status::Ok();
}

Optimizer::Summary Mapper::Solve() {
  if (Status s = impl_->options.Validate(); !s.ok()) {
    Optimizer::Summary summary;
    summary.termination = Termination::kInvalidGraph;
    summary.message = s.message();
    return summary;
  }
  return impl_->Solve();
}

const std::vector<Optimizer::Summary>& Mapper::solves() const { return impl_->solves; }

const Optimizer::Summary* Mapper::last_scheduled_solve() const {
  return impl_->scheduled && !impl_->solves.empty() ? &impl_->solves.back() : nullptr;
}

const Graph& Mapper::graph() const { return impl_->graph; }

Result<Pose2> Mapper::Pose2Estimate(Key id) const {
  if (Status s = impl_->CheckKnown(id, VariableType::kPose2); !s.ok()) return s;
  return impl_->graph.variable(id).AsPose2();
}

Result<Pose3> Mapper::Pose3Estimate(Key id) const {
  if (Status s = impl_->CheckKnown(id, VariableType::kPose3); !s.ok()) return s;
  return impl_->graph.variable(id).AsPose3();
}

Result<Eigen::Vector2d> Mapper::Point2Estimate(Key id) const {
  if (Status s = impl_->CheckKnown(id, VariableType::kPoint2); !s.ok()) return s;
  return impl_->graph.variable(id).AsPoint2();
}

Result<Eigen::Vector3d> Mapper::Point3Estimate(Key id) const {
  if (Status s = impl_->CheckKnown(id, VariableType::kPoint3); !s.ok()) return s;
  return impl_->graph.variable(id).AsPoint3();
}

Result<Eigen::MatrixXd> Mapper::Marginal(Key id) { return impl_->Covariance({id}, false); }

Result<std::vector<Eigen::MatrixXd>> Mapper::Marginals(const std::vector<Key>& ids) {
  Result<Eigen::MatrixXd> side_by_side = impl_->Covariance(ids, false);
  if (!side_by_side.ok()) return side_by_side.status();
  std::vector<Eigen::MatrixXd> out;
  int column = 0;
  for (Key id : ids) {
    const int d = TangentSize(impl_->graph.variable(id).type);
    out.emplace_back(side_by_side.value().block(0, column, d, d));
    column += d;
  }
  return out;
}

Result<Eigen::MatrixXd> Mapper::JointMarginal(const std::vector<Key>& ids) {
  return impl_->Covariance(ids, true);
}

}  // namespace fullslam
