// fullslam/backend/noise_calibration.h
//
// Noise calibration from a solved graph's residuals: variance component
// estimation (Helmert; Förstner's iterative form), one variance factor per
// noise channel. The channels are the parts of the factors' own noise
// models:
//  - odometry x, y, θ: the components of the SE2 odometry factors
//    (kBetweenPose2 with role kOdometry), in the frame of the pose each
//    starts from, scaled as Σ ← D Σ D (D the channels' σ ratios,
//    correlations kept);
//  - odometry as a whole: when most SE2 odometry factors have a nearly
//    singular stated covariance (the smallest eigenvalue of its correlation
//    matrix below `min_correlation_eigenvalue`: e.g. Victoria Park's, whose
//    laser moves sideways by 3.78 m × the turn, corr(y, θ) ≈ 0.999), their
//    components cannot be scaled apart (D Σ D would turn the near-null
//    direction, the vehicle's kinematic constraint), and every odometry
//    factor not given by parts is scaled as a whole, Σ ← s² Σ, with this
//    one channel instead of x, y, θ (`notes` says so; its σ is reported
//    relative to the stated covariance: sigma_stated 1);
//  - velocity v, ω: odometry factors whose covariance the caller gives as
//    parts (FactorNoiseParts: a factor composed of unicycle commands has
//    Σ = Q_v + Q_ω, each propagated from σ_v or σ_ω alone), scaled as
//    Σ ← s_v² Q_v + s_ω² Q_ω (+ what the parts leave over, unscaled, e.g. a
//    variance floor). Such a factor feeds these channels and not x, y, θ;
//  - range and bearing: the components of the range–bearing factors
//    (kRangeBearing2), scaled as the odometry components.
// Every other factor (loop closures, priors, point factors, custom ones)
// takes part in each solve and in the marginals with its noise as given,
// and is not estimated.
//
// What CalibrateNoise promises:
//  - the estimate is the REML fixed point. With G_c = ∂Σ/∂(log v_c) of a
//    factor at the current noise (½(E_c Σ + Σ E_c) for a component, E_c
//    selecting it; s_c² Q_c for a part), W = Σ⁻¹ and the residual covariance
//    Σ_e = Σ − J Σ_x Jᵀ (Σ_x the joint marginal covariance of the factor's
//    variables: Mapper::JointMarginals, one factorisation for every factor),
//      v̂_c / v_c = Σ_{factors} eᵀ W G_c W e / Σ_{factors} tr(W Σ_e W G_c).
//    For a factor with a diagonal Σ this is Förstner's
//      σ̂²_c / σ²_c = Σ_{i∈c} ẽ_i² / r_c,  r_c = Σ_{i∈c} (1 − h_ii),
//    ẽ_i = e_i / σ_i, h_ii the diagonal of J Σ_x Jᵀ W; the denominator is
//    the channel's redundancy r_c, and Σ_c r_c over every factor is the
//    graph's degrees of freedom;
//  - re-weighting: each channel's noise is rescaled as above, the graph is
//    solved again (warm, from its values) and the estimate repeated until
//    every channel's variance ratio is within `tolerance` of 1 and the
//    sightings left out are those the last test failed, or
//    `max_iterations` solves were made;
//  - robustness: each estimated factor is tested every iteration with its
//    normalised residual t = ẽᵀ Σ̃_e⁻¹ ẽ (Baarda's test; ẽ and Σ̃_e scaled by
//    the factor's σ_i, Σ̃_e on its numerical rank) against
//    χ²_rank(outlier_probability), 99.9% by default. A factor that fails is
//    left out of the estimate and counted. Excluded range–bearing factors
//    are also disabled in the next solve (so that a wrong association pulls
//    neither its landmark nor its pose), and tested again by their
//    prediction residual (Σ̃ + J Σ_x Jᵀ, the same statistic for a factor
//    outside the solve); a sighting readmitted once that fails again stays
//    out for good (two sightings of one landmark can take turns
//    otherwise). Excluded odometry stays in the solve (the chain must stay
//    connected). The first iteration tests at a robust scale (the median of
//    each channel's per-factor ratios over χ²₁'s median), so that stated
//    noise far too small does not exclude half the inliers. The kept
//    factors' denominators are corrected for the truncation of the test
//    (E[χ²_d | χ²_d ≤ q] = d·F_{d+2}(q)/F_d(q));
//  - the interval: the variance ratio lies in
//    [v̂ ν / χ²_ν(1 − α/2), v̂ ν / χ²_ν(α/2)] with α = 1 − confidence
//    (Boost.Math's χ², ν not necessarily whole). ν = r_c would hold for a
//    channel estimated alone; estimated together, channels that share the
//    redundancy of the same variables (a pose held by both its odometry and
//    its sightings) trade residual between them, and their estimates vary
//    more than χ²_{r_c} says (on 40 simulated runs of 500 steps, the
//    odometry σ ratios fell outside their 95% χ²_{r_c} interval 11 times in
//    120). So ν is the effective degrees of freedom 2 / (I⁻¹)_cc of the
//    REML information of the variance components, I_cd = ½ tr(R Q_c R Q_d)
//    (with it, 3 times in 120; ν ≈ r_c / 2 for odometry there), estimated with `interval_probes`
//    random probes on one sparse factorisation (src/backend/variance_components.h) and capped at
//    r_c; with 0 probes, the global share, or a graph it does not cover (Pose3, custom factors), ν
//    = r_c and `notes` says so;
//  - a channel with fewer than `min_samples` kept terms or a redundancy
//    below `min_redundancy` (e.g. an odometry chain without loops or
//    landmarks: its residuals are zero) is reported as not estimable, with
//    the reason, scale 1 and the interval [0, +∞): never a NaN. Residuals
//    that are all zero (noise-free data) are not estimable either;
//  - each iteration changes a channel's variance by a factor in
//    [1e-4, 1e4] at most, so that one solve stays well conditioned;
//  - robust kernels on the estimated factors are removed for the
//    calibration (it is a least-squares estimate with an explicit test);
//  - the input graph is not changed: the calibration solves a copy
//    (calibrated_graph of the result is that copy at the end).
// Redundancy: exact (above) by default. The joint marginals cost about one
// sparse factorisation and its selected inverse per iteration (Victoria
// Park, 7231 poses and 49k sightings: 0.7 s, docs/run.md); with
// Redundancy::kGlobalShare, or kAuto on a graph of more than
// `exact_max_variables` variables (100k-pose graphs), every factor gets the
// graph's global redundancy share dof / (number of residual components)
// instead (Σ_e ≈ share · Σ): no marginals, but a channel whose factors are
// better (or worse) constrained than the graph's average is biased. The
// result says which was used. If the marginals cannot be computed (rank
// deficient) the calibration falls back to the global share and says so in
// `notes`.
// Thread-safety: CalibrateNoise only reads its arguments; calls on
// different graphs may run concurrently (the solver's own threads:
// Options::solver.num_threads).
#ifndef FULLSLAM_BACKEND_NOISE_CALIBRATION_H_
#define FULLSLAM_BACKEND_NOISE_CALIBRATION_H_

#include <array>
#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "fullslam/backend/optimizer.h"
#include "fullslam/common/status.h"
#include "fullslam/graph/graph.h"

namespace fullslam {

enum class NoiseChannel {
  kOdometryX,
  kOdometryY,
  kOdometryTheta,
  kOdometry,
  kVelocityV,
  kVelocityOmega,
  kRange,
  kBearing,
};
inline constexpr int kNumNoiseChannels = 8;
// "odometry_x", "odometry_y", "odometry_theta", "odometry", "velocity_v",
// "velocity_omega", "range", "bearing".
const char* ToString(NoiseChannel channel);
// The unit of the channel's σ: "m", "rad" (per factor component), "m/s",
// "rad/s" (velocity: the commands' own σ), "stated" (odometry as a whole:
// relative to the stated covariance).
const char* UnitOf(NoiseChannel channel);

// One part of an odometry factor's covariance: Q, the covariance that the
// channel's stated noise alone gives the factor, and that noise's variance
// as stated (e.g. the variance per second the composed VEL commands add,
// Σ dt² var_v / Σ dt), for reporting.
struct NoisePart {
  NoiseChannel channel = NoiseChannel::kVelocityV;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  double stated_variance = 0.0;
};
struct FactorNoiseParts {
  std::size_t factor = 0;  // Index in graph.factors(): an enabled SE2 odometry factor.
  std::vector<NoisePart> parts;
};

struct NoiseChannelEstimate {
  NoiseChannel channel = NoiseChannel::kOdometryX;
  bool estimable = false;
  std::string reason;  // Why not, when not estimable.
  // σ̂ / σ_stated (variance ratio = scale²) and its interval; 1 and
  // [0, +∞) when not estimable.
  double scale = 1.0;
  double scale_ci_low = 0.0;
  double scale_ci_high = 0.0;
  // A check of the Gaussian model: the σ ratio from the median of the
  // channel's per-component ratios ẽ_i² / ((Σ_e)_ii / Σ_ii) (the factors
  // in the solve, excluded ones included)
  // over χ²₁'s median. Near `scale` when the errors are Gaussian; below it
  // when they have heavy tails (the core is narrower than the moment
  // estimate of the kept factors). Components only (empty for parts).
  std::optional<double> scale_median;
  // Another: the fraction of the channel's components beyond 3σ of their
  // residual (the same ratio > 9; the sightings left out count as beyond),
  // 0.27% for Gaussian errors. Components only.
  std::optional<double> beyond_3_sigma;
  // RMS of the stated σ over the channel's kept terms [UnitOf], and
  // scale × it, with the interval. Components: per factor (per composed
  // odometry step, per observation); parts: the stated noise of the part.
  double sigma_stated = 0.0;
  double sigma = 0.0;
  double sigma_ci_low = 0.0;
  double sigma_ci_high = 0.0;
  std::size_t samples = 0;   // Terms in the estimate (components or parts).
  double redundancy = 0.0;   // r_c: Σ tr(W Σ_e W G_c), truncation-corrected.
  double dof = 0.0;          // ν of the interval (≤ r_c; see above).
  std::size_t excluded = 0;  // Terms of factors that failed the test.
  // Σ eᵀ W G_c W e of the kept terms at the last solve's noise (≈ the
  // redundancy once converged).
  double chi2 = 0.0;
};

// The calibrated odometry-component noise as a rate: the calibrated
// variance summed over the kept odometry factors (components, not parts),
// per metre travelled and per radian turned (a random-walk figure of the
// calibrated model, not a fit of a per-metre model). Empty where nothing
// was travelled or turned, or the channel is not estimable.
struct OdometryNoiseRates {
  double distance_m = 0.0;                           // Σ ‖t_z‖ of the kept odometry factors.
  double turned_rad = 0.0;                           // Σ |θ_z|.
  std::optional<double> x_per_sqrt_m, y_per_sqrt_m;  // [m/√m]
  std::optional<double> theta_per_sqrt_m;            // [rad/√m]
  std::optional<double> theta_per_sqrt_rad;          // [rad/√rad]
};

// χ² and degrees of freedom of a graph: Σ eᵀΩe over enabled factors, and
// Σ dim over enabled factors − Σ tangent sizes of the variables they touch
// that the gauge does not hold (ChooseGauge).
struct Chi2Dof {
  double chi2 = 0.0;
  double dof = 0.0;
  // χ²/dof; 0 when dof ≤ 0.
  double PerDof() const { return dof > 0 ? chi2 / dof : 0.0; }
};
Chi2Dof GraphChi2Dof(const Graph& graph);

// One iteration: the σ ratios it solved at, the variance ratios it found
// (1 for a channel not estimable) and the factors it excluded.
struct NoiseCalibrationStep {
  std::array<double, kNumNoiseChannels> scales{};
  std::array<double, kNumNoiseChannels> variance_ratios{};
  std::size_t excluded_odometry = 0, excluded_sightings = 0;
};

struct NoiseCalibration {
  std::array<NoiseChannelEstimate, kNumNoiseChannels> channels;
  const NoiseChannelEstimate& channel(NoiseChannel c) const {
    return channels[static_cast<std::size_t>(c)];
  }
  OdometryNoiseRates odometry_rates;
  int iterations = 0;            // Solves made.
  bool converged = false;        // The fixed point was reached within max_iterations.
  bool exact_redundancy = true;  // False: the global redundancy share.
  bool effective_dof = false;    // The intervals' ν from the REML information (else r_c).
  double confidence = 0.95;
  double outlier_probability = 0.999;
  std::size_t excluded_odometry = 0;  // Factors that failed the test.
  std::size_t excluded_sightings = 0;
  // The copy at the stated noise (solved once, kernels removed) and at the
  // calibrated noise (the last solve).
  Chi2Dof before, after;
  double time_s = 0.0;                      // The whole calibration.
  double covariance_time_s = 0.0;           // Of which in the joint marginals,
  double interval_time_s = 0.0;             // and in the intervals' ν.
  std::vector<NoiseCalibrationStep> steps;  // Every iteration, in order.
  std::vector<std::string> notes;           // Fallbacks and caveats, one line each.
  // The graph of the last solve: calibrated information, excluded
  // sightings disabled.
  std::shared_ptr<const Graph> calibrated_graph;
};

struct NoiseCalibrationOptions {
  enum class Redundancy { kAuto, kExact, kGlobalShare };
  // Each solve's minimiser, tolerances, threads, fixed variables.
  Optimizer::Options solver;
  Redundancy redundancy = Redundancy::kAuto;
  // kAuto: exact up to this many variables, the global share above.
  std::size_t exact_max_variables = 50000;
  int max_iterations = 20;  // Solves at most (≥ 1).
  // Stop when every channel's variance ratio is within this of 1 (> 0):
  // 1% of a variance is 0.5% of a σ, well inside any interval here.
  double tolerance = 0.01;
  double confidence = 0.95;  // Of the intervals, in (0, 1).
  // Of the per-factor test, in (0, 1]; 1 turns the test off.
  double outlier_probability = 0.999;
  // Random probes for the intervals' effective degrees of freedom (≥ 0;
  // 0: ν = r_c). Deterministic (a fixed seed).
  int interval_probes = 16;
  // Odometry as a whole below this smallest correlation eigenvalue, in
  // [0, 1) (see above; 0: never).
  double min_correlation_eigenvalue = 0.01;
  int min_samples = 5;          // Kept terms for a channel to be estimable (≥ 1).
  double min_redundancy = 1.0;  // Its least redundancy (> 0).

  // Names the field, the value and the rule.
  Status Validate() const;
};

// Calibrates the noise channels of `graph` (every variable must have an
// estimate; the graph must pass Graph::Validate). `parts` split the
// covariance of some odometry factors (each factor at most once; each
// part's covariance symmetric positive semi-definite, their sum within
// 1e-6 relative (1e-9 absolute) of the factor's covariance below it).
// Errors: invalid options, an invalid graph, invalid parts (naming the
// factor), a failed solve (naming the iteration). A graph without any
// estimated factor is no error: every channel is reported as not estimable.
Result<NoiseCalibration> CalibrateNoise(const Graph& graph,
                                        const NoiseCalibrationOptions& options,
                                        const std::vector<FactorNoiseParts>& parts = {});

}  // namespace fullslam

#endif  // FULLSLAM_BACKEND_NOISE_CALIBRATION_H_
