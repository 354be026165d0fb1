// A loop-closing pipeline driving fullslam::Mapper: a robot drives a square
// twice with drifting odometry, sees two landmarks, and a (hypothetical)
// place recogniser reports two loop closures — one right, one false. The
// false one is added with a Cauchy kernel and, once the solve shows it does
// not fit, disabled. Prints the estimates with their marginal covariances.
//
//   build/examples/loop_closing/fullslam_loop_closing
#include <cmath>
#include <cstdio>

#include "fullslam/backend/mapper.h"
#include "fullslam/graph/factor_errors.h"

int main() {
  using fullslam::Mapper;
  using fullslam::Pose2;
  Mapper::Options options;
  options.solve_every = 10;  // A solve after every 10 new poses (and on Solve()).
  Mapper mapper(options);

  const Eigen::Matrix3d odometry_information = Eigen::Vector3d(400, 400, 2500).asDiagonal();
  const Eigen::Matrix2d sighting_information = Eigen::Vector2d(100, 3000).asDiagonal();
  if (!mapper.AddPose(0, Pose2(0, 0, 0)).ok()) return 1;
  // Odometry that under-reports every turn by 0.02 rad: the square drifts.
  for (int i = 1; i <= 32; ++i) {
    const bool corner = i % 4 == 0;
    const Pose2 z(2.0, 0.0, corner ? M_PI / 2 - 0.02 : 0.0);
    if (!mapper.AddOdometry(i - 1, i, z, odometry_information).ok()) return 1;
  }
  // Landmark 100 at (4, 4), seen from poses 2 and 18 (the same place, two laps).
  for (int pose : {2, 18}) {
    if (!mapper.AddRangeBearing(pose, 100, std::hypot(0.0, 4.0), M_PI / 2, sighting_information)
             .ok()) {
      return 1;
    }
  }
  // Two loop closures: pose 16 is back at pose 0 (right); pose 24 "is at"
  // pose 6 (wrong: a look-alike corridor).
  const Eigen::Matrix3d loop_information = Eigen::Vector3d(100, 100, 1000).asDiagonal();
  auto right = mapper.AddLoopClosure(16, 0, Pose2(0, 0, 0), loop_information);
  auto wrong = mapper.AddLoopClosure(
      24, 6, Pose2(0, 0, 0), loop_information, {fullslam::RobustKernel::kCauchy, 1.0});
  if (!right.ok() || !wrong.ok()) return 1;
  auto summary = mapper.Solve();
  std::printf("with both loops:  %s\n", summary.BriefReport().c_str());
  // The false loop does not fit: take it out and solve again.
  const fullslam::Factor& factor = mapper.graph().factors()[wrong.value()];
  std::printf("chi2 of loop 16-0: %.3g, of loop 24-6: %.3g (3 dof: 11.3 is the 99%% bound)\n",
              fullslam::FactorChi2(mapper.graph().factors()[right.value()], mapper.graph()),
              fullslam::FactorChi2(factor, mapper.graph()));
  if (!mapper.SetFactorEnabled(wrong.value(), false).ok()) return 1;
  summary = mapper.Solve();
  std::printf("without it:       %s\n", summary.BriefReport().c_str());
  std::printf("solves so far: %zu (scheduled ones included)\n", mapper.solves().size());

  const Pose2 p16 = mapper.Pose2Estimate(16).value();
  const Eigen::MatrixXd c16 = mapper.Marginal(16).value();
  std::printf("pose 16: (%.3f, %.3f, %.4f) sigma (%.3f m, %.3f m, %.4f rad)\n",
              p16.x(),
              p16.y(),
              p16.theta(),
              std::sqrt(c16(0, 0)),
              std::sqrt(c16(1, 1)),
              std::sqrt(c16(2, 2)));
  const Eigen::Vector2d l = mapper.Point2Estimate(100).value();
  const Eigen::MatrixXd joint = mapper.JointMarginal({16, 100}).value();
  std::printf("landmark 100: (%.3f, %.3f) sigma (%.3f, %.3f) m; corr(x16, lx) %.3f\n",
              l.x(),
              l.y(),
              std::sqrt(joint(3, 3)),
              std::sqrt(joint(4, 4)),
              joint(0, 3) / std::sqrt(joint(0, 0) * joint(3, 3)));
  // The right loop closed the square: pose 16 is back near the start.
  return std::hypot(p16.x(), p16.y()) < 0.5 ? 0 : 1;
}
