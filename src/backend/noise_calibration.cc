#include "fullslam/backend/noise_calibration.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <unordered_set>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <boost/math/distributions/chi_squared.hpp>

#include "backend/variance_components.h"
#include "fullslam/backend/mapper.h"
#include "fullslam/graph/factor_errors.h"

namespace fullslam {

const char* ToString(NoiseChannel channel) {
  switch (channel) {
    case NoiseChannel::kOdometryX:
      return "odometry_x";
    case NoiseChannel::kOdometryY:
      return "odometry_y";
    case NoiseChannel::kOdometryTheta:
      return "odometry_theta";
    case NoiseChannel::kOdometry:
      return "odometry";
    case NoiseChannel::kVelocityV:
      return "velocity_v";
    case NoiseChannel::kVelocityOmega:
      return "velocity_omega";
    case NoiseChannel::kRange:
      return "range";
    case NoiseChannel::kBearing:
      return "bearing";
  }
  return "?";
}

const char* UnitOf(NoiseChannel channel) {
  switch (channel) {
    case NoiseChannel::kOdometryTheta:
    case NoiseChannel::kBearing:
      return "rad";
    case NoiseChannel::kVelocityV:
      return "m/s";
    case NoiseChannel::kVelocityOmega:
      return "rad/s";
    case NoiseChannel::kOdometry:
      return "stated";
    default:
      return "m";
  }
}

Status NoiseCalibrationOptions::Validate() const {
  struct Rule {
    bool ok;
    const char* name;
    double value;
    const char* rule;
  };
  const Rule rules[] = {
      {max_iterations >= 1, "max_iterations", double(max_iterations), "must be >= 1"},
      {tolerance > 0.0 && std::isfinite(tolerance), "tolerance", tolerance, "must be > 0"},
      {confidence > 0.0 && confidence < 1.0, "confidence", confidence, "must be in (0, 1)"},
      {outlier_probability > 0.0 && outlier_probability <= 1.0,
       "outlier_probability",
       outlier_probability,
       "must be in (0, 1]"},
      {interval_probes >= 0, "interval_probes", double(interval_probes), "must be >= 0"},
      {min_correlation_eigenvalue >= 0.0 && min_correlation_eigenvalue < 1.0,
       "min_correlation_eigenvalue",
       min_correlation_eigenvalue,
       "must be in [0, 1)"},
      {min_samples >= 1, "min_samples", double(min_samples), "must be >= 1"},
      {min_redundancy > 0.0 && std::isfinite(min_redundancy),
       "min_redundancy",
       min_redundancy,
       "must be finite and > 0"},
  };
  for (const Rule& r : rules) {
    if (!r.ok) {
      char text[160];
      std::snprintf(
          text, sizeof text, "NoiseCalibrationOptions::%s = %.17g %s", r.name, r.value, r.rule);
      return Status::InvalidArgument(text);
    }
  }
  return solver.Validate();
}

Chi2Dof GraphChi2Dof(const Graph& graph) {
  Chi2Dof out;
  out.chi2 = TotalChi2(graph);
  std::unordered_set<Key> touched;
  for (const Factor& f : graph.factors()) {
    if (!f.enabled) continue;
    out.dof += f.dim;
    for (int slot = 0; slot < f.num_keys(); ++slot) touched.insert(f.key(slot));
  }
  const std::vector<Key> gauge_list = ChooseGauge(graph, {});
  const std::unordered_set<Key> gauge(gauge_list.begin(), gauge_list.end());
  for (Key id : touched) {
    const Variable* v = graph.FindVariable(id);
    if (v != nullptr && !v->fixed && gauge.count(id) == 0) out.dof -= TangentSize(v->type);
  }
  return out;
}

namespace {

using Clock = std::chrono::steady_clock;
using Scales = std::array<double, kNumNoiseChannels>;  // σ ratios per channel.
constexpr double kInfinity = std::numeric_limits<double>::infinity();
constexpr double kMedianChi2One = 0.454936423119572714;  // The median of χ²₁.
constexpr double kMaxVarianceStep = 1e4;                 // Per iteration, either way.
constexpr double kRankTolerance = 1e-6;                  // Of a correlation-scaled Σ̃_e.

double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

// An estimated factor: its index, kind, stated noise and how it scales.
struct Target {
  std::size_t factor = 0;
  bool odometry = true;  // SE2 odometry or range–bearing.
  int dim = 3;
  Eigen::MatrixXd information;  // Stated Ω (dim × dim).
  Eigen::MatrixXd covariance;   // Stated Σ = Ω⁻¹.
  // Components (Σ ← D Σ D): the channel of each component. Parts
  // (Σ ← fixed + Σ s_j² Q_j): the channel, Q and stated variance of each.
  bool by_parts = false;
  std::vector<int> channel;
  std::vector<Eigen::MatrixXd> part;
  std::vector<double> stated_variance;
  Eigen::MatrixXd fixed;  // Σ − Σ Q_j.

  std::size_t terms() const { return channel.size(); }
};

Target ComponentTarget(std::size_t k, const Factor& f, bool odometry) {
  Target t;
  t.factor = k;
  t.odometry = odometry;
  t.dim = odometry ? 3 : 2;
  t.information = f.Information();
  t.covariance = t.information.inverse();
  const int first = static_cast<int>(odometry ? NoiseChannel::kOdometryX : NoiseChannel::kRange);
  for (int i = 0; i < t.dim; ++i) {
    t.channel.push_back(first + i);
    t.stated_variance.push_back(t.covariance(i, i));
  }
  return t;
}

// `target` (an odometry component target) split into `parts`, or the
// error that names what is wrong with them.
Status SplitIntoParts(const FactorNoiseParts& parts, Target* target) {
  const std::string name = "noise parts of factor " + std::to_string(parts.factor);
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  target->channel.clear();
  target->stated_variance.clear();
  for (const NoisePart& p : parts.parts) {
    const Eigen::Matrix3d& Q = p.covariance;
    if (!Q.allFinite() || !(Q - Q.transpose()).isZero(1e-12 * (1.0 + Q.norm())) ||
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(Q).eigenvalues().minCoeff() <
            -1e-12 * (1.0 + Q.norm()) ||
        !(p.stated_variance >= 0.0) || !std::isfinite(p.stated_variance)) {
      return Status::InvalidArgument(name + ": a " + ToString(p.channel) +
                                     " part is not a finite symmetric PSD covariance with a "
                                     "finite stated variance >= 0");
    }
    sum += Q;
    target->channel.push_back(static_cast<int>(p.channel));
    target->part.emplace_back(Q);
    target->stated_variance.push_back(p.stated_variance);
  }
  target->fixed = target->covariance - sum;
  const double tolerance = 1e-9 + 1e-6 * target->covariance.norm();
  if (parts.parts.empty() ||
      Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(target->fixed).eigenvalues().minCoeff() <
          -tolerance ||
      target->fixed.norm() > tolerance) {
    return Status::InvalidArgument(name + ": they do not add up to the factor's covariance");
  }
  target->by_parts = true;
  return Status::Ok();
}

// Whether most odometry component targets have a nearly singular
// correlation matrix; if so they become one part each, of the whole
// covariance (channel kOdometry).
void MaybeScaleOdometryAsAWhole(double min_eigenvalue,
                                std::vector<Target>* targets,
                                std::vector<std::string>* notes) {
  std::vector<double> smallest;
  for (const Target& t : *targets) {
    if (!t.odometry || t.by_parts) continue;
    const Eigen::VectorXd d = t.covariance.diagonal().cwiseSqrt().cwiseInverse();
    const Eigen::MatrixXd C = d.asDiagonal() * t.covariance * d.asDiagonal();
    smallest.push_back(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(C).eigenvalues()[0]);
  }
  if (smallest.empty()) return;
  const auto middle = smallest.begin() + static_cast<std::ptrdiff_t>(smallest.size() / 2);
  std::nth_element(smallest.begin(), middle, smallest.end());
  if (!(*middle < min_eigenvalue)) return;
  for (Target& t : *targets) {
    if (!t.odometry || t.by_parts) continue;
    t.by_parts = true;
    t.channel = {static_cast<int>(NoiseChannel::kOdometry)};
    t.part = {t.covariance};
    t.stated_variance = {1.0};
    t.fixed = Eigen::MatrixXd::Zero(t.dim, t.dim);
  }
  char text[200];
  std::snprintf(text,
                sizeof text,
                "odometry scaled as a whole: its covariances are nearly singular (median "
                "smallest correlation eigenvalue %.3g)",
                *middle);
  notes->push_back(text);
}

Result<std::vector<Target>> CollectTargets(const Graph& graph,
                                           const std::vector<FactorNoiseParts>& parts,
                                           const NoiseCalibrationOptions& options,
                                           std::vector<std::string>* notes) {
  std::vector<Target> targets;
  std::vector<int> target_of(graph.factors().size(), -1);
  for (std::size_t k = 0; k < graph.factors().size(); ++k) {
    const Factor& f = graph.factors()[k];
    if (!f.enabled) continue;
    const bool odometry = f.type == FactorType::kBetweenPose2 && f.role == FactorRole::kOdometry;
    if (!odometry && f.type != FactorType::kRangeBearing2) continue;
    target_of[k] = odometry ? static_cast<int>(targets.size()) : -1;
    targets.push_back(ComponentTarget(k, f, odometry));
  }
  for (const FactorNoiseParts& p : parts) {
    if (p.factor >= target_of.size() || target_of[p.factor] < 0) {
      return Status::InvalidArgument("noise parts name factor " + std::to_string(p.factor) +
                                     ", which is not an enabled SE2 odometry factor");
    }
    Target& t = targets[static_cast<std::size_t>(target_of[p.factor])];
    if (t.by_parts) {
      return Status::InvalidArgument("noise parts name factor " + std::to_string(p.factor) +
                                     " twice");
    }
    if (Status s = SplitIntoParts(p, &t); !s.ok()) return s;
  }
  MaybeScaleOdometryAsAWhole(options.min_correlation_eigenvalue, &targets, notes);
  return targets;
}

double Scale(const Scales& scales, int channel) {
  return scales[static_cast<std::size_t>(channel)];
}

// Σ at the given scales.
Eigen::MatrixXd CurrentCovariance(const Target& t, const Scales& scales) {
  if (t.by_parts) {
    Eigen::MatrixXd sigma = t.fixed;
    for (std::size_t j = 0; j < t.terms(); ++j) {
      const double s = Scale(scales, t.channel[j]);
      sigma += s * s * t.part[j];
    }
    return sigma;
  }
  Eigen::VectorXd d(t.dim);
  for (int i = 0; i < t.dim; ++i) d[i] = Scale(scales, t.channel[static_cast<std::size_t>(i)]);
  return d.asDiagonal() * t.covariance * d.asDiagonal();
}

// G_j = ∂Σ/∂(log v) of each term at Σ (see the header).
std::vector<Eigen::MatrixXd> Derivatives(const Target& t,
                                         const Scales& scales,
                                         const Eigen::MatrixXd& sigma) {
  std::vector<Eigen::MatrixXd> G;
  for (std::size_t j = 0; j < t.terms(); ++j) {
    if (t.by_parts) {
      const double s = Scale(scales, t.channel[j]);
      G.emplace_back(s * s * t.part[j]);
      continue;
    }
    Eigen::MatrixXd E = Eigen::MatrixXd::Zero(t.dim, t.dim);
    E(static_cast<Eigen::Index>(j), static_cast<Eigen::Index>(j)) = 1.0;
    G.emplace_back(0.5 * (E * sigma + sigma * E));
  }
  return G;
}

// `work` with every target at the given scales, no kernel on them, and the
// sightings in `left_out` disabled.
Graph ScaledCopy(const Graph& work,
                 const std::vector<Target>& targets,
                 const Scales& scales,
                 const std::vector<char>& left_out) {
  Graph copy = work;
  for (std::size_t k = 0; k < targets.size(); ++k) {
    const Target& t = targets[k];
    Factor& f = copy.mutable_factors()[t.factor];
    const Eigen::MatrixXd sigma = CurrentCovariance(t, scales);
    Eigen::MatrixXd omega = sigma.inverse();
    f.information.topLeftCorner(t.dim, t.dim) = 0.5 * (omega + omega.transpose());
    f.robust = RobustLoss{};
    f.enabled = !(left_out[k] != 0 && !t.odometry);
  }
  return copy;
}

// The error of a target at the graph's values and its Jacobian in the
// tangents of its two variables, side by side.
Eigen::VectorXd TargetError(const Factor& f, const Graph& graph, Eigen::MatrixXd* J) {
  const Variable& a = graph.variable(f.keys[0]);
  const Variable& b = graph.variable(f.keys[1]);
  const auto& m = f.measurement;
  if (f.type == FactorType::kBetweenPose2) {
    Eigen::Matrix3d J_i, J_j;
    const Eigen::Vector3d e =
        BetweenPose2Error(a.AsPose2(), b.AsPose2(), Pose2(m[0], m[1], m[2]), &J_i, &J_j);
    J->resize(3, 6);
    *J << J_i, J_j;
    return e;
  }
  Eigen::Matrix<double, 2, 3> J_x;
  Eigen::Matrix2d J_l;
  const Eigen::Vector2d e =
      RangeBearingError(a.AsPose2(), b.AsPoint2(), Eigen::Vector2d(m[0], m[1]), &J_x, &J_l);
  J->resize(2, 5);
  *J << J_x, J_l;
  return e;
}

// What one evaluation found for one target.
struct Residual {
  Eigen::VectorXd whitened;         // ẽ_i = e_i / σ_i at the current noise.
  Eigen::MatrixXd test_covariance;  // Σ̃_e (in the solve) or Σ̃ + P (left out).
  bool testable = false;            // False: no covariance (its landmark has no other sighting).
  // Per term: eᵀ W G W e, tr(W Σ_e W G) (0 for a target left out), G.
  std::vector<double> chi2, redundancy;
  std::vector<Eigen::MatrixXd> derivative;
};

// Per target: its joint marginal (empty when its variables are not in
// the solve), or none at all when `share` (the global redundancy share) is
// used instead.
struct TargetCovariances {
  std::vector<Eigen::MatrixXd> per_target;
  std::optional<double> share;
};

Residual Evaluate(const Target& t,
                  const Graph& solved,
                  const Scales& scales,
                  bool in_solve,
                  const TargetCovariances& marginals,
                  std::size_t k) {
  Residual r;
  Eigen::MatrixXd J;
  const Eigen::VectorXd e = TargetError(solved.factors()[t.factor], solved, &J);
  const Eigen::MatrixXd sigma = CurrentCovariance(t, scales);
  const Eigen::MatrixXd W = sigma.inverse();
  const Eigen::VectorXd inverse_sigma = sigma.diagonal().cwiseSqrt().cwiseInverse();
  r.whitened = e.cwiseProduct(inverse_sigma);
  Eigen::MatrixXd P;  // J Σ_x Jᵀ, or share-based.
  if (marginals.share) {
    P = (1.0 - *marginals.share) * sigma;
  } else if (marginals.per_target[k].size() > 0) {
    P = J * marginals.per_target[k] * J.transpose();
  }
  r.testable = P.size() > 0;
  const Eigen::MatrixXd residual_covariance =
      in_solve && r.testable ? Eigen::MatrixXd(sigma - P) : Eigen::MatrixXd();
  if (r.testable) {
    const Eigen::MatrixXd C = in_solve ? Eigen::MatrixXd(sigma - P) : Eigen::MatrixXd(sigma + P);
    r.test_covariance = inverse_sigma.asDiagonal() * C * inverse_sigma.asDiagonal();
  }
  r.derivative = Derivatives(t, scales, sigma);
  const Eigen::VectorXd We = W * e;
  for (const Eigen::MatrixXd& G : r.derivative) {
    r.chi2.push_back(We.dot(G * We));
    // A component's: (W Σ_e)_ii = 1 − (J Σ_x Jᵀ W)_ii.
    r.redundancy.push_back(
        residual_covariance.size() > 0 ? (W * residual_covariance * W * G).trace() : 0.0);
  }
  return r;
}

// Baarda's statistic ẽᵀ C⁺ ẽ on C's numerical rank (0: nothing to test).
std::pair<double, int> TestStatistic(const Eigen::VectorXd& whitened, const Eigen::MatrixXd& C) {
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(C);
  double t = 0.0;
  int rank = 0;
  for (Eigen::Index j = 0; j < C.rows(); ++j) {
    const double lambda = eig.eigenvalues()[j];
    if (!(lambda > kRankTolerance)) continue;
    const double projection = eig.eigenvectors().col(j).dot(whitened);
    t += projection * projection / lambda;
    ++rank;
  }
  return {t, rank};
}

// Per rank d of a test (1 … 3): the bound q = χ²_d⁻¹(p), and the truncation
// factor κ = E[χ²_d | χ²_d ≤ q] / d = F_{d+2}(q) / F_d(q) (1 without a test).
struct TestBounds {
  explicit TestBounds(double probability) {
    for (std::size_t d = 1; d <= 3; ++d) {
      if (probability >= 1.0) continue;
      bound[d] = boost::math::quantile(boost::math::chi_squared(double(d)), probability);
      kappa[d] = boost::math::cdf(boost::math::chi_squared(double(d + 2)), bound[d]) / probability;
    }
  }
  std::array<double, 4> bound{kInfinity, kInfinity, kInfinity, kInfinity};
  std::array<double, 4> kappa{1.0, 1.0, 1.0, 1.0};
};

// The χ² test of each target (its rank: 0 untested), with ẽ divided per
// component by √test_ratio of its channel (components) or by the largest
// of its parts' (parts). A `frozen` target fails whatever its
// statistic, and so does one without a covariance (left out with its
// landmark).
struct Verdicts {
  std::vector<char> fails;
  std::vector<int> rank;
};

Verdicts Test(const std::vector<Target>& targets,
              const std::vector<Residual>& residuals,
              const Scales& test_ratio,
              const TestBounds& bounds,
              const std::vector<char>& frozen) {
  Verdicts v;
  v.fails.assign(targets.size(), 0);
  v.rank.assign(targets.size(), 0);
  for (std::size_t k = 0; k < targets.size(); ++k) {
    const Target& t = targets[k];
    const Residual& r = residuals[k];
    if (!r.testable || frozen[k] != 0) {
      v.fails[k] = 1;
      continue;
    }
    Eigen::VectorXd ratio(t.dim);
    double largest = 0.0;  // Of a target by parts: its parts' largest.
    for (int channel : t.channel) largest = std::max(largest, Scale(test_ratio, channel));
    for (int i = 0; i < t.dim; ++i) {
      ratio[i] = t.by_parts ? largest : Scale(test_ratio, t.channel[static_cast<std::size_t>(i)]);
    }
    const auto [stat, rank] =
        TestStatistic(r.whitened.cwiseQuotient(ratio.cwiseSqrt()), r.test_covariance);
    v.rank[k] = rank;
    v.fails[k] = stat > bounds.bound[static_cast<std::size_t>(rank)] ? 1 : 0;
  }
  return v;
}

// A term's squared normalised residual and its expectation: ẽ_i² and
// (Σ_e)_ii / Σ_ii for a component, χ² and r for a part.
std::pair<double, double> TermMoment(const Target& t, const Residual& r, std::size_t j) {
  if (t.by_parts) return {r.chi2[j], r.redundancy[j]};
  const auto i = static_cast<Eigen::Index>(j);
  return {r.whitened[i] * r.whitened[i], r.test_covariance(i, i)};
}

// The robust first-iteration variance ratio per channel: the median of the
// per-term ratios (TermMoment, expectation ≥ 0.1) over χ²₁'s median.
Scales RobustRatios(const std::vector<Target>& targets,
                    const std::vector<Residual>& residuals,
                    const std::vector<char>& in_solve) {
  std::array<std::vector<double>, kNumNoiseChannels> values;
  for (std::size_t k = 0; k < targets.size(); ++k) {
    if (in_solve[k] == 0 || !residuals[k].testable) continue;
    for (std::size_t j = 0; j < targets[k].terms(); ++j) {
      const auto [chi2, r] = TermMoment(targets[k], residuals[k], j);
      if (r >= 0.1) values[static_cast<std::size_t>(targets[k].channel[j])].push_back(chi2 / r);
    }
  }
  Scales out;
  for (std::size_t c = 0; c < out.size(); ++c) {
    std::vector<double>& v = values[c];
    out[c] = 1.0;
    if (v.empty()) continue;
    const auto middle = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
    std::nth_element(v.begin(), middle, v.end());
    const double ratio = *middle / kMedianChi2One;
    if (ratio > 0.0 && std::isfinite(ratio)) out[c] = ratio;
  }
  return out;
}

bool IsComponentChannel(NoiseChannel c) {
  return c == NoiseChannel::kOdometryX || c == NoiseChannel::kOdometryY ||
         c == NoiseChannel::kOdometryTheta || c == NoiseChannel::kRange ||
         c == NoiseChannel::kBearing;
}

// Per component channel: the fraction of components with ẽ²/r > 9 (r ≥ 0.1)
// in the solve, the sightings left out counted as beyond.
Scales BeyondThreeSigma(const std::vector<Target>& targets,
                        const std::vector<Residual>& residuals,
                        const std::vector<char>& in_solve) {
  std::array<double, kNumNoiseChannels> beyond{}, count{};
  for (std::size_t k = 0; k < targets.size(); ++k) {
    const Target& t = targets[k];
    if (t.by_parts) continue;
    for (std::size_t j = 0; j < t.terms(); ++j) {
      const auto c = static_cast<std::size_t>(t.channel[j]);
      if (in_solve[k] == 0) {
        beyond[c] += 1.0;
      } else if (!residuals[k].testable) {
        continue;
      } else {
        const auto [chi2, r] = TermMoment(t, residuals[k], j);
        if (r < 0.1) continue;
        beyond[c] += chi2 / r > 9.0 ? 1.0 : 0.0;
      }
      count[c] += 1.0;
    }
  }
  Scales out;
  for (std::size_t c = 0; c < out.size(); ++c) out[c] = count[c] > 0 ? beyond[c] / count[c] : 0.0;
  return out;
}

// Per channel over the kept terms: Σ χ², Σ r·κ, Σ stated variance, counts.
struct ChannelSums {
  double chi2 = 0.0, redundancy = 0.0, stated_variance = 0.0;
  std::size_t samples = 0, excluded = 0;
};
using AllSums = std::array<ChannelSums, kNumNoiseChannels>;

AllSums Sum(const std::vector<Target>& targets,
            const std::vector<Residual>& residuals,
            const Verdicts& verdicts,
            const std::vector<char>& in_solve,
            const TestBounds& bounds) {
  AllSums sums;
  for (std::size_t k = 0; k < targets.size(); ++k) {
    const Target& t = targets[k];
    const double kappa = bounds.kappa[static_cast<std::size_t>(verdicts.rank[k])];
    for (std::size_t j = 0; j < t.terms(); ++j) {
      ChannelSums& s = sums[static_cast<std::size_t>(t.channel[j])];
      if (verdicts.fails[k] != 0) {
        ++s.excluded;
        continue;
      }
      if (in_solve[k] == 0) continue;  // Passed while left out: back in the next solve.
      s.chi2 += residuals[k].chi2[j];
      s.redundancy += residuals[k].redundancy[j] * kappa;
      s.stated_variance += t.stated_variance[j];
      ++s.samples;
    }
  }
  return sums;
}

// Why channel c cannot be estimated from `s`; empty if it can.
std::string NotEstimable(NoiseChannel c,
                         const ChannelSums& s,
                         const NoiseCalibrationOptions& options) {
  if (s.samples + s.excluded == 0) {
    switch (c) {
      case NoiseChannel::kVelocityV:
      case NoiseChannel::kVelocityOmega:
        return "no odometry factor was given as velocity parts";
      case NoiseChannel::kOdometry:
        return "the odometry is not scaled as a whole";
      case NoiseChannel::kRange:
      case NoiseChannel::kBearing:
        return "no range-bearing factors in the graph";
      default:
        return "no SE2 odometry factors scaled by components";
    }
  }
  char text[200];
  if (s.samples < static_cast<std::size_t>(options.min_samples)) {
    std::snprintf(text,
                  sizeof text,
                  "%zu terms kept (%zu excluded), fewer than min_samples = %d",
                  s.samples,
                  s.excluded,
                  options.min_samples);
    return text;
  }
  if (!(s.redundancy >= options.min_redundancy)) {
    std::snprintf(text,
                  sizeof text,
                  "redundancy %.3g below %.3g: the graph does not over-determine this channel",
                  s.redundancy,
                  options.min_redundancy);
    return text;
  }
  if (!(s.chi2 > 0.0)) return "every residual is zero";
  return {};
}

// The channel's estimate from its sums at the noise of the last solve,
// with the interval's ν (r_c when none).
NoiseChannelEstimate Estimate(NoiseChannel c,
                              const ChannelSums& s,
                              double last_scale,
                              std::optional<double> dof,
                              const NoiseCalibrationOptions& options) {
  NoiseChannelEstimate out;
  out.channel = c;
  out.samples = s.samples;
  out.excluded = s.excluded;
  out.redundancy = s.redundancy;
  out.chi2 = s.chi2;
  out.sigma_stated = s.samples > 0 ? std::sqrt(s.stated_variance / double(s.samples)) : 0.0;
  out.reason = NotEstimable(c, s, options);
  out.estimable = out.reason.empty();
  out.scale = out.estimable ? last_scale * std::sqrt(s.chi2 / s.redundancy) : 1.0;
  out.scale_ci_low = 0.0;
  out.scale_ci_high = kInfinity;
  if (out.estimable) {
    out.dof = std::min(dof.value_or(s.redundancy), s.redundancy);
    const boost::math::chi_squared chi2(out.dof);
    const double alpha = 1.0 - options.confidence;
    const double v = out.scale * out.scale * out.dof;
    out.scale_ci_low = std::sqrt(v / boost::math::quantile(chi2, 1.0 - alpha / 2));
    out.scale_ci_high = std::sqrt(v / boost::math::quantile(chi2, alpha / 2));
  }
  out.sigma = out.scale * out.sigma_stated;
  out.sigma_ci_low = out.scale_ci_low * out.sigma_stated;
  out.sigma_ci_high = out.estimable ? out.scale_ci_high * out.sigma_stated : kInfinity;
  return out;
}

OdometryNoiseRates Rates(const Graph& graph,
                         const std::vector<Target>& targets,
                         const Verdicts& verdicts,
                         const NoiseCalibration& calibration) {
  OdometryNoiseRates out;
  Eigen::Vector3d variance = Eigen::Vector3d::Zero();
  for (std::size_t k = 0; k < targets.size(); ++k) {
    const Target& t = targets[k];
    if (!t.odometry || t.by_parts || verdicts.fails[k] != 0) continue;
    const auto& m = graph.factors()[t.factor].measurement;
    out.distance_m += std::hypot(m[0], m[1]);
    out.turned_rad += std::abs(m[2]);
    for (int i = 0; i < 3; ++i) {
      const double s = calibration.channels[static_cast<std::size_t>(i)].scale;
      variance[i] += s * s * t.covariance(i, i);
    }
  }
  auto rate = [&](int channel, double per) -> std::optional<double> {
    if (!(per > 0.0) || !calibration.channels[static_cast<std::size_t>(channel)].estimable) {
      return std::nullopt;
    }
    return std::sqrt(variance[channel] / per);
  };
  out.x_per_sqrt_m = rate(0, out.distance_m);
  out.y_per_sqrt_m = rate(1, out.distance_m);
  out.theta_per_sqrt_m = rate(2, out.distance_m);
  out.theta_per_sqrt_rad = rate(2, out.turned_rad);
  return out;
}

// Solves `copy` warm from its values; the Mapper keeps the solution.
Result<Mapper> SolveCopy(const Graph& copy, const Optimizer::Options& solver, int iteration) {
  Mapper::Options options;
  options.solver = solver;
  auto mapper = Mapper::FromGraph(copy, options);
  if (!mapper.ok()) return mapper.status();
  const Optimizer::Summary summary = mapper->Solve();
  if (!summary.ok()) {
    return Status::SolverFailure("noise calibration: solve " + std::to_string(iteration) +
                                 " failed: " + summary.BriefReport());
  }
  return mapper;
}

// The joint marginal of each target's two variables (empty for a target
// whose variables are not both in the solve), from one factorisation.
Result<std::vector<Eigen::MatrixXd>> TargetMarginals(Mapper* mapper,
                                                     const std::vector<Target>& targets) {
  const Graph& graph = mapper->graph();
  std::unordered_set<Key> touched;
  for (const Factor& f : graph.factors()) {
    if (!f.enabled) continue;
    for (int slot = 0; slot < f.num_keys(); ++slot) touched.insert(f.key(slot));
  }
  std::vector<std::vector<Key>> groups;
  std::vector<int> group_of(targets.size(), -1);
  for (std::size_t k = 0; k < targets.size(); ++k) {
    const Factor& f = graph.factors()[targets[k].factor];
    if (touched.count(f.keys[0]) == 0 || touched.count(f.keys[1]) == 0) continue;
    group_of[k] = static_cast<int>(groups.size());
    groups.push_back({f.keys[0], f.keys[1]});
  }
  auto joint = mapper->JointMarginals(groups);
  if (!joint.ok()) return joint.status();
  std::vector<Eigen::MatrixXd> out(targets.size());
  for (std::size_t k = 0; k < targets.size(); ++k) {
    if (group_of[k] >= 0) out[k] = std::move((*joint)[static_cast<std::size_t>(group_of[k])]);
  }
  return out;
}

// The global redundancy share: dof / residual components.
double GlobalShare(const Graph& graph) {
  double components = 0.0;
  for (const Factor& f : graph.factors()) components += f.enabled ? f.dim : 0;
  const double dof = GraphChi2Dof(graph).dof;
  return components > 0 ? std::clamp(dof / components, 0.0, 1.0) : 0.0;
}

bool UseExact(const Graph& graph, const NoiseCalibrationOptions& options) {
  using R = NoiseCalibrationOptions::Redundancy;
  if (options.redundancy == R::kAuto) {
    return graph.variables().size() <= options.exact_max_variables;
  }
  return options.redundancy == R::kExact;
}

// One iteration's findings.
struct Iteration {
  Graph solved;
  std::vector<Residual> residuals;
  Verdicts verdicts;
  AllSums sums;
};

// What stays the same over the iterations.
struct Problem {
  const std::vector<Target>& targets;
  const NoiseCalibrationOptions& options;
  TestBounds bounds;
};

// Solve at `scales` with the sightings of `left_out` disabled, the
// residuals and their redundancies, the tests and the sums.
Result<Iteration> RunIteration(const Problem& problem,
                               const Graph& work,
                               const Scales& scales,
                               const std::vector<char>& left_out,
                               const std::vector<char>& frozen,
                               int iteration,
                               NoiseCalibration* calibration) {
  const std::vector<Target>& targets = problem.targets;
  auto mapper =
      SolveCopy(ScaledCopy(work, targets, scales, left_out), problem.options.solver, iteration);
  if (!mapper.ok()) return mapper.status();
  TargetCovariances marginals;
  if (calibration->exact_redundancy) {
    const auto start = Clock::now();
    auto joint = TargetMarginals(&*mapper, targets);
    calibration->covariance_time_s += Seconds(start);
    if (joint.ok()) {
      marginals.per_target = std::move(joint).value();
    } else {
      calibration->exact_redundancy = false;
      calibration->notes.push_back("marginals failed (" + joint.status().message() +
                                   "); the global redundancy share is used instead");
    }
  }
  Iteration it;
  it.solved = mapper->graph();
  if (!calibration->exact_redundancy) marginals.share = GlobalShare(it.solved);
  std::vector<char> in_solve(targets.size(), 1);
  for (std::size_t k = 0; k < targets.size(); ++k) {
    in_solve[k] = it.solved.factors()[targets[k].factor].enabled ? 1 : 0;
    it.residuals.push_back(Evaluate(targets[k], it.solved, scales, in_solve[k] != 0, marginals, k));
  }
  Scales test_ratio;
  test_ratio.fill(1.0);
  // The first test at a robust scale (stated noise may be far off).
  if (iteration == 1) test_ratio = RobustRatios(targets, it.residuals, in_solve);
  it.verdicts = Test(targets, it.residuals, test_ratio, problem.bounds, frozen);
  it.sums = Sum(targets, it.residuals, it.verdicts, in_solve, problem.bounds);
  return it;
}

// ν_c = 2 / (I⁻¹)_cc over the estimable channels (variance_components.h);
// none where it cannot be had (the caller takes r_c, and a note says why).
std::array<std::optional<double>, kNumNoiseChannels> EffectiveDof(const Problem& problem,
                                                                  const Iteration& last,
                                                                  NoiseCalibration* calibration) {
  std::array<std::optional<double>, kNumNoiseChannels> dof;
  const NoiseCalibrationOptions& options = problem.options;
  if (options.interval_probes == 0) return dof;
  if (!calibration->exact_redundancy) {
    calibration->notes.emplace_back("intervals: chi-square with the redundancy as dof");
    return dof;
  }
  const auto start = Clock::now();
  std::vector<internal::ChannelBlock> blocks;
  for (std::size_t k = 0; k < problem.targets.size(); ++k) {
    if (last.verdicts.fails[k] != 0) continue;
    const Target& t = problem.targets[k];
    for (std::size_t j = 0; j < t.terms(); ++j) {
      blocks.push_back({t.factor, t.channel[j], last.residuals[k].derivative[j]});
    }
  }
  auto info = internal::VarianceComponentInformation(
      last.solved, blocks, options.interval_probes, /*seed=*/1);
  calibration->interval_time_s = Seconds(start);
  if (!info.ok()) {
    calibration->notes.push_back("intervals: chi-square with the redundancy as dof (" +
                                 info.status().message() + ")");
    return dof;
  }
  std::vector<int> estimable;
  for (int c = 0; c < kNumNoiseChannels; ++c) {
    const ChannelSums& s = last.sums[static_cast<std::size_t>(c)];
    if (NotEstimable(static_cast<NoiseChannel>(c), s, options).empty()) estimable.push_back(c);
  }
  const auto n = static_cast<Eigen::Index>(estimable.size());
  auto channel = [&](Eigen::Index i) { return estimable[static_cast<std::size_t>(i)]; };
  Eigen::MatrixXd S(n, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < n; ++j) S(i, j) = (*info)(channel(i), channel(j));
  }
  const Eigen::LLT<Eigen::MatrixXd> llt(S);
  if (n == 0 || llt.info() != Eigen::Success) {
    if (n > 0) calibration->notes.emplace_back("intervals: the REML information is not definite");
    return dof;
  }
  const Eigen::MatrixXd covariance = llt.solve(Eigen::MatrixXd::Identity(n, n));
  for (Eigen::Index i = 0; i < n; ++i) {
    dof[static_cast<std::size_t>(channel(i))] = 2.0 / covariance(i, i);
  }
  calibration->effective_dof = true;
  return dof;
}

// The channels' estimates, the odometry rates and the counts from the last
// iteration (none: nothing was estimated).
void Finish(const Graph& graph,
            const Problem& problem,
            Iteration* last,
            const Scales& solved_at,
            NoiseCalibration* out) {
  std::array<std::optional<double>, kNumNoiseChannels> dof;
  if (last != nullptr) dof = EffectiveDof(problem, *last, out);
  for (std::size_t c = 0; c < out->channels.size(); ++c) {
    const ChannelSums sums = last != nullptr ? last->sums[c] : ChannelSums{};
    out->channels[c] =
        Estimate(static_cast<NoiseChannel>(c), sums, solved_at[c], dof[c], problem.options);
  }
  if (last == nullptr) return;
  std::vector<char> in_solve(problem.targets.size(), 0);
  for (std::size_t k = 0; k < problem.targets.size(); ++k) {
    in_solve[k] = last->solved.factors()[problem.targets[k].factor].enabled ? 1 : 0;
  }
  const Scales median = RobustRatios(problem.targets, last->residuals, in_solve);
  const Scales beyond = BeyondThreeSigma(problem.targets, last->residuals, in_solve);
  for (std::size_t c = 0; c < out->channels.size(); ++c) {
    if (!out->channels[c].estimable || !IsComponentChannel(static_cast<NoiseChannel>(c))) continue;
    out->channels[c].scale_median = solved_at[c] * std::sqrt(median[c]);
    out->channels[c].beyond_3_sigma = beyond[c];
  }
  out->odometry_rates = Rates(graph, problem.targets, last->verdicts, *out);
  for (std::size_t k = 0; k < problem.targets.size(); ++k) {
    if (last->verdicts.fails[k] == 0) continue;
    ++(problem.targets[k].odometry ? out->excluded_odometry : out->excluded_sightings);
  }
  out->calibrated_graph = std::make_shared<const Graph>(std::move(last->solved));
}

// The next scales from one iteration's sums, with the step's record;
// whether every estimable channel's ratio is within the tolerance.
bool NextScales(const Iteration& it,
                const Problem& problem,
                Scales* scales,
                NoiseCalibrationStep* step) {
  const NoiseCalibrationOptions& options = problem.options;
  step->scales = *scales;
  step->variance_ratios.fill(1.0);
  for (std::size_t k = 0; k < problem.targets.size(); ++k) {
    if (it.verdicts.fails[k] == 0) continue;
    ++(problem.targets[k].odometry ? step->excluded_odometry : step->excluded_sightings);
  }
  bool settled = true;
  for (std::size_t c = 0; c < scales->size(); ++c) {
    const ChannelSums& s = it.sums[c];
    if (!NotEstimable(static_cast<NoiseChannel>(c), s, options).empty()) continue;
    const double ratio = s.chi2 / s.redundancy;
    step->variance_ratios[c] = ratio;
    settled = settled && std::abs(ratio - 1.0) <= options.tolerance;
    (*scales)[c] *= std::sqrt(std::clamp(ratio, 1.0 / kMaxVarianceStep, kMaxVarianceStep));
  }
  return settled;
}

}  // namespace

Result<NoiseCalibration> CalibrateNoise(const Graph& graph,
                                        const NoiseCalibrationOptions& options,
                                        const std::vector<FactorNoiseParts>& parts) {
  const auto start = Clock::now();
  if (Status s = options.Validate(); !s.ok()) return s;
  const ValidationReport report = graph.Validate();
  if (!report.ok()) return Status::InvalidGraph(report.ToString(5));
  NoiseCalibration out;
  auto targets = CollectTargets(graph, parts, options, &out.notes);
  if (!targets.ok()) return targets.status();
  const Problem problem{*targets, options, TestBounds(options.outlier_probability)};
  out.confidence = options.confidence;
  out.outlier_probability = options.outlier_probability;
  out.exact_redundancy = UseExact(graph, options);
  if (!out.exact_redundancy) {
    out.notes.push_back("redundancy: the global share (the graph has " +
                        std::to_string(graph.variables().size()) + " variables)");
  }
  Scales scales, solved_at;  // Now, and at the last solve.
  scales.fill(1.0);
  solved_at = scales;
  // Sightings left out of the next solve; those readmitted once, and those
  // that failed again after it (out for good: no oscillation).
  const std::size_t n = targets->size();
  std::vector<char> left_out(n, 0), readmitted(n, 0), frozen(n, 0);
  Graph work = graph;
  std::optional<Iteration> last;
  while (n > 0 && out.iterations < options.max_iterations) {
    ++out.iterations;
    auto it = RunIteration(problem, work, scales, left_out, frozen, out.iterations, &out);
    if (!it.ok()) return it.status();
    solved_at = scales;
    if (out.iterations == 1) out.before = GraphChi2Dof(it->solved);
    out.after = GraphChi2Dof(it->solved);
    NoiseCalibrationStep step;
    bool settled = NextScales(*it, problem, &scales, &step);
    out.steps.push_back(step);
    for (std::size_t k = 0; k < n; ++k) {
      if ((*targets)[k].odometry) continue;
      const bool fails = it->verdicts.fails[k] != 0;
      settled = settled && (left_out[k] != 0) == fails;
      if (left_out[k] != 0 && !fails) readmitted[k] = 1;
      if (left_out[k] == 0 && fails && readmitted[k] != 0) frozen[k] = 1;
      left_out[k] = fails ? 1 : 0;
    }
    work = it->solved;
    last = std::move(it).value();
    if (settled) {
      out.converged = true;
      break;
    }
  }
  if (!last) {
    out.converged = true;
    out.before = out.after = GraphChi2Dof(graph);
  }
  Finish(graph, problem, last ? &*last : nullptr, solved_at, &out);
  out.time_s = Seconds(start);
  return out;
}

}  // namespace fullslam
