#include "fullslam/slam/online_slam.h"

#include <cmath>
#include <string>
#include <variant>

#include <gtest/gtest.h>

#include "fullslam/eval/association_score.h"
#include "fullslam/eval/run_metrics.h"
#include "fullslam/sim/simulator.h"

namespace fullslam {
namespace {

SensorLog Simulate(int steps, std::uint64_t seed, WorldType world = WorldType::kUniform) {
  Simulator::Options o;
  o.world = world;
  o.steps = steps;
  o.seed = seed;
  auto log = Simulator(o).Run();
  EXPECT_TRUE(log.ok());
  return *log;
}

std::vector<TimedPosition> Positions(const std::vector<TimedPose>& poses) {
  std::vector<TimedPosition> out;
  for (const auto& p : poses) out.push_back({p.time_s, p.translation});
  return out;
}

TEST(OnlineSlam, GraphBeatsTheEkfWithTheSameAssociations) {
  // 500 steps: the route closes its loop, so smoothing has something to
  // gain (over 300 steps of pure exploration the two are a statistical tie).
  const SensorLog log = Simulate(500, 11);
  for (AssociationMethod method : {AssociationMethod::kKnown, AssociationMethod::kJcbb}) {
    OnlineSlam::Options options;
    options.frontend.association = method;
    options.solve_every = 50;
    OnlineSlam slam(log, options);
    ASSERT_TRUE(slam.Run(log).ok());
    EXPECT_EQ(slam.solves().size(), 10U);  // After steps 50 … 450, and the final one.
    EXPECT_EQ(slam.solves().back().poses, 501U);
    const auto ekf = EvaluateRun(slam.frontend(), log).ate;
    const auto graph = AteAgainstLog(Positions(slam.GraphTrajectory()), log);
    const auto odometry = AteAgainstLog(Positions(slam.DeadReckoning()), log);
    ASSERT_TRUE(ekf && graph && odometry);
    EXPECT_LT(graph->rmse, ekf->rmse) << ToString(method);
    EXPECT_LT(ekf->rmse, odometry->rmse);
    // Every confirmed EKF landmark is in the graph, and only those.
    EXPECT_EQ(static_cast<int>(slam.GraphLandmarks().size()), slam.frontend().num_confirmed());
    EXPECT_TRUE(slam.mapper().graph().Validate().ok());
  }
}

// A log in which the front end inserts landmarks twice: from record
// `from` on, every observation carries true id + 1000, so known association
// starts a second landmark for each one it sees again.
SensorLog Relabelled(const SensorLog& log, std::size_t from) {
  SensorLog out = log;
  for (std::size_t i = from; i < out.records.size(); ++i) {
    if (auto* scan = std::get_if<ScanRecord>(&out.records[i])) {
      for (auto& o : scan->observations) {
        if (o.true_id >= 0) o.true_id += 1000;
      }
    }
  }
  return out;
}

// Known ids, a full solve every 50 poses: the copies the relabelling
// makes stay copies unless a back-end pass finds them.
OnlineSlam::Options KnownIdsEvery50() {
  OnlineSlam::Options options;
  options.frontend.association = AssociationMethod::kKnown;
  options.solve_every = 50;
  return options;
}

TEST(OnlineSlam, MergingFindsTheLandmarksTheFrontEndMappedTwice) {
  const SensorLog log = Simulate(500, 11);
  const SensorLog twice = Relabelled(log, log.records.size() / 2);
  OnlineSlam::Options options = KnownIdsEvery50();
  OnlineSlam right(log, options), duplicated(twice, options);
  ASSERT_TRUE(right.Run(log).ok());
  ASSERT_TRUE(duplicated.Run(twice).ok());
  const auto truth = right.GraphLandmarks();
  ASSERT_GT(duplicated.GraphLandmarks().size(), truth.size() + 5);  // Copies to merge.
  options.merge.enabled = true;
  OnlineSlam merged(twice, options);
  ASSERT_TRUE(merged.Run(twice).ok());
  const auto map = merged.GraphLandmarks();
  EXPECT_EQ(map.size(), truth.size());
  std::size_t merges = 0;
  double tested = 0;
  for (const auto& s : merged.solves()) {
    merges += s.merge.merged;
    tested += static_cast<double>(s.merge.tested);
  }
  EXPECT_EQ(merges, merged.mapper().merges().size());
  EXPECT_GE(tested, static_cast<double>(merges));
  // Each landmark that is left is where the right associations put it.
  for (const auto& [id, p] : map) {
    const auto t = truth.find(id % 1000);
    ASSERT_NE(t, truth.end()) << id;
    EXPECT_LT((p - t->second).norm(), 0.05) << id;
  }
  EXPECT_EQ(merged.solves().back().merge.merged, 0u);  // Ends solved after its last merge.
  EXPECT_EQ(merged.solves().back().landmarks, map.size());
  OnlineSlam::Options bad = options;
  bad.final_merge_rounds = -1;
  EXPECT_FALSE(bad.Validate().ok());
  bad = options;
  bad.merge.significance = 0.0;
  EXPECT_FALSE(bad.Validate().ok());
}

TEST(OnlineSlam, GraphAssignmentsFollowMergesAndReassociation) {
  const SensorLog log = Simulate(500, 11);
  const SensorLog twice = Relabelled(log, log.records.size() / 2);
  OnlineSlam::Options options = KnownIdsEvery50();
  options.association_every = 2;
  options.merge.enabled = true;
  options.reassociation.enabled = true;
  options.landmark_robust.kernel = RobustKernel::kCauchy;
  options.landmark_robust.scale = 2.0;
  OnlineSlam slam(twice, options);
  ASSERT_TRUE(slam.Run(twice).ok());
  std::size_t observations = 0;
  for (const auto& r : twice.records) {
    if (const auto* scan = std::get_if<ScanRecord>(&r)) observations += scan->observations.size();
  }
  const auto assignments = slam.GraphAssignments();
  ASSERT_EQ(assignments.size(), observations);
  const auto map = slam.GraphLandmarks();
  std::vector<AssignedObservation> graph;
  for (const auto& a : assignments) {
    if (a.landmark) {
      EXPECT_EQ(map.count(*a.landmark), 1u) << *a.landmark;
    }
    AssignedObservation o;
    // The relabelled half is the same landmark: score against the real ids.
    o.true_id = a.true_id >= 1000 ? a.true_id - 1000 : a.true_id;
    if (a.landmark) o.landmark = *a.landmark;
    graph.push_back(o);
  }
  std::vector<AssignedObservation> ekf = FrontEndAssignments(slam.frontend());
  for (auto& o : ekf) o.true_id = o.true_id >= 1000 ? o.true_id - 1000 : o.true_id;
  const auto g = ScoreAssociation(graph), e = ScoreAssociation(ekf);
  ASSERT_TRUE(g && e);
  EXPECT_GT(g->recall, e->recall);  // The copies merged…
  EXPECT_LT(g->landmarks, e->landmarks);
  EXPECT_GE(g->precision, e->precision - 1e-9);
  // Passes ran on every second periodic solve and on the final ones only.
  std::size_t passes = 0;
  for (const auto& s : slam.solves()) passes += s.merge.landmarks > 0 ? 1 : 0;
  EXPECT_LT(passes, slam.solves().size());
  EXPECT_EQ(slam.reassociation().passes().size(), passes);
  OnlineSlam::Options bad = options;
  bad.association_every = 0;
  EXPECT_FALSE(bad.Validate().ok());
}

TEST(OnlineSlam, LogWithAssignedIdsLetsAKnownAssociationFilterRepeatTheGraphsDecisions) {
  const SensorLog log = Simulate(300, 11);
  const SensorLog twice = Relabelled(log, log.records.size() / 2);
  OnlineSlam::Options options = KnownIdsEvery50();
  options.merge.enabled = true;  // The copies merge: decisions unlike the ids.
  OnlineSlam slam(twice, options);
  ASSERT_TRUE(slam.Run(twice).ok());
  const auto assignments = slam.GraphAssignments();
  auto fixed = LogWithAssignedIds(twice, assignments);
  ASSERT_TRUE(fixed.ok()) << fixed.status().ToString();
  std::size_t next = 0;
  for (const auto& r : fixed->records) {
    const auto* scan = std::get_if<ScanRecord>(&r);
    if (scan == nullptr) continue;
    for (const Observation& o : scan->observations) {
      const auto& a = assignments[next++];
      EXPECT_EQ(o.true_id, a.landmark ? *a.landmark : kFalseDetection);
    }
  }
  EXPECT_EQ(next, assignments.size());
  EkfFrontEnd::Options known;
  known.association = AssociationMethod::kKnown;
  EkfFrontEnd filter(*fixed, known);
  ASSERT_TRUE(filter.Run(*fixed).ok());
  EXPECT_EQ(static_cast<std::size_t>(filter.num_confirmed()), slam.GraphLandmarks().size());
  EXPECT_LT(slam.GraphLandmarks().size(),
            static_cast<std::size_t>(slam.frontend().num_confirmed()));
  // Assignments that do not follow the log are refused.
  auto short_list = assignments;
  short_list.pop_back();
  EXPECT_FALSE(LogWithAssignedIds(twice, short_list).ok());
  auto shifted = assignments;
  shifted.front().observation += 1;
  EXPECT_FALSE(LogWithAssignedIds(twice, shifted).ok());
}

TEST(OnlineSlam, LogWithAssignedIdsKeepsEmptyScansAndGraphMadeIds) {
  SensorLog log;
  ScanRecord empty, two;
  empty.time_s = 1.0;
  two.time_s = 2.0;
  two.observations.resize(2);
  two.observations[0].true_id = 4;
  two.observations[1].true_id = 5;
  log.records = {empty, two};
  const std::vector<OnlineSlam::Assignment> assignments = {
      {1, 0, 4, OnlineSlam::kGraphLandmarkIdBase + 3}, {1, 1, 5, std::nullopt}};
  auto fixed = LogWithAssignedIds(log, assignments);
  ASSERT_TRUE(fixed.ok()) << fixed.status().ToString();
  ASSERT_EQ(fixed->records.size(), 2u);
  EXPECT_TRUE(std::get<ScanRecord>(fixed->records[0]).observations.empty());
  const ScanRecord& out = std::get<ScanRecord>(fixed->records[1]);
  EXPECT_EQ(out.observations[0].true_id, OnlineSlam::kGraphLandmarkIdBase + 3);
  EXPECT_EQ(out.observations[1].true_id, kFalseDetection);
  EXPECT_EQ(std::get<ScanRecord>(log.records[1]).observations[0].true_id, 4);  // Input untouched.
}

// The largest distance between the two runs' graph poses (+∞ when their
// trajectories differ in length).
double MaxTranslationDifference(const OnlineSlam& a, const OnlineSlam& b) {
  const auto ta = a.GraphTrajectory(), tb = b.GraphTrajectory();
  if (ta.size() != tb.size()) return HUGE_VAL;
  double worst = 0;
  for (std::size_t k = 0; k < ta.size(); ++k) {
    worst = std::max(worst, (ta[k].translation - tb[k].translation).norm());
  }
  return worst;
}

TEST(OnlineSlam, KeptAndRebuiltProblemsGiveTheSameTrajectory) {
  const SensorLog log = Simulate(200, 5);
  OnlineSlam::Options kept, rebuilt;
  kept.frontend.association = rebuilt.frontend.association = AssociationMethod::kKnown;
  kept.solve_every = rebuilt.solve_every = 40;
  rebuilt.keep_problem = false;
  OnlineSlam a(log, kept), b(log, rebuilt);
  ASSERT_TRUE(a.Run(log).ok());
  ASSERT_TRUE(b.Run(log).ok());
  EXPECT_LT(MaxTranslationDifference(a, b), 1e-6);
}

TEST(OnlineSlam, IncrementalUpdatesEndAtThePeriodicSolvesTrajectory) {
  const SensorLog log = Simulate(300, 5);
  OnlineSlam::Options periodic, incremental;
  periodic.frontend.association = incremental.frontend.association = AssociationMethod::kKnown;
  periodic.solver.function_tolerance = incremental.solver.function_tolerance = 1e-12;
  periodic.solve_every = 40;
  incremental.solve_every = 0;  // The rule alone schedules the full solves.
  incremental.incremental.enabled = true;
  OnlineSlam a(log, periodic), b(log, incremental);
  ASSERT_TRUE(a.Run(log).ok());
  ASSERT_TRUE(b.Run(log).ok());
  // Windows between a few full solves (re-sightings that disagree), one
  // per pose in all, and the same final graph.
  EXPECT_GT(b.window_updates().count, 200U);
  EXPECT_GE(b.solves().size(), 2U);
  EXPECT_EQ(b.window_updates().count + b.solves().size(), b.GraphTrajectory().size());
  EXPECT_EQ(a.window_updates().count, 0U);
  EXPECT_LT(MaxTranslationDifference(a, b), 1e-6);
  EXPECT_NEAR(a.solves().back().summary.final_chi2,
              b.solves().back().summary.final_chi2,
              1e-6 * a.solves().back().summary.final_chi2);
}

// Every estimate, bit for bit: the pipelined Run must be Process() in order.
void ExpectSameRun(const OnlineSlam& a, const OnlineSlam& b) {
  const auto ta = a.GraphTrajectory(), tb = b.GraphTrajectory();
  ASSERT_EQ(ta.size(), tb.size());
  for (std::size_t k = 0; k < ta.size(); ++k) {
    EXPECT_EQ(ta[k].translation, tb[k].translation) << "pose " << k;
    EXPECT_EQ(ta[k].rotation.coeffs(), tb[k].rotation.coeffs()) << "pose " << k;
  }
  EXPECT_EQ(a.GraphLandmarks(), b.GraphLandmarks());
  ASSERT_EQ(a.solves().size(), b.solves().size());
  EXPECT_EQ(a.solves().back().summary.final_chi2, b.solves().back().summary.final_chi2);
  EXPECT_EQ(a.window_updates().count, b.window_updates().count);
  const auto ga = a.GraphAssignments(), gb = b.GraphAssignments();
  ASSERT_EQ(ga.size(), gb.size());
  for (std::size_t i = 0; i < ga.size(); ++i) EXPECT_EQ(ga[i].landmark, gb[i].landmark);
}

TEST(OnlineSlam, PipelinedRunIsTheOneThreadRun) {
  const SensorLog log = Simulate(300, 7, WorldType::kVictoria);
  for (const bool incremental : {false, true}) {
    OnlineSlam::Options serial;
    serial.frontend.association = AssociationMethod::kJcbb;
    serial.solve_every = incremental ? 0 : 30;
    serial.incremental.enabled = incremental;
    serial.merge.enabled = true;
    serial.pipeline = false;
    OnlineSlam::Options pipelined = serial;
    pipelined.pipeline = true;
    OnlineSlam a(log, serial), b(log, pipelined);
    std::size_t a_calls = 0, b_calls = 0;
    ASSERT_TRUE(a.Run(log, [&](std::size_t, std::size_t) { return ++a_calls > 0; }).ok());
    ASSERT_TRUE(b.Run(log, [&](std::size_t, std::size_t) { return ++b_calls > 0; }).ok());
    EXPECT_EQ(a_calls, log.records.size());
    EXPECT_EQ(b_calls, log.records.size());
    ExpectSameRun(a, b);
    EXPECT_EQ(a.frontend().trajectory().back().pose.translation(),
              b.frontend().trajectory().back().pose.translation());
  }
}

TEST(OnlineSlam, PipelinedRunStopsWhenAskedAndOnTheFrontEndsError) {
  SensorLog log = Simulate(200, 3);
  OnlineSlam::Options options;
  options.frontend.association = AssociationMethod::kKnown;
  options.solve_every = 20;
  for (const bool pipeline : {false, true}) {
    options.pipeline = pipeline;
    OnlineSlam stopped(log, options);
    std::size_t last = 0;
    const Status s = stopped.Run(log, [&](std::size_t done, std::size_t) {
      last = done;
      return done < 100;
    });
    EXPECT_EQ(s.code(), StatusCode::kCancelled) << pipeline;
    EXPECT_EQ(last, 100U);
    // On one thread the run may go on where it stopped; pipelined, the
    // front end had run ahead, so the object refuses.
    const Status more = stopped.Process(log.records[100]);
    EXPECT_EQ(more.ok(), !pipeline) << more.message();
    if (pipeline) {
      EXPECT_NE(more.message().find("stopped early"), std::string::npos);
    }
  }
  // A motion record the front end refuses, half-way: the same error either
  // way, and the graph never takes a record after it.
  std::size_t bad = log.records.size() / 2;
  while (!std::holds_alternative<OdometryRecord>(log.records[bad])) ++bad;
  std::get<OdometryRecord>(log.records[bad]).covariance(0, 0) = -1.0;
  std::string messages[2];
  for (const bool pipeline : {false, true}) {
    options.pipeline = pipeline;
    OnlineSlam slam(log, options);
    std::size_t taken = 0;
    const Status s = slam.Run(log, [&](std::size_t done, std::size_t) {
      taken = done;
      return true;
    });
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(taken, bad);
    messages[pipeline ? 1 : 0] = s.message();
  }
  EXPECT_EQ(messages[0], messages[1]);
  EXPECT_NE(messages[0].find("odometry covariance"), std::string::npos) << messages[0];
}

TEST(OnlineSlam, MarginalsGiveAPoseNeesPerSolve) {
  const SensorLog log = Simulate(100, 3);
  OnlineSlam::Options options;
  options.frontend.association = AssociationMethod::kKnown;
  options.solve_every = 25;
  options.marginals = true;
  OnlineSlam slam(log, options);
  ASSERT_TRUE(slam.Run(log).ok());
  for (const auto& s : slam.solves()) {
    ASSERT_TRUE(s.newest_covariance.has_value());
    EXPECT_GT(s.newest_covariance->determinant(), 0.0);
  }
  EXPECT_FALSE(slam.Process(log.records.front()).ok());  // After Finish().
}

TEST(OnlineSlam, MotionsBetweenScansAreComposedIntoOnePose) {
  // Three ODOM records per scan; the composed increment is exact and its
  // covariance the first-order propagation.
  SensorLog log;
  log.start = Pose2();
  log.start_time_s = 0.0;
  const Eigen::Matrix3d q = Eigen::Vector3d(1e-4, 1e-4, 1e-5).asDiagonal();
  double t = 0;
  for (int scan = 0; scan < 4; ++scan) {
    for (int k = 0; k < 3; ++k) {
      t += 0.1;
      log.records.emplace_back(OdometryRecord{t, Pose2(0.1, 0.0, 0.05), q});
    }
    ScanRecord s;
    s.time_s = t;
    s.var_range = 0.01;
    s.var_bearing = 1e-4;
    log.records.emplace_back(s);
  }
  t += 0.1;
  log.records.emplace_back(OdometryRecord{t, Pose2(0.1, 0.0, 0.05), q});  // After the last scan.
  OnlineSlam::Options options;
  options.frontend.association = AssociationMethod::kKnown;
  OnlineSlam slam(log, options);
  ASSERT_TRUE(slam.Run(log).ok());
  EXPECT_EQ(slam.GraphTrajectory().size(), 6U);  // Start, 4 scans, the trailing motion.
  const Factor& first = slam.mapper().graph().factors()[0];
  Pose2::Jacobian J_a, J_b;
  const Pose2 two = Pose2(0.1, 0, 0.05).Compose(Pose2(0.1, 0, 0.05), &J_a, &J_b);
  Eigen::Matrix3d cov2 = J_a * q * J_a.transpose() + J_b * q * J_b.transpose();
  Pose2::Jacobian K_a, K_b;
  const Pose2 three = two.Compose(Pose2(0.1, 0, 0.05), &K_a, &K_b);
  const Eigen::Matrix3d cov3 = K_a * cov2 * K_a.transpose() + K_b * q * K_b.transpose();
  EXPECT_NEAR(first.measurement[0], three.x(), 1e-15);
  EXPECT_NEAR(first.measurement[1], three.y(), 1e-15);
  EXPECT_NEAR(first.measurement[2], three.theta(), 1e-15);
  const Eigen::Matrix3d expected = (cov3 + 1e-12 * Eigen::Matrix3d::Identity()).inverse();
  EXPECT_LT((first.Information() - expected).norm(), 1e-9 * expected.norm());
  EXPECT_NEAR(slam.GraphTrajectory().back().time_s, t, 1e-12);

  options.pose_per_motion = true;
  OnlineSlam per_motion(log, options);
  ASSERT_TRUE(per_motion.Run(log).ok());
  EXPECT_EQ(per_motion.GraphTrajectory().size(), 14U);
}

// Before any solve a new pose is the newest estimate composed with the
// filter's motion since it, so the graph's poses telescope to the filter's
// own (its corrections included); with chained odometry, to dead reckoning.
TEST(OnlineSlam, NewPosesStartWhereTheFiltersMotionPutsThem) {
  const SensorLog log = Simulate(120, 5);
  for (int variant = 0; variant < 3; ++variant) {
    const bool from_filter = variant != 1;
    OnlineSlam::Options options;
    options.frontend.association = AssociationMethod::kKnown;
    // Any filter of the family: the UKF's pose is its own mean.
    if (variant == 2) options.frontend.estimator.kind = EstimatorKind::kUkf;
    options.solve_every = 1000000;  // No solve moves an estimate.
    options.poses_from_filter = from_filter;
    OnlineSlam slam(log, options);
    Key pose = 0;
    double largest_correction = 0.0;
    for (const LogRecord& record : log.records) {
      ASSERT_TRUE(slam.Process(record).ok());
      if (!std::holds_alternative<ScanRecord>(record)) continue;
      const std::vector<TimedPose> trajectory = slam.GraphTrajectory();
      pose = static_cast<Key>(trajectory.size()) - 1;
      const Eigen::Vector2d graph(trajectory.back().translation.x(),
                                  trajectory.back().translation.y());
      const Pose2 filter = slam.frontend().estimator().pose();
      const TimedPose dead = slam.DeadReckoning().back();  // A copy: the vector is a temporary.
      const Eigen::Vector2d reckoned(dead.translation.x(), dead.translation.y());
      const Eigen::Vector2d expected = from_filter ? filter.translation() : reckoned;
      EXPECT_LT((graph - expected).norm(), 1e-9) << "pose " << pose;
      const double graph_heading =
          2.0 * std::atan2(trajectory.back().rotation.z(), trajectory.back().rotation.w());
      const double expected_heading =
          from_filter ? filter.theta() : 2.0 * std::atan2(dead.rotation.z(), dead.rotation.w());
      EXPECT_NEAR(std::remainder(graph_heading - expected_heading, 2.0 * M_PI), 0.0, 1e-9);
      largest_correction = std::max(largest_correction, (filter.translation() - reckoned).norm());
    }
    EXPECT_GT(pose, 100);
    EXPECT_GT(largest_correction, 0.1);  // The two differ: the test tells them apart.
  }
}

TEST(OnlineSlam, NonPsdOdometryCovarianceIsRejectedByTheFrontEndsCheck) {
  SensorLog log;
  log.start = Pose2();
  OdometryRecord o;
  o.time_s = 0.5;
  o.increment = Pose2(0.5, 0, 0);
  o.covariance = 4e-4 * Eigen::Matrix3d::Identity();
  o.covariance(0, 1) = o.covariance(1, 0) = 0.01;
  log.records.emplace_back(o);
  OnlineSlam slam(log, OnlineSlam::Options());
  const Status s = slam.Run(log);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("step 1 (ODOM at t = 0.5 s): odometry covariance"), std::string::npos)
      << s.message();
  EXPECT_NE(s.message().find("not positive semi-definite"), std::string::npos);
}

}  // namespace
}  // namespace fullslam
