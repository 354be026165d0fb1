// python/src/graph_convert.h
//
// Conversions between graph.h types and Python values that several binding
// files need: names of variable types and roles, a variable's value as a
// numpy vector, a robust kernel from None / a spec string / a RobustLoss,
// and a pose measurement given as a Pose2 or a Pose3.
#ifndef FULLSLAM_PYTHON_SRC_GRAPH_CONVERT_H_
#define FULLSLAM_PYTHON_SRC_GRAPH_CONVERT_H_

#include <string>

#include <pybind11/pybind11.h>
#include <Eigen/Core>

#include "fullslam/graph/graph.h"

namespace fullslam::python {

namespace py = pybind11;

// The enum value of a name ("Pose2", "loop_closure", "between SE2" ...);
// an InvalidArgumentError listing the names otherwise.
VariableType VariableTypeFromName(const std::string& name);
FactorRole FactorRoleFromName(const std::string& name);
FactorType FactorTypeFromName(const std::string& name);

// The AmbientSize(type) numbers of a variable's value.
Eigen::VectorXd VariableValue(const Variable& v);

// Sets the value and has_estimate; an InvalidArgumentError (and nothing
// changed) when `value` does not have AmbientSize(type) numbers.
void SetVariableValue(Variable* v, const Eigen::VectorXd& value);

// None → no kernel; "KERNEL[:SCALE]" → RobustLossFromString; a RobustLoss
// as it is. Anything else is an InvalidArgumentError.
RobustLoss RobustLossFromObject(const py::object& robust);

// Graph itself (graph_class.cc).
void BindGraphClass(py::module_& m);

}  // namespace fullslam::python

#endif  // FULLSLAM_PYTHON_SRC_GRAPH_CONVERT_H_
