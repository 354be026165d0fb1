// python/src/optimizer_class.cc: the Optimizer class, its Summary, and the
// options plumbing of options.h. A solve runs without the GIL; the
// iteration callback takes it back (Ctrl-C, the user's callback, custom
// factors), so other Python threads run meanwhile.
#include <optional>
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

bool IsProperty(const py::object& type, const std::string& name) {
  static const py::handle property =
      py::object(py::module_::import("builtins").attr("property")).release();
  return py::hasattr(type, name.c_str()) && py::isinstance(type.attr(name.c_str()), property) &&
         name[0] != '_';
}

struct PyOptimizer {
  SolverOptions options;
};

SolverOptions SolverOptionsFrom(const py::object& options, const py::kwargs& kwargs) {
  if (!options.is_none() && !py::isinstance<SolverOptions>(options)) {
    throw py::type_error("Optimizer: options must be an OptimizerOptions or None");
  }
  SolverOptions result = options.is_none() ? SolverOptions() : options.cast<SolverOptions>();
  ApplyKwargs(py::cast(&result, py::return_value_policy::reference), kwargs, "Optimizer");
  ThrowIfError(result.options.Validate());
  return result;
}

void BindInitialization(py::module_& m) {
  py::class_<InitReport>(m, "InitReport", "How initialize() set the estimates.")
      .def_property_readonly("chosen", [](const InitReport& r) { return ToString(r.chosen); })
      .def_readonly("file_chi2", &InitReport::file_chi2, "−1 when the file lacked values.")
      .def_readonly("spanning_tree_chi2", &InitReport::spanning_tree_chi2, "−1: not computed.")
      .def_readonly("chordal_chi2", &InitReport::chordal_chi2, "−1: not computed.")
      .def_readonly("unreached", &InitReport::unreached, "Variables the tree did not reach.")
      .def("brief_report", &InitReport::BriefReport)
      .def("__repr__", &InitReport::BriefReport);
  m.def(
      "initialize",
      [](Graph& graph,
         const std::string& method,
         const std::optional<std::vector<Key>>& gauge,
         bool robust_chordal,
         const GncSchedule& schedule) {
        const InitMethod init = Unwrap(InitMethodFromString(method));
        const ValidationReport report = graph.Validate();
        if (!report.ok()) ThrowIfError(Status::InvalidGraph(report.ToString(5)));
        const std::vector<Key> roots = gauge ? *gauge : ChooseGauge(graph, {});
        return Unwrap(
            WithoutGil([&] { return Initialize(&graph, init, roots, robust_chordal, schedule); }));
      },
      py::arg("graph"),
      py::arg("method") = "auto",
      py::arg("gauge") = py::none(),
      py::arg("robust_chordal") = false,
      py::arg("schedule") = GncSchedule(),
      "Sets every variable's estimate: \"file\" (the file's values), \"spanning-tree\",\n"
      "\"odometry\", \"chordal\", or \"auto\" (the file's values when complete and no worse\n"
      "than the spanning tree's, else the lower-χ² of spanning tree and chordal) — what\n"
      "`fullslam optimize` does before it solves. gauge: the roots (default\n"
      "choose_gauge(graph)); robust_chordal: GNC-weighted loop closures in the chordal guess.");
  m.def("choose_gauge",
        &ChooseGauge,
        py::arg("graph"),
        py::arg("extra") = std::vector<Key>(),
        "The gauge the Optimizer would pick: `extra` plus fixed variables, then the\n"
        "smallest-id pose of each connected part with neither a fixed variable nor a prior.");
  m.def("tls_cost",
        &TlsCost,
        py::arg("graph"),
        py::arg("inlier_probability") = 0.99,
        "The truncated-least-squares cost of the graph's values (loop closures capped).");
}

}  // namespace

Optimizer::Options Solving(const SolverOptions& options) {
  Optimizer::Options solving = options.options;
  solving.callback = SolverCallback(options.callback);
  return solving;
}

void ApplyKwargs(const py::object& target, const py::kwargs& kwargs, const std::string& what) {
  const auto type = py::reinterpret_borrow<py::object>(target.get_type());
  for (const auto& item : kwargs) {
    const std::string name = py::str(item.first);
    if (!IsProperty(type, name)) {
      throw py::type_error(what + "() got an unexpected keyword argument '" + name + "'");
    }
    target.attr(name.c_str()) = item.second;
  }
}

std::string OptionsRepr(const py::object& self) {
  const auto type = py::reinterpret_borrow<py::object>(self.get_type());
  std::string text = py::str(type.attr("__name__"));
  text += "(";
  bool first = true;
  for (const py::handle name : py::list(type.attr("__dict__").attr("keys")())) {
    const std::string field = py::str(name);
    if (!IsProperty(type, field)) continue;
    text += (first ? "" : ", ") + field + "=" + std::string(py::repr(self.attr(name)));
    first = false;
  }
  return text + ")";
}

Optimizer::Summary CheckSummary(Optimizer::Summary summary) {
  StatusCode code = StatusCode::kOk;
  if (summary.termination == Termination::kInvalidGraph) code = StatusCode::kInvalidGraph;
  if (summary.termination == Termination::kInvalidOptions) code = StatusCode::kInvalidArgument;
  if (summary.termination == Termination::kFailure) code = StatusCode::kSolverFailure;
  if (code == StatusCode::kOk) return summary;
  const py::object cls = ExceptionClass(code);
  py::object error = cls(std::string(ToString(summary.termination)) + ": " + summary.message);
  error.attr("code") = ToString(code);
  error.attr("summary") = py::cast(std::move(summary));
  PyErr_SetObject(cls.ptr(), error.ptr());
  throw py::error_already_set();
}

void BindSummary(py::module_& m) {
  using Summary = Optimizer::Summary;
  py::class_<Summary>(m, "Summary", "What a solve did (Optimizer::Summary).")
      .def_property_readonly(
          "termination",
          [](const Summary& s) { return ToString(s.termination); },
          "\"converged\", \"no convergence\", \"failure\", \"user abort\" ...")
      .def_readonly("message", &Summary::message)
      .def_readonly("initial_chi2", &Summary::initial_chi2, "g2o's χ² before the solve.")
      .def_readonly("final_chi2", &Summary::final_chi2, "g2o's χ² after it.")
      .def_readonly("iterations", &Summary::iterations, "Iterations Ceres ran.")
      .def_readonly("time_s", &Summary::time_s, "Wall time, problem build included.")
      .def_readonly("solve_time_s", &Summary::solve_time_s, "Of which in Ceres's Solve().")
      .def_readonly("linear_solver", &Summary::linear_solver)
      .def_readonly("minimizer", &Summary::minimizer)
      .def_readonly("outlier_method", &Summary::outlier_method)
      .def_readonly("gauge", &Summary::gauge, "Variables held constant to fix the gauge.")
      .def_readonly("num_variables", &Summary::num_variables)
      .def_readonly("num_residuals", &Summary::num_residuals)
      .def_readonly("num_factors", &Summary::num_factors)
      .def_readonly("local",
                    &Summary::local,
                    "A window solve (Mapper.update): χ² and counts are the window's factors'.")
      .def_readonly("solver_report", &Summary::solver_report, "Ceres's FullReport().")
      .def_readonly("loop_closures", &Summary::loop_closures, "Each enabled loop closure.")
      .def_readonly("num_outliers", &Summary::num_outliers)
      .def_readonly("final_inlier_chi2", &Summary::final_inlier_chi2)
      .def_readonly("final_tls_cost", &Summary::final_tls_cost)
      .def_readonly("outlier_rounds", &Summary::outlier_rounds)
      .def_readonly("outlier_verify_rejections", &Summary::outlier_verify_rejections)
      .def_readonly("gnc_start_guess_tls", &Summary::gnc_start_guess_tls)
      .def_readonly("gnc_start_final_tls", &Summary::gnc_start_final_tls)
      .def_readonly("gnc_start_kept", &Summary::gnc_start_kept)
      .def_readonly("notes", &Summary::notes)
      .def_property_readonly("ok", &Summary::ok, "Converged or stopped at the iteration limit.")
      .def("brief_report", &Summary::BriefReport)
      .def("to_json", &Summary::ToJson)
      .def("to_dict",
           [](const Summary& s) { return py::module_::import("json").attr("loads")(s.ToJson()); })
      .def("__repr__", &Summary::BriefReport);
}

void BindOptimizerClass(py::module_& m) {
  py::class_<PyOptimizer>(
      m,
      "Optimizer",
      "Solves a factor graph with Ceres (CHOLMOD) and writes the estimates back. The cost\n"
      "is g2o's (χ² = Σ eᵀΩe); the gauge is fixed (fixed variables, else the smallest-id\n"
      "pose of each part without a prior); the graph changes only when the solve succeeds.\n"
      "Optimizer(options=None, **kwargs): keyword arguments of OptimizerOptions' names,\n"
      "checked at once (InvalidArgumentError).")
      .def(py::init([](const py::object& options, const py::kwargs& kwargs) {
             return PyOptimizer{SolverOptionsFrom(options, kwargs)};
           }),
           py::arg("options") = py::none())
      .def_property_readonly(
          "options", [](const PyOptimizer& o) { return o.options; }, "A copy of the options.")
      .def(
          "optimize",
          [](const PyOptimizer& self, Graph& graph) {
            const Optimizer optimizer(Solving(self.options));
            return CheckSummary(WithoutGil([&] { return optimizer.Optimize(&graph); }));
          },
          py::arg("graph"),
          "Solves `graph` in place (every variable needs an estimate: initialize()). Returns\n"
          "the Summary; raises InvalidGraphError or SolverError (with .summary) when nothing\n"
          "was solved, KeyboardInterrupt on Ctrl-C (graph unchanged). A callback returning\n"
          "False ends it with termination \"user abort\" and the graph unchanged.")
      .def(
          "marginals",
          [](const PyOptimizer& self, const Graph& graph, const std::vector<Key>& keys) {
            const Optimizer optimizer(Solving(self.options));
            return Unwrap(WithoutGil([&] { return optimizer.Marginals(graph, keys); }));
          },
          py::arg("graph"),
          py::arg("keys"),
          "Marginal covariances (tangent layout: Pose2 (x, y, θ); Pose3 (δt world, δθ\n"
          "right); points) at the graph's values, the gauge held (its covariance is zero).")
      .def(
          "joint_marginal",
          [](const PyOptimizer& self, const Graph& graph, const std::vector<Key>& keys) {
            const Optimizer optimizer(Solving(self.options));
            return Unwrap(WithoutGil([&] { return optimizer.JointMarginal(graph, keys); }));
          },
          py::arg("graph"),
          py::arg("keys"),
          "The joint covariance of `keys`, blocks in the order given.");
  BindInitialization(m);
}

}  // namespace fullslam::python
