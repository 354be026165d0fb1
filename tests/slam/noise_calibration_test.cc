// Noise calibration (backend/noise_calibration.h) on simulated runs whose
// true noise is known, and the log rewrite that re-runs with it
// (slam/log_noise.h).
#include "fullslam/backend/noise_calibration.h"

#include <cmath>
#include <map>
#include <random>
#include <variant>

#include <gtest/gtest.h>

#include "fullslam/eval/run_metrics.h"
#include "fullslam/sim/simulator.h"
#include "fullslam/slam/log_noise.h"
#include "fullslam/slam/online_slam.h"

namespace fullslam {
namespace {

// The channels of a log with ODOM records, and every channel.
constexpr NoiseChannel kComponents[] = {NoiseChannel::kOdometryX,
                                        NoiseChannel::kOdometryY,
                                        NoiseChannel::kOdometryTheta,
                                        NoiseChannel::kRange,
                                        NoiseChannel::kBearing};
constexpr NoiseChannel kAll[] = {NoiseChannel::kOdometryX,
                                 NoiseChannel::kOdometryY,
                                 NoiseChannel::kOdometryTheta,
                                 NoiseChannel::kOdometry,
                                 NoiseChannel::kVelocityV,
                                 NoiseChannel::kVelocityOmega,
                                 NoiseChannel::kRange,
                                 NoiseChannel::kBearing};

// A 500-step run of the uniform world whose true noise is `factor` times
// what its log states (the simulator's default σ are stated).
SensorLog SimulateMisstated(double factor) {
  Simulator::Options o;
  o.steps = 500;
  o.seed = 6;
  o.odom_sigma_xy *= factor;
  o.odom_sigma_theta *= factor;
  o.range_sigma *= factor;
  o.bearing_sigma *= factor;
  auto log = Simulator(o).Run();
  EXPECT_TRUE(log.ok());
  const double v = 1.0 / (factor * factor);
  for (LogRecord& r : log->records) {
    if (auto* odom = std::get_if<OdometryRecord>(&r)) odom->covariance *= v;
    if (auto* scan = std::get_if<ScanRecord>(&r)) {
      scan->var_range *= v;
      scan->var_bearing *= v;
    }
  }
  return *log;
}

OnlineSlam::Options KnownAssociations() {
  OnlineSlam::Options options;
  options.frontend.association = AssociationMethod::kKnown;
  return options;
}

Result<NoiseCalibration> CalibrateRun(const SensorLog& log, double outlier_probability = 0.999) {
  OnlineSlam slam(log, KnownAssociations());
  if (Status s = slam.Run(log); !s.ok()) return s;
  NoiseCalibrationOptions options;
  options.confidence = 0.99;
  options.outlier_probability = outlier_probability;
  return CalibrateNoise(slam.mapper().graph(), options);
}

void ExpectNoNan(const NoiseCalibration& c) {
  for (const NoiseChannelEstimate& e : c.channels) {
    for (double x :
         {e.scale, e.scale_ci_low, e.sigma_stated, e.sigma, e.sigma_ci_low, e.redundancy, e.chi2}) {
      EXPECT_TRUE(std::isfinite(x)) << ToString(e.channel);
    }
    EXPECT_FALSE(std::isnan(e.scale_ci_high)) << ToString(e.channel);
    EXPECT_FALSE(std::isnan(e.sigma_ci_high)) << ToString(e.channel);
  }
  EXPECT_TRUE(std::isfinite(c.before.chi2) && std::isfinite(c.after.chi2));
}

TEST(NoiseCalibration, RecoversTwiceTheStatedNoiseWithinItsIntervalPerChannel) {
  auto c = CalibrateRun(SimulateMisstated(2.0));
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_TRUE(c->converged);
  EXPECT_TRUE(c->exact_redundancy);
  EXPECT_TRUE(c->effective_dof);
  for (NoiseChannel channel : kComponents) {
    const NoiseChannelEstimate& e = c->channel(channel);
    ASSERT_TRUE(e.estimable) << ToString(channel) << ": " << e.reason;
    EXPECT_LE(e.scale_ci_low, 2.0) << ToString(channel) << " scale " << e.scale;
    EXPECT_GE(e.scale_ci_high, 2.0) << ToString(channel) << " scale " << e.scale;
    // Odometry shares its redundancy with the sightings: its interval is wider.
    EXPECT_NEAR(e.scale, 2.0, channel <= NoiseChannel::kOdometryTheta ? 0.2 : 0.1)
        << ToString(channel);
    EXPECT_GT(e.dof, 0.3 * e.redundancy) << ToString(channel);
    EXPECT_LE(e.dof, e.redundancy) << ToString(channel);
    EXPECT_LT(e.scale_ci_low, e.scale);
    EXPECT_GT(e.scale_ci_high, e.scale);
    EXPECT_NEAR(e.sigma, e.scale * e.sigma_stated, 1e-12);
    ASSERT_TRUE(e.scale_median.has_value());  // Gaussian errors: the median agrees,
    EXPECT_NEAR(*e.scale_median / e.scale, 1.0, 0.1) << ToString(channel);
    ASSERT_TRUE(e.beyond_3_sigma.has_value());  // and 0.27% are beyond 3 sigma.
    EXPECT_LT(*e.beyond_3_sigma, 0.01) << ToString(channel);
    EXPECT_GT(e.redundancy, 100.0) << ToString(channel);
    EXPECT_NEAR(e.chi2 / e.redundancy, 1.0, 0.02) << ToString(channel);  // At the fixed point.
  }
  EXPECT_NEAR(c->channel(NoiseChannel::kRange).sigma_stated, 0.1, 1e-9);
  EXPECT_NEAR(c->channel(NoiseChannel::kBearing).sigma_stated, 0.01, 1e-9);
  // Stated 4× too small in variance: χ²/dof about 4 before, 1 after.
  EXPECT_GT(c->before.PerDof(), 3.0);
  EXPECT_NEAR(c->after.PerDof(), 1.0, 0.1);
  // 1 m per step: the rates are the per-step σ per √m.
  ASSERT_TRUE(c->odometry_rates.x_per_sqrt_m.has_value());
  EXPECT_NEAR(*c->odometry_rates.x_per_sqrt_m,
              c->channel(NoiseChannel::kOdometryX).sigma / std::sqrt(0.5),
              0.01);
  ExpectNoNan(*c);
}

TEST(NoiseCalibration, CorrectNoiseGivesScalesOfOne) {
  auto c = CalibrateRun(SimulateMisstated(1.0));
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  for (NoiseChannel channel : kComponents) {
    const NoiseChannelEstimate& e = c->channel(channel);
    ASSERT_TRUE(e.estimable) << ToString(channel) << ": " << e.reason;
    EXPECT_LE(e.scale_ci_low, 1.0) << ToString(channel) << " scale " << e.scale;
    EXPECT_GE(e.scale_ci_high, 1.0) << ToString(channel) << " scale " << e.scale;
    EXPECT_NEAR(e.scale, 1.0, channel <= NoiseChannel::kOdometryTheta ? 0.1 : 0.05)
        << ToString(channel);
  }
  EXPECT_NEAR(c->before.PerDof(), 1.0, 0.1);
}

// The clean log with one observation of scan `scan_index` relabelled to a
// landmark seen at least 10 times before it and over 5 m from the true one.
SensorLog WithWrongAssociation(const SensorLog& log, std::size_t* relabelled_scan) {
  SensorLog out = log;
  std::map<int, int> seen;
  std::size_t scans = 0;
  for (LogRecord& r : out.records) {
    auto* scan = std::get_if<ScanRecord>(&r);
    if (scan == nullptr) continue;
    if (++scans > 300) {
      for (Observation& o : scan->observations) {
        if (o.true_id < 0) continue;
        for (const auto& [id, count] : seen) {
          if (count < 10 || (log.landmarks.at(id) - log.landmarks.at(o.true_id)).norm() < 5.0) {
            continue;
          }
          o.true_id = id;
          *relabelled_scan = scans;
          return out;
        }
      }
    }
    for (const Observation& o : scan->observations) {
      if (o.true_id >= 0) seen[o.true_id] += 1;
    }
  }
  ADD_FAILURE() << "no observation to relabel";
  return out;
}

TEST(NoiseCalibration, AWrongAssociationIsExcludedAndDoesNotInflateTheRangeSigma) {
  const SensorLog clean = SimulateMisstated(1.0);
  std::size_t scan = 0;
  const SensorLog wrong = WithWrongAssociation(clean, &scan);
  ASSERT_GT(scan, 0u);
  auto reference = CalibrateRun(clean), tested = CalibrateRun(wrong);
  auto untested = CalibrateRun(wrong, /*outlier_probability=*/1.0);
  ASSERT_TRUE(reference.ok() && tested.ok() && untested.ok());
  EXPECT_GE(tested->excluded_sightings, reference->excluded_sightings + 1);
  EXPECT_GE(tested->channel(NoiseChannel::kRange).excluded, 1u);
  const double clean_range = reference->channel(NoiseChannel::kRange).scale;
  EXPECT_NEAR(tested->channel(NoiseChannel::kRange).scale, clean_range, 0.02 * clean_range);
  EXPECT_NEAR(tested->channel(NoiseChannel::kBearing).scale,
              reference->channel(NoiseChannel::kBearing).scale,
              0.02);
  // Without the test the one wrong sighting inflates both.
  EXPECT_EQ(untested->excluded_sightings, 0u);
  EXPECT_GT(untested->channel(NoiseChannel::kRange).scale, 1.1 * clean_range);
}

TEST(NoiseCalibration, RerunWithTheCalibratedLogIsAsConsistentAsWithTheTrueNoise) {
  const SensorLog log = SimulateMisstated(2.0), truly_stated = SimulateMisstated(1.0);
  OnlineSlam first(log, KnownAssociations()), truth(truly_stated, KnownAssociations());
  ASSERT_TRUE(first.Run(log).ok());
  ASSERT_TRUE(truth.Run(truly_stated).ok());
  auto c = CalibrateNoise(first.mapper().graph(), NoiseCalibrationOptions());
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  auto calibrated = ScaleLogNoise(log, ScalesFromCalibration(*c));
  ASSERT_TRUE(calibrated.ok());
  EXPECT_TRUE(ValidateSensorLog(*calibrated).ok());
  OnlineSlam second(*calibrated, KnownAssociations());
  ASSERT_TRUE(second.Run(*calibrated).ok());
  const auto nis_before = EvaluateRun(first.frontend(), log).nis_mean;
  const auto nis_after = EvaluateRun(second.frontend(), *calibrated).nis_mean;
  const auto nis_truth = EvaluateRun(truth.frontend(), truly_stated).nis_mean;
  ASSERT_TRUE(nis_before && nis_after && nis_truth);
  EXPECT_GT(*nis_before, 5.0);
  EXPECT_NEAR(*nis_after, *nis_truth, 0.2);
  EXPECT_GT(GraphChi2Dof(first.mapper().graph()).PerDof(), 3.0);
  EXPECT_NEAR(GraphChi2Dof(second.mapper().graph()).PerDof(), 1.0, 0.05);
}

// The simulated run driven by unicycle commands instead: each step's true
// (v, ω), from its true increment, plus noise `factor` times the stated
// σ_v = 0.04 m/s, σ_ω = 0.01 rad/s, held over `splits` VEL records (as the
// UTIAS import splits a command at scan times).
SensorLog VelocityLog(double factor, int splits) {
  const SensorLog sim = SimulateMisstated(1.0);
  std::map<double, Pose2> truth;
  for (const LogRecord& r : sim.records) {
    if (const auto* t = std::get_if<TruthRecord>(&r)) truth[t->time_s] = t->pose;
  }
  std::mt19937_64 rng(42);
  auto gaussian = [&rng] {  // Box–Muller on the standard's fixed sequence.
    const double u1 = (double(rng() >> 11) + 0.5) / 9007199254740992.0;
    const double u2 = (double(rng() >> 11) + 0.5) / 9007199254740992.0;
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
  };
  const double sigma_v = 0.04, sigma_omega = 0.01;
  SensorLog out = sim;
  out.records.clear();
  for (const LogRecord& r : sim.records) {
    const auto* odom = std::get_if<OdometryRecord>(&r);
    if (odom == nullptr) {
      out.records.push_back(r);
      continue;
    }
    const double dt = 0.5;
    const Pose2 d = truth.at(odom->time_s - dt).Between(truth.at(odom->time_s));
    const double half = 0.5 * d.theta();
    const double arc = std::abs(half) < 1e-9 ? 1.0 : half / std::sin(half);
    const double v = std::hypot(d.x(), d.y()) * arc / dt + factor * sigma_v * gaussian();
    const double omega = d.theta() / dt + factor * sigma_omega * gaussian();
    for (int k = 1; k <= splits; ++k) {
      VelocityRecord vel;
      vel.time_s = odom->time_s - dt + dt * k / splits;
      vel.v = v;
      vel.omega = omega;
      vel.dt_s = dt / splits;
      vel.var_v = sigma_v * sigma_v;
      vel.var_omega = sigma_omega * sigma_omega;
      out.records.push_back(vel);
    }
  }
  return out;
}

Result<NoiseCalibration> CalibrateVelocityRun(const SensorLog& log) {
  OnlineSlam slam(log, KnownAssociations());
  if (Status s = slam.Run(log); !s.ok()) return s;
  auto parts = VelocityNoiseParts(log, slam.mapper().graph(), /*pose_per_motion=*/false);
  if (!parts.ok()) return parts.status();
  EXPECT_EQ(parts->size(), slam.mapper().graph().NumPoses() - 1);
  NoiseCalibrationOptions options;
  options.confidence = 0.99;
  return CalibrateNoise(slam.mapper().graph(), options, *parts);
}

TEST(NoiseCalibration, VelocityPartsRecoverTwiceTheStatedCommandNoise) {
  auto c = CalibrateVelocityRun(VelocityLog(2.0, 1));
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  for (NoiseChannel channel : {NoiseChannel::kVelocityV, NoiseChannel::kVelocityOmega}) {
    const NoiseChannelEstimate& e = c->channel(channel);
    ASSERT_TRUE(e.estimable) << ToString(channel) << ": " << e.reason;
    EXPECT_LE(e.scale_ci_low, 2.0) << ToString(channel) << " scale " << e.scale;
    EXPECT_GE(e.scale_ci_high, 2.0) << ToString(channel) << " scale " << e.scale;
    EXPECT_NEAR(e.scale, 2.0, 0.25) << ToString(channel);
    EXPECT_STREQ(UnitOf(channel), channel == NoiseChannel::kVelocityV ? "m/s" : "rad/s");
  }
  // Stated per second: σ_v 0.04 on every 0.5 s record adds 0.04² · 0.5 m²/s² a second.
  EXPECT_NEAR(c->channel(NoiseChannel::kVelocityV).sigma_stated, 0.04 * std::sqrt(0.5), 1e-12);
  // The odometry is all in parts: no components to estimate.
  EXPECT_FALSE(c->channel(NoiseChannel::kOdometryX).estimable);
  EXPECT_NE(c->channel(NoiseChannel::kOdometryX).reason.find("by components"), std::string::npos);
  EXPECT_NEAR(c->channel(NoiseChannel::kRange).scale, 1.0, 0.05);
}

// A command held over two records is one error, which the unicycle model
// takes for two independent ones of half the interval each: the stated
// variance of the step is half the true one (Σ dt² instead of (Σ dt)²).
TEST(NoiseCalibration, SplittingACommandIntoTwoRecordsHalvesItsStatedVariance) {
  auto whole = CalibrateVelocityRun(VelocityLog(1.0, 1));
  auto split = CalibrateVelocityRun(VelocityLog(1.0, 2));
  ASSERT_TRUE(whole.ok() && split.ok());
  for (NoiseChannel channel : {NoiseChannel::kVelocityV, NoiseChannel::kVelocityOmega}) {
    const NoiseChannelEstimate& w = whole->channel(channel);
    const NoiseChannelEstimate& s = split->channel(channel);
    ASSERT_TRUE(w.estimable && s.estimable);
    EXPECT_LE(w.scale_ci_low, 1.0) << ToString(channel);
    EXPECT_GE(w.scale_ci_high, 1.0) << ToString(channel);
    EXPECT_LE(s.scale_ci_low, std::sqrt(2.0)) << ToString(channel) << " scale " << s.scale;
    EXPECT_GE(s.scale_ci_high, std::sqrt(2.0)) << ToString(channel) << " scale " << s.scale;
    EXPECT_GT(s.scale_ci_low, 1.0) << ToString(channel);
    EXPECT_NEAR(s.scale / w.scale, std::sqrt(2.0), 0.05) << ToString(channel);
  }
}

TEST(NoiseCalibration, PartsThatDoNotAddUpAreRefused) {
  const SensorLog log = VelocityLog(1.0, 1);
  OnlineSlam slam(log, KnownAssociations());
  ASSERT_TRUE(slam.Run(log).ok());
  auto parts = VelocityNoiseParts(log, slam.mapper().graph(), false);
  ASSERT_TRUE(parts.ok());
  std::vector<FactorNoiseParts> wrong = *parts;
  wrong[3].parts[0].covariance *= 2.0;
  auto c = CalibrateNoise(slam.mapper().graph(), NoiseCalibrationOptions(), wrong);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("factor " + std::to_string(wrong[3].factor)),
            std::string::npos);
  EXPECT_NE(c.status().message().find("do not add up"), std::string::npos);
  wrong = {(*parts)[0], (*parts)[0]};
  EXPECT_NE(CalibrateNoise(slam.mapper().graph(), NoiseCalibrationOptions(), wrong)
                .status()
                .message()
                .find("twice"),
            std::string::npos);
  // A graph that is not this log's.
  Graph other;
  ASSERT_TRUE(other.AddVariable(Variable::FromPose2(0, Pose2())).ok());
  EXPECT_FALSE(VelocityNoiseParts(log, other, false).ok());
}

// Odometry whose sideways motion is tied to its turn (a laser ahead of the
// axle, as in Victoria Park): corr(y, θ) ≈ 0.999, so x, y, θ cannot be
// scaled apart and the odometry is scaled as a whole.
TEST(NoiseCalibration, NearlySingularOdometryIsScaledAsAWhole) {
  const SensorLog log = SimulateMisstated(1.0);
  OnlineSlam slam(log, KnownAssociations());
  ASSERT_TRUE(slam.Run(log).ok());
  Graph graph = slam.mapper().graph();
  const Eigen::Vector3d u(0.0, 3.78, 1.0);
  for (Factor& f : graph.mutable_factors()) {
    if (f.type != FactorType::kBetweenPose2) continue;
    const Eigen::Matrix3d sigma = f.information.topLeftCorner<3, 3>().inverse();
    const Eigen::Matrix3d tied = sigma + 4e-2 * u * u.transpose();
    f.information.topLeftCorner<3, 3>() = tied.inverse();
  }
  auto c = CalibrateNoise(graph, NoiseCalibrationOptions());
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  const NoiseChannelEstimate& whole = c->channel(NoiseChannel::kOdometry);
  ASSERT_TRUE(whole.estimable) << whole.reason;
  EXPECT_LT(whole.scale, 1.0);  // The stated covariance holds more than the noise.
  EXPECT_EQ(whole.sigma_stated, 1.0);
  EXPECT_STREQ(UnitOf(NoiseChannel::kOdometry), "stated");
  for (NoiseChannel channel :
       {NoiseChannel::kOdometryX, NoiseChannel::kOdometryY, NoiseChannel::kOdometryTheta}) {
    EXPECT_FALSE(c->channel(channel).estimable) << ToString(channel);
  }
  ASSERT_FALSE(c->notes.empty());
  EXPECT_NE(c->notes.front().find("as a whole"), std::string::npos);
  ExpectNoNan(*c);
  NoiseCalibrationOptions apart;
  apart.min_correlation_eigenvalue = 0.0;
  apart.max_iterations = 3;
  auto components = CalibrateNoise(graph, apart);
  ASSERT_TRUE(components.ok());
  EXPECT_FALSE(components->channel(NoiseChannel::kOdometry).estimable);
  EXPECT_TRUE(components->channel(NoiseChannel::kOdometryX).estimable)
      << components->channel(NoiseChannel::kOdometryX).reason;
}

TEST(NoiseCalibration, AChannelWithoutFactorsIsNotEstimableAndNothingIsNan) {
  // An odometry chain without loops or landmarks: nothing is over-determined.
  Graph chain;
  const Eigen::Matrix3d information = Eigen::Vector3d(100, 100, 1000).asDiagonal();
  for (Key k = 0; k < 20; ++k)
    ASSERT_TRUE(chain.AddVariable(Variable::FromPose2(k, Pose2(double(k), 0, 0))).ok());
  for (Key k = 0; k + 1 < 20; ++k) {
    chain.AddFactor(Factor::BetweenPose2(k, k + 1, Pose2(1.0, 0.01, 0.001), information));
  }
  auto c = CalibrateNoise(chain, NoiseCalibrationOptions());
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  for (NoiseChannel channel : kAll) {
    const NoiseChannelEstimate& e = c->channel(channel);
    EXPECT_FALSE(e.estimable) << ToString(channel);
    EXPECT_FALSE(e.reason.empty());
    EXPECT_EQ(e.scale, 1.0);
    EXPECT_EQ(e.scale_ci_low, 0.0);
    EXPECT_TRUE(std::isinf(e.scale_ci_high));
  }
  EXPECT_NE(c->channel(NoiseChannel::kOdometryX).reason.find("redundancy"), std::string::npos);
  EXPECT_NE(c->channel(NoiseChannel::kRange).reason.find("no range-bearing factors"),
            std::string::npos);
  ExpectNoNan(*c);
  // No factors at all: no solve, no error.
  Graph lone;
  ASSERT_TRUE(lone.AddVariable(Variable::FromPose2(0, Pose2())).ok());
  auto none = CalibrateNoise(lone, NoiseCalibrationOptions());
  ASSERT_TRUE(none.ok()) << none.status().ToString();
  EXPECT_EQ(none->iterations, 0);
  EXPECT_NE(none->channel(NoiseChannel::kOdometryTheta).reason.find("no SE2 odometry"),
            std::string::npos);
  EXPECT_FALSE(none->channel(NoiseChannel::kOdometry).estimable);
  ExpectNoNan(*none);
}

TEST(NoiseCalibration, BadOptionsAndGraphsAreClearErrors) {
  Graph chain;
  ASSERT_TRUE(chain.AddVariable(Variable::FromPose2(0, Pose2())).ok());
  NoiseCalibrationOptions options;
  options.outlier_probability = 0.0;
  auto c = CalibrateNoise(chain, options);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("outlier_probability"), std::string::npos);
  options = NoiseCalibrationOptions();
  options.max_iterations = 0;
  EXPECT_NE(CalibrateNoise(chain, options).status().message().find("max_iterations"),
            std::string::npos);
  // A factor on a missing variable.
  chain.AddFactor(Factor::BetweenPose2(0, 7, Pose2(1, 0, 0), Eigen::Matrix3d::Identity()));
  c = CalibrateNoise(chain, NoiseCalibrationOptions());
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kInvalidGraph);
}

TEST(NoiseCalibration, GraphChi2DofCountsFactorsAgainstFreeVariables) {
  Graph g;
  for (Key k = 0; k < 3; ++k)
    ASSERT_TRUE(g.AddVariable(Variable::FromPose2(k, Pose2(double(k), 0, 0))).ok());
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  g.AddFactor(Factor::BetweenPose2(0, 1, Pose2(1, 0, 0), I));
  g.AddFactor(Factor::BetweenPose2(1, 2, Pose2(1, 0, 0), I));
  g.AddFactor(Factor::BetweenPose2(0, 2, Pose2(2.5, 0, 0), I, FactorRole::kLoopClosure));
  const Chi2Dof d = GraphChi2Dof(g);
  EXPECT_EQ(d.dof, 3.0);  // 9 residuals, poses 1 and 2 free (pose 0 is the gauge).
  EXPECT_NEAR(d.chi2, 0.25, 1e-12);
  EXPECT_NEAR(d.PerDof(), 0.25 / 3, 1e-12);
}

TEST(LogNoise, ScalesOdometryVelocityAndScanNoisePerChannel) {
  SensorLog log;
  OdometryRecord odom;
  odom.time_s = 1;
  odom.covariance << 4, 1, 0, 1, 9, 2, 0, 2, 16;
  VelocityRecord vel;
  vel.time_s = 2;
  vel.dt_s = 1;
  vel.var_v = 0.25;
  vel.var_omega = 0.01;
  ScanRecord scan;
  scan.time_s = 3;
  scan.var_range = 0.04;
  scan.var_bearing = 1e-4;
  scan.observations.push_back({5.0, 0.1, 3, std::nullopt, std::nullopt});
  Observation own{6.0, 0.2, 4, 0.5, Eigen::Matrix2d()};
  *own.covariance << 0.01, 0.001, 0.001, 0.0004;
  scan.observations.push_back(own);
  log.records = {odom, vel, scan};
  LogNoiseScales s;
  s.odometry_x = 2;
  s.odometry_y = 3;
  s.odometry_theta = 0.5;
  s.velocity_v = 2;
  s.velocity_omega = 0.5;
  s.range = 1.5;
  s.bearing = 4;
  auto out = ScaleLogNoise(log, s);
  ASSERT_TRUE(out.ok()) << out.status().ToString();
  const auto& o = std::get<OdometryRecord>(out->records[0]);
  EXPECT_DOUBLE_EQ(o.covariance(0, 0), 16);
  EXPECT_DOUBLE_EQ(o.covariance(0, 1), 6);  // 2·3·1
  EXPECT_DOUBLE_EQ(o.covariance(1, 2), 3);  // 3·0.5·2
  EXPECT_DOUBLE_EQ(o.covariance(2, 2), 4);
  const auto& v = std::get<VelocityRecord>(out->records[1]);
  EXPECT_DOUBLE_EQ(v.var_v, 1.0);
  EXPECT_DOUBLE_EQ(v.var_omega, 0.0025);
  const auto& sc = std::get<ScanRecord>(out->records[2]);
  EXPECT_DOUBLE_EQ(sc.var_range, 0.09);
  EXPECT_DOUBLE_EQ(sc.var_bearing, 16e-4);
  EXPECT_DOUBLE_EQ((*sc.observations[1].covariance)(0, 1), 0.006);  // 1.5·4·0.001
  EXPECT_DOUBLE_EQ((*sc.observations[1].covariance)(1, 1), 0.0064);
  const LogNoiseModel m = DescribeLogNoise(log);
  EXPECT_EQ(m.odom_records, 1u);
  EXPECT_EQ(m.vel_records, 1u);
  EXPECT_EQ(m.observations_with_covariance, 1u);
  EXPECT_DOUBLE_EQ(*m.sigma_v, 0.5);
  // VEL σ is per second: white-noise records (var = q/dt) read back √q.
  SensorLog white;
  for (double dt : {0.01, 0.3, 0.05}) {
    VelocityRecord r;
    r.dt_s = dt;
    r.var_v = 0.0025 / dt;
    r.var_omega = 0.01 / dt;
    white.records.emplace_back(r);
  }
  const LogNoiseModel w = DescribeLogNoise(white);
  EXPECT_NEAR(*w.sigma_v, 0.05, 1e-12);
  EXPECT_NEAR(*w.sigma_omega, 0.1, 1e-12);
  EXPECT_DOUBLE_EQ(m.odom_sigma->z(), 4.0);
  EXPECT_DOUBLE_EQ(*m.sigma_range, 0.2);
  s.bearing = 0.0;
  out = ScaleLogNoise(log, s);
  ASSERT_FALSE(out.ok());
  EXPECT_NE(out.status().message().find("bearing"), std::string::npos);
  s.bearing = std::nan("");
  EXPECT_FALSE(ScaleLogNoise(log, s).ok());
}

TEST(LogNoise, AChannelThatWasNotEstimableKeepsItsNoise) {
  NoiseCalibration c;
  for (std::size_t i = 0; i < c.channels.size(); ++i) {
    c.channels[i].channel = kAll[i];
    c.channels[i].estimable = kAll[i] != NoiseChannel::kRange;
    c.channels[i].scale = 2.0 + double(i);
  }
  LogNoiseScales s = ScalesFromCalibration(c);
  EXPECT_EQ(s.odometry_x, 2.0);
  EXPECT_EQ(s.odometry_theta, 4.0);
  EXPECT_EQ(s.odometry, 5.0);
  EXPECT_EQ(s.velocity_v, 6.0);
  EXPECT_EQ(s.velocity_omega, 7.0);
  EXPECT_EQ(s.range, 1.0);
  EXPECT_EQ(s.bearing, 9.0);
  // Without velocity estimates, VEL records take the x and θ scales, then
  // the odometry's as a whole.
  c.channels[4].estimable = c.channels[5].estimable = false;
  s = ScalesFromCalibration(c);
  EXPECT_EQ(s.velocity_v, 2.0);
  EXPECT_EQ(s.velocity_omega, 4.0);
  c.channels[0].estimable = c.channels[2].estimable = false;
  s = ScalesFromCalibration(c);
  EXPECT_EQ(s.velocity_v, 5.0);
  EXPECT_EQ(s.velocity_omega, 5.0);
}

}  // namespace
}  // namespace fullslam
