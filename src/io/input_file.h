// Opening an input file for the readers (graph files, sensor logs, dataset
// imports, data lines): one place decides what a path may be. A directory
// is an error that says so (opened as a stream it reads as nothing, and a
// seekg/tellg size probe on it returns INT64_MAX, which once reserved
// threw std::bad_alloc). A regular file gets its size as a capacity hint;
// anything else (a FIFO, /dev/stdin, a character device) is read as a
// stream with no hint, since it has no size to probe.
#ifndef FULLSLAM_SRC_IO_INPUT_FILE_H_
#define FULLSLAM_SRC_IO_INPUT_FILE_H_

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

#include "fullslam/common/status.h"

namespace fullslam::internal {

// Fails for a directory or a path that does not exist; *size_hint (if
// given) is the size of a regular file, 0 for any other kind of input.
inline Status ProbeInput(const std::string& path, std::uintmax_t* size_hint = nullptr) {
  std::error_code ec;
  const std::filesystem::file_status status = std::filesystem::status(path, ec);
  if (status.type() == std::filesystem::file_type::directory) {
    return Status::IoError(path + ": is a directory; expected a file");
  }
  if (ec || !std::filesystem::exists(status)) {
    return Status::IoError("cannot open '" + path + "' for reading");
  }
  std::uintmax_t size = 0;
  if (std::filesystem::is_regular_file(status)) {
    size = std::filesystem::file_size(path, ec);
    if (ec) size = 0;  // Raced with a change: read it as a stream.
  }
  if (size_hint != nullptr) *size_hint = size;
  return Status::Ok();
}

// ProbeInput, then opens `path` (binary: the readers handle CR themselves).
inline Status OpenInput(const std::string& path,
                        std::ifstream* in,
                        std::uintmax_t* size_hint = nullptr) {
  if (Status s = ProbeInput(path, size_hint); !s.ok()) return s;
  in->open(path, std::ios::binary);
  if (!*in) return Status::IoError("cannot open '" + path + "' for reading");
  return Status::Ok();
}

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_IO_INPUT_FILE_H_
