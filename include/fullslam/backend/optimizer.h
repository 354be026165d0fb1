// fullslam/backend/optimizer.h
//
// Optimizer: solves a factor graph with Ceres (SuiteSparse CHOLMOD) and
// writes the estimates back. What it promises:
//  - the cost is g2o's: each factor's error (factor_errors.h) whitened with
//    U, UᵀU = Ω, so the reported χ² = Σ eᵀΩe equals g2o's on the same graph;
//  - SE2 angles and SE3 rotations live on their manifolds (pose2.h, pose3.h);
//  - the gauge is fixed: variables marked fixed (FIX lines, Options::fixed),
//    else in every connected part without a fixed variable or a prior, the
//    pose with the smallest id is held constant (as g2o holds its first
//    vertex). A graph with a free gauge is never handed to Ceres;
//  - the graph is only changed when the solve succeeds: on a failure (NaN,
//    divergence, interruption) the graph keeps its input values;
//  - outlier methods act on the factors whose role is kLoopClosure (graph.h);
//  - options are checked when the Optimizer is built: invalid ones make
//    every Optimize() return Termination::kInvalidOptions naming the field
//    and the value (status() says so at once).
// Optimizer and Mapper (mapper.h) share one engine (src/backend/problem.h):
// the same cost, gauge, outlier methods and marginal covariances.
// Thread-safety: an Optimizer is immutable after construction; Optimize()
// on different graphs may run concurrently; one graph must not be touched
// while it is optimised.
// Ceres stays behind this header: no Ceres type appears in it.
#ifndef FULLSLAM_BACKEND_OPTIMIZER_H_
#define FULLSLAM_BACKEND_OPTIMIZER_H_

#include <functional>
#include <string>
#include <vector>

#include "fullslam/common/status.h"
#include "fullslam/graph/graph.h"

namespace fullslam {

enum class MinimizerType {
  kLevenbergMarquardt,  // "lm": Ceres's trust-region LM.
  kDogleg,              // "dogleg": Powell's dogleg.
  kGaussNewton,         // "gn": LM started with a huge trust region, so every
                        // accepted step is the Gauss–Newton step; a step that
                        // raises χ² is still rejected (no blind GN).
};
const char* ToString(MinimizerType type);
Result<MinimizerType> MinimizerTypeFromString(const std::string& name);

enum class LinearSolverChoice {
  kAuto,     // "auto": see Options::linear_solver.
  kCholmod,  // "cholmod": sparse normal Cholesky (CHOLMOD) on the full system.
  kSchur,    // "schur": eliminate landmarks first (sparse Schur, CHOLMOD).
};
const char* ToString(LinearSolverChoice choice);
Result<LinearSolverChoice> LinearSolverChoiceFromString(const std::string& name);

enum class Termination {
  kNotRun,          // Optimize() was not called.
  kConverged,       // A tolerance was met.
  kNoConvergence,   // The iteration limit was reached first; estimates written.
  kFailure,         // Ceres failed or produced non-finite values; graph unchanged.
  kUserAbort,       // The callback asked to stop; graph unchanged.
  kInvalidGraph,    // Validation failed; nothing was solved.
  kInvalidOptions,  // The options are out of range (the message names which).
};
const char* ToString(Termination termination);

// How loop closures (Factor::IsLoopClosure) that may be false are handled.
enum class OutlierMethod {
  kNone,        // "none": least squares (with any per-factor robust kernel).
  kSwitchable,  // "switchable": switchable constraints (Sünderhauf & Protzel
                // 2012): a switch s ∈ [0, 1] per loop scales its residual,
                // with a prior (1 − s)/σ; an outlier when s < 0.5.
  kDcs,         // "dcs": dynamic covariance scaling (Agarwal et al. 2013),
                // w = min(1, 2Φ/(Φ + χ²)); an outlier when its final χ² exceeds
                // the inlier bound.
  kGnc,         // "gnc": graduated non-convexity with the truncated least
                // squares cost (Yang et al. 2020): re-solves with weights
                // that go from convex (μ small) to TLS (μ → ∞), μ ×1.4 per
                // round; an outlier when its weight ends below 0.5.
};
const char* ToString(OutlierMethod method);
Result<OutlierMethod> OutlierMethodFromString(const std::string& name);

// The schedule of graduated non-convexity — one for every GNC loop of the
// library: the solver's outer loop and the robust chordal guess.
struct GncSchedule {
  double mu_factor = 1.4;  // μ ← factor · μ per round (> 1).
  int max_rounds = 100;    // Rounds at most (≥ 1).
  // Settled when every weight is within 1e-6 of 0 or 1 and none changed by
  // this much in the last round (> 0).
  double weight_tolerance = 1e-6;
};

// The truncated-least-squares cost of the graph's current values: the χ² of
// every factor, a loop closure's capped at the chi-square quantile of
// `inlier_probability` for its dimension (what GNC minimises; compares two
// guesses or two solutions).
double TlsCost(const Graph& graph, double inlier_probability = 0.99);

class Optimizer {
 public:
  struct IterationReport {
    int iteration = 0;
    double chi2 = 0.0;       // 2 × Ceres cost (robustified if kernels are on).
    double step_norm = 0.0;  // ‖Δx‖ of this iteration.
    double trust_region_radius = 0.0;
    bool step_accepted = false;
    double time_s = 0.0;  // Since the solve started.
    int start = 0;        // GNC from two starts: 0 the first, 1 the second.
  };

  struct Options {
    // Minimiser; "gn" is usually fastest from a good initial guess.
    MinimizerType minimizer = MinimizerType::kGaussNewton;
    // kAuto: sparse Schur when landmarks outnumber poses, else sparse
    // normal Cholesky; both with CHOLMOD.
    LinearSolverChoice linear_solver = LinearSolverChoice::kAuto;
    // Most iterations; reaching it is reported as kNoConvergence.
    int max_iterations = 100;
    // Threads for Jacobian evaluation and the linear solver.
    int num_threads = 1;
    // Every stopping rule is relative: multiplying every information matrix
    // of a graph by a common s gives the same iterations and χ² × s (the
    // problem is handed to Ceres divided by the information's common scale:
    // the geometric mean over the factors of trace(Ω)/dim).
    // Stop when an iteration lowers χ² by less than this fraction.
    double function_tolerance = 1e-6;
    // Stop when the largest gradient entry is below this, in units of the
    // information's common scale (the gradient of χ²/2 divided by it).
    double gradient_tolerance = 1e-10;
    // Stop when ‖Δx‖ ≤ tolerance · (‖x‖ + tolerance). Ceres makes this
    // relative to ‖x‖, so far-off coordinates (1e9 m) would stop a solve
    // after one step at Ceres's default 1e-8: keep it tiny.
    double parameter_tolerance = 1e-14;
    // Extra variables to hold constant; with none, FIX lines and then the
    // smallest-id pose per unanchored part fix the gauge.
    std::vector<Key> fixed;
    // Called after every iteration; return false to stop the solve (the
    // graph is then left unchanged).
    std::function<bool(const IterationReport&)> callback;

    // Outlier-aware loop closures (see OutlierMethod) and their settings.
    OutlierMethod outliers = OutlierMethod::kNone;
    // A loop closure is an inlier when its χ² is below the chi-square
    // quantile of this probability for its dimension (GNC's c̄², and the
    // classification of "none" and "dcs").
    double inlier_probability = 0.99;
    double dcs_phi = 1.0;       // Φ of DCS.
    double switch_sigma = 1.0;  // σ of the switch prior.
    GncSchedule gnc_schedule;   // GNC's rounds (and the robust chordal guess's).
    // GNC starts at its TLS end (μ huge: weights = the inlier test at the
    // initial guess, re-tested after each solve) instead of the convex
    // surrogate: for a guess that false loops did not bend (the robust
    // chordal guess, initialization.h; `fullslam optimize` sets it then).
    bool gnc_trust_initial_guess = false;
    // With a trusted guess, GNC solves from 2 starts: the guess (trusted)
    // and the odometry chain (the convex surrogate) — the false loops can
    // corrupt the guess, or its inlier test lock out true loops — the one
    // with the lower TLS cost first; the solution with the lower final TLS
    // cost (what GNC minimises) is kept. 1: the guess alone.
    int gnc_starts = 2;
    // After GNC: reject, one at a time, accepted loops whose deletion χ²
    // (what removing them takes off the cost, from the joint marginal of
    // their poses) exceeds this quantile — each such flip lowers the TLS
    // cost — re-solving after each, at most `gnc_verify_rounds` times
    // (0: no verification).
    double gnc_verify_probability = 0.9999;
    int gnc_verify_rounds = 10;

    // Names the field, value and rule when an option is out of range.
    Status Validate() const;
  };

  struct Summary {
    Termination termination = Termination::kNotRun;
    std::string message = "Solve was not called.";
    double initial_chi2 = 0.0;  // g2o's χ² before and after.
    double final_chi2 = 0.0;
    int iterations = 0;         // Iterations Ceres ran (accepted or not).
    double time_s = 0.0;        // Wall time of Optimize(), problem build included.
    double solve_time_s = 0.0;  // Of which in Ceres's Solve().
    std::string linear_solver;  // As used: "SPARSE_NORMAL_CHOLESKY (SUITE_SPARSE)" …
    std::string minimizer;
    std::string outlier_method = "none";
    std::vector<Key> gauge;         // Variables held constant to fix the gauge.
    std::size_t num_variables = 0;  // Optimised (not fixed, touched).
    std::size_t num_residuals = 0;
    std::size_t num_factors = 0;
    // A local solve (Mapper::Update between full solves): only a window of
    // variables moved; the χ² and the counts above are those of the factors
    // on the window, not of the whole graph.
    bool local = false;
    // Ceres's FullReport(): where the time went (preprocessing, Jacobians,
    // linear solver). Empty when Ceres did not run.
    std::string solver_report;

    // Each enabled loop closure after the solve (empty when there are none).
    struct LoopClosure {
      std::size_t factor = 0;  // Index in graph.factors().
      double chi2 = 0.0;       // Unweighted eᵀΩe at the solution.
      double weight = 1.0;     // Switch value, DCS or GNC weight (1: plain).
      bool inlier = true;
    };
    std::vector<LoopClosure> loop_closures;
    std::size_t num_outliers = 0;    // Loop closures classified outliers.
    double final_inlier_chi2 = 0.0;  // final_chi2 without the outliers' terms.
    // The truncated-least-squares cost of the classification:
    // final_inlier_chi2 plus, per outlier, its inlier bound (what GNC
    // minimises; compares two robust solutions). TlsCost() (above) is the
    // same function of the values alone (each loop capped at its bound,
    // whatever its verdict): equal when every inlier is within its bound
    // and every outlier beyond it.
    double final_tls_cost = 0.0;
    int outlier_rounds = 0;             // GNC rounds run.
    int outlier_verify_rejections = 0;  // Loops the GNC verification rejected.
    // GNC from two starts (Options::gnc_starts): the TLS cost of each guess
    // and of each solution, in the order solved, and which was kept (-1:
    // one start).
    std::vector<double> gnc_start_guess_tls;
    std::vector<double> gnc_start_final_tls;
    int gnc_start_kept = -1;
    // What a user should know about how the solve went (one line each):
    // the two GNC starts, for instance.
    std::vector<std::string> notes;

    bool ok() const {
      return termination == Termination::kConverged || termination == Termination::kNoConvergence;
    }
    // One line: "converged: chi2 1.2e9 -> 137.91 in 6 iterations, 0.08 s (...)".
    std::string BriefReport() const;
    // The summary as a JSON object.
    std::string ToJson() const;
  };

  Optimizer();
  // Validates `options` (status() says the result).
  explicit Optimizer(Options options);

  // OK, or what is wrong with the options (then Optimize() does nothing).
  const Status& status() const { return status_; }

  // Solves `graph` in place: every variable must have an estimate
  // (initialization.h gives them one). Returns the summary; estimates are
  // written back only when summary.ok().
  Summary Optimize(Graph* graph) const;

  // Marginal covariances at the graph's current values (usually after
  // Optimize), with the gauge held (its variables' covariance is zero): the
  // Gauss–Newton information JᵀJ (robust weights applied, loop closures
  // that the outlier method has not switched off included) inverted on its
  // sparsity pattern by one sparse factorisation (a selected inverse), each
  // off-pattern entry by a solve. Tangent layout: Pose2 (x, y, θ); Pose3
  // (δt in the world frame, δθ on the right, pose3.h); points the world
  // frame. With GNC the factors weighed are those GNC would keep at these
  // values (its TLS inlier test). Mapper::Marginals is the same function.
  Result<std::vector<Eigen::MatrixXd>> Marginals(const Graph& graph,
                                                 const std::vector<Key>& ids) const;
  // The joint covariance of `ids`, blocks in the order given.
  Result<Eigen::MatrixXd> JointMarginal(const Graph& graph, const std::vector<Key>& ids) const;

  const Options& options() const { return options_; }

 private:
  Summary OptimizeFromTwoStarts(Graph* graph) const;
  Result<Eigen::MatrixXd> JointOrDiagonal(const Graph& graph,
                                          const std::vector<Key>& ids,
                                          bool joint) const;

  Options options_;
  Status status_;
};

// The gauge Optimizer would pick: `extra` plus fixed variables, then the
// smallest-id pose of each connected part with neither a fixed variable nor
// a prior. Parts with no pose get their smallest-id variable.
std::vector<Key> ChooseGauge(const Graph& graph, const std::vector<Key>& extra);

}  // namespace fullslam

#endif  // FULLSLAM_BACKEND_OPTIMIZER_H_
