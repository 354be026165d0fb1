// fullslam/eval/trajectory_file.h
//
// TUM trajectory files ("timestamp tx ty tz qx qy qz qw" per line, '#'
// comments), read and written for evaluation. Errors name file and line.
// Thread-safety: stateless functions; safe to call concurrently on different
// streams.
#ifndef FULLSLAM_EVAL_TRAJECTORY_FILE_H_
#define FULLSLAM_EVAL_TRAJECTORY_FILE_H_

#include <iosfwd>
#include <string>
#include <vector>

#include "fullslam/common/status.h"
#include "fullslam/eval/metrics.h"

namespace fullslam {

Result<std::vector<TimedPose>> ReadTum(std::istream& in, const std::string& name);
Result<std::vector<TimedPose>> ReadTumFile(const std::string& path);
void WriteTum(const std::vector<TimedPose>& poses, std::ostream& out);

}  // namespace fullslam

#endif  // FULLSLAM_EVAL_TRAJECTORY_FILE_H_
