// fullslam/common/status.h
//
// Status and Result<T>: how every public operation that can fail on user
// input (files, options, flags) reports the failure. A Status carries a code
// and a human message; the message already names the file, line, token and
// what was expected where those apply (docs/design.md, "Errors").
// Both are [[nodiscard]]: a Status or Result that is ignored does not
// compile under the project's warnings. Reading the value of a Result that
// holds an error is a caller bug: value(), * and -> abort with the error's
// message (FULLSLAM_CHECK), never dereference an empty optional.
// Thread-safety: values; const access from many threads is safe.
#ifndef FULLSLAM_COMMON_STATUS_H_
#define FULLSLAM_COMMON_STATUS_H_

#include <optional>

#include <string>
#include <utility>
#include "fullslam/common/check.h"

namespace fullslam {

enum class StatusCode {
  kOk,
  kInvalidArgument,  // Bad option or flag value.
  kParseError,       // A file that does not follow its format.
  kInvalidGraph,     // A graph that fails validation.
  kIoError,          // A file that cannot be opened, read or written.
  kSolverFailure,    // The solver diverged, produced NaN or was aborted.
  kCancelled,        // The user interrupted the run.
};

const char* ToString(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;  // OK.
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return Status(); }
  static Status InvalidArgument(std::string message) {
    return Status(StatusCode::kInvalidArgument, std::move(message));
  }
  static Status ParseError(std::string message) {
    return Status(StatusCode::kParseError, std::move(message));
  }
  static Status InvalidGraph(std::string message) {
    return Status(StatusCode::kInvalidGraph, std::move(message));
  }
  static Status IoError(std::string message) {
    return Status(StatusCode::kIoError, std::move(message));
  }
  static Status SolverFailure(std::string message) {
    return Status(StatusCode::kSolverFailure, std::move(message));
  }
  static Status Cancelled(std::string message) {
    return Status(StatusCode::kCancelled, std::move(message));
  }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "parse error: file.g2o:3: ..." or "OK".
  std::string ToString() const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

// A value or the Status that explains why there is none.
template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : value_(std::move(value)) {}  // NOLINT: implicit by design.
  // An error; an OK status carries no value, so it is a caller bug here.
  Result(Status status) : status_(std::move(status)) {  // NOLINT
    FULLSLAM_CHECK(!status_.ok()) << "Result built from an OK Status without a value";
  }

  bool ok() const { return status_.ok(); }
  const Status& status() const { return status_; }
  // The value; aborts with the error's message when there is none.
  const T& value() const& { return Checked(); }
  T& value() & { return Checked(); }
  T&& value() && { return std::move(Checked()); }
  const T& operator*() const& { return Checked(); }
  T& operator*() & { return Checked(); }
  const T* operator->() const { return &Checked(); }
  T* operator->() { return &Checked(); }

 private:
  const T& Checked() const {
    FULLSLAM_CHECK(value_.has_value()) << "Result::value() on an error: " << status_.ToString();
    return *value_;
  }
  T& Checked() {
    FULLSLAM_CHECK(value_.has_value()) << "Result::value() on an error: " << status_.ToString();
    return *value_;
  }

  Status status_;
  std::optional<T> value_;
};

}  // namespace fullslam

#endif  // FULLSLAM_COMMON_STATUS_H_
