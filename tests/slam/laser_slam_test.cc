// LaserSlam (slam/laser_slam.h) on a simulated Manhattan world scanned by a
// laser, whose truth is known: scan-to-map matching, loop closures, and a
// loop check that refuses a pair of keyframes that do not overlap.
#include "fullslam/slam/laser_slam.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <variant>
#include <vector>

#include <Eigen/Geometry>

#include <gtest/gtest.h>

#include "fullslam/eval/run_metrics.h"
#include "fullslam/sim/simulator.h"

namespace fullslam {
namespace {

SensorLog ScannedManhattan(int steps) {
  Simulator::Options o;
  o.world = WorldType::kManhattan;
  o.steps = steps;
  o.seed = 2;
  o.scans = true;
  o.laser_resolution = 1.0 * kPi / 180;
  o.field_of_view = kPi;
  o.max_range = 12.0;
  auto log = Simulator(o).Run();
  EXPECT_TRUE(log.ok()) << log.status().message();
  return *log;
}

std::vector<TimedPosition> Positions(const std::vector<TimedPose>& poses) {
  std::vector<TimedPosition> out;
  for (const auto& p : poses) out.push_back({p.time_s, p.translation});
  return out;
}

TEST(LaserSlam, MapsAScannedWorldFarBetterThanOdometry) {
  const SensorLog log = ScannedManhattan(200);
  LaserSlam slam(log, LaserSlam::Options());
  ASSERT_TRUE(slam.Run(log).ok());
  const auto graph = AteAgainstLog(Positions(slam.GraphTrajectory()), log);
  const auto odometry = AteAgainstLog(Positions(slam.DeadReckoning()), log);
  ASSERT_TRUE(graph && odometry);
  // Measured 0.098 m against 0.336 m.
  EXPECT_LT(graph->rmse, 0.5 * odometry->rmse);
  EXPECT_GT(slam.GraphTrajectory().size(), 100u);
  EXPECT_TRUE(slam.mapper().graph().Validate().ok());
}

TEST(LaserSlam, APlantedFalseLoopClosureIsRejectedAndATrueOneVerified) {
  const SensorLog log = ScannedManhattan(200);
  LaserSlam::Options options;
  options.loop_closures = false;
  LaserSlam slam(log, options);
  ASSERT_TRUE(slam.Run(log).ok());
  const auto poses = slam.KeyframePoses();
  ASSERT_GT(poses.size(), 60u);
  const auto before = AteAgainstLog(Positions(slam.GraphTrajectory()), log);
  // Keyframe 0 and the one farthest from it, claimed to be one place (the
  // relative pose of identity) with a confident covariance: the mistake a
  // place-recognition front end makes in a street grid that looks alike.
  std::size_t far = 0;
  for (std::size_t k = 0; k < poses.size(); ++k) {
    if ((poses[k].translation() - poses[0].translation()).norm() >
        (poses[far].translation() - poses[0].translation()).norm()) {
      far = k;
    }
  }
  ASSERT_GT((poses[far].translation() - poses[0].translation()).norm(), 15.0);
  const Eigen::Matrix3d confident = Eigen::Vector3d(1e-4, 1e-4, 1e-6).asDiagonal();
  ASSERT_TRUE(slam.AddLoopClosure(0, static_cast<Key>(far), Pose2(), confident).ok());
  EXPECT_EQ(slam.loops().outliers, 1u);  // GNC rejected it…
  const auto after = AteAgainstLog(Positions(slam.GraphTrajectory()), log);
  ASSERT_TRUE(before && after);
  EXPECT_LT(after->rmse, before->rmse + 0.01);  // …so the map is as it was.
  // A true pair passes the loop check at the graph's relative pose.
  const Pose2 relative = poses[10].Inverse() * poses[11];
  const auto match = slam.VerifyLoop(10, 11, relative, 0.5, 0.2);
  ASSERT_TRUE(match.has_value());
  EXPECT_LT((match->relative.translation() - relative.translation()).norm(), 0.05);
  // Unknown keyframes, bad windows and bad covariances are refused.
  EXPECT_FALSE(slam.VerifyLoop(-1, 11, Pose2(), 1.0, 0.3).has_value());
  EXPECT_FALSE(slam.VerifyLoop(10, 1000000, Pose2(), 1.0, 0.3).has_value());
  EXPECT_FALSE(slam.VerifyLoop(10, 11, Pose2(), -1.0, 0.3).has_value());
  EXPECT_FALSE(slam.AddLoopClosure(0, 5, Pose2(), Eigen::Matrix3d::Zero()).ok());
  EXPECT_FALSE(slam.AddLoopClosure(0, 1000000, Pose2(), confident).ok());
}

// The log's true pose at each of the given times.
std::vector<Pose2> TruthAt(const SensorLog& log, const std::vector<TimedPose>& at) {
  std::vector<Pose2> out;
  for (const TimedPose& p : at) {
    const TruthRecord* best = nullptr;
    for (const auto& r : log.records) {
      const auto* t = std::get_if<TruthRecord>(&r);
      if (t != nullptr &&
          (best == nullptr || std::abs(t->time_s - p.time_s) < std::abs(best->time_s - p.time_s))) {
        best = t;
      }
    }
    out.push_back(best != nullptr ? best->pose : Pose2());
  }
  return out;
}

// Along a street of the grid the scan-to-map match can slide: the scan fits
// the map about as well at the last keyframe's pose as half a metre on, and
// ICP, degenerate along the street, may end there. The odometry rules that
// out: the gate refuses such matches, and every refused one is wrong
// against the truth (≥ 0.15 m, twice the odometry's error) while the
// odometry is right (< 0.1 m).
TEST(LaserSlam, AMatchTheOdometryRulesOutIsRefused) {
  const SensorLog log = ScannedManhattan(200);
  LaserSlam::Options o;
  o.loop_closures = false;
  LaserSlam gated(log, o);
  ASSERT_TRUE(gated.Run(log).ok());
  ASSERT_GE(gated.matches_refused(), 1u);
  ASSERT_EQ(gated.refused_matches().size(), gated.matches_refused());
  const std::vector<Pose2> truth = TruthAt(log, gated.GraphTrajectory());
  const std::vector<TimedPose> odometry = gated.DeadReckoning();
  const auto pose2 = [](const TimedPose& p) {
    return Pose2(p.translation.x(),
                 p.translation.y(),
                 Eigen::AngleAxisd(p.rotation).angle() * Eigen::AngleAxisd(p.rotation).axis().z());
  };
  for (const auto& [k, relative] : gated.refused_matches()) {
    const auto i = static_cast<std::size_t>(k);
    const Pose2 true_motion = truth[i - 1].Inverse() * truth[i];
    const Pose2 odometry_motion = pose2(odometry[i - 1]).Inverse() * pose2(odometry[i]);
    const double odometry_error =
        (odometry_motion.translation() - true_motion.translation()).norm();
    EXPECT_GT((relative.translation() - true_motion.translation()).norm(),
              std::max(0.15, 2.0 * odometry_error))
        << k;
    EXPECT_LT(odometry_error, 0.1) << k;
    // Its heading is right and stays in the graph: a factor informative in
    // rotation only, around the odometry's translation.
    int heading_factors = 0;
    for (const Factor& f : gated.mapper().graph().factors()) {
      if (f.type != FactorType::kBetweenPose2 || f.keys[0] != k - 1 || f.keys[1] != k) continue;
      if (f.information(0, 0) > 1e-3) continue;
      ++heading_factors;
      EXPECT_NEAR(f.measurement[0], odometry_motion.x(), 1e-9) << k;
      EXPECT_NEAR(f.measurement[1], odometry_motion.y(), 1e-9) << k;
      EXPECT_LT(std::abs(WrapAngle(f.measurement[2] - true_motion.theta())), 0.01) << k;
      EXPECT_GT(f.information(2, 2), 1e3) << k;
    }
    EXPECT_EQ(heading_factors, 1) << k;
  }
}

// Wheel slip: one odometry record, 40% along the route, claims 0.4 m more
// than the robot moved. The gate refuses the right match (its translation
// is 0.4 m from the odometry's), but the scan overrules the odometry — at
// the odometry's pose it explains nothing, at the match almost all — so the
// match is used and the keyframe lands where the truth is (measured 8 mm
// off). With the override off it is refused and the keyframe keeps the
// odometry's error. (Where the scan sees a wall it can slide along — 50%
// along this route — the override still takes the better side, 0.19 m off
// where the odometry is 0.40 m off: along that wall only the odometry
// speaks.)
TEST(LaserSlam, TheScanOverrulesOdometryThatSlipped) {
  SensorLog log = ScannedManhattan(80);
  std::size_t odometry_records = 0;
  for (auto& r : log.records) odometry_records += std::holds_alternative<OdometryRecord>(r);
  std::size_t seen = 0;
  double slip_time = 0.0;
  for (auto& r : log.records) {
    auto* odometry = std::get_if<OdometryRecord>(&r);
    if (odometry == nullptr || ++seen != odometry_records * 2 / 5) continue;
    odometry->increment =
        Pose2(odometry->increment.x() + 0.4, odometry->increment.y(), odometry->increment.theta());
    slip_time = odometry->time_s;
  }
  ASSERT_GT(slip_time, 0.0);
  // The worst error of a keyframe's motion from the one before, against
  // the truth, over the keyframes after the slip.
  const auto worst_step_error = [&](const LaserSlam& slam) {
    const std::vector<TimedPose> at = slam.GraphTrajectory();
    const std::vector<Pose2> truth = TruthAt(log, at);
    const std::vector<Pose2> graph = slam.KeyframePoses();
    double worst = 0.0;
    for (std::size_t k = 1; k < graph.size(); ++k) {
      if (at[k].time_s < slip_time || at[k - 1].time_s > slip_time + 1e-9) continue;
      const Pose2 error =
          (truth[k - 1].Inverse() * truth[k]).Inverse() * (graph[k - 1].Inverse() * graph[k]);
      worst = std::max(worst, error.translation().norm());
    }
    return worst;
  };
  LaserSlam::Options o;
  o.loop_closures = false;
  LaserSlam overruled(log, o);
  ASSERT_TRUE(overruled.Run(log).ok());
  EXPECT_GE(overruled.matches_overriding_odometry(), 1u);
  EXPECT_LT(worst_step_error(overruled), 0.03);
  o.override_gain = 1.0;
  LaserSlam gated(log, o);
  ASSERT_TRUE(gated.Run(log).ok());
  EXPECT_EQ(gated.matches_overriding_odometry(), 0u);
  EXPECT_GE(gated.matches_refused(), overruled.matches_refused() + 1);
  EXPECT_GT(worst_step_error(gated), 0.2);
  // The overruled step's odometry factor had its covariance inflated: its
  // information is below the one the gated run kept for the same step.
  const auto odometry_information = [](const LaserSlam& slam, Key to) {
    for (const Factor& f : slam.mapper().graph().factors()) {
      if (f.role == FactorRole::kOdometry && f.keys[1] == to) return f.information(0, 0);
    }
    return -1.0;
  };
  int inflated = 0;
  for (Key k = 1; k < static_cast<Key>(overruled.KeyframePoses().size()); ++k) {
    const double a = odometry_information(overruled, k), b = odometry_information(gated, k);
    ASSERT_GT(a, 0.0) << k;
    if (a < 0.5 * b) ++inflated;
  }
  EXPECT_EQ(inflated, static_cast<int>(overruled.matches_overriding_odometry()));
  // The log as simulated: the odometry is right, and the scan never overrules it.
  const SensorLog as_simulated = ScannedManhattan(40);
  LaserSlam clean(as_simulated, LaserSlam::Options());
  ASSERT_TRUE(clean.Run(as_simulated).ok());
  EXPECT_EQ(clean.matches_overriding_odometry(), 0u);
}

// Without keep_refused_heading a refused keyframe has its odometry factor
// alone.
TEST(LaserSlam, ARefusedMatchGivesNoFactorWhenTold) {
  const SensorLog log = ScannedManhattan(80);
  LaserSlam::Options o;
  o.loop_closures = false;
  o.keep_refused_heading = false;
  LaserSlam slam(log, o);
  ASSERT_TRUE(slam.Run(log).ok());
  ASSERT_GE(slam.matches_refused(), 1u);
  for (const auto& [k, relative] : slam.refused_matches()) {
    int factors = 0;
    for (const Factor& f : slam.mapper().graph().factors()) {
      factors += f.num_keys() == 2 && f.keys[0] == k - 1 && f.keys[1] == k ? 1 : 0;
    }
    EXPECT_EQ(factors, 1) << k;
  }
}

// The loop set's consistency test through the pipeline API: a loop waits
// until another closes a cycle with it through the graph. Two false loops
// (look-alike places claimed to be one) do not agree with each other and
// never enter; two true loops a few keyframes apart do, and enter together.
TEST(LaserSlam, ALoopEntersOnlyWithAConsistentPartner) {
  const SensorLog log = ScannedManhattan(200);
  LaserSlam::Options o;
  o.loop_closures = false;
  o.loop_consistency_window = 30;
  LaserSlam slam(log, o);
  for (const auto& r : log.records) ASSERT_TRUE(slam.Process(r).ok());
  const std::vector<Pose2> truth = TruthAt(log, slam.GraphTrajectory());
  const auto n = static_cast<Key>(truth.size());
  ASSERT_GT(n, 150);
  const Eigen::Matrix3d confident = Eigen::Vector3d(1e-4, 1e-4, 1e-6).asDiagonal();
  const auto true_relative = [&](Key a, Key b) {
    return truth[static_cast<std::size_t>(a)].Inverse() * truth[static_cast<std::size_t>(b)];
  };
  // False: the first keyframes and the last ones claimed to be one place.
  auto first_false = slam.ProposeLoopClosure(0, n - 1, Pose2(), confident);
  ASSERT_TRUE(first_false.ok()) << first_false.status().message();
  EXPECT_FALSE(*first_false);
  auto second_false = slam.ProposeLoopClosure(5, n - 4, Pose2(0.5, 0.0, 0.0), confident);
  ASSERT_TRUE(second_false.ok());
  EXPECT_FALSE(*second_false);
  EXPECT_EQ(slam.loops().accepted, 0u);
  // True: keyframes 10 → 120 and 14 → 125 at their true relative poses.
  auto first_true = slam.ProposeLoopClosure(10, 120, true_relative(10, 120), confident);
  ASSERT_TRUE(first_true.ok());
  EXPECT_FALSE(*first_true);  // Waits for a partner…
  auto second_true = slam.ProposeLoopClosure(14, 125, true_relative(14, 125), confident);
  ASSERT_TRUE(second_true.ok());
  EXPECT_TRUE(*second_true);  // …which confirms it: both enter.
  EXPECT_EQ(slam.loops().accepted, 2u);
  ASSERT_TRUE(slam.Finish().ok());
  EXPECT_EQ(slam.loops().accepted, 2u);
  EXPECT_EQ(slam.loops().unconfirmed, 2u);  // The false pair never entered.
  EXPECT_EQ(slam.loops().outliers, 0u);
  EXPECT_FALSE(slam.ProposeLoopClosure(0, n + 5, Pose2(), confident).ok());
  EXPECT_FALSE(slam.ProposeLoopClosure(0, 5, Pose2(), Eigen::Matrix3d::Zero()).ok());
  // Without the test a proposed loop enters at once.
  o.loop_consistency_window = 0;
  LaserSlam direct(log, o);
  for (const auto& r : log.records) ASSERT_TRUE(direct.Process(r).ok());
  auto entered = direct.ProposeLoopClosure(10, 120, true_relative(10, 120), confident);
  ASSERT_TRUE(entered.ok());
  EXPECT_TRUE(*entered);
}

TEST(LaserSlam, RefusesBadOptionsAndLogsWithoutScans) {
  LaserSlam::Options o;
  o.keyframe_distance = 0.0;
  EXPECT_FALSE(o.Validate().ok());
  o = LaserSlam::Options();
  o.loop_gate_probability = 1.0;
  EXPECT_FALSE(o.Validate().ok());
  o = LaserSlam::Options();
  o.odometry_gate_probability = 0.0;
  EXPECT_FALSE(o.Validate().ok());
  o = LaserSlam::Options();
  o.loop_consistency_window = -1;
  EXPECT_FALSE(o.Validate().ok());
  for (double bad : {-0.1, 1.5, std::numeric_limits<double>::quiet_NaN()}) {
    o = LaserSlam::Options();
    o.override_gain = bad;
    EXPECT_FALSE(o.Validate().ok()) << bad;
    o = LaserSlam::Options();
    o.override_min_score = bad;
    EXPECT_FALSE(o.Validate().ok()) << bad;
  }
  SensorLog empty;
  LaserSlam slam(empty, LaserSlam::Options());
  EXPECT_FALSE(slam.Finish().ok());
  EXPECT_FALSE(slam.Process(OdometryRecord{}).ok());  // After Finish.
}

}  // namespace
}  // namespace fullslam
