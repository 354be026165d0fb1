// `fullslam run --front-end scan-matching`: the laser pipeline
// (slam/laser_slam.h) from flags to an output folder: graph and odometry
// trajectories, the final graph, summary.json (ATE and RPE against the log's
// reference, loop closures, matching time against the scan period).
#ifndef FULLSLAM_TOOLS_LASER_RUN_H_
#define FULLSLAM_TOOLS_LASER_RUN_H_

#include <string>

#include "fullslam/run_calibration.h"
#include "fullslam/slam/laser_slam.h"

namespace fullslam::tools {

struct LaserRunArgs {
  std::string log;
  std::string output_dir;
  bool quiet = false;
  bool loop_closures = true;
  int solve_every = 10;  // Keyframes.
  int max_iterations = 100;
  int local_map_keyframes = 3;
  int loop_search_every = 3;
  double loop_min_score = 0.75;
  double odometry_gate_probability = LaserSlam::Options().odometry_gate_probability;
  double override_gain = LaserSlam::Options().override_gain;
  int loop_consistency_window = LaserSlam::Options().loop_consistency_window;
  bool icp_first = !LaserSlam::Options().correlative_every_keyframe;
  bool no_refused_heading = !LaserSlam::Options().keep_refused_heading;
  // --calibrate-noise: the odometry's noise calibrated from the first run's
  // graph (its odometry factors against the scan matches and loops), and
  // the log run again with it.
  CalibrationArgs calibration;
};

// The process exit code (cli.h's kExit*).
int RunLaserSlam(const LaserRunArgs& args);

}  // namespace fullslam::tools

#endif  // FULLSLAM_TOOLS_LASER_RUN_H_
