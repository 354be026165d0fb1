// `fullslam eval` as a library call: trajectories from TUM or g2o files,
// the automatic alignment choice, ATE and RPE.
#include "fullslam/eval/trajectory_eval.h"

#include <cmath>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

namespace fullslam {
namespace {

TEST(TrajectoryEval, GraphVerticesBecomeATrajectorySortedById) {
  auto poses = ReadTrajectoryFile(std::string(FULLSLAM_TEST_DATA_DIR) + "/loop2d.g2o");
  ASSERT_TRUE(poses.ok()) << poses.status().ToString();
  ASSERT_GE(poses->size(), 2u);
  for (std::size_t i = 1; i < poses->size(); ++i) {
    EXPECT_LT((*poses)[i - 1].time_s, (*poses)[i].time_s);
  }
  EXPECT_TRUE(IsPlanar(*poses));
  EXPECT_FALSE(ReadTrajectoryFile("/nonexistent.tum").ok());
}

TEST(TrajectoryEval, AutoAlignsOffThePlaneInSe3AndRecoversAShiftedCopy) {
  std::vector<TimedPose> truth, estimate;
  const Eigen::Quaterniond tilt(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()));
  for (int i = 0; i < 20; ++i) {
    TimedPose p;
    p.time_s = i;
    p.translation = Eigen::Vector3d(i, std::sin(i), 0.1 * i);
    truth.push_back(p);
    p.translation = tilt * p.translation + Eigen::Vector3d(5, -2, 1);  // A rigid copy.
    p.rotation = tilt;
    estimate.push_back(p);
  }
  EXPECT_FALSE(IsPlanar(truth));
  auto e = EvaluateTrajectory(estimate, truth, TrajectoryEvalOptions());
  ASSERT_TRUE(e.ok()) << e.status().ToString();
  EXPECT_EQ(e->align, AlignMode::kSe3);
  EXPECT_LT(e->ate.rmse, 1e-9);
  ASSERT_TRUE(e->rpe.has_value());
  EXPECT_EQ(e->ate.count, 20u);
  EXPECT_NE(e->ToJson().find("\"rpe_translation\""), std::string::npos);
  TrajectoryEvalOptions planar;
  planar.align = AlignMode::kSe2;
  auto forced = EvaluateTrajectory(estimate, truth, planar);
  ASSERT_TRUE(forced.ok());
  EXPECT_GT(forced->ate.rmse, 0.1);  // A tilt SE2 cannot undo.
}

}  // namespace
}  // namespace fullslam
