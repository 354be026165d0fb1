// fullslam/io/atomic_file.h
//
// AtomicFile: an output that appears whole or not at all, and never replaces
// what the process reads.
//  - Open() checks the target before any work: its folder exists and is a
//    folder, the target is not a folder, not a file this process reads
//    (ProtectInputFile: same device and inode, links resolved) and not the
//    target of another open AtomicFile (special files excepted: two outputs
//    may both go to /dev/null). It then creates a temporary file in
//    the target's folder, named ".fullslam-<pid>-<n>.tmp" whatever the
//    target's name, so a name of up to NAME_MAX characters can be written.
//  - Commit() flushes the temporary file and renames it over the target. A
//    target that exists and is not a regular file (a FIFO, /dev/null, a
//    terminal) is never renamed over: Open() opens it (a FIFO nobody reads
//    is an error then, not a hang), its output is kept in memory and
//    written to it at Commit().
//  - Without Commit(), the destructor removes the temporary file, and so
//    does RemoveTemporaryFilesNow() (async-signal-safe: a signal handler
//    calls it before exiting).
// Thread-safety: one AtomicFile per thread; the checks against the other
// outputs and the protected inputs use a process-wide registry guarded by a
// mutex.
#ifndef FULLSLAM_IO_ATOMIC_FILE_H_
#define FULLSLAM_IO_ATOMIC_FILE_H_

#include <fstream>
#include <memory>
#include <sstream>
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
  // The output's stream; valid from a successful Open() until Commit().
  std::ostream& stream();
  Status Commit();
  // Removes the temporary file now (or drops the buffered output).
  void Abandon();

 private:
  Status OpenTemporary(const std::string& folder);
  Status OpenSpecialFile();
  Status CommitToSpecialFile();

  std::string path_;
  std::string temp_path_;
  int slot_ = -1;              // Where the temporary's name is registered for signals.
  bool special_ = false;       // The target is a FIFO or device: written directly.
  int special_fd_ = -1;        // Its descriptor, opened by Open().
  std::ofstream file_;         // The temporary file (regular targets).
  std::ostringstream buffer_;  // The output for a special target.
  bool open_ = false;
};

// Marks `path` as a file this process reads: AtomicFile::Open refuses to
// write it under any name (hard links and symbolic links included). A path
// that does not exist is ignored (its reader reports it).
void ProtectInputFile(const std::string& path);

// Forgets every protected input: for a long-lived process that goes on to a
// new set of inputs (and for tests: a deleted file's inode is reused).
void ForgetProtectedInputFiles();

// Removes every temporary file of an AtomicFile that is open now. Only
// async-signal-safe calls (unlink): for a signal handler that then exits.
void RemoveTemporaryFilesNow();

// What a path names, compared by identity: an existing file by device and
// inode (links followed), a file yet to be written by its canonical folder
// and name. Two paths are the same file if their identities are equal.
struct FileIdentity {
  bool exists = false;
  unsigned long long device = 0;
  unsigned long long inode = 0;
  std::string canonical;  // For a file that does not exist yet: "FOLDER/NAME".
  bool special = false;   // Exists and is not a regular file (FIFO, device, folder).
  bool operator==(const FileIdentity& other) const;
};
// The identity of `path`; an error if its folder does not exist.
Result<FileIdentity> IdentifyFile(const std::string& path);

}  // namespace fullslam

#endif  // FULLSLAM_IO_ATOMIC_FILE_H_
