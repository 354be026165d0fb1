// Scan matchers on ray-cast scans of constructed rooms: exact recovery of a
// known transform, covariance consistency (NEES over a seeded Monte Carlo),
// partial overlap, the correlative search from far away and its refusal of
// another room, and hostile input.
#include "fullslam/frontend/scan_matching.h"

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <random>

#include <gtest/gtest.h>
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "fullslam/eval/metrics.h"
#include "fullslam/sim/raycast.h"

namespace fullslam {
namespace {

void AddPolygon(const std::vector<Eigen::Vector2d>& corners, World2d* world) {
  for (std::size_t k = 0; k < corners.size(); ++k) {
    world->walls.push_back({corners[k], corners[(k + 1) % corners.size()], -1, -1});
  }
}

// A 10 m × 8 m room with a 0.6 m square pillar off centre (no symmetry).
World2d Room() {
  World2d world;
  AddPolygon({{0, 0}, {10, 0}, {10, 8}, {0, 8}}, &world);
  AddPolygon({{6.5, 5.0}, {7.1, 5.0}, {7.1, 5.6}, {6.5, 5.6}}, &world);
  return world;
}

// Another room: an irregular hexagon, 9 m across, with a pillar.
World2d OtherRoom() {
  World2d world;
  AddPolygon({{0, 0}, {6, -1.5}, {9, 2.5}, {7.5, 7}, {2, 8}, {-1.5, 4}}, &world);
  AddPolygon({{3.2, 2.0}, {3.8, 2.3}, {3.5, 2.9}}, &world);
  return world;
}

LaserOptions Laser() {
  LaserOptions laser;  // 720 beams over the full circle.
  laser.max_range = 30;
  return laser;
}

// Box–Muller on a 64-bit Mersenne Twister: the same numbers everywhere.
class Gaussian {
 public:
  explicit Gaussian(std::uint64_t seed) : engine_(seed) {}
  double operator()() {
    const double u1 = (static_cast<double>(engine_() >> 11) + 0.5) * 0x1.0p-53;
    const double u2 = static_cast<double>(engine_() >> 11) * 0x1.0p-53;
    return std::sqrt(-2 * std::log(u1)) * std::cos(2 * kPi * u2);
  }

 private:
  std::mt19937_64 engine_;
};

std::vector<Eigen::Vector2d> Scan(const World2d& world,
                                  const Pose2& pose,
                                  double sigma = 0.0,
                                  Gaussian* noise = nullptr) {
  LaserScanRecord scan = CastScan(world, pose, Laser(), 0.0);
  if (noise != nullptr) {
    for (double& r : scan.ranges) {
      if (LaserScanRecord::IsReturn(r)) r += sigma * (*noise)();
    }
  }
  return ScanToPoints(scan);
}

// The error of `estimate` against `truth` in the tangent (x, y, θ wrapped).
Eigen::Vector3d Error(const Pose2& estimate, const Pose2& truth) { return estimate.Minus(truth); }

const Pose2 kReferencePose(3.0, 3.0, 0.2);
const Pose2 kCurrentPose(3.6, 3.3, 0.35);

TEST(ScanMatching, ScanToPointsDropsNoReturnsMaxRangeAndBadReadings) {
  LaserScanRecord scan;
  scan.angle_min_rad = 0;
  scan.angle_increment_rad = kPi / 2;
  scan.max_range = 10;
  scan.ranges = {1.0,
                 std::numeric_limits<double>::infinity(),
                 9.95,
                 2.0,
                 -1.0,
                 std::numeric_limits<double>::quiet_NaN()};
  const auto points = ScanToPoints(scan);
  ASSERT_EQ(points.size(), 2u);
  EXPECT_NEAR(points[0].x(), 1.0, 1e-12);
  EXPECT_NEAR(points[0].y(), 0.0, 1e-12);
  EXPECT_NEAR(points[1].x(), 2.0 * std::cos(3 * kPi / 2), 1e-12);
  EXPECT_NEAR(points[1].y(), -2.0, 1e-12);
}

TEST(ScanMatching, ReferenceNormalsAreExactOnWallsAndAbsentAtCorners) {
  const MatchReference reference(Scan(Room(), kReferencePose));
  ASSERT_TRUE(reference.status().ok()) << reference.status().message();
  std::size_t on_walls = 0;
  for (std::size_t i = 0; i < reference.size(); ++i) {
    const Eigen::Vector2d& p = reference.points()[i];
    if (!reference.has_normal(i)) continue;
    // Every normal is one of the walls' exactly: axis-aligned in the world.
    const Eigen::Vector2d n = kReferencePose.rotation() * reference.normal(i);
    EXPECT_LT(std::min(std::abs(n.x()), std::abs(n.y())), 1e-9) << "point " << p.transpose();
    ++on_walls;
  }
  EXPECT_GT(on_walls, reference.size() * 8 / 10);
  EXPECT_LT(on_walls, reference.size());  // Corners have none.
}

TEST(ScanMatching, PointToLineRecoversAKnownTransformOfANoiseFreeRoomScanExactly) {
  const World2d room = Room();
  const MatchReference reference(Scan(room, kReferencePose));
  const auto current = Scan(room, kCurrentPose);
  const Pose2 truth = kReferencePose.Between(kCurrentPose);
  const Pose2 initial = truth.Plus(Eigen::Vector3d(0.15, -0.12, 0.06));
  IcpOptions options;
  // Noise-free: a small σ, so that the gate also drops the two pairs at the
  // room's corners whose nearest reference point lies on the other wall
  // (residuals of 2 and 5 cm, which a 3σ gate at σ = 3 cm keeps).
  options.point_sigma = 1e-3;
  // Both kinds of line: the fitted one (default) and Censi's through the point.
  for (const bool through_point : {false, true}) {
    options.line_through_point = through_point;
    const ScanMatch match = MatchPointToLine(reference, current, initial, options);
    ASSERT_TRUE(match.ok) << match.message;
    const Eigen::Vector3d e = Error(match.relative, truth);
    EXPECT_LT(std::abs(e.x()), 1e-6) << through_point;
    EXPECT_LT(std::abs(e.y()), 1e-6) << through_point;
    EXPECT_LT(std::abs(e.z()), 1e-6) << through_point;
    EXPECT_GT(match.score, 0.95);
    EXPECT_LE(match.score, 1.0);
    EXPECT_GT(match.correspondences, 400u);
    EXPECT_LT(match.iterations, 30);
    // A positive definite covariance.
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(match.covariance);
    EXPECT_GT(eig.eigenvalues().minCoeff(), 0);
  }
}

// ScoreAt is the matchers' score at any pose: equal to the match's at the
// match, high at the truth, low half a metre off, 0 for nothing to score.
TEST(ScanMatching, ScoreAtIsTheMatchersScoreAtAnyPose) {
  const World2d room = Room();
  const MatchReference reference(Scan(room, kReferencePose));
  const auto current = Scan(room, kCurrentPose);
  const Pose2 truth = kReferencePose.Between(kCurrentPose);
  const ScanMatch match = MatchPointToLine(reference, current, truth, IcpOptions());
  ASSERT_TRUE(match.ok) << match.message;
  EXPECT_DOUBLE_EQ(ScoreAt(reference, current, match.relative), match.score);
  EXPECT_GT(ScoreAt(reference, current, truth), 0.95);
  EXPECT_LT(ScoreAt(reference, current, truth.Plus(Eigen::Vector3d(0.5, 0.0, 0.0))), 0.5);
  EXPECT_GT(ScoreAt(reference, current, truth, 1.0), ScoreAt(reference, current, truth, 0.01));
  EXPECT_EQ(ScoreAt(reference, {}, truth), 0.0);
  EXPECT_EQ(ScoreAt(MatchReference({}), current, truth), 0.0);
  const MatchReference broken({Eigen::Vector2d(std::numeric_limits<double>::quiet_NaN(), 0.0)});
  ASSERT_FALSE(broken.status().ok());
  EXPECT_EQ(ScoreAt(broken, current, truth), 0.0);
}

TEST(ScanMatching, PointToLineCovarianceIsConsistentOverAMonteCarloOfNoisyScans) {
  const World2d room = Room();
  const Pose2 truth = kReferencePose.Between(kCurrentPose);
  Gaussian noise(17);
  const int runs = 200;
  double nees_sum = 0;
  for (int run = 0; run < runs; ++run) {
    const double sigma = 0.01 * (1 + run % 3);  // 0.01, 0.02, 0.03 m.
    IcpOptions options;
    options.point_sigma = sigma;
    const MatchReference reference(Scan(room, kReferencePose, sigma, &noise));
    const auto current = Scan(room, kCurrentPose, sigma, &noise);
    const Pose2 initial =
        truth.Plus(Eigen::Vector3d(0.05 * noise(), 0.05 * noise(), 0.02 * noise()));
    const ScanMatch match = MatchPointToLine(reference, current, initial, options);
    ASSERT_TRUE(match.ok) << "run " << run << ": " << match.message;
    const Eigen::Vector3d e = Error(match.relative, truth);
    nees_sum += e.dot(match.covariance.ldlt().solve(e));
  }
  const double mean_nees = nees_sum / runs;
  const auto [low, high] = ChiSquareBounds(3, runs, 0.95);
  std::printf(
      "mean NEES %.3f over %d runs, 95%% bounds [%.3f, %.3f]\n", mean_nees, runs, low, high);
  EXPECT_GE(mean_nees, low);
  EXPECT_LE(mean_nees, high);
}

TEST(ScanMatching, PointToLineConvergesWhenAThirdOfTheCurrentScanSeesAWallTheReferenceDoesNot) {
  const World2d room = Room();
  // A partition 1.5 m ahead of the current pose, put up after the reference
  // scan: it hides 120° of the room from the current scan.
  World2d changed = room;
  const Eigen::Vector2d ahead = kCurrentPose.TransformFrom({1.5, 0.0});
  const Eigen::Vector2d side = kCurrentPose.rotation() * Eigen::Vector2d(0, 1.5 * std::sqrt(3.0));
  changed.walls.push_back({ahead - side, ahead + side, -1, -1});
  Gaussian noise(5);
  const double sigma = 0.02;
  const MatchReference reference(Scan(room, kReferencePose, sigma, &noise));
  const auto current = Scan(changed, kCurrentPose, sigma, &noise);
  // The partition's share of the current scan.
  std::size_t on_partition = 0;
  for (const Eigen::Vector2d& p : current) {
    if (std::abs(p.x() - 1.5) < 0.1) ++on_partition;
  }
  EXPECT_NEAR(
      static_cast<double>(on_partition) / static_cast<double>(current.size()), 1.0 / 3, 0.03);
  const Pose2 truth = kReferencePose.Between(kCurrentPose);
  IcpOptions options;
  options.point_sigma = sigma;
  const ScanMatch match =
      MatchPointToLine(reference, current, truth.Plus(Eigen::Vector3d(0.2, -0.15, 0.08)), options);
  ASSERT_TRUE(match.ok) << match.message;
  const Eigen::Vector3d e = Error(match.relative, truth);
  EXPECT_LT(e.head<2>().norm(), 0.01);
  EXPECT_LT(std::abs(e.z()), 0.2 * kPi / 180);
  EXPECT_LT(match.score, 0.75);  // The partition's points have no counterpart.
}

TEST(ScanMatching, CorrelativeFindsTheMatchFromTwoMetresAndThirtyDegreesAway) {
  const World2d room = Room();
  Gaussian noise(11);
  const double sigma = 0.02;
  const MatchReference reference(Scan(room, kReferencePose, sigma, &noise));
  const auto current = Scan(room, kCurrentPose, sigma, &noise);
  const Pose2 truth = kReferencePose.Between(kCurrentPose);
  CorrelativeOptions options;
  options.icp.point_sigma = sigma;
  for (const Eigen::Vector3d& offset : {Eigen::Vector3d(1.6, -1.2, kPi / 6),
                                        Eigen::Vector3d(-1.2, -1.6, -kPi / 6),
                                        Eigen::Vector3d(0.0, 2.0, kPi / 6)}) {
    const ScanMatch match = MatchCorrelative(reference, current, truth.Plus(offset), options);
    ASSERT_TRUE(match.ok) << match.message;
    const Eigen::Vector3d e = Error(match.relative, truth);
    EXPECT_LT(e.head<2>().norm(), 0.01) << offset.transpose();
    EXPECT_LT(std::abs(e.z()), 0.2 * kPi / 180) << offset.transpose();
    EXPECT_GT(match.score, 0.9);
    EXPECT_GT(match.correlation, 0.5);
    EXPECT_GT(match.candidates, 0u);
  }
  // Without refinement the grid pose is within a cell and an angle step.
  options.refine = false;
  const ScanMatch coarse =
      MatchCorrelative(reference, current, truth.Plus({1.6, -1.2, kPi / 6}), options);
  ASSERT_TRUE(coarse.ok) << coarse.message;
  const Eigen::Vector3d e = Error(coarse.relative, truth);
  EXPECT_LT(e.head<2>().norm(), 2 * options.resolution);
  EXPECT_LT(std::abs(e.z()), 0.02);
}

// A corridor 2 m wide between x = −20 and 20 with posts at `post_x`: its
// points, and the ones within 3 m of the origin in x (what a scan there sees).
std::pair<std::vector<Eigen::Vector2d>, std::vector<Eigen::Vector2d>> Corridor(
    const std::vector<double>& post_x) {
  std::vector<Eigen::Vector2d> all, near;
  for (double x = -20; x <= 20; x += 0.05) {
    all.emplace_back(x, -1.0);
    all.emplace_back(x, 1.0);
  }
  for (double c : post_x) {
    for (int k = 0; k < 40; ++k) {  // A post as wide as a pillar: 40 returns.
      const double a = 2 * kPi * k / 40;
      all.emplace_back(c + 0.15 * std::cos(a), 0.5 + 0.15 * std::sin(a));
    }
  }
  for (const auto& p : all) {
    if (std::abs(p.x()) <= 3.0) near.push_back(p);
  }
  return {all, near};
}

TEST(ScanMatching, CorrelativeFlagsAWindowThatHoldsTwoPlacesThatFit) {
  std::vector<double> periodic, irregular;
  for (int k = -9; k <= 9; ++k) periodic.push_back(2.0 * k);
  irregular = {-17.0, -11.5, -8.2, -3.1, -0.4, 1.3, 2.2, 6.9, 12.4, 18.0};
  CorrelativeOptions options;
  options.ambiguity_radius = 1.0;
  const Pose2 initial(0.3, 0.1, 0.02);
  // Every 2 m the periodic corridor looks the same: the window (±3 m)
  // holds three poses that explain the whole scan.
  const auto [periodic_map, periodic_scan] = Corridor(periodic);
  const ScanMatch aliased =
      MatchCorrelative(MatchReference(periodic_map), periodic_scan, initial, options);
  EXPECT_TRUE(aliased.ambiguous);
  EXPECT_FALSE(aliased.ok);
  EXPECT_NE(aliased.message.find("ambiguous"), std::string::npos) << aliased.message;
  // Without the test the same search returns one of them as a match.
  options.ambiguity_radius = 0.0;
  const ScanMatch unchecked =
      MatchCorrelative(MatchReference(periodic_map), periodic_scan, initial, options);
  EXPECT_TRUE(unchecked.ok) << unchecked.message;
  EXPECT_FALSE(unchecked.ambiguous);
  // Irregular posts fix the place along the corridor: not ambiguous, and
  // the match is the true one.
  options.ambiguity_radius = 1.0;
  const auto [irregular_map, irregular_scan] = Corridor(irregular);
  const ScanMatch unique =
      MatchCorrelative(MatchReference(irregular_map), irregular_scan, initial, options);
  EXPECT_TRUE(unique.ok) << unique.message;
  EXPECT_FALSE(unique.ambiguous);
  EXPECT_LT(unique.relative.translation().norm(), 0.05);
}

TEST(ScanMatching, CorrelativeRefusesAScanOfAnotherRoom) {
  Gaussian noise(23);
  const MatchReference reference(Scan(Room(), kReferencePose, 0.02, &noise));
  const auto other = Scan(OtherRoom(), Pose2(4, 3, 0.3), 0.02, &noise);
  const ScanMatch match = MatchCorrelative(
      reference, other, kReferencePose.Between(kCurrentPose), CorrelativeOptions());
  EXPECT_FALSE(match.ok);
  EXPECT_LT(match.score, 0.5);
  EXPECT_NE(match.message.find("below min_score"), std::string::npos) << match.message;
}

TEST(ScanMatching, HostileInputGivesAMessageNeverACrash) {
  const World2d room = Room();
  const MatchReference reference(Scan(room, kReferencePose));
  const auto current = Scan(room, kCurrentPose);
  const Pose2 initial = kReferencePose.Between(kCurrentPose);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  auto expect_refused = [&](const MatchReference& ref,
                            const std::vector<Eigen::Vector2d>& cur,
                            const Pose2& init,
                            const IcpOptions& icp,
                            const CorrelativeOptions& correlative,
                            const std::string& words) {
    for (const ScanMatch& m :
         {MatchPointToLine(ref, cur, init, icp), MatchCorrelative(ref, cur, init, correlative)}) {
      EXPECT_FALSE(m.ok);
      EXPECT_NE(m.message.find(words), std::string::npos) << m.message;
      EXPECT_TRUE(m.covariance.allFinite());
      EXPECT_TRUE(m.relative.ToVector().allFinite());
    }
  };
  const IcpOptions icp;
  const CorrelativeOptions cor;
  expect_refused(MatchReference({}), current, initial, icp, cor, "no points");
  expect_refused(reference, {}, initial, icp, cor, "no points");
  auto with_nan = current;
  with_nan[7] = Eigen::Vector2d(nan, 1.0);
  expect_refused(reference, with_nan, initial, icp, cor, "current point 7");
  expect_refused(MatchReference(with_nan), current, initial, icp, cor, "reference point 7");
  auto far = current;
  far[3] = Eigen::Vector2d(1e300, 0);
  expect_refused(reference, far, initial, icp, cor, "beyond 1e7 m");
  expect_refused(reference, current, Pose2(inf, 0, 0), icp, cor, "initial pose");
  expect_refused(reference, current, Pose2(0, 0, nan), icp, cor, "initial pose");
  expect_refused(MatchReference(current, -1.0), current, initial, icp, cor, "normal_radius");

  IcpOptions bad_icp;
  bad_icp.max_correspondence_distance = nan;
  CorrelativeOptions bad_cor;
  bad_cor.icp = bad_icp;
  expect_refused(reference, current, initial, bad_icp, bad_cor, "max_correspondence_distance");
  for (auto mutate :
       {+[](CorrelativeOptions* o) { o->resolution = 0; },
        +[](CorrelativeOptions* o) { o->ambiguity_radius = -1; },
        +[](CorrelativeOptions* o) { o->ambiguity_ratio = 0; },
        +[](CorrelativeOptions* o) { o->levels = 40; },
        +[](CorrelativeOptions* o) { o->search_theta = -1; },
        +[](CorrelativeOptions* o) { o->min_score = 2; },
        +[](CorrelativeOptions* o) { o->sigma = std::numeric_limits<double>::infinity(); }}) {
    CorrelativeOptions o;
    mutate(&o);
    const ScanMatch m = MatchCorrelative(reference, current, initial, o);
    EXPECT_FALSE(m.ok);
    EXPECT_FALSE(m.message.empty());
  }
  // Work limits instead of an endless search or an enormous grid.
  CorrelativeOptions huge;
  huge.search_xy = 1e6;
  EXPECT_NE(MatchCorrelative(reference, current, initial, huge).message.find("max_candidates"),
            std::string::npos);
  huge = CorrelativeOptions();
  huge.resolution = 1e-5;
  EXPECT_NE(MatchCorrelative(reference, current, initial, huge).message.find("max_grid_cells"),
            std::string::npos);
  // A single wall does not fix the motion along it.
  World2d wall;
  wall.walls.push_back({{-20, 2}, {20, 2}, -1, -1});
  const MatchReference one_wall(Scan(wall, Pose2()));
  const ScanMatch degenerate =
      MatchPointToLine(one_wall, Scan(wall, Pose2(0.3, 0, 0)), Pose2(), IcpOptions());
  EXPECT_FALSE(degenerate.ok);
  EXPECT_NE(degenerate.message.find("degenerate"), std::string::npos) << degenerate.message;
  // A local map whose poses and scans do not pair up.
  const MatchReference mismatched = MatchReference::FromScans({Pose2()}, {current, current});
  EXPECT_FALSE(mismatched.status().ok());
  EXPECT_EQ(mismatched.Nearest({0, 0}, 1.0), -1);
}

TEST(ScanMatching, PointToLineMatchesAScanAgainstALocalMapOfSeveralScans) {
  const World2d room = Room();
  Gaussian noise(3);
  std::vector<Pose2> poses;
  std::vector<std::vector<Eigen::Vector2d>> scans;
  for (int k = 0; k < 5; ++k) {
    const Pose2 pose(2.0 + 0.4 * k, 2.5 + 0.1 * k, 0.05 * k);
    poses.push_back(kReferencePose.Between(pose));
    scans.push_back(Scan(room, pose, 0.02, &noise));
  }
  const MatchReference map = MatchReference::FromScans(poses, scans);
  ASSERT_TRUE(map.status().ok()) << map.status().message();
  EXPECT_EQ(map.viewpoint(0), poses[0].translation());
  IcpOptions options;
  options.point_sigma = 0.02;
  const Pose2 truth = kReferencePose.Between(kCurrentPose);
  const ScanMatch match = MatchPointToLine(
      map, Scan(room, kCurrentPose, 0.02, &noise), truth.Plus({0.1, 0.1, -0.05}), options);
  ASSERT_TRUE(match.ok) << match.message;
  EXPECT_LT(Error(match.relative, truth).head<2>().norm(), 0.005);
  EXPECT_LT(std::abs(Error(match.relative, truth).z()), 0.001);
}

}  // namespace
}  // namespace fullslam
