// What `ekf`, `run` and `consistency` write alike: an output folder whose
// files appear together at the end (or not at all), the truth beside the
// estimates, the EKF's map and its summary block.
#ifndef FULLSLAM_TOOLS_RUN_OUTPUTS_H_
#define FULLSLAM_TOOLS_RUN_OUTPUTS_H_

#include <cstdint>
#include <deque>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "fullslam/eval/metrics.h"
#include "fullslam/eval/run_metrics.h"
#include "fullslam/frontend/ekf_frontend.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam::tools {

// The EKF front end's flags, alike in `ekf` and `run`.
struct FrontEndArgs {
  std::string association = "jcbb";
  bool fej = true;
  double gate = 0.99;
  double new_gate = 0.9999;
  double unmapped_density = 0.1;
  bool mutual_exclusion = false;
  int confirm = 3;
  // The online filter (estimators/estimator_factory.h) and its own knobs.
  std::string estimator = "ekf";
  int particles = 100;
  std::uint64_t particle_seed = 1;
  int seif_active = 12;
  bool particle_association = false;
};
// Adds --association, --fej/--no-fej, --gate, --new-gate,
// --unmapped-density, --mutual-exclusion, --confirm, --estimator, --particles, --particle-seed
// --seif-active and --particle-association to `cmd`.
void AddFrontEndFlags(CLI::App* cmd, FrontEndArgs* args);
// Sets the front end's options from the flags (an error for a bad value).
Status ApplyFrontEndArgs(const FrontEndArgs& args, EkfFrontEnd::Options* options);

// Files in one folder, each written to a temporary and renamed on Commit().
class OutputFolder {
 public:
  OutputFolder() = default;
  OutputFolder(const OutputFolder&) = delete;
  OutputFolder& operator=(const OutputFolder&) = delete;
  // Without a Commit, the files opened are discarded, and a folder Create
  // made is removed again when it is empty (a failed run leaves nothing).
  ~OutputFolder();
  // Creates the folder if needed.
  Status Create(const std::string& dir);
  // Opens `name` in the folder; the stream is valid until Commit().
  Result<std::ostream*> Open(const std::string& name);
  Status Commit();
  const std::string& dir() const { return dir_; }

 private:
  std::string dir_;
  std::deque<AtomicFile> files_;
  bool created_ = false, committed_ = false;
};

// A 2D pose as a TUM pose (rotation about z).
TimedPose ToTimedPose(double time_s, const Pose2& pose);
// The log's TRUTH poses, else its POSITION records (identity rotation).
std::vector<TimedPose> ReferencePoses(const SensorLog& log);
// Writes truth.tum and truth_landmarks.txt where the log has them.
Status WriteTruth(const SensorLog& log, OutputFolder* out);
// An error for a log of raw LASER scans without observations (they come
// from `fullslam extract`).
Status CheckHasObservations(const SensorLog& log, const std::string& path);
// "# id x y cov_xx cov_xy cov_yy confirmed true_id" per EKF landmark.
void WriteEkfMap(const EkfFrontEnd& frontend, std::ostream& out);
// "time_s,nees_pose" per truth time.
void WriteNeesSeries(const RunMetrics& metrics, std::ostream& out);
// The EKF's figures: ate_rmse, ate{...}, landmarks, NEES, NIS, precision…
nlohmann::json EkfSummary(const EkfFrontEnd& frontend, const RunMetrics& metrics);
// Optional numbers become JSON null.
nlohmann::json Maybe(const std::optional<double>& v);

}  // namespace fullslam::tools

#endif  // FULLSLAM_TOOLS_RUN_OUTPUTS_H_
