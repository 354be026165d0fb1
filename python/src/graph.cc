// python/src/graph.cc: Variable, Factor, RobustLoss, ValidationReport and
// Graph of graph/graph.h, with the χ² functions of graph/factor_errors.h.
// Python gets copies of variables and factors (a reference into a vector
// that grows would dangle); the Graph's methods change them in place.
#include <cmath>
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
#include "fullslam/io/graph_io.h"
#include "graph_convert.h"

namespace fullslam::python {
namespace {

const std::initializer_list<FactorType> kFactorTypes = {FactorType::kPrior,
                                                        FactorType::kBetweenPose2,
                                                        FactorType::kBetweenPose3,
                                                        FactorType::kPosePoint2,
                                                        FactorType::kPosePoint3,
                                                        FactorType::kRangeBearing2,
                                                        FactorType::kBetweenPoint2,
                                                        FactorType::kCustom};

// How many doubles of Factor::measurement a factor uses.
int MeasurementSize(const Factor& f) {
  switch (f.type) {
    case FactorType::kPrior:
      return AmbientSize(f.prior_type);
    case FactorType::kBetweenPose2:
      return 3;
    case FactorType::kBetweenPose3:
      return 7;
    case FactorType::kPosePoint3:
      return 3;
    case FactorType::kPosePoint2:
    case FactorType::kRangeBearing2:
    case FactorType::kBetweenPoint2:
      return 2;
    case FactorType::kCustom:
      return 0;
  }
  return 0;
}

void BindVariable(py::module_& m) {
  py::class_<Variable>(
      m,
      "Variable",
      "A graph variable: id, type (\"Pose2\", \"Pose3\", \"Point2\", \"Point3\"),\n"
      "value (Pose2 x y θ; Pose3 tx ty tz qx qy qz qw; points x y [z]), fixed,\n"
      "has_estimate (false until a file or an initialiser gives one).")
      .def(py::init([](Key id, const std::string& type) {
             return Variable::Uninitialized(id, VariableTypeFromName(type));
           }),
           py::arg("id"),
           py::arg("type"),
           "A placeholder without an estimate.")
      .def_static("from_pose2", &Variable::FromPose2, py::arg("id"), py::arg("pose"))
      .def_static("from_pose3", &Variable::FromPose3, py::arg("id"), py::arg("pose"))
      .def_static("from_point2", &Variable::FromPoint2, py::arg("id"), py::arg("point"))
      .def_static("from_point3", &Variable::FromPoint3, py::arg("id"), py::arg("point"))
      .def_readwrite("id", &Variable::id)
      .def_property(
          "type",
          [](const Variable& v) { return ToString(v.type); },
          [](Variable& v, const std::string& name) { v.type = VariableTypeFromName(name); })
      .def_property(
          "value",
          [](const Variable& v) { return VariableValue(v); },
          [](Variable& v, const Eigen::VectorXd& value) { SetVariableValue(&v, value); },
          "The value in the layout of its type (setting it sets has_estimate).")
      .def_readwrite("fixed", &Variable::fixed, "Held constant by the solver.")
      .def_readwrite("has_estimate", &Variable::has_estimate)
      .def("__repr__", [](const Variable& v) {
        return "Variable(id=" + std::to_string(v.id) + ", type=" + ToString(v.type) +
               (v.fixed ? ", fixed" : "") + (v.has_estimate ? "" : ", no estimate") + ")";
      });
}

void BindRobustLoss(py::module_& m) {
  py::class_<RobustLoss>(m,
                         "RobustLoss",
                         "A Ceres robust kernel (\"none\", \"huber\", \"cauchy\", \"soft_l1\",\n"
                         "\"arctan\", \"tukey\") and its scale in whitened units (√χ²).")
      .def(py::init([](const std::string& kernel, double scale) {
             RobustLoss robust;
             robust.kernel = Unwrap(RobustKernelFromString(kernel));
             if (!(scale > 0.0) || !std::isfinite(scale)) {
               ThrowInvalid("robust scale must be a positive finite number");
             }
             robust.scale = scale;
             return robust;
           }),
           py::arg("kernel") = "none",
           py::arg("scale") = 1.0)
      .def_static(
          "parse",
          [](const std::string& spec) { return Unwrap(RobustLossFromString(spec)); },
          py::arg("spec"),
          "\"KERNEL\" or \"KERNEL:SCALE\", e.g. \"cauchy:1\".")
      .def_property_readonly("kernel", [](const RobustLoss& r) { return ToString(r.kernel); })
      .def_readonly("scale", &RobustLoss::scale)
      .def("__repr__", [](const RobustLoss& r) {
        return std::string("RobustLoss(\"") + ToString(r.kernel) + "\", " + FormatDouble(r.scale) +
               ")";
      });
}

void BindFactorFields(py::class_<Factor>& c) {
  c.def_property_readonly("type", [](const Factor& f) { return ToString(f.type); })
      .def_property_readonly(
          "keys",
          [](const Factor& f) {
            std::vector<Key> keys;
            for (int i = 0; i < f.num_keys(); ++i) keys.push_back(f.key(i));
            return keys;
          },
          "The variables it connects, in order.")
      .def_property_readonly(
          "measurement",
          [](const Factor& f) {
            Eigen::VectorXd z(MeasurementSize(f));
            for (int i = 0; i < z.size(); ++i) z[i] = f.measurement[static_cast<std::size_t>(i)];
            return z;
          },
          "Layout as Variable.value for the measured type; range–bearing: (r, φ).")
      .def_property(
          "information",
          &Factor::Information,
          [](Factor& f, const Eigen::MatrixXd& omega) {
            if (f.type == FactorType::kCustom) ThrowInvalid("a custom factor has no information");
            if (omega.rows() != f.dim || omega.cols() != f.dim) {
              ThrowInvalid("information must be " + std::to_string(f.dim) + "x" +
                           std::to_string(f.dim));
            }
            f.information.topLeftCorner(f.dim, f.dim) = omega;
          },
          "Ω (dim x dim); identity for a custom factor (its residual is whitened).")
      .def_property(
          "robust",
          [](const Factor& f) { return f.robust; },
          [](Factor& f, const py::object& robust) { f.robust = RobustLossFromObject(robust); },
          "The robust kernel (a RobustLoss, a spec like \"cauchy:1\", or None).")
      .def_readwrite("enabled", &Factor::enabled, "Disabled factors stay in the graph, unused.")
      .def_property(
          "role",
          [](const Factor& f) { return ToString(f.role); },
          [](Factor& f, const std::string& role) { f.role = FactorRoleFromName(role); },
          "\"odometry\", \"loop_closure\", \"landmark\", \"prior\" or \"other\"; outlier\n"
          "methods act on loop closures only.")
      .def_readonly("dim", &Factor::dim, "Residual dimension.")
      .def_readonly("offset_id", &Factor::offset_id, "pose-point 3D: the SE3 offset id.")
      .def_property_readonly(
          "custom_factor",
          [](const Factor& f) { return std::const_pointer_cast<CustomFactor>(f.custom); },
          "The CustomFactor of a custom factor, else None.")
      .def("is_loop_closure", &Factor::IsLoopClosure)
      .def("__repr__", [](const Factor& f) {
        std::string keys;
        for (int i = 0; i < f.num_keys(); ++i) keys += (i ? ", " : "") + std::to_string(f.key(i));
        return std::string("Factor(") + ToString(f.type) + ", keys=[" + keys +
               "], role=" + ToString(f.role) + (f.enabled ? "" : ", disabled") + ")";
      });
}

void BindFactorConstructors(py::class_<Factor>& c) {
  c.def_static(
       "between_pose2",
       [](Key a, Key b, const Pose2& z, const Eigen::Matrix3d& info, const std::string& role) {
         return Factor::BetweenPose2(a, b, z, info, FactorRoleFromName(role));
       },
       py::arg("from_"),
       py::arg("to"),
       py::arg("z"),
       py::arg("information"),
       py::arg("role") = "odometry")
      .def_static(
          "between_pose3",
          [](Key a, Key b, const Pose3& z, const Matrix6d& info, const std::string& role) {
            return Factor::BetweenPose3(a, b, z, info, FactorRoleFromName(role));
          },
          py::arg("from_"),
          py::arg("to"),
          py::arg("z"),
          py::arg("information"),
          py::arg("role") = "odometry")
      .def_static(
          "custom",
          [](std::shared_ptr<CustomFactor> custom, const std::string& role) {
            if (!custom) ThrowInvalid("Factor.custom needs a CustomFactor");
            return Factor::Custom(std::move(custom), FactorRoleFromName(role));
          },
          py::arg("factor"),
          py::arg("role") = "other")
      .def_static("pose_point2",
                  &Factor::PosePoint2,
                  py::arg("pose"),
                  py::arg("point"),
                  py::arg("z"),
                  py::arg("information"))
      .def_static("pose_point3",
                  &Factor::PosePoint3,
                  py::arg("pose"),
                  py::arg("point"),
                  py::arg("z"),
                  py::arg("information"),
                  py::arg("offset_id"))
      .def_static("between_point2",
                  &Factor::BetweenPoint2,
                  py::arg("from_"),
                  py::arg("to"),
                  py::arg("z"),
                  py::arg("information"))
      .def_static("range_bearing2",
                  &Factor::RangeBearing2,
                  py::arg("pose"),
                  py::arg("point"),
                  py::arg("range"),
                  py::arg("bearing"),
                  py::arg("information"))
      .def_static(
          "prior_pose2", &Factor::PriorPose2, py::arg("key"), py::arg("z"), py::arg("information"))
      .def_static(
          "prior_pose3", &Factor::PriorPose3, py::arg("key"), py::arg("z"), py::arg("information"))
      .def_static("prior_point2",
                  &Factor::PriorPoint2,
                  py::arg("key"),
                  py::arg("z"),
                  py::arg("information"))
      .def_static("prior_point3",
                  &Factor::PriorPoint3,
                  py::arg("key"),
                  py::arg("z"),
                  py::arg("information"));
}

void BindValidationReport(py::module_& m) {
  py::class_<ValidationReport>(m, "ValidationReport", "What Graph.validate() found.")
      .def_readonly("errors", &ValidationReport::errors, "The graph must not be solved.")
      .def_readonly("warnings", &ValidationReport::warnings, "Solvable; worth telling the user.")
      .def_property_readonly("ok", &ValidationReport::ok)
      .def("to_string", &ValidationReport::ToString, py::arg("max_lines") = 10)
      .def("__repr__", [](const ValidationReport& r) {
        return "ValidationReport(" + std::to_string(r.errors.size()) + " errors, " +
               std::to_string(r.warnings.size()) + " warnings)";
      });
}

}  // namespace

void BindGraph(py::module_& m) {
  BindVariable(m);
  BindRobustLoss(m);
  py::class_<Factor> factor(
      m,
      "Factor",
      "A factor: its type, keys, measurement, information Ω (residual = U e, UᵀU = Ω),\n"
      "robust kernel, enabled flag and role. Build one with the static constructors.");
  BindFactorFields(factor);
  BindFactorConstructors(factor);
  BindValidationReport(m);
  BindGraphClass(m);
}

void SetVariableValue(Variable* v, const Eigen::VectorXd& value) {
  const int n = AmbientSize(v->type);
  if (value.size() != n) {
    ThrowInvalid(std::string("a ") + ToString(v->type) + " value has " + std::to_string(n) +
                 " numbers, got " + std::to_string(value.size()));
  }
  for (int i = 0; i < n; ++i) v->value[static_cast<std::size_t>(i)] = value[i];
  v->has_estimate = true;
}

// Names and helpers shared with the other binding files (graph_convert.h).
VariableType VariableTypeFromName(const std::string& name) {
  return EnumFromName(name, AllVariableTypes(), "variable type");
}

FactorRole FactorRoleFromName(const std::string& name) {
  return EnumFromName(name, AllFactorRoles(), "factor role");
}

FactorType FactorTypeFromName(const std::string& name) {
  return EnumFromName(name, kFactorTypes, "factor type");
}

}  // namespace fullslam::python
