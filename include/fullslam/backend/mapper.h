// fullslam/backend/mapper.h
//
// Mapper: the back end as a library for loop-closing pipelines. A pipeline
// adds poses with their odometry, landmark observations and loop closures
// one at a time, solves when it likes (or every N poses), and reads any
// estimate with its marginal covariance. What it promises:
//  - the Ceres problem is kept between solves and grown as factors arrive
//    (Options::keep_problem; rebuilding every solve is there to measure
//    against), so each solve starts from the last one's estimates;
//  - a pose added by AddOdometry starts at the odometry chained off the
//    current estimate of the pose it follows (or at the initial pose
//    given); a landmark first seen by AddRangeBearing starts at the
//    inverse range–bearing of that sighting;
//  - the engine is Optimizer's (optimizer.h; one implementation,
//    src/backend/problem.h): the same cost, manifolds, gauge (the
//    smallest-id pose of each part without a fixed variable or a prior is
//    held, so a pipeline need not fix anything), every outlier method of
//    Options::solver.outliers on the loop closures (AddLoopClosure, or any
//    factor whose role is kLoopClosure) with its state kept between solves
//    (GNC weights, switch values), and the same marginal covariances;
//  - every call checks its input (keys, types, finite values, SPD
//    information) and on an error changes nothing;
//  - options are checked when the Mapper is built: status() says what is
//    wrong, and Solve() then returns Termination::kInvalidOptions;
//  - a failed solve leaves every estimate as it was;
//  - covariances: Optimizer::Marginals (a selected inverse of JᵀJ at the
//    current estimate, the gauge's variables held: their covariance is
//    zero), tangent layout Pose2 (x, y, θ); Pose3 (δt in the world frame,
//    δθ on the right, pose3.h); points in the world frame. Loop closures
//    the last solve's outlier method switched off are left out;
//  - landmark merging (MergeLandmarks, Options::merge): two Point2
//    landmarks that are one object by the GraphSLAM correspondence test
//    become one, by moving the sightings of one onto the other; every merge
//    is recorded and can be undone (UndoMerge). A pose is a scan for the
//    mutual-exclusion rule: two landmarks sighted from one pose never merge.
// Factor ids are indices into graph().factors(); they never change.
// Thread-safety: none; one Mapper, one thread at a time (a solve may use
// Options::solver.num_threads inside). Different Mappers are independent.
// Ceres stays behind this header: no Ceres type appears in it.
#ifndef FULLSLAM_BACKEND_MAPPER_H_
#define FULLSLAM_BACKEND_MAPPER_H_

#include <cstddef>
#include <limits>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "fullslam/backend/optimizer.h"
#include "fullslam/common/status.h"
#include "fullslam/graph/graph.h"

namespace fullslam {

using FactorId = std::size_t;

class Mapper {
 public:
  // The GraphSLAM correspondence test (Thrun, Burgard & Fox, Probabilistic
  // Robotics §11.6) on the graph's Point2 landmarks. A pair (a, b) merges
  // when all of these hold:
  //  - they are within gating_radius of each other at the estimates (the
  //    candidates; a grid, so a pass is linear in the landmarks at bounded
  //    density);
  //  - no pose sighted both (mutual exclusion: one scan sees two objects);
  //  - their descriptors, where both have one, differ by at most
  //    descriptor_tolerance;
  //  - d² = dᵀ Σd⁻¹ d ≤ χ²₂⁻¹(1 − significance), d = a − b, Σd from their
  //    joint marginal (the engine's selected inverse, one per pass).
  // Each landmark takes part in at most one merge per pass (the marginals
  // are stale after it); the pairs that pass merge in the order of d².
  struct MergeOptions {
    // Run a merge pass after every successful Solve() (scheduled ones
    // included). MergeLandmarks() works either way.
    bool enabled = false;
    // α of the χ²(2) test: the chance that two estimates of one landmark
    // are refused (bound −2 ln α: 5.99 at 0.05). Smaller merges more.
    double significance = 0.05;
    // Most distance [m] between two estimates to test them at all; bounds
    // the work, not the decision (the χ² test decides).
    double gating_radius = 2.0;
    // Most difference of two landmarks' mean descriptors (same unit as the
    // descriptor, e.g. a tree diameter [m]) for them to merge.
    double descriptor_tolerance = 0.2;

    // 0 < significance < 1, gating_radius and descriptor_tolerance > 0 and
    // finite.
    Status Validate() const;
  };

  // What one merge pass did.
  struct MergeSummary {
    std::size_t landmarks = 0;           // Mergeable landmarks (Point2, sightings only).
    std::size_t candidates = 0;          // Pairs within gating_radius.
    std::size_t refused_covisible = 0;   // Sighted from one pose.
    std::size_t refused_descriptor = 0;  // Descriptors disagree.
    std::size_t tested = 0;              // Pairs whose d² was computed.
    std::size_t refused_chi2 = 0;        // d² beyond the bound (or Σd not SPD).
    // Of refused_chi2: refused by a lower bound on d² from the two marginals
    // alone (d² ≥ dᵀ (2(Σaa + Σbb))⁻¹ d), without their cross covariance.
    std::size_t refused_by_bound = 0;
    std::size_t deferred = 0;  // Passed, but a landmark merged already this pass.
    std::size_t merged = 0;
    // The smallest d² the χ² test computed and refused (+∞ if none; the
    // pairs refused by the bound are not in it): how far the bound was from
    // merging more.
    double min_refused_d2 = std::numeric_limits<double>::infinity();
    double covariance_time_s = 0.0;  // Of time_s: the joint marginals.
    double time_s = 0.0;             // The whole pass.
    std::string message;             // Why the pass stopped early; empty if it did not.
  };

  // One merge: `removed`'s enabled sightings were disabled and copied onto
  // `kept`, whose estimate moved to the fused one. Undo restores it.
  struct MergeRecord {
    Key kept = 0, removed = 0;
    double d2 = 0.0;               // The test's Mahalanobis distance².
    std::vector<FactorId> moved;   // removed's sightings, disabled by the merge.
    std::vector<FactorId> copies;  // Their copies on kept (same order).
    Eigen::Vector2d kept_shift = Eigen::Vector2d::Zero();  // fused − kept's estimate.
    double descriptor_sum = 0.0;                           // removed's descriptors, moved to kept.
    int descriptor_count = 0;
    bool undone = false;
  };

  // Incremental solving (Update()): between full solves, only the window
  // is solved — the variables added since the last update, the newest
  // `window_poses` poses and the landmarks the new factors see that were
  // added while one of those poses was the newest — with every other
  // variable held (a problem of the window's factors alone, so an update's
  // cost does not grow with the graph). Older landmarks are held: a window
  // localises the new poses against the map (freeing every re-sighted tree
  // brought in its hundreds of older sightings: Victoria Park's run took
  // 49 s instead of 9). An update is a full solve instead when
  //  - no full solve has run yet, or `full_every_poses` poses were added
  //    since the last one;
  //  - the new factors between poses (loop closures, odometry between poses
  //    already there) disagree with the current estimate: their χ² summed
  //    beyond χ²⁻¹(full_solve_probability) of their summed dimensions, or
  //    one beyond its Bonferroni bound (probability 1 − (1 − p)/n over the
  //    n of them) — a loop closure after drift, which a window would only
  //    bend to meet; chained odometry has χ² 0;
  //  - the window's solution does not explain its data: the χ² of the
  //    window's factors after its solve is beyond χ²⁻¹(full_solve_probability)
  //    of their degrees of freedom (residuals − free tangent dimensions) —
  //    landmarks re-sighted off the map; the window's estimates are then
  //    dropped and the full solve starts from the ones before;
  //  - keep_problem is false (every update is then a full solve);
  //  - the graph changed where a window cannot see it: a factor enabled,
  //    disabled or removed, a merge or its undo, a variable fixed or freed;
  //  - a window solve failed.
  // Solve() is always the full solve, unchanged: a pipeline that ends with
  // it gets the batch optimum of its graph.
  struct IncrementalOptions {
    // solve_every's scheduled solves are Update()s (Update() itself works
    // either way).
    bool enabled = false;
    int window_poses = 10;                 // ≥ 1.
    double full_solve_probability = 0.99;  // In (0, 1).
    int full_every_poses = 0;              // ≥ 0; 0: only the rules above.

    Status Validate() const;
  };

  struct Options {
    // Minimiser, linear solver, tolerances, threads, fixed variables.
    Optimizer::Options solver;
    // Solve by itself every `solve_every` poses (0: only when Solve() is
    // called): adding a pose when that many were added since the last solve
    // solves first, so the earlier poses' observations are all in and the
    // new pose chains off optimised estimates.
    int solve_every = 0;
    // Keep the Ceres problem between solves (true) or build it anew for
    // every solve (false: Optimizer's way, kept to measure against).
    bool keep_problem = true;
    // Landmark merging (MergeOptions); off by default.
    MergeOptions merge;
    // Incremental solving (IncrementalOptions); off by default.
    IncrementalOptions incremental;

    Status Validate() const;
  };

  Mapper();
  // Keeps the options as given; status() says whether they are valid.
  explicit Mapper(Options options);
  // The same, or the options' error at once.
  static Result<Mapper> Create(Options options);
  // Starts from an existing graph (every variable must have an estimate).
  static Result<Mapper> FromGraph(const Graph& graph, Options options);
  ~Mapper();
  Mapper(Mapper&&) noexcept;
  Mapper& operator=(Mapper&&) noexcept;
  Mapper(const Mapper&) = delete;
  Mapper& operator=(const Mapper&) = delete;

  // OK, or what is wrong with the options (then nothing is solved).
  const Status& status() const;

  // ---- Variables. Fail on a duplicate id or a non-finite value.
  Status AddPose(Key id, const Pose2& initial);
  Status AddPose(Key id, const Pose3& initial);
  Status AddPoint2(Key id, const Eigen::Vector2d& initial);
  Status AddPoint3(Key id, const Eigen::Vector3d& initial);
  Status AddVariable(const Variable& variable);
  // Holds a variable constant (true) or frees it again (false).
  Status SetFixed(Key id, bool fixed);

  // ---- Factors. Each returns the new factor's id.
  // Any factor of graph.h on variables already added.
  Result<FactorId> AddFactor(const Factor& factor);
  // Odometry `from` → `to`; when `to` is new it is added at
  // estimate(from) ⊕ z. Counts towards solve_every when `to` is new.
  Result<FactorId> AddOdometry(Key from,
                               Key to,
                               const Pose2& z,
                               const Eigen::Matrix3d& information);
  Result<FactorId> AddOdometry(Key from, Key to, const Pose3& z, const Matrix6d& information);
  // The same, a new `to` starting at `initial` (e.g. a front end's estimate)
  // instead of estimate(from) ⊕ z; `initial` is not used when `to` exists.
  Result<FactorId> AddOdometry(
      Key from, Key to, const Pose2& z, const Eigen::Matrix3d& information, const Pose2& initial);
  // A loop closure between two poses already added (role kLoopClosure: the
  // outlier method may reject it), with an optional robust kernel.
  Result<FactorId> AddLoopClosure(
      Key from, Key to, const Pose2& z, const Eigen::Matrix3d& information, RobustLoss robust = {});
  Result<FactorId> AddLoopClosure(
      Key from, Key to, const Pose3& z, const Matrix6d& information, RobustLoss robust = {});
  // A range–bearing sighting of landmark `point` from `pose`; a new `point`
  // is added where the sighting puts it.
  Result<FactorId> AddRangeBearing(Key pose,
                                   Key point,
                                   double range,
                                   double bearing_rad,
                                   const Eigen::Matrix2d& information,
                                   RobustLoss robust = {});
  // A user-defined residual (custom_factor.h) on variables already added.
  Result<FactorId> AddCustomFactor(std::shared_ptr<const CustomFactor> factor,
                                   FactorRole role = FactorRole::kOther,
                                   RobustLoss robust = {});
  // Puts a factor in the solve (true) or takes it out (false). Refused for
  // a sighting a merge moved (UndoMerge restores it).
  Status SetFactorEnabled(FactorId id, bool enabled);
  // Disables the factor for good: it stays in graph() (disabled) and cannot
  // be enabled again.
  Status RemoveFactor(FactorId id);

  // ---- Solving.
  // The full solve: every variable, the outlier method, a merge pass.
  Optimizer::Summary Solve();
  // An incremental solve (IncrementalOptions): local, or full when a rule
  // asks (the summary's `local` says which). Landmark merging runs after the
  // full ones only (it needs the whole graph's marginals).
  Optimizer::Summary Update();
  // Summaries of every solve so far (scheduled ones included), in order.
  const std::vector<Optimizer::Summary>& solves() const;
  // Summary of the scheduled solve the last Add* call triggered, if any.
  const Optimizer::Summary* last_scheduled_solve() const;

  // ---- Reading.
  const Graph& graph() const;
  Result<Pose2> Pose2Estimate(Key id) const;
  Result<Pose3> Pose3Estimate(Key id) const;
  Result<Eigen::Vector2d> Point2Estimate(Key id) const;
  Result<Eigen::Vector3d> Point3Estimate(Key id) const;

  // Marginal covariance of one variable (tangent size square).
  Result<Eigen::MatrixXd> Marginal(Key id);
  // Marginals of many variables from one factorisation, in order.
  Result<std::vector<Eigen::MatrixXd>> Marginals(const std::vector<Key>& ids);
  // Joint covariance of a few variables: blocks in the order given.
  Result<Eigen::MatrixXd> JointMarginal(const std::vector<Key>& ids);
  // The joint covariance of each group, all from one factorisation.
  Result<std::vector<Eigen::MatrixXd>> JointMarginals(const std::vector<std::vector<Key>>& groups);

  // ---- Landmark merging (MergeOptions).
  // Adds a descriptor sample (e.g. a tree diameter) to a Point2 landmark;
  // the landmark's descriptor is the mean of its samples.
  Status AddLandmarkDescriptor(Key landmark, double value);
  // One merge pass at the current estimates (call after a solve: the test
  // is only as good as the estimates and their marginals). An error (the
  // options, or the marginals could not be computed) changes nothing. The
  // merged landmarks' estimates move to the fused ones; the next solve
  // refines them.
  Result<MergeSummary> MergeLandmarks();
  // Undoes merge `index` of merges(): the copies are removed for good, the
  // moved sightings enabled again, kept's estimate shifted back and its
  // descriptor samples returned. Sightings added later stay where they were
  // added. Fails (changing nothing) when the merge is unknown or undone, or
  // a later merge that is not undone involves either landmark (undo that
  // one first).
  Status UndoMerge(std::size_t index);
  // Every merge, in order (undone ones included, flagged).
  const std::vector<MergeRecord>& merges() const;
  // Every merge pass's summary, in order.
  const std::vector<MergeSummary>& merge_passes() const;
  // The landmark `id` lives on as after the merges not undone: itself when
  // it was not merged away, else the landmark it went into (transitively).
  // A merged-away landmark takes part in no further merge.
  Key MergedInto(Key id) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fullslam

#endif  // FULLSLAM_BACKEND_MAPPER_H_
