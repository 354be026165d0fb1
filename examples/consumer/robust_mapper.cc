// A loop-closing pipeline outside fullslam, built against the installed
// package: a square of odometry, one true and one false loop closure added
// to a Mapper, solved with each outlier method. Exits 0 only when every
// method keeps the true loop and rejects the false one.
// Built and run by tests/tools/consumer_test.sh.
#include <cmath>
#include <cstdio>

#include <fullslam/backend/mapper.h>

namespace {

// Returns true when `method` rejects the false loop and keeps the true one.
bool Run(fullslam::OutlierMethod method) {
  using fullslam::Pose2;
  fullslam::Mapper::Options options;
  options.solver.outliers = method;
  auto mapper = fullslam::Mapper::Create(options);
  if (!mapper.ok()) return false;
  const Eigen::Matrix3d information = Eigen::Vector3d(100, 100, 1000).asDiagonal();
  if (!mapper->AddPose(0, Pose2()).ok()) return false;
  // A 4 m square, four 1 m steps a side, with a little noise on each step.
  for (int i = 1; i <= 16; ++i) {
    const double noise = 0.01 * ((i * 7) % 5 - 2);
    const Pose2 z(1.0 + noise, -noise, i % 4 == 0 ? M_PI / 2 + noise : 0.0);
    if (!mapper->AddOdometry(i - 1, i, z, information).ok()) return false;
  }
  // Pose 16 is back at pose 0 (true); pose 8, at the far corner, "is at"
  // pose 0 (false: a look-alike place).
  auto truth = mapper->AddLoopClosure(16, 0, Pose2(), information);
  auto fake = mapper->AddLoopClosure(8, 0, Pose2(), information);
  if (!truth.ok() || !fake.ok()) return false;
  const fullslam::Optimizer::Summary summary = mapper->Solve();
  bool true_kept = false, false_rejected = false;
  for (const auto& loop : summary.loop_closures) {
    if (loop.factor == *truth) true_kept = loop.inlier;
    if (loop.factor == *fake) false_rejected = !loop.inlier;
  }
  const Pose2 p8 = mapper->Pose2Estimate(8).value();
  std::printf("%-10s %s; true loop %s, false loop %s; pose 8 at (%.3f, %.3f)\n",
              fullslam::ToString(method),
              summary.ok() ? "solved" : "failed",
              true_kept ? "kept" : "REJECTED",
              false_rejected ? "rejected" : "KEPT",
              p8.x(),
              p8.y());
  return summary.ok() && true_kept && false_rejected;
}

}  // namespace

int main() {
  bool ok = true;
  for (auto method : {fullslam::OutlierMethod::kGnc,
                      fullslam::OutlierMethod::kDcs,
                      fullslam::OutlierMethod::kSwitchable}) {
    ok = Run(method) && ok;
  }
  return ok ? 0 : 1;
}
