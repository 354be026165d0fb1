#include "fullslam/frontend/ekf_frontend.h"

#include <cmath>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "fullslam/eval/run_metrics.h"
#include "fullslam/geometry/angle.h"
#include "fullslam/geometry/range_bearing.h"
#include "fullslam/sim/simulator.h"

namespace fullslam {
namespace {

SensorLog Simulate(const Simulator::Options& o) {
  auto log = Simulator(o).Run();
  EXPECT_TRUE(log.ok()) << log.status().ToString();
  return *log;
}

RunMetrics RunFilter(const SensorLog& log,
                     AssociationMethod method,
                     bool fej = false,
                     double unmapped_density = AssociationOptions().unmapped_density) {
  EkfFrontEnd::Options options;
  options.association = method;
  options.estimator.ekf.fej = fej;
  options.gates.unmapped_density = unmapped_density;
  EkfFrontEnd frontend(log, options);
  EXPECT_TRUE(frontend.Run(log).ok());
  return EvaluateRun(frontend, log);
}

TEST(Association, JcbbBeatsNearestNeighbourInAnAmbiguousScene) {
  // Close landmark pairs, clutter and a poor odometry: the robot's error is
  // common to every innovation, which individual gating ignores. The
  // methods alone, without the support test (which lifts NN to 0.98 here).
  double nn = 0, jcbb = 0;
  for (std::uint64_t seed : {1, 2, 3}) {
    Simulator::Options o;
    o.steps = 300;
    o.seed = seed;
    o.num_landmarks = 60;
    o.odom_sigma_xy = 0.1;
    o.odom_sigma_theta = 0.03;
    o.ambiguous_pairs = 40;
    o.ambiguous_separation = 1.0;
    o.clutter_rate = 0.3;
    const SensorLog log = Simulate(o);
    nn += *RunFilter(log, AssociationMethod::kNearestNeighbour, false, 0.0).precision / 3;
    jcbb += *RunFilter(log, AssociationMethod::kJcbb, false, 0.0).precision / 3;
  }
  RecordProperty("nn_precision", std::to_string(nn));
  RecordProperty("jcbb_precision", std::to_string(jcbb));
  EXPECT_GT(jcbb, 0.97);
  EXPECT_LT(nn, 0.96);
  EXPECT_GT(jcbb, nn + 0.02);
}

TEST(Association, ObservationBetweenTheGatesIsDroppedNotGuessed) {
  EkfSlam ekf(Pose2(), 1e-8 * Eigen::Matrix3d::Identity(), EkfSlam::Options());
  const Eigen::Matrix2d R = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  ekf.AddLandmark(Eigen::Vector2d(10, 0), R);
  AssociationOptions gates;
  // D² = 0.1² / 0.02 (range only, innovation variance 2σ²) … choose offsets.
  const double sigma = std::sqrt(0.02);  // Range innovation std (landmark + sensor).
  const std::vector<Eigen::Vector2d> z = {{10 + 0.5 * sigma, 0},  // D² 0.25: match.
                                          {10 + 3.5 * sigma, 0},  // D² 12.25: between gates.
                                          {10 + 10 * sigma, 0}};  // D² 100: new.
  for (auto method : {AssociationMethod::kNearestNeighbour, AssociationMethod::kJcbb}) {
    const AssociationResult r = Associate(ekf, {z[0]}, {R}, {0}, method, gates);
    EXPECT_EQ(r.landmark[0], 0);
    EXPECT_EQ(Associate(ekf, {z[1]}, {R}, {0}, method, gates).landmark[0], kAmbiguous);
    EXPECT_EQ(Associate(ekf, {z[2]}, {R}, {0}, method, gates).landmark[0], kNewLandmark);
  }
}

TEST(Association, MutualExclusionMakesAnObservationOfATakenLandmarkNew) {
  // One landmark mapped at (10, 0); a scan sees it and, 0.35 m behind it, a
  // second object inside its new-landmark gate. One scan sees a landmark
  // once: with mutual exclusion the second is new, without it dropped.
  EkfSlam ekf(Pose2(), 1e-8 * Eigen::Matrix3d::Identity(), EkfSlam::Options());
  const Eigen::Matrix2d R = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  ekf.AddLandmark(Eigen::Vector2d(10, 0), R);
  const double sigma = std::sqrt(0.02);  // Range innovation σ (landmark + sensor).
  const std::vector<Eigen::Vector2d> z = {{10 + 0.2 * sigma, 0}, {10 + 2.5 * sigma, 0}};
  AssociationOptions gates;
  gates.unmapped_density = 0;  // The pairing alone, without the support test.
  for (auto method : {AssociationMethod::kNearestNeighbour, AssociationMethod::kJcbb}) {
    SCOPED_TRACE(ToString(method));
    gates.mutual_exclusion = false;
    const AssociationResult off = Associate(ekf, z, {R, R}, {0}, method, gates);
    EXPECT_THAT(off.landmark, testing::ElementsAre(0, kAmbiguous));
    EXPECT_EQ(off.new_by_exclusion, 0);
    gates.mutual_exclusion = true;
    const AssociationResult on = Associate(ekf, z, {R, R}, {0}, method, gates);
    EXPECT_THAT(on.landmark, testing::ElementsAre(0, kNewLandmark));
    EXPECT_EQ(on.new_by_exclusion, 1);
    // Alone in its scan the same observation is matched, and one between
    // the gates stays ambiguous: nothing took its landmark.
    EXPECT_EQ(Associate(ekf, {z[1]}, {R}, {0}, method, gates).landmark[0], 0);
    const Eigen::Vector2d between(10 + 3.5 * sigma, 0);  // D² 12.25: no gated candidate.
    EXPECT_EQ(Associate(ekf, {between}, {R}, {0}, method, gates).landmark[0], kAmbiguous);
    // Beside a sighting that took the landmark, it is new too.
    EXPECT_THAT(Associate(ekf, {z[0], between}, {R, R}, {0}, method, gates).landmark,
                testing::ElementsAre(0, kNewLandmark));
    // Past the joint limit an observation was never weighed: it keeps its
    // "ambiguous" although the landmark was taken.
    AssociationOptions limited = gates;
    limited.max_joint_observations = 1;
    const AssociationResult past = Associate(ekf, z, {R, R}, {0}, method, limited);
    EXPECT_THAT(past.landmark, testing::ElementsAre(0, kAmbiguous));
    EXPECT_EQ(past.joint_limited, 1);
    EXPECT_EQ(past.new_by_exclusion, 0);
  }
  // With the support test on (its default density), a pairing it drops
  // frees its landmark, so the observation stays ambiguous, not new.
  AssociationOptions supported;
  supported.mutual_exclusion = true;
  supported.support_ratio = 1e30;  // Drops every pairing.
  const AssociationResult dropped =
      Associate(ekf, z, {R, R}, {0}, AssociationMethod::kJcbb, supported);
  EXPECT_THAT(dropped.landmark, testing::ElementsAre(kAmbiguous, kAmbiguous));
  EXPECT_GE(dropped.unsupported, 1);
  EXPECT_EQ(dropped.new_by_exclusion, 0);
  // A second landmark, untaken, inside the unpaired observation's
  // new-landmark gate (D² 13.7) keeps it ambiguous: something in the map may
  // still explain it.
  ekf.AddLandmark(Eigen::Vector2d(10 + 6 * sigma, 0), R);
  const AssociationResult two =
      Associate(ekf, {z[0], {10 + 2.3 * sigma, 0}}, {R, R}, {0}, AssociationMethod::kJcbb, gates);
  EXPECT_THAT(two.landmark, testing::ElementsAre(0, kNewLandmark));
  const AssociationResult rival = Associate(
      ekf, {z[0], {10 + 2.3 * sigma, 0}}, {R, R}, {0, 1}, AssociationMethod::kJcbb, gates);
  EXPECT_THAT(rival.landmark, testing::ElementsAre(0, kAmbiguous));
  EXPECT_EQ(rival.new_by_exclusion, 0);
}

// A filter that has driven blind: pose σ ≈ 3 m, one landmark mapped 10 m ahead.
EkfSlam LostFilter(double position_sigma) {
  Eigen::Matrix3d P =
      Eigen::Vector3d(position_sigma * position_sigma, position_sigma * position_sigma, 1e-4)
          .asDiagonal();
  EkfSlam ekf(Pose2(), 1e-10 * Eigen::Matrix3d::Identity(), EkfSlam::Options());
  const Eigen::Matrix2d R = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  // Sighted (range, bearing) at (10, 0) and (0, 10) while the pose was known …
  ekf.AddLandmark(Eigen::Vector2d(10, 0), R);
  ekf.AddLandmark(Eigen::Vector2d(10, kPi / 2), R);
  ekf.PredictOdometry(Pose2(), P);  // … then the pose lost its way.
  return ekf;
}

TEST(Association, SupportTestDropsALonePairingUnderALargePoseUncertainty) {
  const Eigen::Matrix2d R = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  AssociationOptions options;
  options.unmapped_density = 0.1;
  // 4.5 m off the landmark: inside its 99% gate when σ = 3 m, yet an
  // unmapped tree is the likelier explanation.
  const std::vector<Eigen::Vector2d> z = {{14.5, 0}};
  for (auto method : {AssociationMethod::kNearestNeighbour, AssociationMethod::kJcbb}) {
    const EkfSlam lost = LostFilter(3.0);
    AssociationOptions off = options;
    off.unmapped_density = 0;
    EXPECT_EQ(Associate(lost, z, {R}, {0, 1}, method, off).landmark[0], 0);
    const AssociationResult r = Associate(lost, z, {R}, {0, 1}, method, options);
    EXPECT_EQ(r.landmark[0], kAmbiguous) << ToString(method);
    EXPECT_EQ(r.unsupported, 1);
    // A well-localised filter keeps a close pairing.
    const EkfSlam found = LostFilter(0.05);
    EXPECT_EQ(Associate(found, {{10.05, 0}}, {R}, {0, 1}, method, options).landmark[0], 0);
  }
}

TEST(Association, SupportTestKeepsPairingsThatBackEachOther) {
  // Same lost filter; both landmarks seen, each shifted by the same 2.5 m
  // pose error: given one, the other is sharp, and both are kept.
  const Eigen::Matrix2d R = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  const EkfSlam lost = LostFilter(3.0);
  const Eigen::Vector2d shift(-2.5, 0);  // The robot is 2.5 m further along x.
  std::vector<Eigen::Vector2d> z;
  for (const Eigen::Vector2d& l : {Eigen::Vector2d(10, 0), Eigen::Vector2d(0, 10)}) {
    const Eigen::Vector2d d = l + shift;
    z.emplace_back(d.norm(), std::atan2(d.y(), d.x()));
  }
  AssociationOptions options;
  options.unmapped_density = 0.1;
  const AssociationResult r = Associate(lost, z, {R, R}, {0, 1}, AssociationMethod::kJcbb, options);
  EXPECT_EQ(r.landmark[0], 0);
  EXPECT_EQ(r.landmark[1], 1);
  EXPECT_EQ(r.unsupported, 0);
  // Each alone is dropped.
  EXPECT_EQ(Associate(lost, {z[0]}, {R}, {0, 1}, AssociationMethod::kJcbb, options).landmark[0],
            kAmbiguous);
}

TEST(Association, GatesComeFromTheChiSquareDistribution) {
  EXPECT_NEAR(ChiSquareQuantile(0.95, 2), 5.991464547, 1e-8);
  EXPECT_NEAR(ChiSquareQuantile(0.99, 2), 9.210340372, 1e-8);
}

TEST(EkfFrontEnd, KnownModeNeedsTrueIds) {
  SensorLog log;
  log.start = Pose2();
  ScanRecord scan;
  scan.var_range = 0.01;
  scan.var_bearing = 0.001;
  scan.observations.push_back({5, 0, kUnknownId, std::nullopt, std::nullopt});
  log.records.emplace_back(scan);
  EkfFrontEnd::Options o;
  o.association = AssociationMethod::kKnown;
  EkfFrontEnd frontend(log, o);
  EXPECT_THAT(frontend.Run(log).message(), ::testing::HasSubstr("needs true ids"));
}

TEST(EkfFrontEnd, TentativeClutterLandmarksAreRemoved) {
  Simulator::Options o;
  o.steps = 200;
  o.clutter_rate = 1.0;
  const SensorLog log = Simulate(o);
  EkfFrontEnd::Options options;
  options.association = AssociationMethod::kJcbb;
  EkfFrontEnd frontend(log, options);
  ASSERT_TRUE(frontend.Run(log).ok());
  std::size_t removed = 0;
  for (const auto& s : frontend.scans()) removed += s.removed_ids.size();
  EXPECT_GT(removed, 100u);  // Most of the ~200 false detections.
  for (const auto& l : frontend.landmarks()) {
    if (l.confirmed) {
      EXPECT_GE(l.true_id, 0) << "a confirmed landmark made of clutter";
    }
  }
}

// FastSLAM 2.0 deciding per particle (no NN/JCBB): on a simulated world its
// decisions, as the front end records them, match the true ids.
TEST(EkfFrontEnd, FastSlamPerParticleAssociationMatchesTheTrueIds) {
  Simulator::Options o;
  o.steps = 300;
  o.seed = 5;
  const SensorLog log = Simulate(o);
  EkfFrontEnd::Options options;
  options.association = AssociationMethod::kJcbb;  // Not known: the particles decide.
  options.estimator.kind = EstimatorKind::kFastSlam2;
  options.estimator.fastslam2.particles = 30;
  options.estimator.fastslam2.per_particle_association = true;
  EkfFrontEnd frontend(log, options);
  ASSERT_TRUE(frontend.Run(log).ok());
  const RunMetrics m = EvaluateRun(frontend, log);
  ASSERT_TRUE(m.precision.has_value() && m.recall.has_value());
  RecordProperty("precision", std::to_string(*m.precision));
  RecordProperty("recall", std::to_string(*m.recall));
  EXPECT_GE(*m.precision, 0.95);
  EXPECT_GE(*m.recall, 0.9);
  ASSERT_TRUE(m.nees_landmark_mean.has_value());
  EXPECT_TRUE(std::isfinite(*m.nees_landmark_mean));
  std::size_t removed = 0;
  for (const auto& s : frontend.scans()) removed += s.removed_ids.size();
  EXPECT_GT(removed, 0u);  // Lost at resampling or never confirmed (measured: 70).
  int confirmed_without_truth = 0;
  for (const auto& l : frontend.landmarks())
    confirmed_without_truth += l.confirmed && l.true_id < 0;
  EXPECT_EQ(confirmed_without_truth, 0);
}

TEST(EkfFrontEnd, AverageNeesOverMonteCarloRunsIsWithinItsBounds) {
  // Known correspondences, short runs with mild non-linearity: the average
  // pose NEES over 30 runs lies inside its two-sided 95% bounds.
  const int runs = 30;
  const int steps = 60;
  std::vector<std::vector<double>> series;
  for (int run = 0; run < runs; ++run) {
    Simulator::Options o;
    o.steps = steps;
    o.seed = 1000 + static_cast<std::uint64_t>(run);
    o.odom_sigma_xy = 0.02;
    o.odom_sigma_theta = 0.002;
    o.bearing_sigma = 0.005;
    const SensorLog log = Simulate(o);
    const RunMetrics m = RunFilter(log, AssociationMethod::kKnown);
    ASSERT_EQ(m.nees_pose.size(), static_cast<std::size_t>(steps + 1));
    // Skip step 0: the known start (covariance 1e-10).
    std::vector<double> nees;
    for (std::size_t k = 1; k < m.nees_pose.size(); ++k) nees.push_back(m.nees_pose[k].second);
    series.push_back(std::move(nees));
  }
  const MonteCarloSummary s = SummarizeMonteCarlo(series, 3, 0.95);
  RecordProperty("overall_average_nees", std::to_string(s.overall_average));
  RecordProperty("fraction_inside", std::to_string(s.fraction_inside));
  EXPECT_GT(s.overall_average, s.lower);
  EXPECT_LT(s.overall_average, s.upper);
  EXPECT_GE(s.fraction_inside, 0.85);
}

// 150 well-separated landmarks, each seen ~33 times in one scan of 5000.
TEST(Association, JointTestsCoverAtMostTheirLimitOfGatedObservations) {
  EkfSlam ekf(Pose2(), 1e-8 * Eigen::Matrix3d::Identity(), EkfSlam::Options());
  const Eigen::Matrix2d R = Eigen::Vector2d(0.01, 1e-4).asDiagonal();
  std::vector<int> candidates;
  for (int k = 0; k < 150; ++k)
    candidates.push_back(ekf.AddLandmark({5.0 + k / 30, -3 + 0.2 * (k % 30)}, R));
  std::vector<Eigen::Vector2d> z;
  for (int i = 0; i < 5000; ++i) {
    const int k = i % 150;
    z.emplace_back(5.01 + k / 30, -3 + 0.2 * (k % 30));
  }
  const std::vector<Eigen::Matrix2d> Rs(z.size(), R);
  for (auto method : {AssociationMethod::kNearestNeighbour, AssociationMethod::kJcbb}) {
    AssociationOptions options;
    const AssociationResult r = Associate(ekf, z, Rs, candidates, method, options);
    EXPECT_EQ(r.joint_limited, 5000 - options.max_joint_observations) << ToString(method);
    EXPECT_THAT(r.note, ::testing::HasSubstr("joint test limited to the first 100"));
    for (std::size_t i = 0; i < z.size(); ++i) {
      const int expected = i < 100 ? static_cast<int>(i) : kAmbiguous;
      EXPECT_EQ(r.landmark[i], expected) << ToString(method) << " observation " << i;
    }
  }
}

SensorLog OneScanLog(int observations) {
  SensorLog log;
  log.start = Pose2();
  ScanRecord scan;
  scan.time_s = 1.0;
  scan.var_range = 0.01;
  scan.var_bearing = 1e-4;
  for (int i = 0; i < observations; ++i) {
    scan.observations.push_back(
        {1.0 + 0.002 * i, -3.0 + 6.0 * i / observations, kUnknownId, std::nullopt, std::nullopt});
  }
  log.records.emplace_back(scan);
  return log;
}

TEST(EkfFrontEnd, OneScanAddsAtMostItsLimitOfLandmarks) {
  const SensorLog log = OneScanLog(5000);
  EkfFrontEnd::Options options;
  EkfFrontEnd frontend(log, options);
  ASSERT_TRUE(frontend.Run(log).ok());
  EXPECT_EQ(frontend.ekf().num_landmarks(), options.max_new_landmarks_per_scan);
  int capped = 0;
  for (const auto& d : frontend.scans()[0].decisions) capped += d.capped ? 1 : 0;
  EXPECT_EQ(capped, 5000 - options.max_new_landmarks_per_scan);
  ASSERT_EQ(frontend.notes().size(), 1U);
  EXPECT_THAT(frontend.notes()[0], ::testing::HasSubstr("4900 more dropped"));
}

SensorLog OdometryLog(const Pose2& increment, const Eigen::Matrix3d& covariance) {
  SensorLog log = OneScanLog(1);
  OdometryRecord o;
  o.time_s = 0.5;
  o.increment = increment;
  o.covariance = covariance;
  log.records.insert(log.records.begin(), o);
  return log;
}

TEST(EkfFrontEnd, NonFiniteStateIsAnErrorNotAnEstimate) {
  const SensorLog log = OdometryLog(Pose2(1e308, 0, 0), 1e-4 * Eigen::Matrix3d::Identity());
  EkfFrontEnd frontend(log, EkfFrontEnd::Options());
  const Status s = frontend.Run(log);
  EXPECT_EQ(s.code(), StatusCode::kSolverFailure);
  EXPECT_THAT(s.message(), ::testing::HasSubstr("step 1 (ODOM at t = 0.5 s)"));
  EXPECT_THAT(s.message(), ::testing::HasSubstr("not finite after the motion prediction"));
  for (const auto& e : frontend.trajectory()) EXPECT_TRUE(e.pose.ToVector().allFinite());
}

TEST(EkfFrontEnd, NonPsdOdometryCovarianceIsRejected) {
  Eigen::Matrix3d Q = 4e-4 * Eigen::Matrix3d::Identity();
  Q(0, 1) = Q(1, 0) = 0.01;  // |ρ| > 1.
  const SensorLog log = OdometryLog(Pose2(0.5, 0, 0), Q);
  EkfFrontEnd frontend(log, EkfFrontEnd::Options());
  EXPECT_THAT(frontend.Run(log).message(), ::testing::HasSubstr("not positive semi-definite"));
  // A zero covariance (standing still, variance-free) is PSD and accepted.
  const SensorLog still = OdometryLog(Pose2(), Eigen::Matrix3d::Zero());
  EkfFrontEnd ok(still, EkfFrontEnd::Options());
  EXPECT_TRUE(ok.Run(still).ok());
}

TEST(EkfFrontEnd, MeasurementAndVelocityNoiseAreCheckedTheSameWay) {
  SensorLog log = OneScanLog(2);
  std::get<ScanRecord>(log.records[0]).observations[1].covariance = Eigen::Matrix2d::Zero();
  EkfFrontEnd a(log, EkfFrontEnd::Options());
  EXPECT_THAT(a.Run(log).message(),
              ::testing::HasSubstr("observation 2: measurement covariance (0 0 0 0) is not "
                                   "positive definite"));
  log = OneScanLog(1);
  std::get<ScanRecord>(log.records[0]).observations[0].range = std::nan("");
  EkfFrontEnd b(log, EkfFrontEnd::Options());
  EXPECT_THAT(b.Run(log).message(), ::testing::HasSubstr("range, bearing (nan -3) is not finite"));
  log = OneScanLog(1);
  log.records.insert(log.records.begin(), VelocityRecord{0.5, 1.0, 0.0, 0.5, -1.0, 0.01});
  EkfFrontEnd c(log, EkfFrontEnd::Options());
  EXPECT_THAT(c.Run(log).message(), ::testing::HasSubstr("step 1 (VEL at t = 0.5 s)"));
  EXPECT_THAT(CheckNoiseCovariance(Eigen::Matrix2d::Identity(), true, "R").message(), "");
}

}  // namespace
}  // namespace fullslam
