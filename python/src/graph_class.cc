// python/src/graph_class.cc: the Graph class of graph/graph.h and the χ²
// functions of graph/factor_errors.h, plus the conversions of
// graph_convert.h. Every lookup is checked here first: the library treats a
// missing id as a caller bug (it aborts), Python gets an exception.
#include <map>
#include <string>
#include <utility>
#include <vector>

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "common.h"
#include "fullslam/graph/custom_factor.h"
#include "fullslam/graph/factor_errors.h"
#include "fullslam/graph/graph.h"
#include "graph_convert.h"

namespace fullslam::python {
namespace {

const Variable& Find(const Graph& g, Key id) {
  const Variable* v = g.FindVariable(id);
  if (v == nullptr) throw py::key_error("no variable " + std::to_string(id) + " in the graph");
  return *v;
}

const Variable& FindTyped(const Graph& g, Key id, VariableType type) {
  const Variable& v = Find(g, id);
  if (v.type != type) {
    ThrowInvalid("variable " + std::to_string(id) + " is a " + ToString(v.type) + ", not a " +
                 ToString(type));
  }
  if (!v.has_estimate) ThrowInvalid("variable " + std::to_string(id) + " has no estimate yet");
  return v;
}

std::size_t CheckIndex(const Graph& g, std::size_t index) {
  if (index >= g.factors().size()) {
    throw py::index_error("factor index " + std::to_string(index) + " out of range (" +
                          std::to_string(g.factors().size()) + " factors)");
  }
  return index;
}

// The factor's variables must exist and have estimates for its error.
void CheckEvaluable(const Graph& g, const Factor& f, const std::string& label) {
  for (int i = 0; i < f.num_keys(); ++i) {
    const Variable* v = g.FindVariable(f.key(i));
    if (v == nullptr || !v->has_estimate) {
      ThrowInvalid(label + ": variable " + std::to_string(f.key(i)) +
                   (v == nullptr ? " is not in the graph" : " has no estimate"));
    }
  }
}

// Evaluating a custom factor calls Python; its exception surfaces here.
template <typename Work>
auto EvaluatingCustom(Work&& work) -> decltype(work()) {
  PendingError::Clear();
  auto result = work();
  PendingError::Rethrow();
  return result;
}

void BindGraphVariables(py::class_<Graph>& c) {
  c.def(py::init<>())
      .def(
          "add_variable",
          [](Graph& g, const Variable& v) { ThrowIfError(g.AddVariable(v)); },
          py::arg("variable"),
          "Fails (InvalidGraphError) on a duplicate id; the graph is unchanged then.")
      .def(
          "add_pose",
          [](Graph& g, Key id, const Pose2& p) {
            ThrowIfError(g.AddVariable(Variable::FromPose2(id, p)));
          },
          py::arg("id"),
          py::arg("pose"))
      .def(
          "add_pose",
          [](Graph& g, Key id, const Pose3& p) {
            ThrowIfError(g.AddVariable(Variable::FromPose3(id, p)));
          },
          py::arg("id"),
          py::arg("pose"))
      .def(
          "add_point2",
          [](Graph& g, Key id, const Eigen::Vector2d& p) {
            ThrowIfError(g.AddVariable(Variable::FromPoint2(id, p)));
          },
          py::arg("id"),
          py::arg("point"))
      .def(
          "add_point3",
          [](Graph& g, Key id, const Eigen::Vector3d& p) {
            ThrowIfError(g.AddVariable(Variable::FromPoint3(id, p)));
          },
          py::arg("id"),
          py::arg("point"))
      .def("has_variable", &Graph::HasVariable, py::arg("id"))
      .def("variable", &Find, py::arg("id"), "A copy of the variable (KeyError if absent).")
      .def_property_readonly("variables", &Graph::variables, "Copies, in graph order.")
      .def(
          "keys",
          [](const Graph& g, const py::object& type) {
            std::vector<Key> keys;
            for (const Variable& v : g.variables()) {
              if (type.is_none() || v.type == VariableTypeFromName(py::str(type))) {
                keys.push_back(v.id);
              }
            }
            return keys;
          },
          py::arg("type") = py::none(),
          "Variable ids in graph order, of one type (\"Pose2\" ...) or all.")
      .def(
          "array",
          [](const Graph& g, const std::string& type_name) {
            const VariableType type = VariableTypeFromName(type_name);
            std::vector<const Variable*> of_type;
            for (const Variable& v : g.variables()) {
              if (v.type == type) of_type.push_back(&v);
            }
            Eigen::MatrixXd values(static_cast<Eigen::Index>(of_type.size()), AmbientSize(type));
            for (std::size_t i = 0; i < of_type.size(); ++i) {
              values.row(static_cast<Eigen::Index>(i)) = VariableValue(*of_type[i]).transpose();
            }
            return values;
          },
          py::arg("type"),
          "The values of every variable of `type`, one row each, in the order of keys(type).");
}

void BindGraphValues(py::class_<Graph>& c) {
  c.def(
       "pose2",
       [](const Graph& g, Key id) { return FindTyped(g, id, VariableType::kPose2).AsPose2(); },
       py::arg("id"))
      .def(
          "pose3",
          [](const Graph& g, Key id) { return FindTyped(g, id, VariableType::kPose3).AsPose3(); },
          py::arg("id"))
      .def(
          "point2",
          [](const Graph& g, Key id) { return FindTyped(g, id, VariableType::kPoint2).AsPoint2(); },
          py::arg("id"))
      .def(
          "point3",
          [](const Graph& g, Key id) { return FindTyped(g, id, VariableType::kPoint3).AsPoint3(); },
          py::arg("id"))
      .def(
          "set_value",
          [](Graph& g, Key id, const Eigen::VectorXd& value) {
            Find(g, id);
            SetVariableValue(g.FindMutableVariable(id), value);
          },
          py::arg("id"),
          py::arg("value"),
          "Sets the value (layout of Variable.value) and has_estimate.")
      .def(
          "set_fixed",
          [](Graph& g, Key id, bool fixed) {
            Find(g, id);
            g.FindMutableVariable(id)->fixed = fixed;
          },
          py::arg("id"),
          py::arg("fixed") = true)
      .def_property_readonly("num_variables", [](const Graph& g) { return g.variables().size(); })
      .def_property_readonly("num_poses", &Graph::NumPoses)
      .def_property_readonly("num_landmarks", &Graph::NumLandmarks);
}

void BindGraphFactors(py::class_<Graph>& c) {
  c.def("add_factor",
        &Graph::AddFactor,
        py::arg("factor"),
        "Returns its index. Keys are checked by validate(), not here.")
      .def_property_readonly("factors", &Graph::factors, "Copies, in graph order.")
      .def_property_readonly("num_factors", [](const Graph& g) { return g.factors().size(); })
      .def(
          "factor",
          [](const Graph& g, std::size_t i) { return g.factors()[CheckIndex(g, i)]; },
          py::arg("index"))
      .def(
          "set_factor",
          [](Graph& g, std::size_t i, const Factor& f) {
            g.mutable_factors()[CheckIndex(g, i)] = f;
          },
          py::arg("index"),
          py::arg("factor"))
      .def(
          "set_factor_enabled",
          [](Graph& g, std::size_t i, bool enabled) {
            g.mutable_factors()[CheckIndex(g, i)].enabled = enabled;
          },
          py::arg("index"),
          py::arg("enabled"))
      .def(
          "set_se3_offset",
          [](Graph& g, int id, const Pose3& offset) { g.SetSe3Offset(id, offset); },
          py::arg("id"),
          py::arg("offset"))
      .def_property_readonly("se3_offsets", &Graph::se3_offsets)
      .def(
          "connected_components",
          [](const Graph& g) {
            int n = 0;
            std::vector<int> component = g.ConnectedComponents(&n);
            return py::make_tuple(component, n);
          },
          "(component index per variable in graph order, number of components), over\n"
          "enabled factors.")
      .def("validate", &Graph::Validate, "Names every problem a solver would have with it.");
}

void BindGraphChi2(py::class_<Graph>& c) {
  c.def(
       "factor_error",
       [](const Graph& g, std::size_t i) {
         const Factor& f = g.factors()[CheckIndex(g, i)];
         CheckEvaluable(g, f, "factor " + std::to_string(i));
         return EvaluatingCustom([&] { return FactorError(f, g); });
       },
       py::arg("index"),
       "The unwhitened error e (a custom factor's whitened residual).")
      .def(
          "factor_chi2",
          [](const Graph& g, std::size_t i) {
            const Factor& f = g.factors()[CheckIndex(g, i)];
            CheckEvaluable(g, f, "factor " + std::to_string(i));
            return EvaluatingCustom([&] { return FactorChi2(f, g); });
          },
          py::arg("index"),
          "eᵀ Ω e of one factor at the current values.")
      .def(
          "total_chi2",
          [](const Graph& g) {
            for (std::size_t i = 0; i < g.factors().size(); ++i) {
              const Factor& f = g.factors()[i];
              for (int k = 0; k < f.num_keys(); ++k) {
                if (!g.HasVariable(f.key(k))) {
                  ThrowIfError(Status::InvalidGraph("factor " + std::to_string(i) + ": variable " +
                                                    std::to_string(f.key(k)) +
                                                    " is not in the graph"));
                }
              }
            }
            return EvaluatingCustom([&] { return TotalChi2(g); });
          },
          "Σ χ² over enabled factors whose variables all have estimates (g2o's χ²).")
      .def("copy", [](const Graph& g) { return Graph(g); })
      .def("__copy__", [](const Graph& g) { return Graph(g); })
      .def(
          "__deepcopy__", [](const Graph& g, const py::dict&) { return Graph(g); }, py::arg("memo"))
      .def("__repr__", [](const Graph& g) {
        return "Graph(" + std::to_string(g.variables().size()) + " variables, " +
               std::to_string(g.factors().size()) + " factors)";
      });
}

}  // namespace

Eigen::VectorXd VariableValue(const Variable& v) {
  Eigen::VectorXd value(AmbientSize(v.type));
  for (int i = 0; i < value.size(); ++i) value[i] = v.value[static_cast<std::size_t>(i)];
  return value;
}

RobustLoss RobustLossFromObject(const py::object& robust) {
  if (robust.is_none()) return RobustLoss();
  if (py::isinstance<py::str>(robust)) return Unwrap(RobustLossFromString(py::str(robust)));
  if (py::isinstance<RobustLoss>(robust)) return robust.cast<RobustLoss>();
  ThrowInvalid("robust: expected None, a spec like \"cauchy:1\" or a RobustLoss");
}

void BindGraphClass(py::module_& m) {
  py::class_<Graph> c(m,
                      "Graph",
                      "The factor graph: variables keyed by integer id and factors, plain data.\n"
                      "Solvers read a Graph and write estimates back; validate() names everything\n"
                      "wrong with it before a solver sees it. Copy it with copy().");
  BindGraphVariables(c);
  BindGraphValues(c);
  BindGraphFactors(c);
  BindGraphChi2(c);
}

}  // namespace fullslam::python
