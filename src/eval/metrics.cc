#include "fullslam/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <tuple>
#include <utility>

#include <Eigen/Cholesky>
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

double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const double rank = std::clamp(q, 0.0, 1.0) * static_cast<double>(values.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(rank));
  const std::size_t hi = std::min(lo + 1, values.size() - 1);
  return values[lo] + (rank - static_cast<double>(lo)) * (values[hi] - values[lo]);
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
  s.p90 = Quantile(std::move(errors), 0.9);
  return s;
}

std::string ErrorStats::ToJson() const {
  const nlohmann::json j = {{"count", count},
                            {"rmse", rmse},
                            {"mean", mean},
                            {"median", median},
                            {"p90", p90},
                            {"max", max}};
  return j.dump(2);
}

Status PairingOptions::Validate() const {
  if (!(max_dt_s >= 0.0) || !std::isfinite(max_dt_s)) {
    return Status::InvalidArgument("pairing: max_dt_s must be finite and >= 0, got " +
                                   std::to_string(max_dt_s));
  }
  if (!(max_gap_s >= 0.0) || !std::isfinite(max_gap_s)) {
    return Status::InvalidArgument("pairing: max_gap_s must be finite and >= 0, got " +
                                   std::to_string(max_gap_s));
  }
  return Status::Ok();
}

namespace {

// Finite and never going backwards: what PairByTime's walk relies on.
Status CheckTimes(const std::vector<double>& times, const char* name) {
  for (std::size_t i = 0; i < times.size(); ++i) {
    if (!std::isfinite(times[i])) {
      return Status::InvalidArgument(std::string(name) + " sample " + std::to_string(i) +
                                     ": time is not finite");
    }
    if (i > 0 && times[i] < times[i - 1]) {
      return Status::InvalidArgument(std::string(name) + " sample " + std::to_string(i) +
                                     ": time goes backwards");
    }
  }
  return Status::Ok();
}

template <typename Sample>
std::vector<double> Times(const std::vector<Sample>& samples) {
  std::vector<double> times;
  times.reserve(samples.size());
  for (const auto& x : samples) times.push_back(x.time_s);
  return times;
}

}  // namespace

Result<std::vector<TimePair>> PairByTime(const std::vector<double>& estimate_times,
                                         const std::vector<double>& reference_times,
                                         const PairingOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  if (Status s = CheckTimes(estimate_times, "estimate"); !s.ok()) return s;
  if (Status s = CheckTimes(reference_times, "reference"); !s.ok()) return s;
  std::vector<TimePair> pairs;
  const std::vector<double>& e = estimate_times;
  if (e.empty()) return pairs;
  std::size_t j = 0;  // The first estimate sample later than t (e.size(): none).
  for (std::size_t i = 0; i < reference_times.size(); ++i) {
    const double t = reference_times[i];
    while (j < e.size() && e[j] <= t) ++j;
    // Rule 1: the nearest of e[j − 1] (≤ t, the last of equal times) and
    // e[j] (> t); a tie goes to the later.
    std::optional<std::size_t> nearest;
    if (j < e.size() && e[j] - t <= options.max_dt_s) nearest = j;
    if (j > 0 && t - e[j - 1] <= options.max_dt_s && (!nearest || t - e[j - 1] < e[j] - t)) {
      nearest = j - 1;
    }
    if (nearest) {
      pairs.push_back({i, *nearest, *nearest, 0.0});
    } else if (j > 0 && j < e.size() && e[j] - e[j - 1] <= options.max_gap_s) {
      // Rule 2: e[j − 1] < t < e[j] (rule 1 took t == e[j − 1]).
      pairs.push_back({i, j - 1, j, (t - e[j - 1]) / (e[j] - e[j - 1])});
    }
  }
  return pairs;
}

Result<PairedPositions> PairPositions(const std::vector<TimedPosition>& estimate,
                                      const std::vector<TimedPosition>& reference,
                                      const PairingOptions& options) {
  auto pairs = PairByTime(Times(estimate), Times(reference), options);
  if (!pairs.ok()) return pairs.status();
  PairedPositions out;
  out.times.reserve(pairs->size());
  out.estimate.reserve(pairs->size());
  out.reference.reserve(pairs->size());
  for (const TimePair& p : *pairs) {
    const Eigen::Vector3d& a = estimate[p.before].position;
    const Eigen::Vector3d& b = estimate[p.after].position;
    out.times.push_back(reference[p.reference].time_s);
    out.estimate.push_back(p.weight == 0.0 ? a : Eigen::Vector3d(a + p.weight * (b - a)));
    out.reference.push_back(reference[p.reference].position);
  }
  out.unpaired = reference.size() - pairs->size();
  return out;
}

namespace {

// ‖A(x_i) − g_i‖ of every pair.
std::vector<double> Residuals(const std::vector<Eigen::Vector3d>& estimate,
                              const std::vector<Eigen::Vector3d>& reference,
                              const Alignment& a) {
  std::vector<double> e;
  e.reserve(estimate.size());
  for (std::size_t i = 0; i < estimate.size(); ++i) {
    e.push_back((a.Apply(estimate[i]) - reference[i]).norm());
  }
  return e;
}

// The pairs whose flag is set.
void Select(const std::vector<Eigen::Vector3d>& points,
            const std::vector<char>& keep,
            std::vector<Eigen::Vector3d>* out) {
  out->clear();
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (keep[i] != 0) out->push_back(points[i]);
  }
}

// Why nothing paired: the spans and the tolerances.
Status NoPairs(const std::vector<TimedPosition>& estimate,
               const std::vector<TimedPosition>& reference,
               const PairingOptions& o) {
  auto span = [](const std::vector<TimedPosition>& x) {
    return x.empty() ? std::string("no samples")
                     : std::to_string(x.size()) + " samples, " + std::to_string(x.front().time_s) +
                           " to " + std::to_string(x.back().time_s) + " s";
  };
  return Status::InvalidArgument(
      "no reference sample pairs with the estimate in time (estimate: " + span(estimate) +
      "; reference: " + span(reference) + "; max_dt " + std::to_string(o.max_dt_s) +
      " s, max_gap " + std::to_string(o.max_gap_s) + " s)");
}

bool AllFinite(const std::vector<Eigen::Vector3d>& points) {
  return std::all_of(
      points.begin(), points.end(), [](const Eigen::Vector3d& p) { return p.allFinite(); });
}

int MinPoints(AlignMode mode) {
  switch (mode) {
    case AlignMode::kNone:
      return 1;
    case AlignMode::kSe2:
      return 2;
    default:
      return 3;
  }
}

std::string RuleText(const RejectionOptions& o) {
  char buffer[200];
  std::snprintf(buffer,
                sizeof(buffer),
                "reject e > median(e) + %g * max(1.4826 * MAD(e), %g m); refit on the rest until "
                "the kept set repeats (at most %d refits)",
                o.k,
                o.min_sigma,
                o.max_rounds);
  return buffer;
}

}  // namespace

Status RejectionOptions::Validate() const {
  if (!(k > 0.0) || !std::isfinite(k)) {
    return Status::InvalidArgument("blunder rejection: k must be finite and > 0, got " +
                                   std::to_string(k));
  }
  if (max_rounds < 1) {
    return Status::InvalidArgument("blunder rejection: max_rounds must be >= 1, got " +
                                   std::to_string(max_rounds));
  }
  if (!(min_sigma > 0.0) || !std::isfinite(min_sigma)) {
    return Status::InvalidArgument("blunder rejection: min_sigma must be finite and > 0");
  }
  return Status::Ok();
}

Result<RobustAte> RejectBlunders(const std::vector<Eigen::Vector3d>& estimate,
                                 const std::vector<Eigen::Vector3d>& reference,
                                 AlignMode mode,
                                 const RejectionOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  auto fit = Align(estimate, reference, mode);  // Checks sizes, counts and finiteness.
  if (!fit.ok()) return fit.status();
  if (estimate.empty()) return Status::InvalidArgument("blunder rejection: no paired points");
  if (!AllFinite(estimate) || !AllFinite(reference)) {
    return Status::InvalidArgument("blunder rejection: a position is not finite");
  }
  RobustAte out;
  out.rule = RuleText(options);
  out.alignment = *fit;
  // `keep` is the set `out.alignment` was fitted on (at first every pair).
  std::vector<char> keep(estimate.size(), 1);
  std::vector<Eigen::Vector3d> kept_est, kept_ref;
  for (int round = 0;; ++round) {
    const std::vector<double> e = Residuals(estimate, reference, out.alignment);
    const double median = Quantile(e, 0.5);
    std::vector<double> deviation;
    deviation.reserve(e.size());
    for (double x : e) deviation.push_back(std::abs(x - median));
    const double sigma = std::max(1.4826 * Quantile(std::move(deviation), 0.5), options.min_sigma);
    out.threshold = median + options.k * sigma;
    if (!std::isfinite(out.threshold)) {
      return Status::InvalidArgument("robust ATE: a residual is not finite");
    }
    std::vector<char> next(e.size(), 0);
    int kept = 0;
    for (std::size_t i = 0; i < e.size(); ++i) {
      if (e[i] <= out.threshold) next[i] = 1, ++kept;
    }
    if (next == keep) {
      out.converged = true;
      break;
    }
    if (round == options.max_rounds || kept < MinPoints(mode)) break;
    Select(estimate, next, &kept_est);
    Select(reference, next, &kept_ref);
    auto refit = Align(kept_est, kept_ref, mode);
    if (!refit.ok()) break;  // Stay with the last fit and its set.
    keep = std::move(next);
    out.alignment = *refit;
    out.rounds = round + 1;
  }
  // The figures of the kept samples under the alignment fitted on them.
  const std::vector<double> e = Residuals(estimate, reference, out.alignment);
  std::vector<double> kept_errors;
  for (std::size_t i = 0; i < e.size(); ++i) {
    if (keep[i] != 0) kept_errors.push_back(e[i]);
  }
  out.rejected = e.size() - kept_errors.size();
  out.kept = Summarize(std::move(kept_errors));
  if (!std::isfinite(out.kept.rmse) || !std::isfinite(out.kept.max)) {
    return Status::InvalidArgument("robust ATE is not finite: a position is not finite");
  }
  return out;
}

std::string RobustAte::ToJson() const {
  nlohmann::json j = nlohmann::json::parse(kept.ToJson());
  j["rejected"] = rejected;
  j["threshold"] = threshold;
  j["rounds"] = rounds;
  j["converged"] = converged;
  j["rule"] = rule;
  return j.dump(2);
}

std::string AteStats::ToJson() const {
  nlohmann::json j = nlohmann::json::parse(ErrorStats::ToJson());
  j["unpaired"] = unpaired;
  j["robust"] = robust ? nlohmann::json::parse(robust->ToJson()) : nlohmann::json();
  return j.dump(2);
}

Result<std::vector<TimedError>> PositionErrorOverTime(const std::vector<TimedPosition>& estimate,
                                                      const std::vector<TimedPosition>& truth,
                                                      AlignMode mode,
                                                      const PairingOptions& pairing) {
  auto paired = PairPositions(estimate, truth, pairing);
  if (!paired.ok()) return paired.status();
  if (paired->times.empty()) return NoPairs(estimate, truth, pairing);
  auto a = Align(paired->estimate, paired->reference, mode);
  if (!a.ok()) return a.status();
  std::vector<TimedError> out;
  out.reserve(paired->times.size());
  for (std::size_t k = 0; k < paired->times.size(); ++k) {
    out.push_back(
        {paired->times[k], (a->Apply(paired->estimate[k]) - paired->reference[k]).norm()});
  }
  return out;
}

Result<AteStats> AbsoluteTrajectoryError(const std::vector<TimedPosition>& estimate,
                                         const std::vector<TimedPosition>& reference,
                                         const AteOptions& options,
                                         Alignment* alignment) {
  auto paired = PairPositions(estimate, reference, options.pairing);
  if (!paired.ok()) return paired.status();
  if (paired->times.empty()) return NoPairs(estimate, reference, options.pairing);
  // Sorting a NaN (for the median) is undefined: refuse one before any figure.
  if (!AllFinite(paired->estimate) || !AllFinite(paired->reference)) {
    return Status::InvalidArgument("ATE is not finite: a position is not finite");
  }
  auto a = Align(paired->estimate, paired->reference, options.align);
  if (!a.ok()) return a.status();
  AteStats stats;
  static_cast<ErrorStats&>(stats) = Summarize(Residuals(paired->estimate, paired->reference, *a));
  stats.unpaired = paired->unpaired;
  // A NaN would pass every comparison downstream: never report one as a figure.
  if (!std::isfinite(stats.rmse) || !std::isfinite(stats.max)) {
    return Status::InvalidArgument("ATE is not finite: a position is too large");
  }
  if (options.rejection) {
    auto robust =
        RejectBlunders(paired->estimate, paired->reference, options.align, *options.rejection);
    if (!robust.ok()) return robust.status();
    stats.robust = std::move(robust).value();
  }
  if (alignment != nullptr) *alignment = *a;
  return stats;
}

namespace {

// The estimate's pose at a pair: rule 1 the sample, rule 2 the translation
// interpolated linearly and the rotation by slerp.
TimedPose PoseAt(const std::vector<TimedPose>& estimate, const TimePair& p) {
  const TimedPose& a = estimate[p.before];
  if (p.weight == 0.0) return a;
  const TimedPose& b = estimate[p.after];
  TimedPose x;
  x.time_s = a.time_s + p.weight * (b.time_s - a.time_s);
  x.translation = a.translation + p.weight * (b.translation - a.translation);
  x.rotation = a.rotation.slerp(p.weight, b.rotation);
  return x;
}

}  // namespace

Result<RpeStats> RelativePoseError(const std::vector<TimedPose>& estimate,
                                   const std::vector<TimedPose>& truth,
                                   int delta,
                                   const PairingOptions& pairing) {
  if (delta < 1) return Status::InvalidArgument("RPE delta must be >= 1 frame");
  auto paired = PairByTime(Times(estimate), Times(truth), pairing);
  if (!paired.ok()) return paired.status();
  std::vector<std::pair<TimedPose, const TimedPose*>> pairs;
  pairs.reserve(paired->size());
  for (const TimePair& p : *paired) pairs.emplace_back(PoseAt(estimate, p), &truth[p.reference]);
  if (pairs.size() <= static_cast<std::size_t>(delta)) {
    return Status::InvalidArgument("RPE needs more than " + std::to_string(delta) +
                                   " associated poses, got " + std::to_string(pairs.size()));
  }
  std::vector<double> translation, rotation;
  for (std::size_t i = 0; i + static_cast<std::size_t>(delta) < pairs.size(); ++i) {
    const auto& [xi, gi] = pairs[i];
    const auto& [xj, gj] = pairs[i + static_cast<std::size_t>(delta)];
    const Eigen::Quaterniond dq_x = xi.rotation.conjugate() * xj.rotation;
    const Eigen::Vector3d dt_x = xi.rotation.conjugate() * (xj.translation - xi.translation);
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

double Nees(const Eigen::VectorXd& error, const Eigen::MatrixXd& covariance) {
  const Eigen::LLT<Eigen::MatrixXd> llt(covariance);
  if (llt.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
  return error.dot(llt.solve(error));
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
