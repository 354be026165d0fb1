#include "fullslam/backend/optimizer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <memory>
#include <unordered_set>

#include <ceres/ceres.h>
#include <boost/math/distributions/chi_squared.hpp>
#include <nlohmann/json.hpp>

#include "backend/problem.h"
#include "fullslam/backend/initialization.h"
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
    case Termination::kInvalidOptions:
      return "invalid options";
  }
  return "unknown";
}

namespace {

// "name = value must be rule", the way Ceres's Solver::Options::IsValid says it.
std::string Bad(const char* name, double value, const char* rule) {
  char text[160];
  std::snprintf(text, sizeof text, "Optimizer::Options::%s = %.17g %s", name, value, rule);
  return text;
}

}  // namespace

Status Optimizer::Options::Validate() const {
  struct Rule {
    bool ok;
    const char* name;
    double value;
    const char* rule;
  };
  const GncSchedule& g = gnc_schedule;
  const Rule rules[] = {
      {max_iterations >= 0, "max_iterations", double(max_iterations), "must be >= 0"},
      {num_threads >= 1, "num_threads", double(num_threads), "must be >= 1"},
      {function_tolerance >= 0.0, "function_tolerance", function_tolerance, "must be >= 0"},
      {gradient_tolerance >= 0.0, "gradient_tolerance", gradient_tolerance, "must be >= 0"},
      {parameter_tolerance >= 0.0, "parameter_tolerance", parameter_tolerance, "must be >= 0"},
      {inlier_probability > 0.0 && inlier_probability < 1.0,
       "inlier_probability",
       inlier_probability,
       "must be in (0, 1)"},
      {dcs_phi > 0.0 && std::isfinite(dcs_phi), "dcs_phi", dcs_phi, "must be finite and > 0"},
      {switch_sigma > 0.0 && std::isfinite(switch_sigma),
       "switch_sigma",
       switch_sigma,
       "must be finite and > 0"},
      {g.mu_factor > 1.0 && std::isfinite(g.mu_factor),
       "gnc_schedule.mu_factor",
       g.mu_factor,
       "must be finite and > 1"},
      {g.max_rounds >= 1, "gnc_schedule.max_rounds", double(g.max_rounds), "must be >= 1"},
      {g.weight_tolerance > 0.0,
       "gnc_schedule.weight_tolerance",
       g.weight_tolerance,
       "must be > 0"},
      {gnc_verify_probability > 0.0 && gnc_verify_probability < 1.0,
       "gnc_verify_probability",
       gnc_verify_probability,
       "must be in (0, 1)"},
      {gnc_verify_rounds >= 0, "gnc_verify_rounds", double(gnc_verify_rounds), "must be >= 0"},
      {gnc_starts == 1 || gnc_starts == 2, "gnc_starts", double(gnc_starts), "must be 1 or 2"},
  };
  for (const Rule& r : rules) {
    if (!r.ok) return Status::InvalidArgument(Bad(r.name, r.value, r.rule));
  }
  return Status::Ok();
}

Optimizer::Optimizer() : Optimizer(Options()) {}
Optimizer::Optimizer(Options options)
    : options_(std::move(options)), status_(options_.Validate()) {}

std::string Optimizer::Summary::BriefReport() const {
  char buffer[512];
  std::snprintf(buffer,
                sizeof(buffer),
                "%s: %schi2 %.9g -> %.9g in %d iterations, %.3f s (solve %.3f s), %s, %s%s%s",
                fullslam::ToString(termination),
                local ? "window " : "",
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
  if (local) j["local"] = true;  // Only a window solve says so (Mapper::Update).
  j["outlier_method"] = outlier_method;
  j["loop_closures"] = loop_closures.size();
  j["outliers"] = num_outliers;
  j["final_inlier_chi2"] = final_inlier_chi2;
  j["outlier_rounds"] = outlier_rounds;
  j["outlier_verify_rejections"] = outlier_verify_rejections;
  j["final_tls_cost"] = final_tls_cost;
  if (gnc_start_kept >= 0) {
    j["gnc_start_guess_tls"] = gnc_start_guess_tls;
    j["gnc_start_final_tls"] = gnc_start_final_tls;
    j["gnc_start_kept"] = gnc_start_kept;
  }
  j["notes"] = notes;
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

// The checks every entry point makes before the engine sees the graph.
Status CheckGraphForSolve(const Graph& graph, const std::vector<Key>& fixed) {
  const ValidationReport report = graph.Validate();
  if (!report.ok()) return Status::InvalidGraph(report.ToString(5));
  for (Key id : fixed) {
    if (!graph.HasVariable(id)) {
      return Status::InvalidGraph("fixed variable " + std::to_string(id) + " is not in the graph");
    }
  }
  for (const auto& v : graph.variables()) {
    if (!v.has_estimate) {
      return Status::InvalidGraph("variable " + std::to_string(v.id) +
                                  " has no estimate; initialise the graph first");
    }
  }
  return Status::Ok();
}

}  // namespace

Optimizer::Summary Optimizer::Optimize(Graph* graph) const {
  const auto start = std::chrono::steady_clock::now();
  Summary summary;
  summary.minimizer = ToString(options_.minimizer);
  if (!status_.ok()) {
    summary.termination = Termination::kInvalidOptions;
    summary.message = status_.message();
    return summary;
  }
  if (Status s = CheckGraphForSolve(*graph, options_.fixed); !s.ok()) {
    summary.termination = Termination::kInvalidGraph;
    summary.message = s.message();
    return summary;
  }
  const bool any_loop = std::any_of(graph->factors().begin(),
                                    graph->factors().end(),
                                    [](const Factor& f) { return f.enabled && f.IsLoopClosure(); });
  if (options_.outliers == OutlierMethod::kGnc && options_.gnc_trust_initial_guess &&
      options_.gnc_starts == 2 && any_loop) {
    summary = OptimizeFromTwoStarts(graph);
  } else {
    summary = internal::SolveEngine(graph, options_, /*fast_removal=*/false).Solve(start);
  }
  summary.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

// GNC from two starts (Options::gnc_starts): the trusted guess in the graph
// and the odometry chain; the lower-TLS guess first, the lower final TLS
// cost kept.
Optimizer::Summary Optimizer::OptimizeFromTwoStarts(Graph* graph) const {
  const auto start = std::chrono::steady_clock::now();
  Graph other = *graph;
  const std::vector<Key> gauge = ChooseGauge(*graph, options_.fixed);
  if (!Initialize(&other, InitMethod::kOdometry, gauge, true, options_.gnc_schedule).ok()) {
    return internal::SolveEngine(graph, options_, false).Solve(start);
  }
  const double chordal_cost = TlsCost(*graph, options_.inlier_probability);
  const double odometry_cost = TlsCost(other, options_.inlier_probability);
  Options first = options_, second = options_;
  second.gnc_trust_initial_guess = false;
  const bool odometry_first = odometry_cost < chordal_cost;
  if (odometry_first) {
    std::swap(*graph, other);
    std::swap(first.gnc_trust_initial_guess, second.gnc_trust_initial_guess);
  }
  char text[240];
  std::snprintf(
      text,
      sizeof text,
      "gnc from two starts, the %s first (TLS cost of the guess: chordal %.6g, "
      "odometry %.6g)",
      odometry_first ? "odometry chain (convex surrogate)" : "robust chordal guess (trusted)",
      chordal_cost,
      odometry_cost);
  Summary summary = internal::SolveEngine(graph, first, false).Solve(start, 0);
  summary.notes.emplace_back(text);
  summary.gnc_start_guess_tls = {odometry_first ? odometry_cost : chordal_cost,
                                 odometry_first ? chordal_cost : odometry_cost};
  summary.gnc_start_final_tls = {summary.final_tls_cost};
  summary.gnc_start_kept = 0;
  if (!summary.ok()) return summary;
  Summary other_summary = internal::SolveEngine(&other, second, false).Solve(start, 1);
  const bool take_second =
      other_summary.ok() && other_summary.final_tls_cost < summary.final_tls_cost;
  const double second_cost =
      other_summary.ok() ? other_summary.final_tls_cost : std::numeric_limits<double>::infinity();
  std::snprintf(text,
                sizeof text,
                "gnc final TLS cost: first start %.9g, second %.9g; kept the %s",
                summary.final_tls_cost,
                second_cost,
                take_second ? "second" : "first");
  summary.notes.emplace_back(text);
  summary.gnc_start_final_tls.push_back(second_cost);
  if (other_summary.termination == Termination::kUserAbort) {
    summary.termination = Termination::kUserAbort;
    summary.message = other_summary.message;
    return summary;
  }
  if (take_second) {
    *graph = std::move(other);
    other_summary.notes = std::move(summary.notes);
    other_summary.gnc_start_guess_tls = summary.gnc_start_guess_tls;
    other_summary.gnc_start_final_tls = summary.gnc_start_final_tls;
    other_summary.gnc_start_kept = 1;
    return other_summary;
  }
  return summary;
}

Result<std::vector<Eigen::MatrixXd>> Optimizer::Marginals(const Graph& graph,
                                                          const std::vector<Key>& ids) const {
  Result<Eigen::MatrixXd> side_by_side = JointOrDiagonal(graph, ids, false);
  if (!side_by_side.ok()) return side_by_side.status();
  return internal::SplitDiagonalBlocks(graph, ids, *side_by_side);
}

Result<Eigen::MatrixXd> Optimizer::JointMarginal(const Graph& graph,
                                                 const std::vector<Key>& ids) const {
  return JointOrDiagonal(graph, ids, true);
}

Result<Eigen::MatrixXd> Optimizer::JointOrDiagonal(const Graph& graph,
                                                   const std::vector<Key>& ids,
                                                   bool joint) const {
  if (!status_.ok()) return status_;
  if (Status s = CheckGraphForSolve(graph, options_.fixed); !s.ok()) return s;
  Graph copy = graph;
  internal::SolveEngine engine(&copy, options_, false);
  engine.ClassifyLoopsAtCurrentValues();
  return engine.Covariance(ids, joint);
}

}  // namespace fullslam
