// The campaign folder's small files: read whole, written atomically
// (io/atomic_file.h), folders made on demand. Shared by the folder and the
// executors.
#ifndef FULLSLAM_SRC_CAMPAIGN_FILES_H_
#define FULLSLAM_SRC_CAMPAIGN_FILES_H_

#include <string>

#include "fullslam/common/status.h"

namespace fullslam::internal {

// A regular file's bytes; an I/O error for anything else (a FIFO would block).
Result<std::string> ReadText(const std::string& path);
// `text` as the whole of `path`, atomically.
Status WriteText(const std::string& path, const std::string& text);
// `dir` made if absent; an error when it exists and is not a folder.
Status MakeFolder(const std::string& dir);

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_CAMPAIGN_FILES_H_
