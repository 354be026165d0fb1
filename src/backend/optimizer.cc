#include "fullslam/backend/optimizer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <unordered_set>

#include <ceres/ceres.h>
#include <nlohmann/json.hpp>

#include "backend/cost_functions.h"
#include "backend/manifolds.h"
#include "fullslam/graph/factor_errors.h"

namespace fullslam {

const char* ToString(MinimizerType type) {
  switch (type) {
    case MinimizerType::kLevenbergMarquardt:
      return "lm";
    case MinimizerType::kDogleg:
      return "dogleg";
    case MinimizerType::kGaussNewton:
      return "gn";
  }
  return "unknown";
}

Result<MinimizerType> MinimizerTypeFromString(const std::string& name) {
  if (name == "lm") return MinimizerType::kLevenbergMarquardt;
  if (name == "dogleg") return MinimizerType::kDogleg;
  if (name == "gn") return MinimizerType::kGaussNewton;
  return Status::InvalidArgument("unknown solver '" + name + "'; expected one of lm, dogleg, gn");
}

const char* ToString(LinearSolverChoice choice) {
  switch (choice) {
    case LinearSolverChoice::kAuto:
      return "auto";
    case LinearSolverChoice::kCholmod:
      return "cholmod";
    case LinearSolverChoice::kSchur:
      return "schur";
  }
  return "unknown";
}

Result<LinearSolverChoice> LinearSolverChoiceFromString(const std::string& name) {
  if (name == "auto") return LinearSolverChoice::kAuto;
  if (name == "cholmod") return LinearSolverChoice::kCholmod;
  if (name == "schur") return LinearSolverChoice::kSchur;
  return Status::InvalidArgument("unknown linear solver '" + name +
                                 "'; expected one of auto, cholmod, schur");
}

const char* ToString(Termination termination) {
  switch (termination) {
    case Termination::kNotRun:
      return "not run";
    case Termination::kConverged:
      return "converged";
    case Termination::kNoConvergence:
      return "no convergence";
    case Termination::kFailure:
      return "failure";
    case Termination::kUserAbort:
      return "user abort";
    case Termination::kInvalidGraph:
      return "invalid graph";
  }
  return "unknown";
}

Status Optimizer::Options::Validate() const {
  if (max_iterations < 0) {
    return Status::InvalidArgument("max_iterations = " + std::to_string(max_iterations) +
                                   " must be >= 0");
  }
  if (num_threads < 1) {
    return Status::InvalidArgument("num_threads = " + std::to_string(num_threads) +
                                   " must be >= 1");
  }
  if (!(function_tolerance >= 0.0) || !(gradient_tolerance >= 0.0) ||
      !(parameter_tolerance >= 0.0)) {
    return Status::InvalidArgument("tolerances must be >= 0");
  }
  return Status::Ok();
}

Optimizer::Optimizer() : Optimizer(Options()) {}
Optimizer::Optimizer(Options options) : options_(std::move(options)) {}

std::string Optimizer::Summary::BriefReport() const {
  char buffer[512];
  std::snprintf(buffer,
                sizeof(buffer),
                "%s: chi2 %.9g -> %.9g in %d iterations, %.3f s (solve %.3f s), %s, %s%s%s",
                fullslam::ToString(termination),
                initial_chi2,
                final_chi2,
                iterations,
                time_s,
                solve_time_s,
                minimizer.c_str(),
                linear_solver.c_str(),
                message.empty() ? "" : "; ",
                message.c_str());
  return buffer;
}

std::string Optimizer::Summary::ToJson() const {
  nlohmann::json j;
  j["termination"] = fullslam::ToString(termination);
  j["message"] = message;
  j["initial_chi2"] = initial_chi2;
  j["final_chi2"] = final_chi2;
  j["iterations"] = iterations;
  j["time_s"] = time_s;
  j["solve_time_s"] = solve_time_s;
  j["linear_solver"] = linear_solver;
  j["minimizer"] = minimizer;
  j["gauge"] = gauge;
  j["num_variables"] = num_variables;
  j["num_residuals"] = num_residuals;
  j["num_factors"] = num_factors;
  return j.dump(2);
}

std::vector<Key> ChooseGauge(const Graph& graph, const std::vector<Key>& extra) {
  int num_components = 0;
  const std::vector<int> component = graph.ConnectedComponents(&num_components);
  std::vector<char> anchored(static_cast<std::size_t>(num_components), 0);
  std::vector<Key> gauge;
  std::unordered_set<Key> extra_set(extra.begin(), extra.end());
  const auto& variables = graph.variables();
  for (std::size_t i = 0; i < variables.size(); ++i) {
    if (variables[i].fixed || extra_set.count(variables[i].id) != 0) {
      anchored[static_cast<std::size_t>(component[i])] = 1;
      gauge.push_back(variables[i].id);
    }
  }
  std::unordered_map<Key, std::size_t> index;
  for (std::size_t i = 0; i < variables.size(); ++i) index.emplace(variables[i].id, i);
  for (const auto& f : graph.factors()) {
    if (!f.enabled || f.type != FactorType::kPrior) continue;
    auto it = index.find(f.keys[0]);
    if (it != index.end()) anchored[static_cast<std::size_t>(component[it->second])] = 1;
  }
  // Smallest-id pose per unanchored part (else smallest-id variable).
  std::vector<std::ptrdiff_t> best(static_cast<std::size_t>(num_components), -1);
  for (std::size_t i = 0; i < variables.size(); ++i) {
    const auto c = static_cast<std::size_t>(component[i]);
    if (anchored[c]) continue;
    const std::ptrdiff_t b = best[c];
    const bool better =
        b < 0 ||
        (IsPose(variables[i].type) && !IsPose(variables[static_cast<std::size_t>(b)].type)) ||
        (IsPose(variables[i].type) == IsPose(variables[static_cast<std::size_t>(b)].type) &&
         variables[i].id < variables[static_cast<std::size_t>(b)].id);
    if (better) best[c] = static_cast<std::ptrdiff_t>(i);
  }
  for (std::ptrdiff_t b : best) {
    if (b >= 0) gauge.push_back(variables[static_cast<std::size_t>(b)].id);
  }
  return gauge;
}

namespace {

class CallbackAdapter final : public ceres::IterationCallback {
 public:
  CallbackAdapter(const std::function<bool(const Optimizer::IterationReport&)>& callback,
                  std::chrono::steady_clock::time_point start)
      : callback_(callback), start_(start) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    Optimizer::IterationReport r;
    r.iteration = s.iteration;
    r.chi2 = 2.0 * s.cost;
    r.step_norm = s.step_norm;
    r.trust_region_radius = s.trust_region_radius;
    r.step_accepted = s.step_is_successful;
    r.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    if (!std::isfinite(s.cost)) return ceres::SOLVER_ABORT;
    return callback_(r) ? ceres::SOLVER_CONTINUE : ceres::SOLVER_ABORT;
  }

 private:
  const std::function<bool(const Optimizer::IterationReport&)>& callback_;
  std::chrono::steady_clock::time_point start_;
};

ceres::LossFunction* MakeLoss(const RobustLoss& robust) {
  switch (robust.kernel) {
    case RobustKernel::kNone:
      return nullptr;
    case RobustKernel::kHuber:
      return new ceres::HuberLoss(robust.scale);
    case RobustKernel::kCauchy:
      return new ceres::CauchyLoss(robust.scale);
  }
  return nullptr;
}

}  // namespace

Optimizer::Summary Optimizer::Optimize(Graph* graph) const {
  const auto start = std::chrono::steady_clock::now();
  auto elapsed = [&] {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  };
  Summary summary;
  summary.minimizer = ToString(options_.minimizer);
  if (Status s = options_.Validate(); !s.ok()) {
    summary.termination = Termination::kInvalidGraph;
    summary.message = s.message();
    return summary;
  }
  const ValidationReport report = graph->Validate();
  if (!report.ok()) {
    summary.termination = Termination::kInvalidGraph;
    summary.message = report.ToString(5);
    return summary;
  }
  for (Key id : options_.fixed) {
    if (!graph->HasVariable(id)) {
      summary.termination = Termination::kInvalidGraph;
      summary.message = "fixed variable " + std::to_string(id) + " is not in the graph";
      return summary;
    }
  }
  auto& variables = graph->mutable_variables();
  for (const auto& v : variables) {
    if (!v.has_estimate) {
      summary.termination = Termination::kInvalidGraph;
      summary.message =
          "variable " + std::to_string(v.id) + " has no estimate; initialise the graph first";
      return summary;
    }
  }
  summary.gauge = ChooseGauge(*graph, options_.fixed);
  summary.initial_chi2 = TotalChi2(*graph);

  // Parameter storage: one contiguous copy of the values, so a failed solve
  // leaves the graph as it was.
  std::vector<std::size_t> offset(variables.size());
  std::size_t total = 0;
  std::unordered_map<Key, std::size_t> index;
  index.reserve(variables.size());
  for (std::size_t i = 0; i < variables.size(); ++i) {
    offset[i] = total;
    total += static_cast<std::size_t>(AmbientSize(variables[i].type));
    index.emplace(variables[i].id, i);
  }
  std::vector<double> parameters(total);
  for (std::size_t i = 0; i < variables.size(); ++i) {
    std::copy_n(variables[i].value.data(), AmbientSize(variables[i].type), &parameters[offset[i]]);
  }

  internal::Pose2Manifold pose2_manifold;
  internal::Pose3Manifold pose3_manifold;
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.enable_fast_removal = false;
  ceres::Problem problem(problem_options);
  std::vector<char> used(variables.size(), 0);
  std::vector<double*> blocks;
  for (const auto& f : graph->factors()) {
    if (!f.enabled) continue;
    blocks.clear();
    for (int slot = 0; slot < f.num_keys(); ++slot) {
      const std::size_t i = index.at(f.keys[static_cast<std::size_t>(slot)]);
      double* block = &parameters[offset[i]];
      if (!used[i]) {
        used[i] = 1;
        const VariableType type = variables[i].type;
        if (type == VariableType::kPose2) {
          problem.AddParameterBlock(block, 3, &pose2_manifold);
        } else if (type == VariableType::kPose3) {
          problem.AddParameterBlock(block, 7, &pose3_manifold);
        } else {
          problem.AddParameterBlock(block, AmbientSize(type));
        }
      }
      blocks.push_back(block);
    }
    problem.AddResidualBlock(
        internal::MakeCostFunction(f, *graph).release(), MakeLoss(f.robust), blocks);
    ++summary.num_factors;
  }
  std::unordered_set<Key> constant(summary.gauge.begin(), summary.gauge.end());
  std::size_t num_landmarks = 0, num_poses = 0;
  for (std::size_t i = 0; i < variables.size(); ++i) {
    if (!used[i]) continue;
    if (constant.count(variables[i].id) != 0) {
      problem.SetParameterBlockConstant(&parameters[offset[i]]);
    } else {
      ++summary.num_variables;
      (IsPose(variables[i].type) ? num_poses : num_landmarks) += 1;
    }
  }
  summary.num_residuals = static_cast<std::size_t>(problem.NumResiduals());

  ceres::Solver::Options solver;
  solver.max_num_iterations = options_.max_iterations;
  solver.num_threads = options_.num_threads;
  solver.function_tolerance = options_.function_tolerance;
  solver.gradient_tolerance = options_.gradient_tolerance;
  solver.parameter_tolerance = options_.parameter_tolerance;
  solver.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  solver.logging_type = ceres::SILENT;
  solver.minimizer_progress_to_stdout = false;
  switch (options_.minimizer) {
    case MinimizerType::kLevenbergMarquardt:
      solver.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
      break;
    case MinimizerType::kDogleg:
      solver.trust_region_strategy_type = ceres::DOGLEG;
      break;
    case MinimizerType::kGaussNewton:
      // A trust region so large that the LM damping (1/radius) vanishes:
      // accepted steps are Gauss–Newton steps; a rejected one shrinks it.
      solver.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
      solver.initial_trust_region_radius = 1e12;
      solver.max_trust_region_radius = 1e16;
      break;
  }
  bool schur = options_.linear_solver == LinearSolverChoice::kSchur;
  if (options_.linear_solver == LinearSolverChoice::kAuto) {
    // Measured on Victoria Park (151 landmarks, 6969 poses): Schur 12.9 s,
    // plain CHOLMOD 0.67 s. Schur pays off only when landmarks dominate.
    schur = num_landmarks > num_poses;
  }
  if (schur && num_landmarks > 0) {
    solver.linear_solver_type = ceres::SPARSE_SCHUR;
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    for (std::size_t i = 0; i < variables.size(); ++i) {
      if (used[i])
        ordering->AddElementToGroup(&parameters[offset[i]], IsPose(variables[i].type) ? 1 : 0);
    }
    solver.linear_solver_ordering = ordering;
    summary.linear_solver = "SPARSE_SCHUR (SUITE_SPARSE)";
  } else {
    solver.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    summary.linear_solver = "SPARSE_NORMAL_CHOLESKY (SUITE_SPARSE)";
  }
  std::unique_ptr<CallbackAdapter> adapter;
  const std::function<bool(const IterationReport&)> always = [](const IterationReport&) {
    return true;
  };
  adapter =
      std::make_unique<CallbackAdapter>(options_.callback ? options_.callback : always, start);
  solver.callbacks.push_back(adapter.get());

  std::string why;
  if (!solver.IsValid(&why)) {
    summary.termination = Termination::kFailure;
    summary.message = "Ceres options: " + why;
    summary.time_s = elapsed();
    return summary;
  }
  ceres::Solver::Summary ceres_summary;
  if (summary.num_factors > 0 && summary.num_variables > 0) {
    const auto solve_start = std::chrono::steady_clock::now();
    ceres::Solve(solver, &problem, &ceres_summary);
    summary.solve_time_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - solve_start).count();
    summary.iterations = static_cast<int>(ceres_summary.iterations.size()) - 1;
    if (summary.iterations < 0) summary.iterations = 0;
    switch (ceres_summary.termination_type) {
      case ceres::CONVERGENCE:
        summary.termination = Termination::kConverged;
        break;
      case ceres::NO_CONVERGENCE:
        summary.termination = Termination::kNoConvergence;
        break;
      case ceres::USER_SUCCESS:
        summary.termination = Termination::kConverged;
        break;
      case ceres::USER_FAILURE:
        summary.termination = Termination::kUserAbort;
        break;
      case ceres::FAILURE:
        summary.termination = Termination::kFailure;
        break;
    }
    summary.message = ceres_summary.message;
    summary.solver_report = ceres_summary.FullReport();
  } else {
    summary.termination = Termination::kConverged;
    summary.message = "nothing to optimise";
  }
  if (summary.termination == Termination::kUserAbort && !std::isfinite(ceres_summary.final_cost)) {
    summary.termination = Termination::kFailure;
    summary.message = "the cost became non-finite";
  }
  for (double p : parameters) {
    if (!std::isfinite(p)) {
      summary.termination = Termination::kFailure;
      summary.message = "the solution has non-finite values";
      break;
    }
  }
  if (!summary.ok()) {
    summary.final_chi2 = summary.initial_chi2;
    summary.time_s = elapsed();
    return summary;
  }
  std::vector<std::array<double, 7>> backup;
  backup.reserve(variables.size());
  for (std::size_t i = 0; i < variables.size(); ++i) {
    backup.push_back(variables[i].value);
    std::copy_n(&parameters[offset[i]], AmbientSize(variables[i].type), variables[i].value.data());
  }
  summary.final_chi2 = TotalChi2(*graph);
  if (!std::isfinite(summary.final_chi2)) {
    for (std::size_t i = 0; i < variables.size(); ++i) variables[i].value = backup[i];
    summary.termination = Termination::kFailure;
    summary.message = "the final chi2 is not finite";
    summary.final_chi2 = summary.initial_chi2;
  }
  summary.time_s = elapsed();
  return summary;
}

}  // namespace fullslam
