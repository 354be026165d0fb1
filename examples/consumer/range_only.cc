// A custom factor written outside fullslam: range-only sightings of radio
// beacons at known places (a factor the library does not ship), added to a
// Mapper beside odometry. The beacons pull a drifting odometry chain back.
// Built against the installed package by tests/tools/consumer_test.sh.
#include <cmath>
#include <cstdio>
#include <memory>

#include <fullslam/backend/mapper.h>

#include "custom_factors/range_to_beacon.h"

using fullslam::examples::RangeToBeacon;

int main() {
  using fullslam::Pose2;
  fullslam::Mapper mapper;
  const Eigen::Matrix3d information = Eigen::Vector3d(100, 100, 400).asDiagonal();
  if (!mapper.AddPose(0, Pose2()).ok()) return 1;
  // The robot drives straight along x; odometry over-reports every step by 5 cm.
  for (int i = 1; i <= 10; ++i) {
    if (!mapper.AddOdometry(i - 1, i, Pose2(1.05, 0, 0), information).ok()) return 1;
  }
  const Eigen::Vector2d beacons[] = {{5.0, 3.0}, {10.0, -3.0}};
  for (int i = 1; i <= 10; ++i) {  // True pose i is at (i, 0).
    for (const auto& b : beacons) {
      const double range = (Eigen::Vector2d(i, 0) - b).norm();
      auto added = mapper.AddCustomFactor(std::make_shared<RangeToBeacon>(i, b, range, 0.01));
      if (!added.ok()) return 1;
    }
  }
  const auto summary = mapper.Solve();
  const Pose2 p = mapper.Pose2Estimate(10).value();
  std::printf("range-only beacons: %s\npose 10 at (%.4f, %.4f); odometry alone says 10.5\n",
              summary.BriefReport().c_str(),
              p.x(),
              p.y());
  return summary.ok() && std::abs(p.x() - 10.0) < 0.02 && std::abs(p.y()) < 0.02 ? 0 : 1;
}
