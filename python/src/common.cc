// python/src/common.cc: the exception classes, PendingError and the solver
// callback of common.h.
#include "common.h"

#include <map>
#include <mutex>

namespace fullslam::python {
namespace {

// Class objects live as long as the interpreter: kept as leaked handles so
// that no Python object is released after the interpreter has gone.
std::map<StatusCode, py::handle>& Classes() {
  static auto* classes = new std::map<StatusCode, py::handle>();
  return *classes;
}

py::handle NewException(
    py::module_& m, const char* name, py::handle base, py::handle extra_base, const char* doc) {
  const std::string qualified = std::string("fullslam.") + name;
  py::object bases =
      extra_base ? py::object(py::make_tuple(base, extra_base)) : py::object(py::make_tuple(base));
  PyObject* cls = PyErr_NewExceptionWithDoc(qualified.c_str(), doc, bases.ptr(), nullptr);
  if (cls == nullptr) throw py::error_already_set();
  m.add_object(name, py::handle(cls));  // add_object steals nothing: one reference stays ours.
  return py::handle(cls);
}

std::mutex& PendingMutex() {
  static auto* mutex = new std::mutex();
  return *mutex;
}
// Owned with the GIL held; never destroyed at exit (see Classes()).
py::error_already_set*& PendingSlot() {
  static py::error_already_set* slot = nullptr;
  return slot;
}

}  // namespace

void RegisterExceptions(py::module_& m) {
  auto& classes = Classes();
  const py::handle error = NewException(
      m,
      "Error",
      PyExc_Exception,
      py::handle(),
      "Base of every error fullslam raises; `code` is the library's status code name.");
  classes[StatusCode::kOk] = error;
  classes[StatusCode::kInvalidArgument] = NewException(
      m, "InvalidArgumentError", error, PyExc_ValueError, "A bad option or argument value.");
  classes[StatusCode::kParseError] = NewException(
      m, "ParseError", error, PyExc_ValueError, "A file that does not follow its format.");
  classes[StatusCode::kInvalidGraph] = NewException(
      m, "InvalidGraphError", error, PyExc_ValueError, "A graph that fails validation.");
  classes[StatusCode::kIoError] = NewException(
      m, "IoError", error, PyExc_OSError, "A file that cannot be opened, read or written.");
  classes[StatusCode::kSolverFailure] =
      NewException(m, "SolverError", error, py::handle(), "The solver diverged or produced NaN.");
  classes[StatusCode::kCancelled] =
      NewException(m, "CancelledError", error, py::handle(), "The run was interrupted.");

  py::register_exception_translator([](std::exception_ptr pointer) {
    try {
      if (pointer) std::rethrow_exception(pointer);
    } catch (const StatusError& e) {
      const py::object cls = ExceptionClass(e.status().code());
      py::object instance = cls(e.status().message());
      instance.attr("code") = ToString(e.status().code());
      PyErr_SetObject(cls.ptr(), instance.ptr());
    }
  });
}

py::object ExceptionClass(StatusCode code) {
  auto& classes = Classes();
  auto it = classes.find(code);
  if (it == classes.end()) it = classes.find(StatusCode::kOk);
  return py::reinterpret_borrow<py::object>(it->second);
}

void PendingError::Store(py::error_already_set&& error) {
  std::lock_guard<std::mutex> lock(PendingMutex());
  if (PendingSlot() == nullptr) PendingSlot() = new py::error_already_set(std::move(error));
}

bool PendingError::Pending() {
  std::lock_guard<std::mutex> lock(PendingMutex());
  return PendingSlot() != nullptr;
}

void PendingError::Rethrow() {
  py::error_already_set* pending = nullptr;
  {
    std::lock_guard<std::mutex> lock(PendingMutex());
    std::swap(pending, PendingSlot());
  }
  if (pending == nullptr) return;
  py::error_already_set error = std::move(*pending);
  delete pending;
  throw error;
}

void PendingError::Clear() {
  py::error_already_set* pending = nullptr;
  {
    std::lock_guard<std::mutex> lock(PendingMutex());
    std::swap(pending, PendingSlot());
  }
  delete pending;
}

std::function<bool(const Optimizer::IterationReport&)> SolverCallback(std::shared_ptr<PyRef> user) {
  return [user](const Optimizer::IterationReport& report) {
    py::gil_scoped_acquire gil;
    // A custom factor failed: stop at once, its exception is what to report.
    if (PendingError::Pending()) return false;
    // Ctrl-C: Python's handler only set a flag; this runs it (raising
    // KeyboardInterrupt) from the solver's thread while it holds the GIL.
    if (PyErr_CheckSignals() != 0) {
      PendingError::Store(py::error_already_set());
      return false;
    }
    if (!user || user->get().is_none()) return true;
    try {
      const py::object verdict = user->get()(report);
      return verdict.is_none() || py::bool_(verdict);
    } catch (py::error_already_set& e) {
      PendingError::Store(std::move(e));
      return false;
    }
  };
}

std::initializer_list<VariableType> AllVariableTypes() {
  static const std::initializer_list<VariableType> all = {
      VariableType::kPose2, VariableType::kPose3, VariableType::kPoint2, VariableType::kPoint3};
  return all;
}

std::initializer_list<FactorRole> AllFactorRoles() {
  static const std::initializer_list<FactorRole> all = {FactorRole::kOdometry,
                                                        FactorRole::kLoopClosure,
                                                        FactorRole::kLandmark,
                                                        FactorRole::kPrior,
                                                        FactorRole::kOther};
  return all;
}

}  // namespace fullslam::python
