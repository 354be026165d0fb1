// fullslam/frontend/extraction.h
//
// Landmark extraction from raw range scans (LaserScanRecord): the first step
// of the SLAM loop, turning a laser's readings into re-observable points that
// the front end associates. Three extractors, each with its options:
//
//  - spike:  the classic spike detector for poles and thin trunks. A cluster
//            (a run of consecutive returns whose neighbours differ by less
//            than `cluster_jump`) at most `max_width` wide that stands out
//            from both neighbouring beams by at least `min_jump` (they are
//            farther away or have no return). The landmark is the object's
//            centre: the cluster's mean range plus half its width along the
//            middle beam.
//  - trees:  clusters fitted as circles (centre and diameter) as in the
//            Victoria Park tree detector: least squares on the exact range
//            model of each beam meeting the circle (Gauss–Newton on centre
//            and radius), kept when the fit passes a χ² test, the diameter is
//            in range and the cluster is not occluded or cut by the field of
//            view at either end. Descriptor: the diameter [m].
//  - lines:  walls by sequential RANSAC (seeded, so deterministic), each
//            line refitted by weighted least squares in Hessian normal form
//            (α, ρ) and split where its points leave gaps; the landmarks are
//            the corners: intersections of two segments at least
//            `min_corner_angle` apart whose ends both lie within
//            `corner_gap` of the intersection (convex and concave corners
//            alike). Line segments themselves are returned for inspection but
//            are not landmarks.
//
// Every landmark comes with its (range, bearing) covariance propagated from
// the scan's range variance through the fit (trees, lines) or through the
// beam quantisation and the width estimate (spike) — never a constant.
// Positions are in the sensor frame (the laser at the origin, x ahead).
//
// Thread-safety: stateless functions (RANSAC draws from a generator local to
// each call, seeded from the options); safe to call concurrently.
#ifndef FULLSLAM_FRONTEND_EXTRACTION_H_
#define FULLSLAM_FRONTEND_EXTRACTION_H_

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "fullslam/common/status.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam {

struct ExtractedLandmark {
  double range = 0.0;                                        // [m]
  double bearing_rad = 0.0;                                  // 0 ahead, counter-clockwise.
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Identity();  // (range, bearing)
  std::optional<double> descriptor;                          // trees: diameter [m]
  Eigen::Vector2d position = Eigen::Vector2d::Zero();        // Sensor frame.
  Eigen::Matrix2d position_covariance = Eigen::Matrix2d::Identity();
};

struct SpikeOptions {
  double cluster_jump = 0.3;  // Neighbouring returns farther apart split clusters [m].
  double min_jump = 0.5;      // The spike stands out from both neighbours by this [m].
  double max_width = 0.6;     // Widest object taken as a spike [m].
  double min_range = 0.3;     // Closer returns are ignored (the robot itself) [m].
};

struct TreeOptions {
  double cluster_jump = 0.3;  // [m]
  int min_points = 4;         // Beams on the trunk.
  double min_diameter = 0.1;  // [m]
  double max_diameter = 1.5;  // [m]
  double min_range = 0.3;     // [m]
  // The fit's χ² (range residuals over var_range) must stay below this
  // quantile of χ²(n − 3).
  double fit_probability = 0.999;
};

struct LineOptions {
  double inlier_threshold = 0.05;   // Point-to-line distance of an inlier [m].
  int min_points = 10;              // On one segment.
  double min_length = 0.5;          // Of one segment [m].
  double max_gap = 0.5;             // Between consecutive points of one segment [m].
  int iterations = 100;             // RANSAC samples per line.
  int max_lines = 30;               // Per scan.
  double min_corner_angle = 0.785;  // Between two walls meeting at a corner [rad] (45°).
  double corner_gap = 0.3;          // From the corner to each segment's end [m].
  double min_range = 0.3;           // [m]
  std::uint64_t seed = 1;           // RANSAC's samples (per scan: the same seed).
};

// A wall: n·p = ρ with n = (cos α, sin α), ρ ≥ 0, from `first` to `last`.
struct LineSegment {
  double alpha_rad = 0.0;
  double rho = 0.0;
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Identity();  // (α, ρ)
  Eigen::Vector2d first = Eigen::Vector2d::Zero();           // End points (projected).
  Eigen::Vector2d last = Eigen::Vector2d::Zero();
  int num_points = 0;
};

struct LineExtraction {
  std::vector<LineSegment> segments;
  std::vector<ExtractedLandmark> corners;
};

std::vector<ExtractedLandmark> ExtractSpikes(const LaserScanRecord& scan,
                                             const SpikeOptions& options);
std::vector<ExtractedLandmark> ExtractTrees(const LaserScanRecord& scan,
                                            const TreeOptions& options);
LineExtraction ExtractLines(const LaserScanRecord& scan, const LineOptions& options);

enum class ExtractionMethod { kSpike, kTrees, kLines };
const char* ToString(ExtractionMethod method);
Result<ExtractionMethod> ExtractionMethodFromString(const std::string& name);

struct ExtractorOptions {
  ExtractionMethod method = ExtractionMethod::kTrees;
  SpikeOptions spike;
  TreeOptions trees;
  LineOptions lines;
  // Every field of every method: lengths positive and finite (min_range and
  // the gaps may be 0), counts at least their minimum (trees: 3 beams fit a
  // circle, lines: 2 points), min_diameter < max_diameter, fit_probability
  // in (0, 1), the corner angle in (0, π/2]. The error names the field.
  Status Validate() const;
};

// The scan's landmarks as a SCAN record (observations with their own
// covariances and descriptors; true ids unknown), at the scan's time. Its
// var_range/var_bearing are the laser's range variance and the square of the
// beam spacing (informative only: every observation carries its covariance).
ScanRecord ExtractObservations(const LaserScanRecord& scan, const ExtractorOptions& options);

// For evaluation only (never used to decide): gives each observation the id
// of the true landmark nearest to where it puts the landmark, seen from the
// true pose, when one is within `gate` [m]; −1 (a false detection) otherwise.
void LabelWithTruth(const Pose2& true_pose,
                    const std::map<int, Eigen::Vector2d>& landmarks,
                    double gate,
                    ScanRecord* scan);

}  // namespace fullslam

#endif  // FULLSLAM_FRONTEND_EXTRACTION_H_
