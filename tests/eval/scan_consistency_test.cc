// Scan consistency (eval/scan_consistency.h) on ray-cast scans of a room:
// the true trajectory makes consecutive scans overlap, a pose moved by 10 cm
// loosens exactly the two pairs it belongs to, and bad input is refused.
#include "fullslam/eval/scan_consistency.h"

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "fullslam/frontend/scan_matching.h"
#include "fullslam/sim/raycast.h"

namespace fullslam {
namespace {

// A 10 m × 8 m room with a pillar, scanned from five poses along a path.
struct ScannedRoom {
  std::vector<Pose2> truth;
  std::vector<std::vector<Eigen::Vector2d>> scans;
};

ScannedRoom Scanned() {
  World2d world;
  const std::vector<Eigen::Vector2d> room = {{0, 0}, {10, 0}, {10, 8}, {0, 8}};
  const std::vector<Eigen::Vector2d> pillar = {{6.5, 5.0}, {7.1, 5.0}, {7.1, 5.6}, {6.5, 5.6}};
  for (const auto* polygon : {&room, &pillar}) {
    for (std::size_t k = 0; k < polygon->size(); ++k) {
      world.walls.push_back({(*polygon)[k], (*polygon)[(k + 1) % polygon->size()], -1, -1});
    }
  }
  LaserOptions laser;
  laser.max_range = 30;
  ScannedRoom out;
  for (int k = 0; k < 5; ++k) {
    out.truth.emplace_back(2.0 + 0.4 * k, 3.0 + 0.1 * k, 0.1 * k);
    out.scans.push_back(ScanToPoints(CastScan(world, out.truth.back(), laser, k)));
  }
  return out;
}

TEST(ScanConsistency, AMovedPoseLoosensExactlyItsTwoPairs) {
  const ScannedRoom room = Scanned();
  std::vector<Pose2> moved = room.truth;
  moved[2] = Pose2(moved[2].x() + 0.1, moved[2].y(), moved[2].theta());
  auto c = ConsecutiveScanConsistency(room.scans, {room.truth, moved});
  ASSERT_TRUE(c.ok()) << c.status().message();
  ASSERT_EQ(c->size(), 2u);
  const ScanConsistency& truth = (*c)[0];
  const ScanConsistency& off = (*c)[1];
  ASSERT_EQ(truth.pair_fraction.size(), 4u);
  for (double f : truth.pair_fraction) EXPECT_GT(f, 0.9);
  EXPECT_LT(off.pair_fraction[1], 0.6);
  EXPECT_LT(off.pair_fraction[2], 0.6);
  EXPECT_DOUBLE_EQ(off.pair_fraction[0], truth.pair_fraction[0]);
  EXPECT_DOUBLE_EQ(off.pair_fraction[3], truth.pair_fraction[3]);
  EXPECT_GT(truth.mean, off.mean);
  EXPECT_EQ(PairsTighter(truth, off, 0.02), 2u);
  EXPECT_EQ(PairsTighter(off, truth, 0.02), 0u);
  // The whole trajectory moved rigidly changes nothing.
  std::vector<Pose2> shifted;
  for (const Pose2& p : room.truth) shifted.push_back(Pose2(1.0, -2.0, 0.7) * p);
  auto same = ConsecutiveScanConsistency(room.scans, {shifted});
  ASSERT_TRUE(same.ok());
  EXPECT_NEAR((*same)[0].mean, truth.mean, 1e-12);
}

TEST(ScanConsistency, RefusesBadInputAndScoresEmptyScansZero) {
  const ScannedRoom room = Scanned();
  std::vector<Pose2> short_path(room.truth.begin(), room.truth.begin() + 3);
  auto c = ConsecutiveScanConsistency(room.scans, {short_path});
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("3 poses for 5 scans"), std::string::npos);
  std::vector<Pose2> bad = room.truth;
  bad[1] = Pose2(std::numeric_limits<double>::quiet_NaN(), 0, 0);
  c = ConsecutiveScanConsistency(room.scans, {bad});
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("pose 1"), std::string::npos);
  for (double d : {0.0, -1.0, std::numeric_limits<double>::infinity()}) {
    ScanConsistencyOptions o;
    o.inlier_distance = d;
    EXPECT_FALSE(ConsecutiveScanConsistency(room.scans, {room.truth}, o).ok()) << d;
  }
  for (const std::size_t k : {std::size_t{0}, room.scans.size() - 1}) {
    std::vector<std::vector<Eigen::Vector2d>> hostile = room.scans;
    hostile[k].emplace_back(std::numeric_limits<double>::quiet_NaN(), 1.0);
    c = ConsecutiveScanConsistency(hostile, {room.truth});
    ASSERT_FALSE(c.ok()) << k;
    EXPECT_NE(c.status().message().find("scan " + std::to_string(k)), std::string::npos);
    hostile[k].back() = Eigen::Vector2d(2e7, 0.0);
    EXPECT_FALSE(ConsecutiveScanConsistency(hostile, {room.truth}).ok()) << k;
  }
  std::vector<std::vector<Eigen::Vector2d>> scans = room.scans;
  scans[3].clear();
  c = ConsecutiveScanConsistency(scans, {room.truth});
  ASSERT_TRUE(c.ok());
  EXPECT_EQ((*c)[0].pair_fraction[2], 0.0);  // Scan 3 has nothing to score.
  EXPECT_EQ((*c)[0].pair_fraction[3], 0.0);  // Nothing to score against.
  c = ConsecutiveScanConsistency({room.scans[0]}, {{room.truth[0]}});
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE((*c)[0].pair_fraction.empty());
  EXPECT_EQ((*c)[0].mean, 0.0);
}

}  // namespace
}  // namespace fullslam
