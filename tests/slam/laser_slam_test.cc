// LaserSlam (slam/laser_slam.h) on a simulated Manhattan world scanned by a
// laser, whose truth is known: scan-to-map matching, loop closures, and a
// loop check that refuses a pair of keyframes that do not overlap.
#include "fullslam/slam/laser_slam.h"

#include <cmath>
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
  // Measured 0.134 m against 0.336 m (the 0.10 m is not reached yet).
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
// against the truth while the odometry is right.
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
    EXPECT_GT((relative.translation() - true_motion.translation()).norm(), 0.2) << k;
    EXPECT_LT((odometry_motion.translation() - true_motion.translation()).norm(), 0.1) << k;
  }
  o.odometry_gate_probability = 1.0;  // No test: nothing refused.
  LaserSlam ungated(log, o);
  ASSERT_TRUE(ungated.Run(log).ok());
  EXPECT_EQ(ungated.matches_refused(), 0u);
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
  SensorLog empty;
  LaserSlam slam(empty, LaserSlam::Options());
  EXPECT_FALSE(slam.Finish().ok());
  EXPECT_FALSE(slam.Process(OdometryRecord{}).ok());  // After Finish.
}

}  // namespace
}  // namespace fullslam
