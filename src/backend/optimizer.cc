#include "fullslam/backend/optimizer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <unordered_map>
#include <unordered_set>

#include <ceres/ceres.h>
#include <boost/math/distributions/chi_squared.hpp>
#include <nlohmann/json.hpp>

#include "backend/cost_functions.h"
#include "backend/manifolds.h"
#include "backend/outliers.h"
#include "backend/selected_inverse.h"
#include "backend/solve.h"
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

double TlsCost(const Graph& graph, double inlier_probability) {
  double cost = 0.0;
  for (const Factor& f : graph.factors()) {
    if (!f.enabled) continue;
    const double chi2 = FactorChi2(f, graph);
    cost +=
        f.IsLoopClosure()
            ? std::min(chi2,
                       boost::math::quantile(boost::math::chi_squared(f.dim), inlier_probability))
            : chi2;
  }
  return cost;
}

const char* ToString(OutlierMethod method) {
  switch (method) {
    case OutlierMethod::kNone:
      return "none";
    case OutlierMethod::kSwitchable:
      return "switchable";
    case OutlierMethod::kDcs:
      return "dcs";
    case OutlierMethod::kGnc:
      return "gnc";
  }
  return "unknown";
}

Result<OutlierMethod> OutlierMethodFromString(const std::string& name) {
  if (name == "none") return OutlierMethod::kNone;
  if (name == "switchable") return OutlierMethod::kSwitchable;
  if (name == "dcs") return OutlierMethod::kDcs;
  if (name == "gnc") return OutlierMethod::kGnc;
  return Status::InvalidArgument("unknown outlier method '" + name +
                                 "'; expected one of none, switchable, dcs, gnc");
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
  if (!(inlier_probability > 0.0 && inlier_probability < 1.0)) {
    return Status::InvalidArgument("inlier_probability must be in (0, 1)");
  }
  if (!(dcs_phi > 0.0) || !(switch_sigma > 0.0) || !(gnc_mu_factor > 1.0) || gnc_max_rounds < 1 ||
      !(gnc_verify_probability > 0.0 && gnc_verify_probability < 1.0) || gnc_verify_rounds < 0) {
    return Status::InvalidArgument(
        "dcs_phi and switch_sigma must be > 0, gnc_mu_factor > 1, gnc_max_rounds >= 1, "
        "gnc_verify_probability in (0, 1), gnc_verify_rounds >= 0");
  }
  return Status::Ok();
}

namespace {

// Σ(a, b) (na × nb, row-major) of two parameter blocks in their tangent
// spaces; zero for a constant block; false when not available.
using CovarianceBlock = std::function<bool(const double*, const double*, int, int, double*)>;

// The marginal covariance blocks of the problem's variables that share a
// residual block (and each variable's own): the Gauss–Newton information
// JᵀJ at the current values (losses applied; constant blocks held, their
// covariance zero), inverted on its pattern by the selected inverse.
std::optional<CovarianceBlock> MarginalBlocks(ceres::Problem* problem) {
  std::vector<double*> all;
  problem->GetParameterBlocks(&all);
  std::vector<double*> free;
  auto column = std::make_shared<std::unordered_map<const double*, std::pair<int, int>>>();
  int columns = 0;
  for (double* block : all) {
    if (problem->IsParameterBlockConstant(block)) continue;
    const int size = problem->ParameterBlockTangentSize(block);
    free.push_back(block);
    column->emplace(block, std::make_pair(columns, size));
    columns += size;
  }
  ceres::Problem::EvaluateOptions evaluate;
  evaluate.parameter_blocks = free;
  evaluate.apply_loss_function = true;
  ceres::CRSMatrix crs;
  if (!problem->Evaluate(evaluate, nullptr, nullptr, nullptr, &crs)) return std::nullopt;
  const Eigen::Map<const Eigen::SparseMatrix<double, Eigen::RowMajor>> J(
      crs.num_rows,
      crs.num_cols,
      static_cast<Eigen::Index>(crs.values.size()),
      crs.rows.data(),
      crs.cols.data(),
      crs.values.data());
  const Eigen::SparseMatrix<double> H = Eigen::SparseMatrix<double>(J.transpose()) * J;
  auto inverse = std::make_shared<internal::SelectedInverse>();
  if (!inverse->Compute(H)) return std::nullopt;
  return CovarianceBlock(
      [column, inverse](const double* a, const double* b, int na, int nb, double* out) {
        const auto ia = column->find(a), ib = column->find(b);
        if (ia == column->end() || ib == column->end()) {  // A constant block.
          std::fill(out, out + na * nb, 0.0);
          return true;
        }
        if (ia->second.second != na || ib->second.second != nb) return false;
        const int ca = ia->second.first, cb = ib->second.first;
        for (int u = 0; u < na; ++u) {
          for (int v = 0; v < nb; ++v) {
            const auto z = inverse->Get(ca + u, cb + v);
            if (!z) return false;
            out[u * nb + v] = *z;
          }
        }
        return true;
      });
}

// The deletion χ² of a between factor at the current parameters: rᵀ S⁻¹ r
// with S = I − J Σ Jᵀ (r and J whitened, J in the tangent spaces, Σ the
// joint marginal of its two poses): the χ² its removal takes off the
// optimum's cost (to first order). +0 when S is singular (a bridge: nothing
// else constrains the pair, so nothing contradicts it).
double DeletionChi2(const Factor& f,
                    const Graph& graph,
                    const std::vector<double>& parameters,
                    const std::vector<std::size_t>& offset,
                    const std::unordered_map<Key, std::size_t>& index,
                    const CovarianceBlock& covariance) {
  const auto cost = internal::MakeCostFunction(f, graph);
  const int m = cost->num_residuals();
  const std::size_t ia = index.at(f.keys[0]), ib = index.at(f.keys[1]);
  const double* x[2] = {&parameters[offset[ia]], &parameters[offset[ib]]};
  const VariableType type = graph.variables()[ia].type;
  const int ambient = AmbientSize(type), tangent = TangentSize(type);
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  RowMajor ja(m, ambient), jb(m, ambient);
  double* jacobians[2] = {ja.data(), jb.data()};
  Eigen::VectorXd r(m);
  if (!cost->Evaluate(x, r.data(), jacobians)) return 0.0;
  internal::Pose2Manifold pose2;
  internal::Pose3Manifold pose3;
  const ceres::Manifold& manifold =
      type == VariableType::kPose3 ? static_cast<const ceres::Manifold&>(pose3) : pose2;
  Eigen::MatrixXd J(m, 2 * tangent);
  for (int k = 0; k < 2; ++k) {
    RowMajor plus(ambient, tangent);
    if (!manifold.PlusJacobian(x[k], plus.data())) return 0.0;
    J.middleCols(k * tangent, tangent) = (k == 0 ? ja : jb) * plus;
  }
  Eigen::MatrixXd sigma(2 * tangent, 2 * tangent);
  RowMajor block(tangent, tangent);
  for (int a = 0; a < 2; ++a) {
    for (int b = a; b < 2; ++b) {
      if (!covariance(x[a], x[b], tangent, tangent, block.data())) return 0.0;
      sigma.block(a * tangent, b * tangent, tangent, tangent) = block;
      if (a != b) sigma.block(b * tangent, a * tangent, tangent, tangent) = block.transpose();
    }
  }
  const Eigen::MatrixXd S = Eigen::MatrixXd::Identity(m, m) - J * sigma * J.transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(S);
  if (!(eig.eigenvalues().minCoeff() > 1e-6)) return 0.0;
  return r.dot(eig.eigenvectors() * eig.eigenvalues().cwiseInverse().asDiagonal() *
               eig.eigenvectors().transpose() * r);
}

}  // namespace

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
  j["outlier_method"] = outlier_method;
  j["loop_closures"] = loop_closures.size();
  j["outliers"] = num_outliers;
  j["final_inlier_chi2"] = final_inlier_chi2;
  j["outlier_rounds"] = outlier_rounds;
  j["outlier_verify_rejections"] = outlier_verify_rejections;
  j["final_tls_cost"] = final_tls_cost;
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
  // Losses are ours, so that a GNC weight outlives its residual block when
  // the verification below removes a rejected loop from the problem.
  std::vector<std::unique_ptr<ceres::LossFunction>> losses;
  auto own = [&losses](ceres::LossFunction* loss) {
    if (loss != nullptr) losses.emplace_back(loss);
    return loss;
  };
  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  problem_options.enable_fast_removal = false;
  ceres::Problem problem(problem_options);
  std::vector<char> used(variables.size(), 0);
  std::vector<double*> blocks;
  // Outlier handling: per loop closure its factor, residual block, switch
  // or GNC weight.
  struct Loop {
    std::size_t factor;
    ceres::ResidualBlockId residual;
    internal::WeightLoss* weight = nullptr;  // GNC.
    double* switch_value = nullptr;          // Switchable constraints.
  };
  std::vector<Loop> loops;
  std::deque<double> switches;  // Stable addresses.
  const auto& factors = graph->factors();
  for (std::size_t k = 0; k < factors.size(); ++k) {
    const Factor& f = factors[k];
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
    ++summary.num_factors;
    if (!f.IsLoopClosure()) {
      problem.AddResidualBlock(internal::MakeCostFunction(f, *graph).release(),
                               own(internal::MakeLoss(f.robust)),
                               blocks);
      continue;
    }
    Loop loop{k, nullptr};
    switch (options_.outliers) {
      case OutlierMethod::kNone:
        loop.residual = problem.AddResidualBlock(internal::MakeCostFunction(f, *graph).release(),
                                                 own(internal::MakeLoss(f.robust)),
                                                 blocks);
        break;
      case OutlierMethod::kDcs:
        loop.residual = problem.AddResidualBlock(internal::MakeCostFunction(f, *graph).release(),
                                                 own(new internal::DcsLoss(options_.dcs_phi)),
                                                 blocks);
        break;
      case OutlierMethod::kGnc: {
        auto* weight = new internal::WeightLoss();
        own(weight);
        loop.weight = weight;
        loop.residual = problem.AddResidualBlock(
            internal::MakeCostFunction(f, *graph).release(), weight, blocks);
        break;
      }
      case OutlierMethod::kSwitchable: {
        switches.push_back(1.0);
        double* s = &switches.back();
        loop.switch_value = s;
        blocks.push_back(s);
        loop.residual = problem.AddResidualBlock(
            new internal::SwitchedCost(internal::MakeCostFunction(f, *graph)), nullptr, blocks);
        problem.AddResidualBlock(new internal::SwitchPriorCost(options_.switch_sigma), nullptr, s);
        problem.SetParameterLowerBound(s, 0, 0.0);
        problem.SetParameterUpperBound(s, 0, 1.0);
        break;
      }
    }
    loops.push_back(loop);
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

  std::vector<double*> landmark_blocks, pose_blocks;
  const bool schur = internal::UseSchur(options_.linear_solver, num_poses, num_landmarks);
  if (schur) {
    for (std::size_t i = 0; i < variables.size(); ++i) {
      if (used[i]) {
        (IsPose(variables[i].type) ? pose_blocks : landmark_blocks)
            .push_back(&parameters[offset[i]]);
      }
    }
    for (double& s : switches) pose_blocks.push_back(&s);
  }
  const ceres::Solver::Options solver =
      internal::MakeSolverOptions(options_, schur, landmark_blocks, pose_blocks, &summary);
  summary.outlier_method = ToString(options_.outliers);
  // χ² of a loop closure at the current parameters, without loss or switch.
  auto loop_chi2 = [&](const Loop& loop) {
    const Factor& f = factors[loop.factor];
    std::vector<double*> ptrs;
    ptrs.reserve(2);
    for (int slot = 0; slot < f.num_keys(); ++slot) {
      ptrs.push_back(&parameters[offset[index.at(f.keys[static_cast<std::size_t>(slot)])]]);
    }
    const auto cost = internal::MakeCostFunction(f, *graph);
    std::vector<double> r(static_cast<std::size_t>(cost->num_residuals()));
    cost->Evaluate(ptrs.data(), r.data(), nullptr);
    double chi2 = 0.0;
    for (double v : r) chi2 += v * v;
    return chi2;
  };
  auto inlier_bound = [&](const Factor& f) {
    return boost::math::quantile(boost::math::chi_squared(f.dim), options_.inlier_probability);
  };
  auto verify_bound = [&](const Factor& f) {
    return boost::math::quantile(boost::math::chi_squared(f.dim), options_.gnc_verify_probability);
  };
  if (summary.num_factors > 0 && summary.num_variables > 0) {
    const bool gnc = options_.outliers == OutlierMethod::kGnc && !loops.empty();
    if (!gnc) {
      internal::RunCeres(options_, solver, &problem, start, &summary);
    } else {
      summary.termination = Termination::kConverged;
    }
    if (gnc) {
      // Graduated non-convexity, from the initial guess (not from the least
      // squares solution, which false loops distort: measured on M3500 with
      // 100 of them, precision 0.27 from LS, 0.39 from the odometry guess):
      // rounds of weights from the convex surrogate towards TLS.
      double max_ratio = 0.0;  // Largest χ² relative to its bound.
      for (const Loop& loop : loops) {
        max_ratio = std::max(max_ratio, loop_chi2(loop) / inlier_bound(factors[loop.factor]));
      }
      // A trusted guess (robust chordal) starts GNC at its TLS end: the
      // weights are the inlier test at the guess, μ so large they stay 0/1.
      double mu = options_.gnc_trust_initial_guess ? 1e9 : internal::GncInitialMu(max_ratio, 1.0);
      int total_iterations = summary.iterations;
      while (mu > 0.0 && summary.outlier_rounds < options_.gnc_max_rounds) {
        double change = 0.0;
        bool binary = true;
        for (Loop& loop : loops) {
          const double ratio = loop_chi2(loop) / inlier_bound(factors[loop.factor]);
          const double w = internal::GncTlsWeight(ratio, 1.0, mu);
          change = std::max(change, std::abs(w - loop.weight->weight()));
          binary = binary && (w < 1e-6 || w > 1.0 - 1e-6);
          loop.weight->set_weight(w);
          // A loop at weight 0 leaves the problem (its block would only add
          // fill to every factorisation: 1000 false loops make sphere2500's
          // dense) and comes back if a later round gives it weight again.
          if (w == 0.0 && loop.residual != nullptr) {
            problem.RemoveResidualBlock(loop.residual);
            loop.residual = nullptr;
          } else if (w > 0.0 && loop.residual == nullptr) {
            const Factor& f = factors[loop.factor];
            loop.residual =
                problem.AddResidualBlock(internal::MakeCostFunction(f, *graph).release(),
                                         loop.weight,
                                         {&parameters[offset[index.at(f.keys[0])]],
                                          &parameters[offset[index.at(f.keys[1])]]});
          }
        }
        ++summary.outlier_rounds;
        internal::RunCeres(options_, solver, &problem, start, &summary);
        total_iterations += summary.iterations;
        if (!summary.ok()) break;
        if (binary && change < 1e-6) break;
        mu *= options_.gnc_mu_factor;
      }
      // GNC can end in a local minimum of the TLS cost where a false loop
      // is accepted because the solution bent to fit it. One-flip search on
      // TLS: a loop's deletion χ² (the χ² its removal takes off the whole
      // cost, rᵀ(I − J Σ Jᵀ)⁻¹r in whitened units, Σ the poses' joint
      // marginal) above the verification bound means rejecting it lowers
      // the TLS cost: reject the worst such loop, re-solve, repeat.
      // Rejected loops leave the problem first: their (zero-weight) blocks
      // would only fill the covariance's factorisation.
      for (int pass = 0; summary.ok() && pass < options_.gnc_verify_rounds; ++pass) {
        std::vector<const Loop*> accepted;
        for (Loop& loop : loops) {
          if (loop.weight->weight() < 0.5) {
            if (loop.residual != nullptr) problem.RemoveResidualBlock(loop.residual);
            loop.residual = nullptr;
          } else {
            accepted.push_back(&loop);
          }
        }
        if (accepted.empty()) break;
        const auto covariance = MarginalBlocks(&problem);
        if (!covariance) break;  // Keep GNC's answer.
        const Loop* worst = nullptr;
        double worst_excess = 0.0;
        for (const Loop* loop : accepted) {
          const Factor& f = factors[loop->factor];
          const double chi2 = DeletionChi2(f, *graph, parameters, offset, index, *covariance);
          const double excess = chi2 / verify_bound(f);
          if (excess > 1.0 && excess > worst_excess) {
            worst = loop;
            worst_excess = excess;
          }
        }
        if (worst == nullptr) break;
        worst->weight->set_weight(0.0);
        ++summary.outlier_verify_rejections;
        internal::RunCeres(options_, solver, &problem, start, &summary);
        total_iterations += summary.iterations;
      }
      summary.iterations = total_iterations;
    }
  } else {
    summary.termination = Termination::kConverged;
    summary.message = "nothing to optimise";
  }
  for (const Loop& loop : loops) {
    Summary::LoopClosure c;
    c.factor = loop.factor;
    c.chi2 = loop_chi2(loop);
    const double bound = inlier_bound(factors[loop.factor]);
    switch (options_.outliers) {
      case OutlierMethod::kNone:
        c.inlier = c.chi2 <= bound;
        break;
      case OutlierMethod::kDcs:
        c.weight = internal::DcsLoss::Weight(c.chi2, options_.dcs_phi);
        c.inlier = c.chi2 <= bound;
        break;
      case OutlierMethod::kGnc:
        c.weight = loop.weight->weight();
        c.inlier = c.weight >= 0.5;
        break;
      case OutlierMethod::kSwitchable:
        c.weight = *loop.switch_value;
        c.inlier = c.weight >= 0.5;
        break;
    }
    summary.num_outliers += c.inlier ? 0 : 1;
    summary.loop_closures.push_back(c);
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
  summary.final_inlier_chi2 = summary.final_chi2;
  summary.final_tls_cost = summary.final_chi2;
  for (const auto& c : summary.loop_closures) {
    if (c.inlier) continue;
    summary.final_inlier_chi2 -= c.chi2;
    summary.final_tls_cost += inlier_bound(factors[c.factor]) - c.chi2;
  }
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
