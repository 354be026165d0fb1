#include "fullslam/io/atomic_file.h"

#include <cerrno>
#include <cstdio>
#include <cstring>

#include <unistd.h>

namespace fullslam {

AtomicFile::~AtomicFile() { Abandon(); }

Status AtomicFile::Open(const std::string& path) {
  Abandon();
  path_ = path;
  temp_path_ = path + ".tmp." + std::to_string(::getpid());
  stream_.open(temp_path_, std::ios::out | std::ios::trunc);
  if (!stream_) {
    return Status::IoError("cannot write '" + path + "': cannot create '" + temp_path_ +
                           "': " + std::strerror(errno));
  }
  open_ = true;
  return Status::Ok();
}

Status AtomicFile::Commit() {
  if (!open_) return Status::IoError("no open output for '" + path_ + "'");
  stream_.flush();
  const bool good = static_cast<bool>(stream_);
  stream_.close();
  if (!good) {
    Abandon();
    return Status::IoError("write to '" + temp_path_ + "' failed");
  }
  if (std::rename(temp_path_.c_str(), path_.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    Abandon();
    return Status::IoError("cannot rename '" + temp_path_ + "' to '" + path_ + "': " + reason);
  }
  open_ = false;
  return Status::Ok();
}

void AtomicFile::Abandon() {
  if (!open_) return;
  if (stream_.is_open()) stream_.close();
  std::remove(temp_path_.c_str());
  open_ = false;
}

}  // namespace fullslam
