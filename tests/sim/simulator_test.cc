#include "fullslam/sim/simulator.h"

#include <cmath>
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

}  // namespace
}  // namespace fullslam
