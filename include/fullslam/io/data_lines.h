// fullslam/io/data_lines.h
//
// The small whitespace-separated text files the tools exchange (false-loop
// labels, landmark maps): every line that is neither empty nor a '#'
// comment goes to a callback with its 1-based number, so that an error can
// name file and line. Thread-safety: stateless; safe to call concurrently.
#ifndef FULLSLAM_IO_DATA_LINES_H_
#define FULLSLAM_IO_DATA_LINES_H_

#include <cstddef>
#include <functional>
#include <string>

#include "fullslam/common/status.h"

namespace fullslam {

// Calls `line` for each data line of `path`; stops at, and returns, the
// first error it returns. An unreadable file (or a directory) is an IoError
// naming it.
Status ForEachDataLine(
    const std::string& path,
    const std::function<Status(std::size_t number, const std::string& text)>& line);

}  // namespace fullslam

#endif  // FULLSLAM_IO_DATA_LINES_H_
