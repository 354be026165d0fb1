// fullslam/eval/scan_consistency.h
//
// How well a trajectory makes consecutive laser scans agree: for each pair
// of consecutive scans (k, k+1), the fraction of scan k+1's points that land
// within inlier_distance of a point of scan k when both are placed at the
// trajectory's poses. It needs no reference, so it can weigh the reference
// itself: where two trajectories disagree on a step, the one whose poses
// make the scans overlap more tightly is the one the scans support. (A
// trajectory fitted to the scans gains a little from the fit itself — three
// parameters against hundreds of points — so only clear margins count.)
//
// What it promises: one reference (MatchReference, nearest neighbours on a
// grid) per scan, built once and shared by every trajectory compared; any
// number of trajectories of the same scans; errors for sizes that do not
// agree, an inlier distance that is not positive and finite, non-finite
// poses, and a point in any scan that is not finite or lies beyond ±1e7 m.
// Pure functions: thread-safe.
#ifndef FULLSLAM_EVAL_SCAN_CONSISTENCY_H_
#define FULLSLAM_EVAL_SCAN_CONSISTENCY_H_

#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "fullslam/common/status.h"
#include "fullslam/geometry/pose2.h"

namespace fullslam {

struct ScanConsistencyOptions {
  // 3 cm: tighter than the matchers' 10 cm score, so that a few centimetres
  // of error between two scans show.
  double inlier_distance = 0.03;
};

// Per trajectory: the fraction for each consecutive pair, and their mean.
struct ScanConsistency {
  std::vector<double> pair_fraction;  // pair_fraction[k]: scans k and k+1.
  double mean = 0.0;                  // 0 with fewer than two scans.
};

// scans[k]: scan k's points in its own frame (ScanToPoints); trajectories[t][k]:
// scan k's pose in trajectory t. A pair whose later scan has no points
// scores 0.
Result<std::vector<ScanConsistency>> ConsecutiveScanConsistency(
    const std::vector<std::vector<Eigen::Vector2d>>& scans,
    const std::vector<std::vector<Pose2>>& trajectories,
    const ScanConsistencyOptions& options = ScanConsistencyOptions());

// The pairs where a overlaps more tightly than b by more than `margin`.
std::size_t PairsTighter(const ScanConsistency& a, const ScanConsistency& b, double margin);

}  // namespace fullslam

#endif  // FULLSLAM_EVAL_SCAN_CONSISTENCY_H_
