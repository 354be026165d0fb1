#include "fullslam/sim/simulator.h"

#include <cmath>
#include <map>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "fullslam/backend/initialization.h"
#include "fullslam/backend/optimizer.h"
#include "fullslam/io/log_graph.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam {
namespace {

std::string Text(const SensorLog& log) {
  std::ostringstream out;
  EXPECT_TRUE(WriteSensorLog(log, out).ok());
  return out.str();
}

SensorLog Simulate(Simulator::Options o) {
  auto log = Simulator(o).Run();
  EXPECT_TRUE(log.ok()) << log.status().ToString();
  return *log;
}

TEST(Simulator, SameSeedGivesIdenticalLogsOtherSeedsDiffer) {
  for (WorldType w : {WorldType::kUniform, WorldType::kManhattan, WorldType::kVictoria}) {
    Simulator::Options o;
    o.world = w;
    o.steps = 150;
    o.clutter_rate = 0.5;
    o.detection_probability = 0.9;
    o.seed = 7;
    const std::string a = Text(Simulate(o));
    EXPECT_EQ(a, Text(Simulate(o))) << ToString(w);
    o.seed = 8;
    EXPECT_NE(a, Text(Simulate(o))) << ToString(w);
  }
}

// The noise the simulator adds, recovered from the log's truth.
struct NoiseSamples {
  std::vector<Eigen::Vector3d> odometry;
  std::vector<Eigen::Vector2d> observation;
};

NoiseSamples Recover(const SensorLog& log) {
  NoiseSamples out;
  Pose2 last = *log.start;
  Pose2 truth = last;
  const OdometryRecord* pending = nullptr;
  for (const auto& r : log.records) {
    if (const auto* o = std::get_if<OdometryRecord>(&r)) pending = o;
    if (const auto* t = std::get_if<TruthRecord>(&r)) {
      truth = t->pose;
      if (pending != nullptr) {
        const Pose2 inc = last.Between(truth);
        out.odometry.push_back(pending->increment.ToVector() - inc.ToVector());
        out.odometry.back()[2] = WrapAngle(out.odometry.back()[2]);
        pending = nullptr;
      }
      last = truth;
    }
    if (const auto* s = std::get_if<ScanRecord>(&r)) {
      for (const auto& obs : s->observations) {
        if (obs.true_id < 0) continue;
        const Eigen::Vector2d d = log.landmarks.at(obs.true_id) - truth.translation();
        out.observation.emplace_back(
            obs.range - d.norm(),
            WrapAngle(obs.bearing_rad - (std::atan2(d.y(), d.x()) - truth.theta())));
      }
    }
  }
  return out;
}

template <int N>
void ExpectMeanAndCovariance(const std::vector<Eigen::Matrix<double, N, 1>>& samples,
                             const Eigen::Matrix<double, N, 1>& sigma) {
  ASSERT_GT(samples.size(), 1000u);
  const double n = static_cast<double>(samples.size());
  Eigen::Matrix<double, N, 1> mean = Eigen::Matrix<double, N, 1>::Zero();
  for (const auto& s : samples) mean += s;
  mean /= n;
  Eigen::Matrix<double, N, N> cov = Eigen::Matrix<double, N, N>::Zero();
  for (const auto& s : samples) cov += (s - mean) * (s - mean).transpose();
  cov /= (n - 1);
  for (int i = 0; i < N; ++i) {
    // Mean within 5 standard errors; variance within 10% (n > 1000: the
    // relative standard error of a variance is √(2/n) < 4.5%).
    EXPECT_LT(std::abs(mean[i]), 5 * sigma[i] / std::sqrt(n)) << "component " << i;
    EXPECT_NEAR(cov(i, i), sigma[i] * sigma[i], 0.1 * sigma[i] * sigma[i]) << "component " << i;
    for (int j = 0; j < i; ++j) {
      EXPECT_LT(std::abs(cov(i, j)) / (sigma[i] * sigma[j]), 0.1) << i << "," << j;
    }
  }
}

TEST(Simulator, NoiseHasTheConfiguredMeanAndCovariance) {
  Simulator::Options o;
  o.steps = 3000;
  o.seed = 11;
  o.odom_sigma_xy = 0.03;
  o.odom_sigma_theta = 0.004;
  o.range_sigma = 0.2;
  o.bearing_sigma = 0.02;
  const NoiseSamples noise = Recover(Simulate(o));
  ExpectMeanAndCovariance<3>(noise.odometry, Eigen::Vector3d(0.03, 0.03, 0.004));
  ExpectMeanAndCovariance<2>(noise.observation, Eigen::Vector2d(0.2, 0.02));
}

TEST(Simulator, ObservationsRespectRangeAndFieldOfView) {
  Simulator::Options o;
  o.steps = 400;
  o.max_range = 8;
  o.field_of_view = kPi / 2;
  o.range_sigma = 0;
  o.bearing_sigma = 0;
  o.clutter_rate = 1.0;
  const SensorLog log = Simulate(o);
  std::size_t real = 0, clutter = 0;
  for (const auto& r : log.records) {
    if (const auto* s = std::get_if<ScanRecord>(&r)) {
      for (const auto& obs : s->observations) {
        EXPECT_LE(obs.range, 8.0 + 1e-9);
        EXPECT_LE(std::abs(obs.bearing_rad), kPi / 4 + 1e-9);
        (obs.true_id >= 0 ? real : clutter) += 1;
      }
    }
  }
  EXPECT_GT(real, 100u);
  EXPECT_NEAR(static_cast<double>(clutter) / 401.0, 1.0, 0.2);  // Poisson mean 1.
}

TEST(Simulator, AmbiguousPairsAreCloseTogether) {
  Simulator::Options o;
  o.steps = 1;
  o.num_landmarks = 20;
  o.ambiguous_pairs = 5;
  o.ambiguous_separation = 0.3;
  const SensorLog log = Simulate(o);
  ASSERT_EQ(log.landmarks.size(), 25u);
  for (int id = 20; id < 25; ++id) {
    double nearest = 1e9;
    for (int other = 0; other < 20; ++other) {
      nearest = std::min(nearest, (log.landmarks.at(id) - log.landmarks.at(other)).norm());
    }
    EXPECT_NEAR(nearest, 0.3, 1e-9);
  }
}

TEST(Simulator, BadOptionsNameTheField) {
  Simulator::Options o;
  o.detection_probability = 1.5;
  EXPECT_THAT(Simulator(o).Run().status().message(), ::testing::HasSubstr("detection_probability"));
}

TEST(Simulator, NoiseFreeG2oExportOptimisesToZeroAndRecoversTruth) {
  Simulator::Options o;
  o.steps = 300;
  o.seed = 2;
  o.odom_sigma_xy = 0;
  o.odom_sigma_theta = 0;
  o.range_sigma = 0;
  o.bearing_sigma = 0;
  const SensorLog log = Simulate(o);
  auto lg = GraphFromLog(log);
  ASSERT_TRUE(lg.ok());
  Graph& graph = lg->graph;
  // Perturb the guess so the solver has work to do.
  for (auto& v : graph.mutable_variables()) {
    if (!v.fixed) v.value[0] += 0.05 * std::sin(static_cast<double>(v.id));
  }
  const Optimizer::Summary s = Optimizer().Optimize(&graph);
  ASSERT_TRUE(s.ok()) << s.BriefReport();
  EXPECT_LT(s.final_chi2, 1e-6);
  ASSERT_EQ(lg->true_poses.size(), graph.NumPoses());
  for (Key id = 0; id < static_cast<Key>(lg->true_poses.size()); ++id) {
    const Pose2 estimate = graph.variable(id).AsPose2();
    EXPECT_LT(estimate.Minus(lg->true_poses[static_cast<std::size_t>(id)]).norm(), 1e-5) << id;
  }
  for (const auto& [id, p] : log.landmarks) {
    const Variable* v = graph.FindVariable(lg->landmark_id_offset + id);
    if (v != nullptr) {
      EXPECT_LT((v->AsPoint2() - p).norm(), 1e-5);
    }
  }
}

// With scans the run is the same run: the same world, route and odometry,
// LASER records in place of SCAN records.
TEST(Simulator, ScansKeepTheWorldRouteAndOdometry) {
  for (WorldType world : {WorldType::kUniform, WorldType::kManhattan, WorldType::kVictoria}) {
    Simulator::Options o;
    o.world = world;
    o.steps = 60;
    o.seed = 11;
    auto points = Simulator(o).Run();
    o.scans = true;
    auto scans = Simulator(o).Run();
    ASSERT_TRUE(points.ok() && scans.ok());
    EXPECT_EQ(points->landmarks, scans->landmarks);
    ASSERT_EQ(points->records.size(), scans->records.size());
    for (std::size_t i = 0; i < points->records.size(); ++i) {
      const auto& a = points->records[i];
      const auto& b = scans->records[i];
      if (std::holds_alternative<ScanRecord>(a)) {
        const auto* laser = std::get_if<LaserScanRecord>(&b);
        ASSERT_NE(laser, nullptr);
        EXPECT_EQ(laser->ranges.size(), 720u);  // 0.5° over the full circle.
      } else if (const auto* o1 = std::get_if<OdometryRecord>(&a)) {
        EXPECT_EQ(o1->increment.x(), std::get<OdometryRecord>(b).increment.x());
      } else if (const auto* t1 = std::get_if<TruthRecord>(&a)) {
        EXPECT_EQ(t1->pose.theta(), std::get<TruthRecord>(b).pose.theta());
      }
    }
    EXPECT_EQ(scans->NumLaserScans(), 61u);
  }
}

// The geometry stands for the landmarks: circles centred on them, or
// building corners at wall ends.
TEST(Simulator, GeometryMatchesTheLandmarks) {
  Simulator::Options o;
  o.world = WorldType::kManhattan;
  o.steps = 10;
  auto log = Simulator(o).Run();
  auto geometry = Simulator(o).Geometry();
  ASSERT_TRUE(log.ok() && geometry.ok());
  std::map<int, int> ends;  // Landmark → wall ends at it.
  for (const auto& w : geometry->walls) {
    if (w.corner_a >= 0) {
      EXPECT_LT((w.a - log->landmarks.at(w.corner_a)).norm(), 1e-12);
      ++ends[w.corner_a];
    }
    if (w.corner_b >= 0) {
      EXPECT_LT((w.b - log->landmarks.at(w.corner_b)).norm(), 1e-12);
      ++ends[w.corner_b];
    }
  }
  EXPECT_EQ(ends.size(), log->landmarks.size());
  for (const auto& [id, count] : ends) EXPECT_EQ(count, 2) << id;  // Two walls meet at a corner.
  o.world = WorldType::kVictoria;
  geometry = Simulator(o).Geometry();
  log = Simulator(o).Run();
  ASSERT_TRUE(log.ok() && geometry.ok());
  ASSERT_EQ(geometry->circles.size(), log->landmarks.size());
  for (const auto& c : geometry->circles) {
    EXPECT_EQ(c.centre, log->landmarks.at(c.landmark_id));
    EXPECT_GE(2 * c.radius, 0.2);
    EXPECT_LE(2 * c.radius, 0.8);
  }
}

}  // namespace
}  // namespace fullslam
