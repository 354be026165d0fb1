// fullslam/frontend/scan_matching.h
//
// Scan matching of raw range scans (LaserScanRecord): the relative pose of a
// current scan in the frame of a reference (one scan, or a local map of
// several scans already placed in one frame), with its covariance. Two
// matchers share one reference type (docs/scan_matching.md):
//
//  - MatchPointToLine: point-to-line ICP (Censi 2008, PL-ICP). Each current
//    point is paired with its nearest reference point and measured against
//    that point's line (its normal, through the centroid of the neighbours
//    that fitted it; or through the point itself); Gauss–Newton on SE2 with
//    a Huber loss, then gated least squares. Local: it needs an initial
//    guess within about max_correspondence_distance.
//  - MatchCorrelative: the correlative matcher (Olson 2009) searched by
//    branch and bound over max-pooled grids (Hess et al. 2016,
//    Cartographer): the best pose on a likelihood grid of the reference over
//    every (x, y, θ) of a window around the initial guess, exact at the
//    finest resolution; then refined by MatchPointToLine. Global within its
//    window; it says no (ok = false) when the best pose explains too few of
//    the current points.
//
// Frames: current points are in the robot frame of the current scan with the
// sensor at its origin (ScanToPoints); ScanMatch::relative is T_ref_cur, so
// relative.TransformFrom(p_cur) is p_cur in the reference frame.
//
// Errors: no function here aborts or returns NaN on data. Empty sets,
// non-finite or absurdly far points (beyond ±1e7 m), non-finite initial
// poses and bad options give ok = false with a message naming the problem.
//
// Thread-safety: MatchReference is immutable after construction; its const
// methods and all the free functions here may be called concurrently (the
// matchers keep their scratch space per call).
#ifndef FULLSLAM_FRONTEND_SCAN_MATCHING_H_
#define FULLSLAM_FRONTEND_SCAN_MATCHING_H_

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "fullslam/common/status.h"
#include "fullslam/geometry/pose2.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam {

// A scan's returns as points in the robot frame (the sensor at the robot's
// origin, x ahead), in beam order. Drops beams with no return, readings that
// are not finite or negative, and readings ≥ max_range_fraction·max_range
// (max-range readings are often no-returns in disguise).
std::vector<Eigen::Vector2d> ScanToPoints(const LaserScanRecord& scan,
                                          double max_range_fraction = 0.99);

// How a MatchReference estimates its normals.
struct ReferenceOptions {
  // Neighbours within this radius [m] give a point its normal: the
  // least-median-of-squares line through the point, then a PCA of the
  // neighbours within 3 robust σ of it (three rounds), so that a corner's
  // other wall does not tilt it.
  double normal_radius = 0.25;
  int min_neighbours = 3;  // Points (the point included) supporting the line.
  // Share of the neighbourhood that must support the line (> 1/2: near a
  // corner, where two walls share the neighbourhood, there is no normal).
  double min_support = 2.0 / 3.0;
  // A normal is well defined when the support is flat: the smaller
  // eigenvalue of its scatter over the larger below this.
  double max_flatness = 0.1;
  Status Validate() const;
};

// A point set prepared for matching (the reference side): a grid for nearest
// neighbours and a normal per point from its neighbours. Points without a
// well-defined normal (corners, clutter, isolated points) are kept for the
// correlative matcher and the score but not used by point-to-line.
//
// Each point also remembers where it was seen from (its viewpoint), so that
// the ICP covariance can project the range noise of the reference on the
// normal: the origin for a single scan, each scan's position for FromScans.
//
// Construction never fails; bad input (non-finite or too far points, bad
// options) leaves status() not ok, and every matcher given such a reference
// returns ok = false with that message. An empty reference is valid to build
// (status() ok, size() 0) and refused by the matchers.
class MatchReference {
 public:
  // One scan's points seen from the origin of the reference frame.
  explicit MatchReference(std::vector<Eigen::Vector2d> points, double normal_radius = 0.25);
  MatchReference(std::vector<Eigen::Vector2d> points, const ReferenceOptions& options);
  // Points with their viewpoints (one per point, same frame).
  MatchReference(std::vector<Eigen::Vector2d> points,
                 std::vector<Eigen::Vector2d> viewpoints,
                 const ReferenceOptions& options);
  // A local map: each scan's points (robot frame, as ScanToPoints gives them)
  // placed at its pose T_ref_scan, seen from that pose's position.
  static MatchReference FromScans(const std::vector<Pose2>& poses,
                                  const std::vector<std::vector<Eigen::Vector2d>>& scans,
                                  const ReferenceOptions& options = ReferenceOptions());

  const Status& status() const { return status_; }
  const std::vector<Eigen::Vector2d>& points() const { return points_; }
  std::size_t size() const { return points_.size(); }
  const ReferenceOptions& options() const { return options_; }
  // The unit normal of point i (sign arbitrary), or zero when it has none.
  const Eigen::Vector2d& normal(std::size_t i) const { return normals_[i]; }
  bool has_normal(std::size_t i) const { return has_normal_[i] != 0; }
  std::size_t num_normals() const { return num_normals_; }
  const Eigen::Vector2d& viewpoint(std::size_t i) const { return viewpoints_[i]; }
  // Point i's line: through line_point(i) (the centroid of the neighbours
  // that fitted it) with normal(i); its support, those neighbours, and the
  // sum of their squared offsets along the line from line_point(i) (empty and
  // 0 without a normal). The ICP covariance propagates the support's noise.
  const Eigen::Vector2d& line_point(std::size_t i) const { return centroids_[i]; }
  const std::uint32_t* support_begin(std::size_t i) const {
    return support_.data() + support_start_[i];
  }
  const std::uint32_t* support_end(std::size_t i) const {
    return support_.data() + support_start_[i + 1];
  }
  double support_spread(std::size_t i) const { return spreads_[i]; }

  // The index of the reference point nearest to p within max_distance, or
  // −1 when there is none (or p is not finite).
  int Nearest(const Eigen::Vector2d& p, double max_distance) const;
  // Indices of the reference points within radius of p (any order).
  void Within(const Eigen::Vector2d& p, double radius, std::vector<int>* out) const;

  // Bounding box of the points (zero when empty).
  const Eigen::Vector2d& min_corner() const { return min_; }
  const Eigen::Vector2d& max_corner() const { return max_; }

 private:
  void Build();
  void BuildGrid();
  void EstimateNormals();
  bool FitOf(std::size_t self,
             const std::vector<int>& members,
             Eigen::Vector2d* normal,
             Eigen::Vector2d* centroid,
             std::vector<std::uint8_t>* keep) const;
  bool CellOf(const Eigen::Vector2d& p, long* cx, long* cy) const;

  ReferenceOptions options_;
  Status status_;
  std::vector<Eigen::Vector2d> points_;
  std::vector<Eigen::Vector2d> viewpoints_;
  std::vector<Eigen::Vector2d> normals_;
  std::vector<std::uint8_t> has_normal_;
  std::size_t num_normals_ = 0;
  std::vector<Eigen::Vector2d> centroids_;
  std::vector<double> spreads_;
  std::vector<std::uint32_t> support_start_;  // size() + 1 entries.
  std::vector<std::uint32_t> support_;
  Eigen::Vector2d min_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d max_ = Eigen::Vector2d::Zero();
  // Dense grid over the bounding box: cell (cx, cy) holds the points
  // cell_order_[cell_start_[c] .. cell_start_[c + 1]) with c = cy·nx + cx.
  double cell_ = 1.0;
  long nx_ = 0;
  long ny_ = 0;
  std::vector<std::uint32_t> cell_start_;
  std::vector<std::uint32_t> cell_order_;
};

struct ScanMatch {
  bool ok = false;  // Converged / found; false with `message` otherwise.
  Pose2 relative;   // Pose of the current scan in the reference's frame (T_ref_cur).
  // Of `relative`, in the tangent (x, y, θ) of pose2.h.
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
  // Fraction of current points with a reference point within the inlier
  // distance at `relative`, in [0, 1].
  double score = 0.0;
  std::size_t inliers = 0;  // Those current points.
  int iterations = 0;       // Gauss–Newton iterations (of the refinement, for the correlative).
  std::string message;      // Why not ok; or a note (e.g. "refinement failed: …").
  // MatchPointToLine: point-to-line pairs in the final least squares.
  std::size_t correspondences = 0;
  // MatchCorrelative: the best mean likelihood on the grid (before
  // refinement), in [0, 1], and the search nodes scored.
  double correlation = 0.0;
  std::size_t candidates = 0;
  // MatchCorrelative with an ambiguity test (CorrelativeOptions): a pose
  // farther than ambiguity_radius from the best scores at least
  // ambiguity_ratio of it, so the window holds two places that fit (a
  // periodic world, a corridor's length); then ok is false.
  bool ambiguous = false;
};

struct IcpOptions {
  int max_iterations = 50;
  // Pairs farther apart than this [m] are not formed.
  double max_correspondence_distance = 0.5;
  // Huber threshold on the point-to-line distance [m] while converging; 0:
  // plain least squares.
  double huber = 0.05;
  // Range noise σ [m] of both scans' points, for the weights and the
  // covariance (each point's noise lies along its beam).
  double point_sigma = 0.03;
  // false: the reference is noise-free (e.g. a map); only the current
  // scan's noise enters the covariance.
  bool reference_noise = true;
  // Each pair's line: false, the nearest reference point's fitted line
  // (through the centroid of its support: its offset averages the support's
  // noise); true, the line through the nearest point itself with its normal
  // (Censi's PL-ICP; the point's noise enters whole).
  bool line_through_point = false;
  // After the Huber phase converges, pairs with a point-to-line distance
  // above inlier_gate standard deviations are dropped and the rest solved by
  // weighted least squares: the estimate the covariance describes.
  double inlier_gate = 3.0;
  double inlier_distance = 0.1;  // For the score [m].
  std::size_t min_correspondences = 10;
  // Converged when a step moves less than both, or by less than 1% of a
  // standard deviation of the estimate (δᵀHδ < 10⁻⁴).
  double translation_tolerance = 1e-7;  // [m]
  double rotation_tolerance = 1e-8;     // [rad]
  // Every field finite; counts at least 1 (min_correspondences 3); lengths
  // positive (huber may be 0). The error names the field.
  Status Validate() const;
};

// Point-to-line ICP (Censi 2008 PL-ICP: each current point against the line
// of its nearest reference point, with that point's normal), robust to
// partial overlap (Huber, then gated), Gauss–Newton on SE2. The covariance
// is the least-squares sandwich H⁻¹ B H⁻¹ at the result, where B is the
// covariance of the gradient under the range noise of both scans (each
// point's σ along its beam, projected on the line normal; a reference
// point's noise enters every pair whose line it supports, summed before its
// variance is applied, so shared points are correlated): Censi's closed
// form for fixed pairs. ok = false when the inputs are bad, fewer than
// min_correspondences pairs form, the geometry does not constrain all of
// x, y, θ (a single wall, a bare corridor), or it does not converge; a
// limit cycle of less than a standard deviation between pairings is
// accepted halfway, with a note in `message`.
ScanMatch MatchPointToLine(const MatchReference& reference,
                           const std::vector<Eigen::Vector2d>& current,
                           const Pose2& initial,
                           const IcpOptions& options);

struct CorrelativeOptions {
  double search_xy = 3.0;     // Half-width of the window in x and in y [m].
  double search_theta = 0.6;  // Half-width in θ [rad].
  double resolution = 0.05;   // Finest grid cell [m]; the angle step follows from it.
  // Grids in the branch-and-bound pyramid (each level pools 2×2 cells of
  // the one below). The result does not depend on it, the time does: more
  // levels prune more but cost more grid to build (6 was fastest for 3 m
  // windows at 5 cm; 3 took 20× longer).
  int levels = 6;
  double sigma = 0.05;           // Of the likelihood grid's Gaussian [m].
  double min_score = 0.5;        // ok only when score (the inlier fraction) reaches this.
  double inlier_distance = 0.1;  // For the score [m].
  bool refine = true;            // Refine by MatchPointToLine (and take its covariance).
  // The ambiguity test (ScanMatch::ambiguous), off when the radius is 0: a
  // second branch and bound over the translations farther than this [m]
  // from the best, pruned at ambiguity_ratio × the best correlation (so it
  // stops at the first rival and costs little when there is none).
  double ambiguity_radius = 0.0;
  double ambiguity_ratio = 0.9;
  IcpOptions icp;  // For the refinement.
  // Work limits: the likelihood grid's cells and the top-level candidates.
  std::size_t max_grid_cells = std::size_t{1} << 26;
  std::size_t max_candidates = std::size_t{1} << 26;
  // Lengths positive and finite, search_theta in [0, π], levels in
  // [1, 16], min_score in [0, 1], ambiguity_radius ≥ 0 and finite,
  // ambiguity_ratio in (0, 1], icp valid. The error names the field.
  Status Validate() const;
};

// Correlative multi-resolution matcher: exhaustive over x, y, θ within the
// window around `initial` on a likelihood grid of the reference (Gaussian of
// the distance to the nearest reference point, cut at 3σ), coarse to fine
// with max-pooled grids (branch and bound), so the best finest-level
// candidate is found exactly. Angle step: resolution over the farthest
// current point's range. The covariance is the refinement's (Censi) when it
// succeeds; otherwise one cell and one angle step as standard deviations
// (with a note in `message`). ok only when score ≥ min_score. The search
// costs O(points · angles · translations / pruning); it is refused (ok =
// false) when the grid or the top level would exceed the work limits.
ScanMatch MatchCorrelative(const MatchReference& reference,
                           const std::vector<Eigen::Vector2d>& current,
                           const Pose2& initial,
                           const CorrelativeOptions& options);

// The matchers' score of `current` placed at `pose` (T_ref_cur): the
// fraction of its points with a reference point within inlier_distance; 0
// for an empty set or a reference that is not ok. How well a pose that no
// matcher chose (the odometry's, another estimate's) explains the scan.
double ScoreAt(const MatchReference& reference,
               const std::vector<Eigen::Vector2d>& current,
               const Pose2& pose,
               double inlier_distance = 0.1);

}  // namespace fullslam

#endif  // FULLSLAM_FRONTEND_SCAN_MATCHING_H_
