// fullslam/sim/simulator.h
//
// Simulated 2D worlds with ground truth, for the EKF, the online pipeline
// and their tests. Every run is fixed by its seed: the random numbers come
// from a 64-bit Mersenne Twister and distributions written here (Box–Muller,
// Knuth's Poisson), not the standard library's, whose outputs differ between
// implementations — so the same seed gives byte-identical logs everywhere.
//
// A run: the robot follows the world's route (a unicycle steered to its
// waypoints), one step per dt. Each step it records noisy odometry (the true
// increment composed with Gaussian noise of the configured sigmas, and that
// covariance), its true pose, and a scan: every landmark within the maximum
// range and field of view is detected with the detection probability and
// measured with Gaussian range and bearing noise; false detections arrive as
// a Poisson number per scan, uniform in range and field of view. The true
// landmark behind each observation is recorded (−1 for a false one).
//
// With `scans` the robot carries a laser instead: each step records a raw
// LASER scan ray-cast in the world's geometry (raycast.h) with Gaussian range
// noise, and no SCAN observations — those come from landmark extraction.
// The geometry: uniform-world landmarks are poles (circles of 0.3 m
// diameter), Victoria-world landmarks trees (circles of 0.2–0.8 m diameter),
// Manhattan-world landmarks the corners of 12 m square buildings (walls as
// segments); ambiguous twins are poles. The world, the route and the
// odometry are the same as without `scans` for the same seed.
//
// Thread-safety: a Simulator is immutable after construction; Run, Geometry
// and Laser each draw from generators of their own, so they are safe to call
// concurrently.
#ifndef FULLSLAM_SIM_SIMULATOR_H_
#define FULLSLAM_SIM_SIMULATOR_H_

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "fullslam/common/status.h"
#include "fullslam/geometry/pose2.h"
#include "fullslam/io/sensor_log.h"
#include "fullslam/sim/raycast.h"

namespace fullslam {

enum class WorldType {
  kUniform,    // "uniform": landmarks uniform in a square; the route loops around it.
  kManhattan,  // "manhattan": city blocks, landmarks at building corners; a
               // random walk on the street grid.
  kVictoria,   // "victoria": a park of a few hundred clustered trees and a long
               // drive with several loops, like Victoria Park.
};
const char* ToString(WorldType world);
Result<WorldType> WorldTypeFromString(const std::string& name);

enum class RouteType {
  kDefault,      // "default": the world's own (uniform: loop, manhattan: grid, victoria: drive).
  kLoop,         // "loop": laps of a rounded rectangle.
  kFigureEight,  // "figure8": a figure eight.
  kGridWalk,     // "grid": a random walk on a grid of streets.
};
const char* ToString(RouteType route);
Result<RouteType> RouteTypeFromString(const std::string& name);

class Simulator {
 public:
  struct Options {
    WorldType world = WorldType::kUniform;
    RouteType route = RouteType::kDefault;
    int steps = 1000;           // Motion steps (each followed by a scan).
    std::uint64_t seed = 1;     // Fixes the world, the route and all noise.
    double dt_s = 0.5;          // Time per step [s].
    double speed = 1.0;         // Forward speed [m/s].
    double world_size = 100.0;  // Side of the square world [m] (victoria: ×2).
    int num_landmarks = 0;      // 0: the world's default (uniform 100, victoria 300).
    // Odometry noise per step, in the robot frame (x, y) [m] and heading [rad].
    double odom_sigma_xy = 0.02;
    double odom_sigma_theta = 0.005;
    double range_sigma = 0.1;        // [m]
    double bearing_sigma = 0.01;     // [rad]
    double max_range = 15.0;         // [m]
    double field_of_view = 2 * kPi;  // Full width [rad], centred ahead.
    double detection_probability = 1.0;
    double clutter_rate = 0.0;  // Mean false detections per scan.
    // Landmark pairs placed this close together, to make association
    // ambiguous on demand (0 pairs: none).
    int ambiguous_pairs = 0;
    double ambiguous_separation = 0.5;  // [m]
    // Raw laser scans instead of observations (see above): beams
    // `laser_resolution` apart over the field of view, out to max_range.
    bool scans = false;
    double laser_resolution = 0.5 * kPi / 180;  // [rad]
    double laser_range_sigma = 0.02;            // [m]
    // Names the field, the value and the rule when one is out of range.
    Status Validate() const;
  };

  explicit Simulator(const Options& options) : options_(options) {}

  // The world, the route and the log of one run.
  Result<SensorLog> Run() const;
  // The world's geometry for ray casting (the same for every call).
  Result<World2d> Geometry() const;
  // The laser the `scans` option uses.
  LaserOptions Laser() const;

 private:
  Options options_;
};

}  // namespace fullslam

#endif  // FULLSLAM_SIM_SIMULATOR_H_
