#include "fullslam/slam/online_slam.h"

#include <gtest/gtest.h>

#include "fullslam/frontend/run_metrics.h"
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
  const SensorLog log = Simulate(300, 11);
  for (AssociationMethod method : {AssociationMethod::kKnown, AssociationMethod::kJcbb}) {
    OnlineSlam::Options options;
    options.frontend.association = method;
    options.solve_every = 50;
    OnlineSlam slam(log, options);
    ASSERT_TRUE(slam.Run(log).ok());
    EXPECT_EQ(slam.solves().size(), 6U);  // After steps 50 … 250, and the final one.
    EXPECT_EQ(slam.solves().back().poses, 301U);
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

TEST(OnlineSlam, KeptAndRebuiltProblemsGiveTheSameTrajectory) {
  const SensorLog log = Simulate(200, 5);
  OnlineSlam::Options kept, rebuilt;
  kept.frontend.association = rebuilt.frontend.association = AssociationMethod::kKnown;
  kept.solve_every = rebuilt.solve_every = 40;
  rebuilt.keep_problem = false;
  OnlineSlam a(log, kept), b(log, rebuilt);
  ASSERT_TRUE(a.Run(log).ok());
  ASSERT_TRUE(b.Run(log).ok());
  const auto ta = a.GraphTrajectory(), tb = b.GraphTrajectory();
  ASSERT_EQ(ta.size(), tb.size());
  double worst = 0;
  for (std::size_t k = 0; k < ta.size(); ++k) {
    worst = std::max(worst, (ta[k].translation - tb[k].translation).norm());
  }
  EXPECT_LT(worst, 1e-6);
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

}  // namespace
}  // namespace fullslam
