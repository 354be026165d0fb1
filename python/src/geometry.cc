// python/src/geometry.cc: Pose2, Pose3 and the free functions of
// geometry/pose2.h and pose3.h, numpy arrays in and out. Quaternions travel
// as [qx, qy, qz, qw], the layout of Variable::value and of g2o files.
#include <cmath>
#include <string>

#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "common.h"
#include "fullslam/geometry/pose2.h"
#include "fullslam/geometry/pose3.h"
#include "fullslam/io/graph_io.h"

namespace fullslam::python {
namespace {

Eigen::Quaterniond QuaternionFromArray(const Eigen::Vector4d& xyzw) {
  const double norm = xyzw.norm();
  if (!std::isfinite(norm) || norm < 1e-12) {
    ThrowInvalid("quaternion [qx, qy, qz, qw] must be finite and non-zero");
  }
  return Eigen::Quaterniond(xyzw[3], xyzw[0], xyzw[1], xyzw[2]);
}

Eigen::Vector4d QuaternionToArray(const Eigen::Quaterniond& q) {
  return {q.x(), q.y(), q.z(), q.w()};
}

std::string Pose2Repr(const Pose2& p) {
  return "Pose2(x=" + FormatDouble(p.x()) + ", y=" + FormatDouble(p.y()) +
         ", theta=" + FormatDouble(p.theta()) + ")";
}

std::string Pose3Repr(const Pose3& p) {
  const Eigen::Vector3d& t = p.translation();
  const Eigen::Vector4d q = QuaternionToArray(p.rotation());
  return "Pose3(translation=[" + FormatDouble(t.x()) + ", " + FormatDouble(t.y()) + ", " +
         FormatDouble(t.z()) + "], quaternion=[" + FormatDouble(q[0]) + ", " + FormatDouble(q[1]) +
         ", " + FormatDouble(q[2]) + ", " + FormatDouble(q[3]) + "])";
}

void BindPose2(py::module_& m) {
  py::class_<Pose2>(m,
                    "Pose2",
                    "A rigid motion of the plane, (x, y, theta) with theta wrapped to (-pi, pi].\n"
                    "T_a_b * T_b_c = T_a_c. The tangent of plus/minus and of every Jacobian is\n"
                    "additive in (x, y, theta), theta wrapped.")
      .def(py::init<double, double, double>(),
           py::arg("x") = 0.0,
           py::arg("y") = 0.0,
           py::arg("theta") = 0.0)
      .def_static("identity", &Pose2::Identity)
      .def_static("from_vector", &Pose2::FromVector, py::arg("v"), "From [x, y, theta].")
      .def_property_readonly("x", &Pose2::x)
      .def_property_readonly("y", &Pose2::y)
      .def_property_readonly("theta", &Pose2::theta, "Heading [rad], in (-pi, pi].")
      .def_property_readonly("translation", &Pose2::translation, "[x, y].")
      .def_property_readonly("rotation", &Pose2::rotation, "The 2x2 rotation matrix.")
      .def("to_vector", &Pose2::ToVector, "[x, y, theta].")
      .def(
          "compose",
          [](const Pose2& a, const Pose2& b, bool jacobians) -> py::object {
            if (!jacobians) return py::cast(a.Compose(b));
            Pose2::Jacobian J_a, J_b;
            const Pose2 c = a.Compose(b, &J_a, &J_b);
            return py::make_tuple(c, J_a, J_b);
          },
          py::arg("other"),
          py::arg("jacobians") = false,
          "self ⊕ other; with jacobians=True also (∂c/∂self, ∂c/∂other).")
      .def("__mul__", [](const Pose2& a, const Pose2& b) { return a * b; })
      .def(
          "inverse",
          [](const Pose2& a, bool jacobians) -> py::object {
            if (!jacobians) return py::cast(a.Inverse());
            Pose2::Jacobian J;
            const Pose2 inv = a.Inverse(&J);
            return py::make_tuple(inv, J);
          },
          py::arg("jacobians") = false)
      .def(
          "between",
          [](const Pose2& a, const Pose2& b, bool jacobians) -> py::object {
            if (!jacobians) return py::cast(a.Between(b));
            Pose2::Jacobian J_a, J_b;
            const Pose2 d = a.Between(b, &J_a, &J_b);
            return py::make_tuple(d, J_a, J_b);
          },
          py::arg("other"),
          py::arg("jacobians") = false,
          "self⁻¹ ⊕ other: other expressed in self's frame.")
      .def(
          "transform_to",
          [](const Pose2& a, const Eigen::Vector2d& p, bool jacobians) -> py::object {
            if (!jacobians) return py::cast(a.TransformTo(p));
            Eigen::Matrix<double, 2, 3> J_pose;
            Eigen::Matrix2d J_p;
            const Eigen::Vector2d q = a.TransformTo(p, &J_pose, &J_p);
            return py::make_tuple(q, J_pose, J_p);
          },
          py::arg("p"),
          py::arg("jacobians") = false,
          "p expressed in this frame: R⁻¹ (p − t); jacobians 2x3 (pose) and 2x2 (p).")
      .def("transform_from", &Pose2::TransformFrom, py::arg("p"), "R p + t.")
      .def("plus", &Pose2::Plus, py::arg("delta"), "(x+dx, y+dy, wrap(θ+dθ)).")
      .def("minus", &Pose2::Minus, py::arg("other"), "self ⊟ other.")
      .def("__repr__", &Pose2Repr)
      .def(py::pickle([](const Pose2& p) { return py::make_tuple(p.x(), p.y(), p.theta()); },
                      [](const py::tuple& t) {
                        return Pose2(t[0].cast<double>(), t[1].cast<double>(), t[2].cast<double>());
                      }));

  m.def(
      "unicycle_increment",
      [](double v, double omega, double dt, bool jacobian) -> py::object {
        if (!jacobian) return py::cast(UnicycleIncrement(v, omega, dt));
        Eigen::Matrix<double, 3, 2> J;
        const Pose2 inc = UnicycleIncrement(v, omega, dt, &J);
        return py::make_tuple(inc, J);
      },
      py::arg("v"),
      py::arg("omega"),
      py::arg("dt"),
      py::arg("jacobian") = false,
      "The motion of a unicycle at speed v [m/s] and turn rate omega [rad/s] for dt [s],\n"
      "as an increment in its frame at the start; with jacobian=True also ∂inc/∂(v, ω).");
}

void BindPose3(py::module_& m) {
  py::class_<Pose3>(
      m,
      "Pose3",
      "A rigid motion of space: a unit quaternion [qx, qy, qz, qw] and a translation.\n"
      "The tangent is (δt, δθ): translation additive in the world, rotation\n"
      "perturbed on the right, q ⊗ Exp(δθ).")
      .def(py::init([](const Eigen::Vector3d& t, const Eigen::Vector4d& q) {
             return Pose3(QuaternionFromArray(q), t);
           }),
           py::arg("translation") = Eigen::Vector3d::Zero().eval(),
           py::arg("quaternion") = Eigen::Vector4d(0, 0, 0, 1),
           "The quaternion is normalised; a zero one is an InvalidArgumentError.")
      .def_static("identity", &Pose3::Identity)
      .def_static("from_roll_pitch_yaw",
                  &Pose3::FromRollPitchYaw,
                  py::arg("translation"),
                  py::arg("roll"),
                  py::arg("pitch"),
                  py::arg("yaw"),
                  "R = Rz(yaw) Ry(pitch) Rx(roll), as GTSAM's EDGE3.")
      .def_static(
          "from_matrix",
          [](const Eigen::Matrix4d& T) {
            const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
            if (!R.allFinite() ||
                ((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() > 1e-6)) {
              ThrowInvalid("from_matrix: the top-left 3x3 block is not a rotation");
            }
            return Pose3(Eigen::Quaterniond(R), T.topRightCorner<3, 1>());
          },
          py::arg("T"),
          "From a 4x4 homogeneous transform.")
      .def_property_readonly(
          "quaternion",
          [](const Pose3& p) { return QuaternionToArray(p.rotation()); },
          "[qx, qy, qz, qw].")
      .def_property_readonly("translation", &Pose3::translation)
      .def_property_readonly("rotation_matrix", &Pose3::rotation_matrix)
      .def(
          "matrix",
          [](const Pose3& p) {
            Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
            T.topLeftCorner<3, 3>() = p.rotation_matrix();
            T.topRightCorner<3, 1>() = p.translation();
            return T;
          },
          "The 4x4 homogeneous transform.")
      .def("compose", &Pose3::Compose, py::arg("other"))
      .def("__mul__", [](const Pose3& a, const Pose3& b) { return a * b; })
      .def("inverse", &Pose3::Inverse)
      .def("between", &Pose3::Between, py::arg("other"), "self⁻¹ ⊕ other.")
      .def(
          "transform_to",
          [](const Pose3& a, const Eigen::Vector3d& p, bool jacobians) -> py::object {
            if (!jacobians) return py::cast(a.TransformTo(p));
            Eigen::Matrix<double, 3, 6> J_pose;
            Eigen::Matrix3d J_p;
            const Eigen::Vector3d q = a.TransformTo(p, &J_pose, &J_p);
            return py::make_tuple(q, J_pose, J_p);
          },
          py::arg("p"),
          py::arg("jacobians") = false,
          "p expressed in this frame: Rᵀ (p − t); jacobians 3x6 (pose) and 3x3 (p).")
      .def("transform_from", &Pose3::TransformFrom, py::arg("p"), "R p + t.")
      .def("plus", &Pose3::Plus, py::arg("delta"), "(t + δt, q ⊗ Exp(δθ)).")
      .def("minus", &Pose3::Minus, py::arg("other"), "self ⊟ other.")
      .def("__repr__", &Pose3Repr)
      .def(py::pickle(
          [](const Pose3& p) {
            return py::make_tuple(p.translation(), QuaternionToArray(p.rotation()));
          },
          [](const py::tuple& t) {
            return Pose3(QuaternionFromArray(t[1].cast<Eigen::Vector4d>()),
                         t[0].cast<Eigen::Vector3d>());
          }));

  m.def(
      "quaternion_exp",
      [](const Eigen::Vector3d& v) { return QuaternionToArray(QuaternionExp(v)); },
      py::arg("rotation_vector"),
      "Rotation vector → unit quaternion [qx, qy, qz, qw].");
  m.def(
      "quaternion_log",
      [](const Eigen::Vector4d& q) { return QuaternionLog(QuaternionFromArray(q).normalized()); },
      py::arg("quaternion"),
      "Unit quaternion [qx, qy, qz, qw] → rotation vector of angle in [0, pi].");
  m.def("skew", &Skew, py::arg("v"), "[v]× such that [v]× w = v × w.");
}

}  // namespace

void BindGeometry(py::module_& m) {
  BindPose2(m);
  BindPose3(m);
}

}  // namespace fullslam::python
