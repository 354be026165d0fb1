#include "fullslam/backend/mapper.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <string>

#include "backend/problem.h"
#include "fullslam/geometry/range_bearing.h"
#include "fullslam/graph/custom_factor.h"

namespace fullslam {

Status Mapper::Options::Validate() const {
  if (solve_every < 0) {
    return Status::InvalidArgument("solve_every = " + std::to_string(solve_every) +
                                   " must be >= 0");
  }
  return solver.Validate();
}

struct Mapper::Impl {
  explicit Impl(Options o) : options(std::move(o)), status(options.Validate()) {}

  Options options;
  Status status;  // Of the options, checked once.
  Graph graph;
  std::vector<char> removed;  // Per factor: RemoveFactor() was called.
  // The engine on `graph` (problem.h), kept between solves (keep_problem).
  std::unique_ptr<internal::SolveEngine> engine;
  int poses_since_solve = 0;
  std::vector<Optimizer::Summary> solves;
  bool scheduled = false;

  internal::SolveEngine& Engine() {
    if (!engine || !options.keep_problem) {
      engine = std::make_unique<internal::SolveEngine>(&graph, options.solver, true);
    }
    return *engine;
  }
  // For covariances: a new engine has no outlier state of its own, so it
  // takes the loop closures' verdicts from the inlier test at the estimates.
  internal::SolveEngine& CovarianceEngine() {
    const bool fresh = !engine || !options.keep_problem;
    internal::SolveEngine& e = Engine();
    if (fresh) e.ClassifyLoopsAtCurrentValues();
    return e;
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
};

Optimizer::Summary Mapper::Impl::Solve() {
  const auto start = std::chrono::steady_clock::now();
  Optimizer::Summary summary;
  summary.minimizer = ToString(options.solver.minimizer);
  if (!status.ok()) {
    summary.termination = Termination::kInvalidOptions;
    summary.message = status.message();
    return summary;
  }
  for (Key id : options.solver.fixed) {
    if (!graph.HasVariable(id)) {
      summary.termination = Termination::kInvalidGraph;
      summary.message = "fixed variable " + std::to_string(id) + " is not in the graph";
      solves.push_back(summary);
      return summary;
    }
  }
  summary = Engine().Solve(start);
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
  return graph.AddVariable(v);
}

Result<FactorId> Mapper::Impl::AddFactor(const Factor& f) {
  std::vector<std::string> errors;
  graph.CheckFactor(f, "factor " + std::to_string(graph.factors().size()), &errors);
  if (!errors.empty()) return Status::InvalidArgument(errors.front());
  const FactorId k = graph.AddFactor(f);
  removed.push_back(0);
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
    // Two distinct ids into an empty graph: these cannot fail.
    (void)probe.AddVariable(graph.variable(known));
    (void)probe.AddVariable(Variable::Uninitialized(fresh, type));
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

// ---- Mapper.

Mapper::Mapper() : Mapper(Options()) {}
Mapper::Mapper(Options options) : impl_(std::make_unique<Impl>(std::move(options))) {}

Result<Mapper> Mapper::Create(Options options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  return Mapper(std::move(options));
}

const Status& Mapper::status() const { return impl_->status; }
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
  Factor f = Factor::BetweenPose2(from, to, z, information, FactorRole::kLoopClosure);
  f.robust = robust;
  return impl_->AddFactor(f);
}

Result<FactorId> Mapper::AddLoopClosure(
    Key from, Key to, const Pose3& z, const Matrix6d& information, RobustLoss robust) {
  Factor f = Factor::BetweenPose3(from, to, z, information, FactorRole::kLoopClosure);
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

Result<FactorId> Mapper::AddCustomFactor(std::shared_ptr<const CustomFactor> factor,
                                         FactorRole role,
                                         RobustLoss robust) {
  if (factor == nullptr) return Status::InvalidArgument("AddCustomFactor: no factor given");
  Factor f = Factor::Custom(std::move(factor), role);
  f.robust = robust;
  return impl_->AddFactor(f);
}

Status Mapper::SetFactorEnabled(FactorId id, bool enabled) {
  Impl& m = *impl_;
  if (id >= m.graph.factors().size()) {
    return Status::InvalidArgument("factor " + std::to_string(id) + " does not exist");
  }
  if (m.removed[id]) {
    return Status::InvalidArgument("factor " + std::to_string(id) + " was removed");
  }
  // The engine follows at the next solve or covariance.
  m.graph.mutable_factors()[id].enabled = enabled;
  return Status::Ok();
}

Status Mapper::RemoveFactor(FactorId id) {
  if (Status s = SetFactorEnabled(id, false); !s.ok()) return s;
  impl_->removed[id] = 1;
  return Status::Ok();
}

Optimizer::Summary Mapper::Solve() { return impl_->Solve(); }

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

Result<Eigen::MatrixXd> Mapper::Marginal(Key id) {
  if (!impl_->status.ok()) return impl_->status;
  return impl_->CovarianceEngine().Covariance({id}, false);
}

Result<std::vector<Eigen::MatrixXd>> Mapper::Marginals(const std::vector<Key>& ids) {
  if (!impl_->status.ok()) return impl_->status;
  Result<Eigen::MatrixXd> side_by_side = impl_->CovarianceEngine().Covariance(ids, false);
  if (!side_by_side.ok()) return side_by_side.status();
  return internal::SplitDiagonalBlocks(impl_->graph, ids, *side_by_side);
}

Result<Eigen::MatrixXd> Mapper::JointMarginal(const std::vector<Key>& ids) {
  if (!impl_->status.ok()) return impl_->status;
  return impl_->CovarianceEngine().Covariance(ids, true);
}

}  // namespace fullslam
