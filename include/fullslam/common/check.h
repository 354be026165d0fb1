// fullslam/common/check.h
//
// FULLSLAM_CHECK(cond) << values: contract checks for caller bugs (code
// breaking a documented precondition), always on, in every build type. File
// data never reaches a check: bad input is reported through Status.
// Thread-safety: FULLSLAM_CHECK may be used on any thread; a failure writes
// its message to stderr in one call and aborts the whole process.
#ifndef FULLSLAM_COMMON_CHECK_H_
#define FULLSLAM_COMMON_CHECK_H_

#include <sstream>

namespace fullslam::internal {

// Collects the streamed message and aborts in its destructor.
class CheckFailure {
 public:
  CheckFailure(const char* file, int line, const char* condition);
  [[noreturn]] ~CheckFailure();
  CheckFailure(const CheckFailure&) = delete;
  CheckFailure& operator=(const CheckFailure&) = delete;
  std::ostream& stream() { return stream_; }

 private:
  std::ostringstream stream_;
};

// Makes `cond ? (void)0 : Voidify() & stream` well-formed.
struct Voidify {
  void operator&(std::ostream&) {}
};

}  // namespace fullslam::internal

// The expansion must end in a stream so that `<< values` can follow it.
// NOLINTBEGIN(bugprone-macro-parentheses)
#define FULLSLAM_CHECK(condition)                 \
  (condition) ? (void)0                           \
              : ::fullslam::internal::Voidify() & \
                    ::fullslam::internal::CheckFailure(__FILE__, __LINE__, #condition).stream()
// NOLINTEND(bugprone-macro-parentheses)

#endif  // FULLSLAM_COMMON_CHECK_H_
