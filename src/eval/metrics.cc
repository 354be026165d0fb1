#include "fullslam/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <tuple>
#include <utility>

#include <Eigen/Geometry>
#include <boost/math/distributions/chi_squared.hpp>
#include <nlohmann/json.hpp>

namespace fullslam {

TimedPose TimedPose2d(double time_s, double x, double y, double theta_rad) {
  TimedPose p;
  p.time_s = time_s;
  p.translation = Eigen::Vector3d(x, y, 0.0);
  p.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(theta_rad, Eigen::Vector3d::UnitZ()));
  return p;
}

const char* ToString(AlignMode mode) {
  switch (mode) {
    case AlignMode::kNone:
      return "none";
    case AlignMode::kSe2:
      return "se2";
    case AlignMode::kSe3:
      return "se3";
    case AlignMode::kSim3:
      return "sim3";
  }
  return "unknown";
}

Result<AlignMode> AlignModeFromString(const std::string& name) {
  if (name == "none") return AlignMode::kNone;
  if (name == "se2") return AlignMode::kSe2;
  if (name == "se3") return AlignMode::kSe3;
  if (name == "sim3") return AlignMode::kSim3;
  return Status::InvalidArgument("unknown alignment '" + name +
                                 "'; expected one of none, se2, se3, sim3");
}

Result<Alignment> Align(const std::vector<Eigen::Vector3d>& estimate,
                        const std::vector<Eigen::Vector3d>& truth,
                        AlignMode mode) {
  if (estimate.size() != truth.size()) {
    return Status::InvalidArgument(
        "alignment needs paired points: " + std::to_string(estimate.size()) + " vs " +
        std::to_string(truth.size()));
  }
  Alignment a;
  if (mode == AlignMode::kNone) return a;
  const int min_points = mode == AlignMode::kSe2 ? 2 : 3;
  if (static_cast<int>(estimate.size()) < min_points) {
    return Status::InvalidArgument("alignment needs at least " + std::to_string(min_points) +
                                   " paired points, got " + std::to_string(estimate.size()));
  }
  const auto n = static_cast<Eigen::Index>(estimate.size());
  if (mode == AlignMode::kSe2) {
    // Planar points as 3D points with z = 0: the cross-covariance has rank 2
    // = m − 1, for which Umeyama's rotation is unique, and it turns about z.
    Eigen::Matrix3Xd src(3, n), dst(3, n);
    for (Eigen::Index i = 0; i < n; ++i) {
      src.col(i) << estimate[static_cast<std::size_t>(i)].head<2>(), 0.0;
      dst.col(i) << truth[static_cast<std::size_t>(i)].head<2>(), 0.0;
    }
    if (!src.allFinite() || !dst.allFinite()) {
      return Status::InvalidArgument("se2 alignment: a position is not finite");
    }
    const Eigen::Matrix4d T = Eigen::umeyama(src, dst, false);
    a.rotation = T.topLeftCorner<3, 3>();
    a.translation = T.topRightCorner<3, 1>();
    return a;
  }
  Eigen::Matrix3Xd src(3, n), dst(3, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    src.col(i) = estimate[static_cast<std::size_t>(i)];
    dst.col(i) = truth[static_cast<std::size_t>(i)];
  }
  if (!src.allFinite() || !dst.allFinite()) {
    return Status::InvalidArgument(std::string(ToString(mode)) +
                                   " alignment: a position is not finite");
  }
  if (mode == AlignMode::kSim3) {
    // Umeyama's scale is a ratio of spreads: 0/0 (NaN) or x/0 (inf) when a
    // trajectory stands still, and 0 (a singular rotation) when the truth does.
    for (const auto& [points, name] :
         {std::pair{&src, "estimated"}, std::pair{&dst, "ground-truth"}}) {
      const double variance =
          (points->colwise() - points->rowwise().mean()).squaredNorm() / static_cast<double>(n);
      if (!(variance > 0.0)) {
        return Status::InvalidArgument(std::string("sim3 alignment: the ") + name +
                                       " positions do not spread (variance 0); use --align se3");
      }
    }
  }
  const Eigen::Matrix4d T = Eigen::umeyama(src, dst, mode == AlignMode::kSim3);
  a.scale = std::cbrt(T.topLeftCorner<3, 3>().determinant());
  a.rotation = T.topLeftCorner<3, 3>() / a.scale;
  a.translation = T.topRightCorner<3, 1>();
  if (!(a.scale > 0.0) || !std::isfinite(a.scale) || !a.rotation.allFinite() ||
      !a.translation.allFinite()) {
    return Status::InvalidArgument(std::string(ToString(mode)) +
                                   " alignment has no finite solution (scale " +
                                   std::to_string(a.scale) + "); use --align se3");
  }
  return a;
}

ErrorStats Summarize(std::vector<double> errors) {
  ErrorStats s;
  s.count = errors.size();
  if (errors.empty()) return s;
  double sum = 0, sum2 = 0;
  for (double e : errors) {
    sum += e;
    sum2 += e * e;
    s.max = std::max(s.max, e);
  }
  const auto n = static_cast<double>(errors.size());
  s.mean = sum / n;
  s.rmse = std::sqrt(sum2 / n);
  std::sort(errors.begin(), errors.end());
  const std::size_t mid = errors.size() / 2;
  s.median = errors.size() % 2 == 1 ? errors[mid] : 0.5 * (errors[mid - 1] + errors[mid]);
  return s;
}

std::string ErrorStats::ToJson() const {
  const nlohmann::json j = {
      {"count", count}, {"rmse", rmse}, {"mean", mean}, {"median", median}, {"max", max}};
  return j.dump(2);
}

namespace {

// (estimate index, truth index) of each truth sample paired with its
// nearest estimate within `max_dt_s`.
std::vector<std::pair<std::size_t, std::size_t>> PairByTime(
    const std::vector<TimedPosition>& estimate,
    const std::vector<TimedPosition>& truth,
    double max_dt_s) {
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  if (estimate.empty()) return pairs;
  std::size_t j = 0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const double t = truth[i].time_s;
    // Both are in time order: advance to the estimate nearest in time.
    while (j + 1 < estimate.size() &&
           std::abs(estimate[j + 1].time_s - t) <= std::abs(estimate[j].time_s - t)) {
      ++j;
    }
    if (std::abs(estimate[j].time_s - t) <= max_dt_s) pairs.emplace_back(j, i);
  }
  return pairs;
}

}  // namespace

void AssociateByTime(const std::vector<TimedPosition>& estimate,
                     const std::vector<TimedPosition>& truth,
                     double max_dt_s,
                     std::vector<Eigen::Vector3d>* est_out,
                     std::vector<Eigen::Vector3d>* gt_out) {
  est_out->clear();
  gt_out->clear();
  for (const auto& [e, g] : PairByTime(estimate, truth, max_dt_s)) {
    est_out->push_back(estimate[e].position);
    gt_out->push_back(truth[g].position);
  }
}

Result<std::vector<TimedError>> PositionErrorOverTime(const std::vector<TimedPosition>& estimate,
                                                      const std::vector<TimedPosition>& truth,
                                                      AlignMode mode,
                                                      double max_dt_s) {
  const auto pairs = PairByTime(estimate, truth, max_dt_s);
  if (pairs.empty()) return Status::InvalidArgument("no estimate is close in time to the truth");
  std::vector<Eigen::Vector3d> est, gt;
  for (const auto& [e, g] : pairs) {
    est.push_back(estimate[e].position);
    gt.push_back(truth[g].position);
  }
  auto a = Align(est, gt, mode);
  if (!a.ok()) return a.status();
  std::vector<TimedError> out;
  out.reserve(pairs.size());
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    out.push_back({truth[pairs[k].second].time_s, (a->Apply(est[k]) - gt[k]).norm()});
  }
  return out;
}

Result<ErrorStats> AbsoluteTrajectoryError(const std::vector<TimedPosition>& estimate,
                                           const std::vector<TimedPosition>& truth,
                                           AlignMode mode,
                                           double max_dt_s,
                                           Alignment* alignment) {
  std::vector<Eigen::Vector3d> est, gt;
  AssociateByTime(estimate, truth, max_dt_s, &est, &gt);
  if (est.empty()) return Status::InvalidArgument("no estimate is close in time to the truth");
  auto a = Align(est, gt, mode);
  if (!a.ok()) return a.status();
  if (alignment != nullptr) *alignment = *a;
  std::vector<double> errors;
  errors.reserve(est.size());
  for (std::size_t i = 0; i < est.size(); ++i) errors.push_back((a->Apply(est[i]) - gt[i]).norm());
  ErrorStats stats = Summarize(std::move(errors));
  // A NaN would pass every comparison downstream: never report one as a figure.
  if (!std::isfinite(stats.rmse) || !std::isfinite(stats.max)) {
    return Status::InvalidArgument("ATE is not finite: a position is not finite");
  }
  return stats;
}

Result<RpeStats> RelativePoseError(const std::vector<TimedPose>& estimate,
                                   const std::vector<TimedPose>& truth,
                                   int delta,
                                   double max_dt_s) {
  if (delta < 1) return Status::InvalidArgument("RPE delta must be >= 1 frame");
  // Associate by time (each truth pose with its nearest estimate).
  std::vector<std::pair<const TimedPose*, const TimedPose*>> pairs;
  std::size_t j = 0;
  for (const auto& g : truth) {
    if (estimate.empty()) break;
    while (j + 1 < estimate.size() &&
           std::abs(estimate[j + 1].time_s - g.time_s) <= std::abs(estimate[j].time_s - g.time_s)) {
      ++j;
    }
    if (std::abs(estimate[j].time_s - g.time_s) <= max_dt_s) pairs.emplace_back(&estimate[j], &g);
  }
  if (pairs.size() <= static_cast<std::size_t>(delta)) {
    return Status::InvalidArgument("RPE needs more than " + std::to_string(delta) +
                                   " associated poses, got " + std::to_string(pairs.size()));
  }
  std::vector<double> translation, rotation;
  for (std::size_t i = 0; i + static_cast<std::size_t>(delta) < pairs.size(); ++i) {
    const auto& [xi, gi] = pairs[i];
    const auto& [xj, gj] = pairs[i + static_cast<std::size_t>(delta)];
    const Eigen::Quaterniond dq_x = xi->rotation.conjugate() * xj->rotation;
    const Eigen::Vector3d dt_x = xi->rotation.conjugate() * (xj->translation - xi->translation);
    const Eigen::Quaterniond dq_g = gi->rotation.conjugate() * gj->rotation;
    const Eigen::Vector3d dt_g = gi->rotation.conjugate() * (gj->translation - gi->translation);
    const Eigen::Quaterniond q_e = dq_g.conjugate() * dq_x;
    const Eigen::Vector3d t_e = dq_g.conjugate() * (dt_x - dt_g);
    translation.push_back(t_e.norm());
    rotation.push_back(Eigen::AngleAxisd(q_e.normalized()).angle());
  }
  RpeStats out;
  out.translation = Summarize(std::move(translation));
  out.rotation = Summarize(std::move(rotation));
  if (!std::isfinite(out.translation.rmse) || !std::isfinite(out.rotation.rmse)) {
    return Status::InvalidArgument(
        "RPE is not finite: a position or rotation is not finite (a zero quaternion?)");
  }
  return out;
}

std::pair<double, double> ChiSquareBounds(int dof, int runs, double probability) {
  const boost::math::chi_squared chi2(static_cast<double>(dof * runs));
  const double lower = boost::math::quantile(chi2, (1.0 - probability) / 2.0);
  const double upper = boost::math::quantile(chi2, (1.0 + probability) / 2.0);
  return {lower / runs, upper / runs};
}

MonteCarloSummary SummarizeMonteCarlo(const std::vector<std::vector<double>>& series,
                                      int dof,
                                      double probability) {
  MonteCarloSummary out;
  std::size_t steps = 0;
  for (const auto& run : series) steps = std::max(steps, run.size());
  out.average.assign(steps, 0.0);
  out.runs.assign(steps, 0);
  for (const auto& run : series) {
    for (std::size_t k = 0; k < run.size(); ++k) {
      out.average[k] += run[k];
      ++out.runs[k];
    }
  }
  const int total_runs = static_cast<int>(series.size());
  if (total_runs == 0 || steps == 0) return out;
  std::tie(out.lower, out.upper) = ChiSquareBounds(dof, total_runs, probability);
  std::size_t inside = 0;
  double sum = 0;
  for (std::size_t k = 0; k < steps; ++k) {
    out.average[k] /= out.runs[k];
    const auto [lo, hi] = out.runs[k] == total_runs
                              ? std::pair{out.lower, out.upper}
                              : ChiSquareBounds(dof, out.runs[k], probability);
    inside += out.average[k] >= lo && out.average[k] <= hi;
    sum += out.average[k];
  }
  out.fraction_inside = static_cast<double>(inside) / static_cast<double>(steps);
  out.overall_average = sum / static_cast<double>(steps);
  return out;
}

LandmarkErrorStats LandmarkError(const std::vector<Eigen::Vector2d>& estimate,
                                 const std::vector<Eigen::Vector2d>& truth,
                                 const Alignment& alignment,
                                 double max_distance) {
  // Greedy by distance over all pairs: each landmark matched at most once.
  std::vector<std::tuple<double, std::size_t, std::size_t>> pairs;
  for (std::size_t i = 0; i < estimate.size(); ++i) {
    const Eigen::Vector3d p = alignment.Apply(Eigen::Vector3d(estimate[i].x(), estimate[i].y(), 0));
    for (std::size_t j = 0; j < truth.size(); ++j) {
      const double d = (p.head<2>() - truth[j]).norm();
      if (d <= max_distance) pairs.emplace_back(d, i, j);
    }
  }
  std::sort(pairs.begin(), pairs.end());
  std::vector<char> used_e(estimate.size(), 0), used_t(truth.size(), 0);
  std::vector<double> errors;
  for (const auto& [d, i, j] : pairs) {
    if (used_e[i] || used_t[j]) continue;
    used_e[i] = used_t[j] = 1;
    errors.push_back(d);
  }
  LandmarkErrorStats out;
  out.unmatched = estimate.size() - errors.size();
  out.error = Summarize(std::move(errors));
  return out;
}

}  // namespace fullslam
