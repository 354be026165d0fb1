// python/src/optimizer.cc: Optimizer (backend/optimizer.h) with its options
// as keyword arguments of the same names and defaults, its Summary as a
// typed object, marginal covariances as numpy arrays; initialize() and
// choose_gauge() of backend/initialization.h.
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "common.h"
#include "fullslam/backend/initialization.h"
#include "fullslam/backend/optimizer.h"
#include "options.h"

namespace fullslam::python {
namespace {

template <typename T>
void Field(py::class_<SolverOptions>& c,
           const char* name,
           T Optimizer::Options::*member,
           const char* doc) {
  c.def_property(
      name,
      [member](const SolverOptions& o) { return o.options.*member; },
      [member](SolverOptions& o, const T& value) { o.options.*member = value; },
      doc);
}

template <typename Enum>
void EnumField(py::class_<SolverOptions>& c,
               const char* name,
               Enum Optimizer::Options::*member,
               std::initializer_list<Enum> values,
               const char* doc) {
  c.def_property(
      name,
      [member](const SolverOptions& o) { return std::string(ToString(o.options.*member)); },
      [member, names = std::vector<Enum>(values), name](SolverOptions& o,
                                                        const std::string& value) {
        o.options.*member = EnumFromName(value, names, name);
      },
      doc);
}

void BindGncSchedule(py::module_& m) {
  py::class_<GncSchedule>(m, "GncSchedule", "The schedule of graduated non-convexity.")
      .def(py::init([](double mu_factor, int max_rounds, double weight_tolerance) {
             GncSchedule s;
             s.mu_factor = mu_factor;
             s.max_rounds = max_rounds;
             s.weight_tolerance = weight_tolerance;
             return s;
           }),
           py::arg("mu_factor") = GncSchedule().mu_factor,
           py::arg("max_rounds") = GncSchedule().max_rounds,
           py::arg("weight_tolerance") = GncSchedule().weight_tolerance)
      .def_readwrite("mu_factor", &GncSchedule::mu_factor, "μ ← factor · μ per round (> 1).")
      .def_readwrite("max_rounds", &GncSchedule::max_rounds, "Rounds at most (≥ 1).")
      .def_readwrite("weight_tolerance", &GncSchedule::weight_tolerance);
}

void BindOptimizerOptions(py::module_& m) {
  py::class_<SolverOptions> c(
      m,
      "OptimizerOptions",
      "Optimizer::Options: the same names and defaults; enum options by the library's\n"
      "names. OptimizerOptions(**kwargs) sets any of them.");
  c.def(py::init([](const py::kwargs& kwargs) { return NewFromKwargs<SolverOptions>(kwargs); }));
  EnumField(
      c,
      "minimizer",
      &Optimizer::Options::minimizer,
      {MinimizerType::kLevenbergMarquardt, MinimizerType::kDogleg, MinimizerType::kGaussNewton},
      "\"gn\" (default: LM started with a huge trust region), \"lm\" or \"dogleg\".");
  EnumField(
      c,
      "linear_solver",
      &Optimizer::Options::linear_solver,
      {LinearSolverChoice::kAuto, LinearSolverChoice::kCholmod, LinearSolverChoice::kSchur},
      "\"auto\": Schur when landmarks outnumber poses, else CHOLMOD; \"cholmod\"; \"schur\".");
  Field(c,
        "max_iterations",
        &Optimizer::Options::max_iterations,
        "Most iterations; reaching it is reported as \"no convergence\".");
  Field(c,
        "num_threads",
        &Optimizer::Options::num_threads,
        "Threads for Jacobian evaluation and the linear solver.");
  Field(c,
        "function_tolerance",
        &Optimizer::Options::function_tolerance,
        "Stop when an iteration lowers χ² by less than this fraction.");
  Field(
      c,
      "gradient_tolerance",
      &Optimizer::Options::gradient_tolerance,
      "Stop when the largest gradient entry is below this (in units of the information's scale).");
  Field(c,
        "parameter_tolerance",
        &Optimizer::Options::parameter_tolerance,
        "Stop when ‖Δx‖ ≤ tolerance · (‖x‖ + tolerance).");
  Field(c, "fixed", &Optimizer::Options::fixed, "Extra variables to hold constant.");
  EnumField(
      c,
      "outliers",
      &Optimizer::Options::outliers,
      {OutlierMethod::kNone, OutlierMethod::kSwitchable, OutlierMethod::kDcs, OutlierMethod::kGnc},
      "Outlier method on loop closures: \"none\", \"switchable\", \"dcs\", \"gnc\".");
  Field(c,
        "inlier_probability",
        &Optimizer::Options::inlier_probability,
        "A loop closure is an inlier when its χ² is below this chi-square quantile.");
  Field(c, "dcs_phi", &Optimizer::Options::dcs_phi, "Φ of DCS.");
  Field(c, "switch_sigma", &Optimizer::Options::switch_sigma, "σ of the switch prior.");
  Field(c, "gnc_schedule", &Optimizer::Options::gnc_schedule, "GNC's rounds.");
  Field(c,
        "gnc_trust_initial_guess",
        &Optimizer::Options::gnc_trust_initial_guess,
        "GNC starts at its TLS end (for a guess false loops did not bend).");
  Field(c,
        "gnc_starts",
        &Optimizer::Options::gnc_starts,
        "With a trusted guess: solve from the guess and the odometry chain (2) or the guess (1).");
  Field(c,
        "gnc_verify_probability",
        &Optimizer::Options::gnc_verify_probability,
        "Deletion-χ² quantile above which GNC's verification rejects an accepted loop.");
  Field(c,
        "gnc_verify_rounds",
        &Optimizer::Options::gnc_verify_rounds,
        "Verification re-solves at most (0: none).");
  c.def_property(
      "callback",
      [](const SolverOptions& o) { return o.callback ? o.callback->get() : py::none(); },
      [](SolverOptions& o, const py::object& f) {
        if (!f.is_none() && !PyCallable_Check(f.ptr())) ThrowInvalid("callback must be callable");
        o.callback = f.is_none() ? nullptr : std::make_shared<PyRef>(f);
      },
      "Called with an IterationReport after every iteration; return False to stop (the\n"
      "graph is then left unchanged).");
  c.def(
      "validate",
      [](const SolverOptions& o) { ThrowIfError(o.options.Validate()); },
      "Raises InvalidArgumentError naming the field, value and rule when one is out of range.");
  c.def("__repr__", &OptionsRepr);
}

void BindReports(py::module_& m) {
  using Report = Optimizer::IterationReport;
  py::class_<Report>(m, "IterationReport", "What the callback gets after each iteration.")
      .def_readonly("iteration", &Report::iteration)
      .def_readonly("chi2", &Report::chi2, "2 × Ceres cost (robustified if kernels are on).")
      .def_readonly("step_norm", &Report::step_norm)
      .def_readonly("trust_region_radius", &Report::trust_region_radius)
      .def_readonly("step_accepted", &Report::step_accepted)
      .def_readonly("time_s", &Report::time_s, "Since the solve started.")
      .def_readonly("start", &Report::start, "GNC from two starts: 0 the first, 1 the second.");

  using Loop = Optimizer::Summary::LoopClosure;
  py::class_<Loop>(m, "LoopClosureResult", "One enabled loop closure after the solve.")
      .def_readonly("factor", &Loop::factor, "Index in graph.factors.")
      .def_readonly("chi2", &Loop::chi2, "Unweighted eᵀΩe at the solution.")
      .def_readonly("weight", &Loop::weight, "Switch value, DCS or GNC weight (1: plain).")
      .def_readonly("inlier", &Loop::inlier)
      .def("__repr__", [](const Loop& l) {
        return "LoopClosureResult(factor=" + std::to_string(l.factor) +
               (l.inlier ? ", inlier)" : ", outlier)");
      });
  BindSummary(m);
}

}  // namespace

void BindOptimizer(py::module_& m) {
  BindGncSchedule(m);
  BindOptimizerOptions(m);
  BindReports(m);
  BindOptimizerClass(m);
}

}  // namespace fullslam::python
