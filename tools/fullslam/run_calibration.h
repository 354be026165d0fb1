// `fullslam run --calibrate-noise`: after the run, the noise of each channel
// is calibrated from the final graph's residuals
// (backend/noise_calibration.h), the log's noise is rescaled with it
// (slam/log_noise.h) and the EKF and the graph run again on that log. This
// part of the command: the flags, the calibration between the two runs,
// the figures before and after, the "calibration" block of summary.json,
// the result lines and the optional calibrated log (--calibrated-log, an
// output like any other: never the input, never another output).
// Thread-safety: one RunCalibration per run, on one thread.
#ifndef FULLSLAM_TOOLS_RUN_CALIBRATION_H_
#define FULLSLAM_TOOLS_RUN_CALIBRATION_H_

#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "fullslam/backend/noise_calibration.h"
#include "fullslam/cli.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/sensor_log.h"
#include "fullslam/slam/log_noise.h"
#include "fullslam/slam/online_slam.h"

namespace fullslam::tools {

struct CalibrationArgs {
  bool enabled = false;        // --calibrate-noise
  std::string calibrated_log;  // --calibrated-log FILE (needs --calibrate-noise)
  double confidence = 0.95;    // --calibration-confidence
  double outlier_probability = NoiseCalibrationOptions().outlier_probability;
};
// Adds --calibrate-noise, and --calibrated-log, --calibration-confidence and
// --calibration-outlier-probability, which need it, to `cmd`.
void AddCalibrationFlags(CLI::App* cmd, CalibrationArgs* args);

// A run's figures that calibration should move: EKF NIS and NEES, the
// graph's χ²/dof, ATE, landmarks.
struct RunFigures {
  std::optional<double> nis_mean, nees_pose_mean, ekf_ate_rmse, graph_ate_rmse;
  Chi2Dof graph;
  std::size_t graph_landmarks = 0;
  int ekf_landmarks = 0;
  double run_time_s = 0.0;
  // RecordFixedDecisions only: the graph's decisions the filter did not
  // take (its own limits: e.g. two new landmarks under one id in a scan).
  std::size_t decisions_not_repeated = 0;
};
RunFigures FiguresOf(const OnlineSlam& slam, const SensorLog& log, double run_time_s);

class RunCalibration {
 public:
  explicit RunCalibration(CalibrationArgs args) : args_(std::move(args)) {}

  // Before any work: opens --calibrated-log (OpenOutputs: refused when it
  // is the input or another output).
  Status OpenOutput(const std::string& input_log);
  // Calibrates from `first`'s final graph (its run on `log` with
  // `options`), its VEL odometry by velocity parts (log_noise.h); returns
  // the log with the calibrated noise.
  Result<SensorLog> Calibrate(const OnlineSlam& first,
                              const SensorLog& log,
                              const OnlineSlam::Options& options,
                              double first_run_s);
  // The same from any run's final graph on `log` (the scan-matching front
  // end's: odometry factors and scan matches), with `before` its figures
  // and `parts` as CalibrateNoise takes them.
  Result<SensorLog> Calibrate(const Graph& graph,
                              const Optimizer::Options& solver,
                              const std::vector<FactorNoiseParts>& parts,
                              const SensorLog& log,
                              const RunFigures& before);
  // After Calibrate: an error (naming each channel's reason) when no
  // channel was estimable, so that a second run would change nothing.
  Status CheckEstimable() const;
  // The re-run's figures, on the calibrated log.
  void RecordAfter(const OnlineSlam& second, const SensorLog& calibrated, double run_time_s);
  void RecordAfter(const RunFigures& after) { after_ = after; }
  // The filter again on `first`'s graph decisions, fixed (a
  // known-association EKF with `frontend`'s other options on
  // LogWithAssignedIds), once with the stated noise (`log`) and once with
  // the calibrated: the noise's own consistency, apart from what a filter
  // re-deciding with it associates. Fills the EKF figures of RunFigures;
  // a filter that fails is a note, and the block stays empty.
  void RecordFixedDecisions(const OnlineSlam& first,
                            const SensorLog& log,
                            const SensorLog& calibrated,
                            EkfFrontEnd::Options frontend);

  // summary.json's "calibration" block.
  nlohmann::json ToJson() const;
  // The result lines (stdout).
  void Print(const Console& console) const;
  // Writes the calibrated log, if asked for.
  Status Commit();

 private:
  CalibrationArgs args_;
  AtomicFile log_file_;
  NoiseCalibration calibration_;
  LogNoiseScales scales_;
  LogNoiseModel stated_, calibrated_;
  RunFigures before_, after_;
  std::optional<RunFigures> fixed_before_, fixed_after_;  // RecordFixedDecisions.
  std::vector<std::string> notes_;
};

}  // namespace fullslam::tools

#endif  // FULLSLAM_TOOLS_RUN_CALIBRATION_H_
