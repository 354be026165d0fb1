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
//    current estimate of the pose it follows; a landmark first seen by
//    AddRangeBearing starts at the inverse range–bearing of that sighting;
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
//    the last solve's outlier method switched off are left out.
// Factor ids are indices into graph().factors(); they never change.
// Thread-safety: none; one Mapper, one thread at a time (a solve may use
// Options::solver.num_threads inside). Different Mappers are independent.
// Ceres stays behind this header: no Ceres type appears in it.
#ifndef FULLSLAM_BACKEND_MAPPER_H_
#define FULLSLAM_BACKEND_MAPPER_H_

#include <cstddef>
#include <memory>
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
  // Puts a factor in the solve (true) or takes it out (false).
  Status SetFactorEnabled(FactorId id, bool enabled);
  // Disables the factor for good: it stays in graph() (disabled) and cannot
  // be enabled again.
  Status RemoveFactor(FactorId id);

  // ---- Solving.
  Optimizer::Summary Solve();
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

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fullslam

#endif  // FULLSLAM_BACKEND_MAPPER_H_
