// The smallest fullslam program: a three-pose loop, solved, printed.
// Built against an installed fullslam by tests/tools/consumer_test.sh.
#include <cstdio>

#include <fullslam/backend/optimizer.h>
#include <fullslam/graph/graph.h>

int main() {
  using fullslam::Factor;
  using fullslam::Pose2;
  using fullslam::Variable;
  fullslam::Graph graph;
  const Eigen::Matrix3d information = Eigen::Vector3d(100, 100, 1000).asDiagonal();
  // Odometry says each step is 1 m forward then a 120° turn: a triangle.
  const Pose2 step(1.0, 0.0, 2.0 * fullslam::kPi / 3.0);
  (void)graph.AddVariable(Variable::FromPose2(0, Pose2()));
  (void)graph.AddVariable(Variable::FromPose2(1, Pose2(1.1, 0.1, 2.0)));
  (void)graph.AddVariable(Variable::FromPose2(2, Pose2(0.4, 0.9, -2.0)));
  graph.AddFactor(Factor::BetweenPose2(0, 1, step, information));
  graph.AddFactor(Factor::BetweenPose2(1, 2, step, information));
  graph.AddFactor(
      Factor::BetweenPose2(2, 0, step, information, fullslam::FactorRole::kLoopClosure));
  const fullslam::Optimizer::Summary summary = fullslam::Optimizer().Optimize(&graph);
  std::printf("%s\n", summary.BriefReport().c_str());
  const Pose2 p = graph.variable(2).AsPose2();
  std::printf("pose 2: %.6f %.6f %.6f\n", p.x(), p.y(), p.theta());
  return summary.ok() && summary.final_chi2 < 1e-12 ? 0 : 1;
}
