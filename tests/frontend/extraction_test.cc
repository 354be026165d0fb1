// Landmark extraction on constructed and simulated scans: exact walls of a
// room, and recall, precision and covariance consistency (a chi-square test
// of the position errors) against the true landmarks of simulated worlds.
#include "fullslam/frontend/extraction.h"

#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include <gtest/gtest.h>

#include "fullslam/eval/metrics.h"
#include "fullslam/sim/raycast.h"
#include "fullslam/sim/simulator.h"

namespace fullslam {
namespace {

// A 10 m × 6 m room, corners (0,0) (10,0) (10,6) (0,6), seen from inside.
World2d Room() {
  World2d world;
  const Eigen::Vector2d c[4] = {{0, 0}, {10, 0}, {10, 6}, {0, 6}};
  for (int k = 0; k < 4; ++k) world.walls.push_back({c[k], c[(k + 1) % 4], k, (k + 1) % 4});
  return world;
}

TEST(Extraction, RansacFindsTheWallsOfARoomExactlyOnANoiseFreeScan) {
  const World2d room = Room();
  const Pose2 sensor(3.7, 2.2, 0.4);
  LaserOptions laser;
  laser.max_range = 30;
  const LaserScanRecord scan = CastScan(room, sensor, laser, 0.0);
  const LineExtraction lines = ExtractLines(scan, LineOptions{});
  ASSERT_EQ(lines.segments.size(), 4u);
  // Each wall in the sensor frame: n·p = ρ.
  std::set<int> matched;
  for (const WallSegment& w : room.walls) {
    const Eigen::Vector2d a = sensor.TransformTo(w.a), b = sensor.TransformTo(w.b);
    const Eigen::Vector2d d = (b - a).normalized();
    Eigen::Vector2d n(-d.y(), d.x());
    if (n.dot(a) < 0) n = -n;
    const double rho = n.dot(a);
    int found = 0;
    for (std::size_t i = 0; i < lines.segments.size(); ++i) {
      const LineSegment& s = lines.segments[i];
      if (std::abs(WrapAngle(s.alpha_rad - std::atan2(n.y(), n.x()))) < 1e-9 &&
          std::abs(s.rho - rho) < 1e-9) {
        ++found;
        matched.insert(static_cast<int>(i));
      }
    }
    EXPECT_EQ(found, 1) << "wall from " << w.a.transpose() << " to " << w.b.transpose();
  }
  EXPECT_EQ(matched.size(), 4u);
  // The four corners, exactly.
  ASSERT_EQ(lines.corners.size(), 4u);
  for (const WallSegment& w : room.walls) {
    const Eigen::Vector2d corner = sensor.TransformTo(w.a);
    double nearest = 1e9;
    for (const auto& c : lines.corners) nearest = std::min(nearest, (c.position - corner).norm());
    EXPECT_LT(nearest, 1e-9) << "corner " << w.a.transpose();
  }
}

TEST(Extraction, EveryExtractorReportsPositiveDefiniteCovariances) {
  LaserScanRecord scan;
  scan.angle_min_rad = -kPi / 2;
  scan.angle_increment_rad = kPi / 360;
  scan.max_range = 30;
  scan.var_range = 1e-4;
  World2d world = Room();
  world.circles.push_back({{6, 3}, 0.3, 10});
  LaserOptions laser;
  laser.angle_min_rad = -kPi / 2;
  laser.beams = 361;
  laser.max_range = 30;
  scan = CastScan(world, Pose2(2, 3, 0), laser, 0.0);
  const auto trees = ExtractTrees(scan, TreeOptions{});
  ASSERT_EQ(trees.size(), 1u);
  EXPECT_NEAR(trees[0].position.x(), 4.0, 1e-6);
  EXPECT_NEAR(trees[0].position.y(), 0.0, 1e-6);
  EXPECT_NEAR(*trees[0].descriptor, 0.6, 1e-6);
  for (const auto& l : trees) EXPECT_GT(l.covariance.determinant(), 0.0);
  const auto spikes = ExtractSpikes(scan, SpikeOptions{});
  ASSERT_EQ(spikes.size(), 1u);
  EXPECT_NEAR(spikes[0].bearing_rad, 0.0, 0.01);
  EXPECT_GT(spikes[0].covariance.determinant(), 0.0);
}

// Extraction against the truth over a simulated run.
struct Score {
  int visible = 0;    // True landmarks the scans show well enough (see below).
  int found = 0;      // Of those, extracted.
  int extracted = 0;  // Landmarks extracted.
  int correct = 0;    // Of those, within the gate of a true landmark.
  double nees_sum = 0.0;
  int nees_count = 0;
  double MeanNees() const { return nees_sum / nees_count; }
};

// Casts the simulator's world along its true trajectory (noise from the
// simulator's own LASER records) and scores `extract` on every scan. A true
// landmark is visible in a scan when `visible` says so from the beam hits.
template <typename Extract, typename Visible>
Score ScoreRun(const Simulator::Options& options, double gate, Extract extract, Visible visible) {
  Simulator sim(options);
  auto log = sim.Run();
  auto world = sim.Geometry();
  EXPECT_TRUE(log.ok() && world.ok());
  Score score;
  Pose2 pose;
  for (const auto& record : log->records) {
    if (const auto* t = std::get_if<TruthRecord>(&record)) pose = t->pose;
    const auto* scan = std::get_if<LaserScanRecord>(&record);
    if (!scan) continue;
    std::vector<BeamHit> hits;
    (void)CastScan(*world, pose, sim.Laser(), scan->time_s, &hits);
    const std::set<int> shown = visible(*world, *scan, hits);
    const std::vector<ExtractedLandmark> found = extract(*scan);
    std::set<int> matched;
    for (const ExtractedLandmark& l : found) {
      ++score.extracted;
      int best = -1;
      double best_d = gate;
      for (const auto& [id, p] : log->landmarks) {
        const double d = (pose.TransformTo(p) - l.position).norm();
        if (d < best_d) {
          best = id;
          best_d = d;
        }
      }
      if (best < 0) continue;
      ++score.correct;
      matched.insert(best);
      const Eigen::Vector2d e = pose.TransformTo(log->landmarks.at(best)) - l.position;
      score.nees_sum += e.dot(l.position_covariance.ldlt().solve(e));
      ++score.nees_count;
    }
    for (int id : shown) {
      ++score.visible;
      score.found += matched.count(id) ? 1 : 0;
    }
  }
  return score;
}

// Trees and poles hit by at least `min_beams` beams, not occluded at either
// end (the beams beside the first and last hit meet nothing nearer).
auto CirclesShown(int min_beams) {
  return [min_beams](
             const World2d& world, const LaserScanRecord& scan, const std::vector<BeamHit>& hits) {
    std::set<int> shown;
    std::map<int, std::vector<std::size_t>> beams;
    for (std::size_t k = 0; k < hits.size(); ++k) {
      if (hits[k].kind == BeamHit::Kind::kCircle) beams[hits[k].index].push_back(k);
    }
    const std::size_t n = hits.size();
    for (const auto& [index, b] : beams) {
      if (static_cast<int>(b.size()) < min_beams) continue;
      const Circle& c = world.circles[static_cast<std::size_t>(index)];
      const double r = scan.ranges[b.front()];
      const std::size_t before = (b.front() + n - 1) % n, after = (b.back() + 1) % n;
      const bool clear =
          b.back() - b.front() + 1 == b.size() &&
          (!LaserScanRecord::IsReturn(scan.ranges[before]) || scan.ranges[before] > r + 1.0) &&
          (!LaserScanRecord::IsReturn(scan.ranges[after]) ||
           scan.ranges[after] > scan.ranges[b.back()] + 1.0);
      if (clear && c.landmark_id >= 0) shown.insert(c.landmark_id);
    }
    return shown;
  };
}

// Prints the scores; checks recall ≥ 0.95 and precision ≥ 0.98, and the mean
// NEES of the position errors against the 99% chi-square bounds for that
// many landmarks (`conservative_ok`: only the upper bound, and at least 1.2 —
// covariances at most ~40% too wide).
void ExpectConsistent(const Score& s, const char* what, bool conservative_ok = false) {
  const auto [lo, hi] = ChiSquareBounds(2, s.nees_count, 0.99);
  ASSERT_GT(s.visible, 200);
  ASSERT_GT(s.nees_count, 200);
  EXPECT_GE(double(s.found) / s.visible, 0.95) << what;
  EXPECT_GE(double(s.correct) / s.extracted, 0.98) << what;
  EXPECT_LE(s.MeanNees(), hi) << what;
  EXPECT_GE(s.MeanNees(), conservative_ok ? 1.2 : lo) << what;
  std::printf(
      "%s: recall %d/%d = %.3f, precision %d/%d = %.3f, mean NEES %.3f over %d "
      "(99%% bounds [%.3f, %.3f])\n",
      what,
      s.found,
      s.visible,
      double(s.found) / s.visible,
      s.correct,
      s.extracted,
      double(s.correct) / s.extracted,
      s.MeanNees(),
      s.nees_count,
      lo,
      hi);
}

TEST(Extraction, TreesOnTheVictoriaWorld) {
  Simulator::Options o;
  o.world = WorldType::kVictoria;
  o.steps = 300;
  o.seed = 5;
  o.scans = true;
  o.max_range = 20;
  const Score s = ScoreRun(
      o, 1.0, [](const LaserScanRecord& scan) { return ExtractTrees(scan, {}); }, CirclesShown(6));
  ExpectConsistent(s, "trees");
}

TEST(Extraction, SpikesOnTheUniformWorld) {
  Simulator::Options o;
  o.world = WorldType::kUniform;
  o.steps = 300;
  o.seed = 6;
  o.scans = true;
  const Score s = ScoreRun(
      o, 1.0, [](const LaserScanRecord& scan) { return ExtractSpikes(scan, {}); }, CirclesShown(1));
  ExpectConsistent(s, "spikes");
}

TEST(Extraction, CornersOnTheManhattanWorld) {
  Simulator::Options o;
  o.world = WorldType::kManhattan;
  o.steps = 300;
  o.seed = 7;
  o.scans = true;
  // A corner shows when both walls meeting at it are hit by ≥ 10 beams within 2 m of it.
  auto shown = [](const World2d& world, const LaserScanRecord&, const std::vector<BeamHit>& hits) {
    std::map<int, std::map<int, int>> near;  // corner → wall → beams
    for (const BeamHit& h : hits) {
      if (h.kind != BeamHit::Kind::kWall) continue;
      const WallSegment& w = world.walls[static_cast<std::size_t>(h.index)];
      if (w.corner_a >= 0 && (h.point - w.a).norm() < 2.0) ++near[w.corner_a][h.index];
      if (w.corner_b >= 0 && (h.point - w.b).norm() < 2.0) ++near[w.corner_b][h.index];
    }
    std::set<int> out;
    for (const auto& [corner, walls] : near) {
      int good = 0;
      for (const auto& [wall, count] : walls) good += count >= 10 ? 1 : 0;
      if (good >= 2) out.insert(corner);
    }
    return out;
  };
  const Score s = ScoreRun(
      o, 1.0, [](const LaserScanRecord& scan) { return ExtractLines(scan, {}).corners; }, shown);
  // Conservative: walls seen at grazing incidence get a variance floor.
  ExpectConsistent(s, "corners", /*conservative_ok=*/true);
}

}  // namespace
}  // namespace fullslam
