// python/src/custom_factor.cc: fullslam.CustomFactor, a residual (and
// optionally its Jacobians) written in Python, as a graph/custom_factor.h
// CustomFactor. The solver calls it without the GIL; each evaluation takes
// the GIL, copies the values into numpy arrays and calls Python, so it is
// much slower than a C++ factor (docs/python.md gives the figures) and
// evaluations from several solver threads run one at a time. An exception
// in the Python code makes the evaluation fail (the solver sees a step it
// cannot take) and is raised when the solve returns.
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "common.h"
#include "fullslam/graph/custom_factor.h"
#include "graph_convert.h"

namespace fullslam::python {
namespace {

using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

// Raises ValueError(message) into PendingError (the GIL is held).
void StoreValueError(const std::string& message) {
  PyErr_SetString(PyExc_ValueError, message.c_str());
  PendingError::Store(py::error_already_set());
}

class PyCustomFactor final : public CustomFactor {
 public:
  PyCustomFactor(std::vector<Key> keys,
                 std::vector<VariableType> types,
                 int residual_dim,
                 py::object residual,
                 py::object jacobian)
      : CustomFactor(keys, types, residual_dim),
        residual_(std::make_shared<PyRef>(std::move(residual))),
        jacobian_(jacobian.is_none() ? nullptr : std::make_shared<PyRef>(std::move(jacobian))),
        numeric_(std::move(keys),
                 std::move(types),
                 residual_dim,
                 [this](const double* const* values, double* r) {
                   py::gil_scoped_acquire gil;
                   return CallResidual(Values(values), r);
                 }) {}

  bool Evaluate(const double* const* values,
                double* residual,
                double* const* jacobians) const override {
    // Without a Jacobian callable: the library's central differences, each
    // difference one call of the residual.
    if (!jacobian_) return numeric_.Evaluate(values, residual, jacobians);
    py::gil_scoped_acquire gil;
    const py::list arrays = Values(values);
    if (!CallResidual(arrays, residual)) return false;
    if (jacobians == nullptr) return true;
    return CallJacobian(arrays, jacobians);
  }

  const py::object& residual_function() const { return residual_->get(); }
  py::object jacobian_function() const { return jacobian_ ? jacobian_->get() : py::none(); }

 private:
  // The values as numpy arrays (copies), in the layout of Variable::value.
  py::list Values(const double* const* values) const {
    py::list arrays;
    for (std::size_t k = 0; k < types().size(); ++k) {
      const auto n = static_cast<py::ssize_t>(AmbientSize(types()[k]));
      arrays.append(Array(n, values[k]));
    }
    return arrays;
  }

  // The GIL is held. False: the residual cannot be evaluated here (the
  // callable returned None or False, or raised: then PendingError has it).
  bool CallResidual(const py::list& arrays, double* residual) const {
    if (PendingError::Pending()) return false;
    try {
      const py::object r = residual_->get()(arrays);
      if (r.is_none() || (py::isinstance<py::bool_>(r) && !py::bool_(r))) return false;
      const Array a = Array::ensure(r);
      if (!a || a.size() != residual_dim()) {
        StoreValueError("custom factor: the residual must have " + std::to_string(residual_dim()) +
                        " numbers");
        return false;
      }
      std::copy(a.data(), a.data() + a.size(), residual);
      return true;
    } catch (py::error_already_set& e) {
      PendingError::Store(std::move(e));
      return false;
    }
  }

  bool CallJacobian(const py::list& arrays, double* const* jacobians) const {
    if (PendingError::Pending()) return false;
    try {
      const py::object result = jacobian_->get()(arrays);
      if (result.is_none()) return false;
      const py::sequence blocks = py::reinterpret_borrow<py::sequence>(result);
      if (!py::isinstance<py::sequence>(result) || blocks.size() != types().size()) {
        StoreValueError("custom factor: the jacobian must return one matrix per key (" +
                        std::to_string(types().size()) + ")");
        return false;
      }
      for (std::size_t k = 0; k < types().size(); ++k) {
        if (jacobians[k] == nullptr) continue;
        const Array J = Array::ensure(blocks[k]);
        const int cols = TangentSize(types()[k]);
        if (!J || J.ndim() != 2 || J.shape(0) != residual_dim() || J.shape(1) != cols) {
          StoreValueError("custom factor: jacobian " + std::to_string(k) + " must be " +
                          std::to_string(residual_dim()) + "x" + std::to_string(cols));
          return false;
        }
        std::copy(J.data(), J.data() + J.size(), jacobians[k]);  // Row-major, as promised.
      }
      return true;
    } catch (py::error_already_set& e) {
      PendingError::Store(std::move(e));
      return false;
    }
  }

  std::shared_ptr<PyRef> residual_;
  std::shared_ptr<PyRef> jacobian_;
  NumericCustomFactor numeric_;
};

// What CustomFactor's constructor would abort on, as exceptions.
std::shared_ptr<PyCustomFactor> MakeCustomFactor(std::vector<Key> keys,
                                                 const std::vector<std::string>& type_names,
                                                 int residual_dim,
                                                 py::object residual,
                                                 py::object jacobian) {
  if (keys.empty()) ThrowInvalid("CustomFactor: needs at least one key");
  if (keys.size() != type_names.size()) {
    ThrowInvalid("CustomFactor: " + std::to_string(keys.size()) + " keys but " +
                 std::to_string(type_names.size()) + " types");
  }
  if (std::set<Key>(keys.begin(), keys.end()).size() != keys.size()) {
    ThrowInvalid("CustomFactor: the keys must be distinct");
  }
  if (residual_dim < 1) ThrowInvalid("CustomFactor: residual_dim must be >= 1");
  if (!PyCallable_Check(residual.ptr())) ThrowInvalid("CustomFactor: residual must be callable");
  if (!jacobian.is_none() && !PyCallable_Check(jacobian.ptr())) {
    ThrowInvalid("CustomFactor: jacobian must be callable or None");
  }
  std::vector<VariableType> types;
  for (const std::string& name : type_names) types.push_back(VariableTypeFromName(name));
  return std::make_shared<PyCustomFactor>(
      std::move(keys), std::move(types), residual_dim, std::move(residual), std::move(jacobian));
}

}  // namespace

void BindCustomFactor(py::module_& m) {
  py::class_<CustomFactor, std::shared_ptr<CustomFactor>>(
      m, "CustomFactorBase", "A user-defined residual as the library sees it (see CustomFactor).")
      .def_property_readonly("keys", &CustomFactor::keys)
      .def_property_readonly("types",
                             [](const CustomFactor& f) {
                               std::vector<std::string> names;
                               for (VariableType t : f.types()) names.emplace_back(ToString(t));
                               return names;
                             })
      .def_property_readonly("residual_dim", &CustomFactor::residual_dim);

  py::class_<PyCustomFactor, CustomFactor, std::shared_ptr<PyCustomFactor>>(
      m,
      "CustomFactor",
      "A residual written in Python, for Graph.add_factor(Factor.custom(f)) or\n"
      "Mapper.add_custom_factor(f).\n\n"
      "residual(values) gets one numpy array per key, in the layout of Variable.value\n"
      "(Pose2 x y θ; Pose3 tx ty tz qx qy qz qw; points x y [z]), and returns the\n"
      "WHITENED residual (χ² = ‖r‖²: divide by σ yourself) of residual_dim numbers, or\n"
      "None when it cannot be evaluated there. jacobian(values), when given, returns one\n"
      "residual_dim x TangentSize matrix per key: ∂r/∂δ in the tangent the solver\n"
      "perturbs (Pose2 (δx, δy, δθ) added; Pose3 δt added to t, δθ on the right; points\n"
      "added). Without it the Jacobians are central differences of the residual.\n"
      "Each evaluation takes the GIL and calls Python: far slower than a C++ factor.")
      .def(py::init(&MakeCustomFactor),
           py::arg("keys"),
           py::arg("types"),
           py::arg("residual_dim"),
           py::arg("residual"),
           py::arg("jacobian") = py::none())
      .def_property_readonly("residual", &PyCustomFactor::residual_function)
      .def_property_readonly("jacobian", &PyCustomFactor::jacobian_function);
}

}  // namespace fullslam::python
