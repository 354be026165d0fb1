// fullslam/common/status.h
//
// Status and Result<T>: how every public operation that can fail on user
// input (files, options, flags) reports the failure. A Status carries a code
// and a human message; the message already names the file, line, token and
// what was expected where those apply (DESIGN.md, "Errors and results").
// Nothing here aborts or prints.
#ifndef FULLSLAM_COMMON_STATUS_H_
#define FULLSLAM_COMMON_STATUS_H_

#include <optional>
#include <string>
#include <utility>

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

class Status {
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
class Result {
 public:
  Result(T value) : value_(std::move(value)) {}          // NOLINT: implicit by design.
  Result(Status status) : status_(std::move(status)) {}  // NOLINT

  bool ok() const { return status_.ok(); }
  const Status& status() const { return status_; }
  const T& value() const& { return *value_; }
  T& value() & { return *value_; }
  T&& value() && { return std::move(*value_); }
  const T& operator*() const& { return *value_; }
  T& operator*() & { return *value_; }
  const T* operator->() const { return &*value_; }
  T* operator->() { return &*value_; }

 private:
  Status status_;
  std::optional<T> value_;
};

}  // namespace fullslam

#endif  // FULLSLAM_COMMON_STATUS_H_
