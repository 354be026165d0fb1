// python/src/options.h
//
// How options travel from Python: each options struct is a class whose
// fields are properties of the C++ names, and a constructor or a solver
// takes them as keyword arguments (ApplyKwargs sets each, an unknown name is
// a TypeError). SolverOptions is Optimizer::Options plus the Python
// callback, which Solving() turns into the interrupt-aware callback of
// common.h. Shared by optimizer.cc, optimizer_class.cc and mapper.cc.
#ifndef FULLSLAM_PYTHON_SRC_OPTIONS_H_
#define FULLSLAM_PYTHON_SRC_OPTIONS_H_

#include <memory>
#include <string>

#include <pybind11/pybind11.h>

#include "common.h"
#include "fullslam/backend/optimizer.h"

namespace fullslam::python {

struct SolverOptions {
  Optimizer::Options options;       // callback unused: see `callback`.
  std::shared_ptr<PyRef> callback;  // The user's Python callable, or null.
};

// The options a solve runs with: `options` with SolverCallback(callback).
Optimizer::Options Solving(const SolverOptions& options);

// Sets each keyword argument as a property of `target` (a bound options
// object); a name that is not one of its properties is a TypeError naming
// `what`.
void ApplyKwargs(const py::object& target, const py::kwargs& kwargs, const std::string& what);

// A new T with `kwargs` applied (for py::init of options classes).
template <typename T>
std::unique_ptr<T> NewFromKwargs(const py::kwargs& kwargs) {
  auto object = std::make_unique<T>();
  const py::object view = py::cast(object.get(), py::return_value_policy::reference);
  ApplyKwargs(view, kwargs, py::str(view.get_type().attr("__name__")));
  return object;
}

// "Name(field=value, ...)" over the properties of a bound options object.
std::string OptionsRepr(const py::object& self);

// Raises the exception for a summary that is neither a solution nor a stop
// the user asked for (invalid graph, solver failure), with the summary as
// its `summary` attribute; else returns it.
Optimizer::Summary CheckSummary(Optimizer::Summary summary);

void BindSummary(py::module_& m);
void BindOptimizerClass(py::module_& m);

}  // namespace fullslam::python

#endif  // FULLSLAM_PYTHON_SRC_OPTIONS_H_
