// Where the shared benchmark datasets are: $FULLSLAM_DATASETS, else
// ../shared/datasets beside the source tree. Empty when absent (tests skip).
#ifndef FULLSLAM_TESTS_TESTING_DATASETS_H_
#define FULLSLAM_TESTS_TESTING_DATASETS_H_

#include <sys/stat.h>
#include <cstdlib>
#include <string>

namespace fullslam::testing {

inline std::string DatasetsDir() {
  std::string dir;
  if (const char* env = std::getenv("FULLSLAM_DATASETS"); env != nullptr && *env != '\0') {
    dir = env;
  } else {
    dir = std::string(FULLSLAM_SOURCE_DIR) + "/../shared/datasets";
  }
  struct stat info {};
  if (::stat(dir.c_str(), &info) != 0 || !S_ISDIR(info.st_mode)) return "";
  return dir;
}

#define FULLSLAM_SKIP_WITHOUT_DATASETS(dir)                                            \
  if ((dir).empty())                                                                   \
  GTEST_SKIP() << "shared datasets not found (set FULLSLAM_DATASETS or place them at " \
                  "../shared/datasets); skipping"

}  // namespace fullslam::testing

#endif  // FULLSLAM_TESTS_TESTING_DATASETS_H_
