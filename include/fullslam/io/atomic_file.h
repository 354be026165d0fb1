// fullslam/io/atomic_file.h
//
// AtomicFile: an output that appears whole or not at all. Open() creates a
// temporary file beside the target (so an unwritable destination fails
// before any work is done); Commit() flushes it and renames it over the
// target; a destructor without Commit() removes the temporary file. The
// target itself is never opened for writing.
// Thread-safety: none; one AtomicFile per thread. The temporary file is the
// target's name plus ".tmp.<pid>", so within one process two AtomicFiles
// must not write the same target at the same time.
#ifndef FULLSLAM_IO_ATOMIC_FILE_H_
#define FULLSLAM_IO_ATOMIC_FILE_H_

#include <fstream>
#include <string>

#include "fullslam/common/status.h"

namespace fullslam {

class AtomicFile {
 public:
  AtomicFile() = default;
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  Status Open(const std::string& path);
  std::ofstream& stream() { return stream_; }
  Status Commit();
  // Removes the temporary file now.
  void Abandon();

 private:
  std::string path_;
  std::string temp_path_;
  std::ofstream stream_;
  bool open_ = false;
};

}  // namespace fullslam

#endif  // FULLSLAM_IO_ATOMIC_FILE_H_
