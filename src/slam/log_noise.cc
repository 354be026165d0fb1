#include "fullslam/slam/log_noise.h"

#include <cmath>
#include <initializer_list>
#include <map>
#include <string>
#include <type_traits>
#include <variant>

namespace fullslam {

Status LogNoiseScales::Validate() const {
  const std::pair<const char*, double> fields[] = {{"odometry_x", odometry_x},
                                                   {"odometry_y", odometry_y},
                                                   {"odometry_theta", odometry_theta},
                                                   {"odometry", odometry},
                                                   {"velocity_v", velocity_v},
                                                   {"velocity_omega", velocity_omega},
                                                   {"range", range},
                                                   {"bearing", bearing}};
  for (const auto& [name, value] : fields) {
    if (!(value > 0.0 && std::isfinite(value))) {
      return Status::InvalidArgument(std::string("LogNoiseScales::") + name + " = " +
                                     std::to_string(value) + " must be finite and > 0");
    }
  }
  return Status::Ok();
}

LogNoiseScales ScalesFromCalibration(const NoiseCalibration& calibration) {
  auto scale = [&](std::initializer_list<NoiseChannel> channels) {
    for (NoiseChannel c : channels) {
      if (calibration.channel(c).estimable) return calibration.channel(c).scale;
    }
    return 1.0;
  };
  using C = NoiseChannel;
  LogNoiseScales s;
  s.odometry_x = scale({C::kOdometryX});
  s.odometry_y = scale({C::kOdometryY});
  s.odometry_theta = scale({C::kOdometryTheta});
  s.odometry = scale({C::kOdometry});
  s.velocity_v = scale({C::kVelocityV, C::kOdometryX, C::kOdometry});
  s.velocity_omega = scale({C::kVelocityOmega, C::kOdometryTheta, C::kOdometry});
  s.range = scale({C::kRange});
  s.bearing = scale({C::kBearing});
  return s;
}

namespace {

// Running sums of variances for an RMS.
struct Rms {
  double sum = 0.0;
  std::size_t count = 0;
  void Add(double variance) {
    sum += variance;
    ++count;
  }
  std::optional<double> Get() const {
    return count > 0 ? std::optional<double>(std::sqrt(sum / double(count))) : std::nullopt;
  }
};

// Running sums of VEL records' Σ dt² var and Σ dt: the variance the
// records add per second (a white-noise log's density σ²; a per-record
// log's σ² times its mean dt).
struct PerSecond {
  double sum = 0.0, seconds = 0.0;
  void Add(double dt, double variance) {
    sum += dt * dt * variance;
    seconds += dt;
  }
  // 0 when the records span no time.
  double Variance() const { return seconds > 0.0 ? sum / seconds : 0.0; }
};

}  // namespace

LogNoiseModel DescribeLogNoise(const SensorLog& log) {
  LogNoiseModel m;
  Rms range, bearing, odom[3];
  PerSecond v, omega;
  for (const LogRecord& record : log.records) {
    if (const auto* o = std::get_if<OdometryRecord>(&record)) {
      ++m.odom_records;
      for (int i = 0; i < 3; ++i) odom[i].Add(o->covariance(i, i));
    } else if (const auto* vel = std::get_if<VelocityRecord>(&record)) {
      ++m.vel_records;
      v.Add(vel->dt_s, vel->var_v);
      omega.Add(vel->dt_s, vel->var_omega);
    } else if (const auto* scan = std::get_if<ScanRecord>(&record)) {
      ++m.scans;
      range.Add(scan->var_range);
      bearing.Add(scan->var_bearing);
      for (const Observation& obs : scan->observations) {
        m.observations_with_covariance += obs.covariance ? 1 : 0;
      }
    }
  }
  if (v.seconds > 0.0) {
    m.sigma_v = std::sqrt(v.Variance());
    m.sigma_omega = std::sqrt(omega.Variance());
  }
  m.sigma_range = range.Get();
  m.sigma_bearing = bearing.Get();
  if (m.odom_records > 0)
    m.odom_sigma = Eigen::Vector3d(*odom[0].Get(), *odom[1].Get(), *odom[2].Get());
  return m;
}

Result<SensorLog> ScaleLogNoise(const SensorLog& log, const LogNoiseScales& scales) {
  if (Status s = scales.Validate(); !s.ok()) return s;
  const Eigen::Vector3d d_odom =
      scales.odometry *
      Eigen::Vector3d(scales.odometry_x, scales.odometry_y, scales.odometry_theta);
  const Eigen::Vector2d d_scan(scales.range, scales.bearing);
  SensorLog out = log;
  for (LogRecord& record : out.records) {
    if (auto* o = std::get_if<OdometryRecord>(&record)) {
      o->covariance = d_odom.asDiagonal() * o->covariance * d_odom.asDiagonal();
    } else if (auto* vel = std::get_if<VelocityRecord>(&record)) {
      vel->var_v *= scales.velocity_v * scales.velocity_v;
      vel->var_omega *= scales.velocity_omega * scales.velocity_omega;
    } else if (auto* scan = std::get_if<ScanRecord>(&record)) {
      scan->var_range *= scales.range * scales.range;
      scan->var_bearing *= scales.bearing * scales.bearing;
      for (Observation& obs : scan->observations) {
        if (obs.covariance)
          *obs.covariance = d_scan.asDiagonal() * *obs.covariance * d_scan.asDiagonal();
      }
    }
  }
  return out;
}

namespace {

// The motion since the last pose, composed, with its covariance in parts.
struct PendingMotion {
  bool pending = false;
  bool odom = false;  // An ODOM record is in it: no parts.
  Pose2 increment;
  Eigen::Matrix3d Q_v = Eigen::Matrix3d::Zero(), Q_omega = Eigen::Matrix3d::Zero();
  PerSecond var_v, var_omega;  // The VEL records' stated noise, per second.

  void Add(const Pose2& step, const Eigen::Matrix3d& step_v, const Eigen::Matrix3d& step_omega) {
    if (!pending) {
      increment = step;
      Q_v = step_v;
      Q_omega = step_omega;
    } else {
      // Σ ← J_a Σ J_aᵀ + J_b Σ_b J_bᵀ for a ⊕ b, part by part (online_slam.cc).
      Pose2::Jacobian J_a, J_b;
      increment = increment.Compose(step, &J_a, &J_b);
      Q_v = J_a * Q_v * J_a.transpose() + J_b * step_v * J_b.transpose();
      Q_omega = J_a * Q_omega * J_a.transpose() + J_b * step_omega * J_b.transpose();
    }
    pending = true;
  }
};

// Pose k → the index of the odometry factor from k to k + 1.
std::map<Key, std::size_t> OdometryFactors(const Graph& graph) {
  std::map<Key, std::size_t> out;
  for (std::size_t k = 0; k < graph.factors().size(); ++k) {
    const Factor& f = graph.factors()[k];
    if (f.enabled && f.type == FactorType::kBetweenPose2 && f.role == FactorRole::kOdometry &&
        f.keys[1] == f.keys[0] + 1) {
      out.emplace(f.keys[0], k);
    }
  }
  return out;
}

}  // namespace

Result<std::vector<FactorNoiseParts>> VelocityNoiseParts(const SensorLog& log,
                                                         const Graph& graph,
                                                         bool pose_per_motion) {
  const std::map<Key, std::size_t> factor_from = OdometryFactors(graph);
  std::vector<FactorNoiseParts> out;
  PendingMotion motion;
  Key pose = 0;
  auto flush = [&]() -> Status {
    if (!motion.pending) return Status::Ok();
    const auto f = factor_from.find(pose);
    if (f == factor_from.end()) {
      return Status::InvalidArgument("the graph has no odometry factor from pose " +
                                     std::to_string(pose) + " to the next");
    }
    if (!motion.odom) {
      // Stated per second, as DescribeLogNoise states the log.
      out.push_back(
          {f->second,
           {{NoiseChannel::kVelocityV, motion.Q_v, motion.var_v.Variance()},
            {NoiseChannel::kVelocityOmega, motion.Q_omega, motion.var_omega.Variance()}}});
    }
    motion = PendingMotion();
    ++pose;
    return Status::Ok();
  };
  for (const LogRecord& record : log.records) {
    if (const auto* v = std::get_if<VelocityRecord>(&record)) {
      Eigen::Matrix<double, 3, 2> J;
      const Pose2 step = UnicycleIncrement(v->v, v->omega, v->dt_s, &J);
      motion.Add(step,
                 v->var_v * J.col(0) * J.col(0).transpose(),
                 v->var_omega * J.col(1) * J.col(1).transpose());
      motion.var_v.Add(v->dt_s, v->var_v);
      motion.var_omega.Add(v->dt_s, v->var_omega);
    } else if (const auto* o = std::get_if<OdometryRecord>(&record)) {
      motion.Add(o->increment, Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero());
      motion.odom = true;
    } else if (!std::holds_alternative<ScanRecord>(record)) {
      continue;
    }
    if (std::holds_alternative<ScanRecord>(record) || pose_per_motion) {
      if (Status s = flush(); !s.ok()) return s;
    }
  }
  if (Status s = flush(); !s.ok()) return s;
  return out;
}

}  // namespace fullslam
