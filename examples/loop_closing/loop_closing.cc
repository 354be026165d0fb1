// A loop-closing pipeline driving fullslam::Mapper: a robot drives a square
// twice with drifting odometry, sees two landmarks, and a (hypothetical)
// place recogniser reports two loop closures — one right, one false. The
// Mapper runs graduated non-convexity on its loop closures, so the false
// one is rejected by the solve itself; a custom factor (a range-only
// beacon, written here) joins the same graph. Prints the verdicts and the
// estimates with their marginal covariances.
//
//   build/examples/loop_closing/fullslam_loop_closing
#include <cmath>
#include <cstdio>

#include <memory>

#include "custom_factors/range_to_beacon.h"
#include "fullslam/backend/mapper.h"

using fullslam::examples::RangeToBeacon;

int main() {
  using fullslam::Mapper;
  using fullslam::Pose2;
  Mapper::Options options;
  options.solve_every = 10;  // A solve after every 10 new poses (and on Solve()).
  options.solver.outliers = fullslam::OutlierMethod::kGnc;  // Or kDcs, kSwitchable.
  auto created = Mapper::Create(options);                   // Checks the options.
  if (!created.ok()) return 1;
  Mapper mapper = std::move(created).value();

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
  auto wrong = mapper.AddLoopClosure(24, 6, Pose2(0, 0, 0), loop_information);
  if (!right.ok() || !wrong.ok()) return 1;
  // A radio beacon at (8, 4) ranged from pose 20 (at (8, 0): 4 m): a factor
  // the library does not ship, with its analytic Jacobian.
  if (!mapper.AddCustomFactor(std::make_shared<RangeToBeacon>(20, Eigen::Vector2d(8, 4), 4.0, 0.05))
           .ok()) {
    return 1;
  }
  const auto summary = mapper.Solve();
  std::printf("%s\n", summary.BriefReport().c_str());
  for (const auto& loop : summary.loop_closures) {
    const fullslam::Factor& f = mapper.graph().factors()[loop.factor];
    std::printf("loop %lld-%lld: chi2 %.3g, weight %.2f -> %s\n",
                static_cast<long long>(f.keys[0]),
                static_cast<long long>(f.keys[1]),
                loop.chi2,
                loop.weight,
                loop.inlier ? "kept" : "rejected");
  }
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
  // The right loop closed the square (pose 16 back near the start) and the
  // wrong one was rejected.
  bool wrong_rejected = false;
  for (const auto& loop : summary.loop_closures) {
    if (loop.factor == wrong.value()) wrong_rejected = !loop.inlier;
  }
  return std::hypot(p16.x(), p16.y()) < 0.5 && wrong_rejected ? 0 : 1;
}
