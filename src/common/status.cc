#include "fullslam/common/status.h"

namespace fullslam {

const char* ToString(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return "OK";
    case StatusCode::kInvalidArgument:
      return "invalid argument";
    case StatusCode::kParseError:
      return "parse error";
    case StatusCode::kInvalidGraph:
      return "invalid graph";
    case StatusCode::kIoError:
      return "I/O error";
    case StatusCode::kSolverFailure:
      return "solver failure";
    case StatusCode::kCancelled:
      return "cancelled";
  }
  return "unknown";
}

std::string Status::ToString() const {
  if (ok()) return "OK";
  return std::string(fullslam::ToString(code_)) + ": " + message_;
}

}  // namespace fullslam
