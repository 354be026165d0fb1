// python/src/common.h
//
// What every binding file of the `fullslam` Python module shares:
//  - the exception classes (fullslam.Error and one subclass per StatusCode)
//    and ThrowIfError / Unwrap, which turn a Status or a failed Result into
//    the matching Python exception carrying the library's message;
//  - PyRef, a Python object that library code may copy without the GIL
//    (callbacks and custom factors are copied inside the solver);
//  - PendingError, where an exception raised by Python code the solver calls
//    (a custom factor, an iteration callback, Ctrl-C) waits until the solve
//    returns, since it cannot cross Ceres;
//  - SolverCallback, the iteration callback every solve gets: it takes the
//    GIL, checks for Ctrl-C (PyErr_CheckSignals) and calls the user's
//    callback;
//  - enum names: every enum option travels as the library's own name
//    ("gn", "gnc", "loop_closure", "Pose2" ...).
// Thread-safety: PendingError is guarded by a mutex; everything else that
// touches Python objects holds the GIL.
#ifndef FULLSLAM_PYTHON_SRC_COMMON_H_
#define FULLSLAM_PYTHON_SRC_COMMON_H_

#include <functional>
#include <initializer_list>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <pybind11/pybind11.h>

#include "fullslam/backend/optimizer.h"
#include "fullslam/common/status.h"

namespace fullslam::python {

namespace py = pybind11;

// A C++ exception carrying a Status; the module's translator raises the
// Python class of its code with its message.
class StatusError : public std::exception {
 public:
  explicit StatusError(Status status) : status_(std::move(status)) {}
  const Status& status() const { return status_; }
  const char* what() const noexcept override { return status_.message().c_str(); }

 private:
  Status status_;
};

// Creates fullslam.Error and its subclasses in `m` and registers the
// translator of StatusError.
void RegisterExceptions(py::module_& m);
// The Python class for `code` (fullslam.Error for kOk, which never raises).
py::object ExceptionClass(StatusCode code);

inline void ThrowIfError(const Status& status) {
  if (!status.ok()) throw StatusError(status);
}
template <typename T>
T Unwrap(Result<T> result) {
  if (!result.ok()) throw StatusError(result.status());
  return std::move(result).value();
}
// An InvalidArgument exception: what a binding checks before the library.
[[noreturn]] inline void ThrowInvalid(const std::string& message) {
  throw StatusError(Status::InvalidArgument(message));
}

// A Python object whose last reference is dropped with the GIL held, so a
// std::shared_ptr<PyRef> may be copied and destroyed by library code
// running without the GIL.
class PyRef {
 public:
  explicit PyRef(py::object object) : object_(std::move(object)) {}
  ~PyRef() {
    py::gil_scoped_acquire gil;
    object_ = py::object();
  }
  PyRef(const PyRef&) = delete;
  PyRef& operator=(const PyRef&) = delete;
  // Call only with the GIL held.
  const py::object& get() const { return object_; }

 private:
  py::object object_;
};

// The first Python exception raised inside library code since the last
// Rethrow(). Store() is called with the GIL held, with the Python error
// indicator set (or with an error_already_set); Rethrow() needs the GIL.
class PendingError {
 public:
  // Keeps `error` if none is pending.
  static void Store(py::error_already_set&& error);
  static bool Pending();
  // Raises the pending exception (and clears it), if any.
  static void Rethrow();
  // Drops it (a new top-level call starts clean).
  static void Clear();
};

// The callback every solve runs with: with the GIL, Ctrl-C (a pending
// signal handler that raised) stops the solve; then `user` (a Python
// callable taking an IterationReport, may be None) is called and a False
// return stops it. An exception from either is kept in PendingError.
std::function<bool(const Optimizer::IterationReport&)> SolverCallback(std::shared_ptr<PyRef> user);

// Runs `work` with the GIL released, then raises what Python code called
// inside it raised (Ctrl-C as KeyboardInterrupt) before its result is looked
// at: a custom factor's exception explains the solver failure it caused.
template <typename Work>
auto WithoutGil(Work&& work) -> decltype(work()) {
  PendingError::Clear();
  if constexpr (std::is_void_v<decltype(work())>) {
    {
      py::gil_scoped_release release;
      work();
    }
    PendingError::Rethrow();
  } else {
    std::optional<decltype(work())> result;
    {
      py::gil_scoped_release release;
      result.emplace(work());
    }
    PendingError::Rethrow();
    return std::move(*result);
  }
}

// The enum value whose ToString is `name`, of those in `values`; an
// InvalidArgument naming `what` and the accepted names otherwise.
template <typename Values>
auto EnumFromName(const std::string& name, const Values& values, const std::string& what) ->
    typename Values::value_type {
  std::string accepted;
  for (auto value : values) {
    if (name == ToString(value)) return value;
    accepted += (accepted.empty() ? "" : ", ") + std::string("\"") + ToString(value) + "\"";
  }
  ThrowInvalid(what + ": unknown name \"" + name + "\" (expected one of " + accepted + ")");
}

// The list of every value of each enum the module passes by name.
std::initializer_list<VariableType> AllVariableTypes();
std::initializer_list<FactorRole> AllFactorRoles();

// Binding entry points, one per file.
void BindGeometry(py::module_& m);
void BindGraph(py::module_& m);
void BindCustomFactor(py::module_& m);
void BindIo(py::module_& m);
void BindOptimizer(py::module_& m);
void BindMapper(py::module_& m);
void BindSimulation(py::module_& m);
void BindEstimators(py::module_& m);
void BindEval(py::module_& m);

}  // namespace fullslam::python

#endif  // FULLSLAM_PYTHON_SRC_COMMON_H_
