#include "backend/solve.h"

#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

namespace fullslam::internal {
namespace {

class CallbackAdapter final : public ceres::IterationCallback {
 public:
  CallbackAdapter(const std::function<bool(const Optimizer::IterationReport&)>& callback,
                  std::chrono::steady_clock::time_point start,
                  double cost_scale)
      : callback_(callback), start_(start), cost_scale_(cost_scale) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    if (!std::isfinite(s.cost)) return ceres::SOLVER_ABORT;
    if (!callback_) return ceres::SOLVER_CONTINUE;
    Optimizer::IterationReport r;
    r.iteration = s.iteration;
    r.chi2 = 2.0 * s.cost / cost_scale_;
    r.step_norm = s.step_norm;
    r.trust_region_radius = s.trust_region_radius;
    r.step_accepted = s.step_is_successful;
    r.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    return callback_(r) ? ceres::SOLVER_CONTINUE : ceres::SOLVER_ABORT;
  }

 private:
  const std::function<bool(const Optimizer::IterationReport&)>& callback_;
  std::chrono::steady_clock::time_point start_;
  double cost_scale_;
};

}  // namespace

ceres::LossFunction* MakeLoss(const RobustLoss& robust) {
  switch (robust.kernel) {
    case RobustKernel::kNone:
      return nullptr;
    case RobustKernel::kHuber:
      return new ceres::HuberLoss(robust.scale);
    case RobustKernel::kCauchy:
      return new ceres::CauchyLoss(robust.scale);
    case RobustKernel::kSoftLOne:
      return new ceres::SoftLOneLoss(robust.scale);
    case RobustKernel::kArctan:
      return new ceres::ArctanLoss(robust.scale);
    case RobustKernel::kTukey:
      return new ceres::TukeyLoss(robust.scale);
  }
  return nullptr;
}

bool UseSchur(LinearSolverChoice choice, std::size_t num_poses, std::size_t num_landmarks) {
  if (num_landmarks == 0) return false;
  if (choice == LinearSolverChoice::kSchur) return true;
  return choice == LinearSolverChoice::kAuto && num_landmarks > num_poses;
}

ceres::Solver::Options MakeSolverOptions(const Optimizer::Options& options,
                                         bool schur,
                                         const std::vector<double*>& landmarks,
                                         const std::vector<double*>& poses,
                                         Optimizer::Summary* summary) {
  ceres::Solver::Options solver;
  solver.max_num_iterations = options.max_iterations;
  solver.num_threads = options.num_threads;
  solver.function_tolerance = options.function_tolerance;
  solver.gradient_tolerance = options.gradient_tolerance;
  solver.parameter_tolerance = options.parameter_tolerance;
  solver.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  solver.logging_type = ceres::SILENT;
  solver.minimizer_progress_to_stdout = false;
  switch (options.minimizer) {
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
  if (schur && !landmarks.empty()) {
    solver.linear_solver_type = ceres::SPARSE_SCHUR;
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    for (double* block : landmarks) ordering->AddElementToGroup(block, 0);
    for (double* block : poses) ordering->AddElementToGroup(block, 1);
    solver.linear_solver_ordering = ordering;
    summary->linear_solver = "SPARSE_SCHUR (SUITE_SPARSE)";
  } else {
    solver.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    summary->linear_solver = "SPARSE_NORMAL_CHOLESKY (SUITE_SPARSE)";
  }
  return solver;
}

double InformationScale(const Graph& graph) {
  double log_sum = 0.0;
  int count = 0;
  for (const Factor& f : graph.factors()) {
    if (!f.enabled || f.type == FactorType::kCustom) continue;
    const double mean = f.information.topLeftCorner(f.dim, f.dim).trace() / f.dim;
    if (!(mean > 0.0) || !std::isfinite(mean)) continue;
    // Logarithms: a geometric mean is not swayed by one stiff prior, and
    // a sum of 1e-12-scaled entries cannot underflow.
    log_sum += std::log(mean);
    ++count;
  }
  return count > 0 ? std::exp(log_sum / count) : 1.0;
}

namespace {

// The callback aborts on a non-finite cost: that is a failure, not the user's.
void NoteNonFiniteCost(const ceres::Solver::Summary& ceres_summary, Optimizer::Summary* summary) {
  if (summary->termination == Termination::kUserAbort && !std::isfinite(ceres_summary.final_cost)) {
    summary->termination = Termination::kFailure;
    summary->message = "the cost became non-finite";
  }
}

}  // namespace

void RunCeres(const Optimizer::Options& options,
              ceres::Solver::Options solver,
              ceres::Problem* problem,
              double cost_scale,
              std::chrono::steady_clock::time_point start,
              Optimizer::Summary* summary,
              bool full_report) {
  CallbackAdapter adapter(options.callback, start, cost_scale);
  solver.callbacks.push_back(&adapter);
  std::string why;
  if (!solver.IsValid(&why)) {
    summary->termination = Termination::kFailure;
    summary->message = "Ceres options: " + why;
    return;
  }
  ceres::Solver::Summary ceres_summary;
  const auto solve_start = std::chrono::steady_clock::now();
  ceres::Solve(solver, problem, &ceres_summary);
  summary->solve_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - solve_start).count();
  summary->iterations = static_cast<int>(ceres_summary.iterations.size()) - 1;
  if (summary->iterations < 0) summary->iterations = 0;
  switch (ceres_summary.termination_type) {
    case ceres::CONVERGENCE:
    case ceres::USER_SUCCESS:
      summary->termination = Termination::kConverged;
      break;
    case ceres::NO_CONVERGENCE:
      summary->termination = Termination::kNoConvergence;
      break;
    case ceres::USER_FAILURE:
      summary->termination = Termination::kUserAbort;
      break;
    case ceres::FAILURE:
      summary->termination = Termination::kFailure;
      break;
  }
  summary->message = ceres_summary.message;
  if (!full_report) return NoteNonFiniteCost(ceres_summary, summary);
  // Ceres's costs are of the normalised problem: say so, or its "Initial
  // cost" would contradict the χ² reported beside it.
  char note[160];
  std::snprintf(note,
                sizeof note,
                "(Ceres's costs below are chi2/2 times %.6g: the solve divides the information "
                "by its common scale)\n",
                cost_scale);
  summary->solver_report = note + ceres_summary.FullReport();
  NoteNonFiniteCost(ceres_summary, summary);
}

}  // namespace fullslam::internal
