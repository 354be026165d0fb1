// The pieces of Mapper's landmark merging (mapper.h, MergeLandmarks) that
// need no engine: which landmarks may merge and who sighted them, the
// candidate pairs near each other, and the correspondence test itself
// (Thrun, Burgard & Fox, Probabilistic Robotics §11.6) on a pair's joint
// marginal. Mapper orchestrates them and owns the undo records.
// Thread-safety: pure functions of their arguments; safe concurrently.
#ifndef FULLSLAM_SRC_BACKEND_LANDMARK_MERGE_H_
#define FULLSLAM_SRC_BACKEND_LANDMARK_MERGE_H_

#include <cstddef>
#include <map>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "fullslam/graph/graph.h"

namespace fullslam::internal {

// One landmark's enabled sightings: the factors and the poses (scans) they
// come from, sorted and unique.
struct Sightings {
  std::vector<std::size_t> factors;
  std::vector<Key> poses;
};

// Every Point2 landmark that is not fixed and whose enabled factors are all
// sightings from a Pose2 (kRangeBearing2 or kPosePoint2, the landmark in
// slot 1), with at least one: those a merge can move. A landmark with any
// other enabled factor (a prior, a point–point factor) is left out: moving
// such a factor would change what it means. Ordered by key (deterministic
// passes).
std::map<Key, Sightings> CollectSightings(const Graph& graph);

// Whether two landmarks were sighted from one pose (one scan): then they
// are two objects (mutual exclusion). Linear in the sighting counts.
bool SightedTogether(const Sightings& a, const Sightings& b);

// The pairs (i < j, indices into `points`) closer than `radius`, from a
// hash grid of cell `radius`: O(n + pairs) at bounded density instead of
// O(n²). Sorted. radius must be > 0 and finite.
std::vector<std::pair<std::size_t, std::size_t>> NearPairs(
    const std::vector<Eigen::Vector2d>& points, double radius);

// The χ²(2) bound at significance α (0 < α < 1): P(χ²₂ > bound) = α, in
// closed form −2 ln α.
double Chi2Bound2(double significance);

// The correspondence test of landmarks a and b at xa, xb with joint
// covariance `joint` (4 × 4, a's block first): d = xa − xb, Σd = Σaa + Σbb −
// Σab − Σba, d² = dᵀ Σd⁻¹ d. `fused`: where both are if they are one (the
// Gaussian conditioned on d = 0: xa − cov(xa, d) Σd⁻¹ d). valid is false
// when Σd is not positive definite (then the pair must not merge).
struct PairTest {
  bool valid = false;
  double d2 = 0.0;
  Eigen::Vector2d fused = Eigen::Vector2d::Zero();
};
PairTest TestPair(const Eigen::Vector2d& xa,
                  const Eigen::Vector2d& xb,
                  const Eigen::MatrixXd& joint);

// A lower bound on TestPair's d² from the marginals alone (`block_diagonal`:
// the joint with its cross blocks zero): Σd ⪯ 2(Σaa + Σbb), since
// (u − v)(u − v)ᵀ ⪯ 2(uuᵀ + vvᵀ), so d² ≥ dᵀ (2(Σaa + Σbb))⁻¹ d. A pair whose
// bound already fails the test needs no cross covariance (a solve per
// column). 0 (no bound) when Σaa + Σbb is not positive definite.
double D2LowerBound(const Eigen::Vector2d& xa,
                    const Eigen::Vector2d& xb,
                    const Eigen::MatrixXd& block_diagonal);

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_BACKEND_LANDMARK_MERGE_H_
