// fullslam/sim/raycast.h
//
// Ray casting of a 2D laser in a world of circles (trees, poles) and
// segments (walls): the raw scans behind `fullslam simulate --scans` and the
// extraction tests. Each beam returns the distance to the nearest surface it
// meets within the maximum range, or no return (+∞); `CastScan` also says
// what each beam hit, so that tests know which landmarks a scan can show.
// Thread-safety: pure functions; safe to call concurrently.
#ifndef FULLSLAM_SIM_RAYCAST_H_
#define FULLSLAM_SIM_RAYCAST_H_

#include <vector>

#include <Eigen/Core>

#include "fullslam/geometry/pose2.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam {

struct Circle {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  double radius = 0.0;   // [m]
  int landmark_id = -1;  // The landmark it stands for (its centre), or −1.
};

struct WallSegment {
  Eigen::Vector2d a = Eigen::Vector2d::Zero();
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  // Landmarks (corners) at the ends a and b, or −1.
  int corner_a = -1;
  int corner_b = -1;
};

struct World2d {
  std::vector<Circle> circles;
  std::vector<WallSegment> walls;
};

struct LaserOptions {
  double angle_min_rad = -kPi;  // Bearing of the first beam.
  double angle_increment_rad = kPi / 360;
  int beams = 720;
  double max_range = 15.0;    // [m]
  double range_sigma = 0.02;  // Only written to the record (CastScan adds no noise).
};

// What one beam hit.
struct BeamHit {
  enum class Kind { kNothing, kCircle, kWall };
  Kind kind = Kind::kNothing;
  int index = -1;                                   // Into World2d::circles or ::walls.
  Eigen::Vector2d point = Eigen::Vector2d::Zero();  // World frame.
};

// The noise-free scan from `sensor` (the robot pose: the laser sits at its
// origin, looking along its x axis). Circles that contain the sensor are not
// seen. `hits`, when given, gets one entry per beam.
LaserScanRecord CastScan(const World2d& world,
                         const Pose2& sensor,
                         const LaserOptions& options,
                         double time_s,
                         std::vector<BeamHit>* hits = nullptr);

}  // namespace fullslam

#endif  // FULLSLAM_SIM_RAYCAST_H_
