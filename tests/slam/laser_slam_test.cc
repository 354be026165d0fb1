// LaserSlam (slam/laser_slam.h) on a simulated Manhattan world scanned by a
// laser, whose truth is known: scan-to-map matching, loop closures, and a
// loop check that refuses a pair of keyframes that do not overlap.
#include "fullslam/slam/laser_slam.h"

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
  const SensorLog log = ScannedManhattan(400);
  LaserSlam slam(log, LaserSlam::Options());
  ASSERT_TRUE(slam.Run(log).ok());
  const auto graph = AteAgainstLog(Positions(slam.GraphTrajectory()), log);
  const auto odometry = AteAgainstLog(Positions(slam.DeadReckoning()), log);
  ASSERT_TRUE(graph && odometry);
  EXPECT_LT(graph->rmse, 0.10);
  EXPECT_LT(graph->rmse, 0.2 * odometry->rmse);
  EXPECT_GT(slam.GraphTrajectory().size(), 100u);
  EXPECT_EQ(slam.loops().outliers, 0u);
  EXPECT_TRUE(slam.mapper().graph().Validate().ok());
}

TEST(LaserSlam, TheLoopCheckRefusesKeyframesThatDoNotOverlap) {
  const SensorLog log = ScannedManhattan(400);
  LaserSlam::Options options;
  options.loop_closures = false;
  LaserSlam slam(log, options);
  ASSERT_TRUE(slam.Run(log).ok());
  const auto poses = slam.KeyframePoses();
  ASSERT_GT(poses.size(), 60u);
  // The first keyframe and the one farthest from it: claimed to be a loop
  // with the relative pose the graph says, they must still not match.
  std::size_t far = 0;
  for (std::size_t k = 0; k < poses.size(); ++k) {
    if ((poses[k].translation() - poses[0].translation()).norm() >
        (poses[far].translation() - poses[0].translation()).norm()) {
      far = k;
    }
  }
  ASSERT_GT((poses[far].translation() - poses[0].translation()).norm(), 15.0);
  const Key current = static_cast<Key>(far);
  // A planted candidate: "keyframe 0 is right here" (the relative pose of
  // identity), the mistake a place-recognition front end can make.
  EXPECT_FALSE(slam.VerifyLoop(0, current, Pose2(), 1.0, 0.3).has_value());
  // A true pair passes: two keyframes 35 apart, if they overlap, at the
  // graph's relative pose.
  const Key a = 10, b = 11;
  const auto match = slam.VerifyLoop(a, b, poses[10].Inverse() * poses[11], 0.5, 0.2);
  ASSERT_TRUE(match.has_value());
  EXPECT_LT((match->relative.translation() - (poses[10].Inverse() * poses[11]).translation()).norm(),
            0.05);
  // Unknown keyframes and bad windows are refused, not crashed on.
  EXPECT_FALSE(slam.VerifyLoop(-1, b, Pose2(), 1.0, 0.3).has_value());
  EXPECT_FALSE(slam.VerifyLoop(a, 1000000, Pose2(), 1.0, 0.3).has_value());
  EXPECT_FALSE(slam.VerifyLoop(a, b, Pose2(), -1.0, 0.3).has_value());
}

TEST(LaserSlam, RefusesBadOptionsAndLogsWithoutScans) {
  LaserSlam::Options o;
  o.keyframe_distance = 0.0;
  EXPECT_FALSE(o.Validate().ok());
  o = LaserSlam::Options();
  o.loop_gate_probability = 1.0;
  EXPECT_FALSE(o.Validate().ok());
  SensorLog empty;
  LaserSlam slam(empty, LaserSlam::Options());
  EXPECT_FALSE(slam.Finish().ok());
  EXPECT_FALSE(slam.Process(OdometryRecord{}).ok());  // After Finish.
}

}  // namespace
}  // namespace fullslam
