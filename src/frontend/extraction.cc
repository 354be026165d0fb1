// Landmark extractors (extraction.h).
#include "fullslam/frontend/extraction.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <tuple>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "fullslam/frontend/association.h"
#include "fullslam/geometry/angle.h"

namespace fullslam {

const char* ToString(ExtractionMethod method) {
  switch (method) {
    case ExtractionMethod::kSpike:
      return "spike";
    case ExtractionMethod::kTrees:
      return "trees";
    case ExtractionMethod::kLines:
      return "lines";
  }
  return "unknown";
}

namespace {

// "spike.min_jump = -1: must be > 0" when `ok` is false.
Status Check(bool ok, const char* field, double value, const char* rule) {
  if (ok) return Status::Ok();
  char text[64];
  std::snprintf(text, sizeof(text), "%g", value);
  return Status::InvalidArgument(std::string(field) + " = " + text + ": must be " + rule);
}

bool Positive(double x) { return std::isfinite(x) && x > 0; }
bool NonNegative(double x) { return std::isfinite(x) && x >= 0; }

}  // namespace

Status ExtractorOptions::Validate() const {
  const std::pair<bool, std::tuple<const char*, double, const char*>> rules[] = {
      {Positive(spike.cluster_jump), {"spike.cluster_jump", spike.cluster_jump, "> 0"}},
      {Positive(spike.min_jump), {"spike.min_jump", spike.min_jump, "> 0"}},
      {Positive(spike.max_width), {"spike.max_width", spike.max_width, "> 0"}},
      {NonNegative(spike.min_range), {"spike.min_range", spike.min_range, ">= 0"}},
      {Positive(trees.cluster_jump), {"trees.cluster_jump", trees.cluster_jump, "> 0"}},
      {trees.min_points >= 3, {"trees.min_points", trees.min_points, ">= 3"}},
      {Positive(trees.min_diameter), {"trees.min_diameter", trees.min_diameter, "> 0"}},
      {Positive(trees.max_diameter) && trees.max_diameter > trees.min_diameter,
       {"trees.max_diameter", trees.max_diameter, "finite and > trees.min_diameter"}},
      {NonNegative(trees.min_range), {"trees.min_range", trees.min_range, ">= 0"}},
      {trees.fit_probability > 0 && trees.fit_probability < 1,
       {"trees.fit_probability", trees.fit_probability, "in (0, 1)"}},
      {Positive(lines.inlier_threshold), {"lines.inlier_threshold", lines.inlier_threshold, "> 0"}},
      {lines.min_points >= 2, {"lines.min_points", lines.min_points, ">= 2"}},
      {NonNegative(lines.min_length), {"lines.min_length", lines.min_length, ">= 0"}},
      {Positive(lines.max_gap), {"lines.max_gap", lines.max_gap, "> 0"}},
      {lines.iterations >= 1, {"lines.iterations", lines.iterations, ">= 1"}},
      {lines.max_lines >= 1, {"lines.max_lines", lines.max_lines, ">= 1"}},
      {lines.min_corner_angle > 0 && lines.min_corner_angle <= kPi / 2,
       {"lines.min_corner_angle", lines.min_corner_angle, "in (0, pi/2]"}},
      {NonNegative(lines.corner_gap), {"lines.corner_gap", lines.corner_gap, ">= 0"}},
      {NonNegative(lines.min_range), {"lines.min_range", lines.min_range, ">= 0"}},
  };
  for (const auto& [ok, rule] : rules) {
    if (Status s = Check(ok, std::get<0>(rule), std::get<1>(rule), std::get<2>(rule)); !s.ok()) {
      return s;
    }
  }
  return Status::Ok();
}

Result<ExtractionMethod> ExtractionMethodFromString(const std::string& name) {
  if (name == "spike") return ExtractionMethod::kSpike;
  if (name == "trees") return ExtractionMethod::kTrees;
  if (name == "lines") return ExtractionMethod::kLines;
  return Status::InvalidArgument("unknown extraction method '" + name +
                                 "'; expected one of spike, trees, lines");
}

namespace {

// The smallest share of the range variance a point keeps across a surface
// (at grazing incidence the range noise runs along the surface; the floor
// keeps such beams from dominating a fit through model errors).
constexpr double kMinIncidence2 = 0.1;

bool FullCircle(const LaserScanRecord& scan) {
  return static_cast<double>(scan.ranges.size()) * scan.angle_increment_rad >=
         2 * kPi - 0.5 * scan.angle_increment_rad;
}

Eigen::Vector2d BeamDirection(const LaserScanRecord& scan, std::size_t k) {
  const double a = scan.Bearing(k);
  return {std::cos(a), std::sin(a)};
}

// A landmark at sensor-frame position c with covariance Σ_c, in polar form.
ExtractedLandmark FromPosition(const Eigen::Vector2d& c, const Eigen::Matrix2d& cov) {
  ExtractedLandmark l;
  l.position = c;
  l.position_covariance = cov;
  const double r2 = c.squaredNorm();
  l.range = std::sqrt(r2);
  l.bearing_rad = std::atan2(c.y(), c.x());
  Eigen::Matrix2d J;
  J << c.x() / l.range, c.y() / l.range, -c.y() / r2, c.x() / r2;
  l.covariance = J * cov * J.transpose();
  l.covariance = 0.5 * (l.covariance + l.covariance.transpose());
  return l;
}

// Runs of consecutive usable returns (beams start … start+count−1, modulo the
// beam count on a full-circle scan) whose neighbours differ by ≤ jump.
struct Cluster {
  std::size_t start = 0;
  std::size_t count = 0;
};

// What lies next to a cluster's end beam.
enum class Neighbour { kFarther, kCloser, kEdge };

class Segmenter {
 public:
  Segmenter(const LaserScanRecord& scan, double jump, double min_range)
      : scan_(scan), jump_(jump), min_range_(min_range), full_(FullCircle(scan)) {}

  std::size_t size() const { return scan_.ranges.size(); }
  std::size_t Beam(const Cluster& c, std::size_t k) const { return (c.start + k) % size(); }
  double Range(std::size_t beam) const { return scan_.ranges[beam]; }

  std::vector<Cluster> Clusters() const {
    std::vector<Cluster> clusters;
    const std::size_t n = size();
    if (n == 0) return clusters;
    std::size_t k0 = 0;
    if (full_) {
      // Start after a break so that no cluster straddles the seam.
      while (k0 < n && Connected((k0 + n - 1) % n, k0)) ++k0;
      if (k0 == n) return clusters;  // One closed ring: no object stands out.
    }
    for (std::size_t j = 0; j < n; ++j) {
      const std::size_t k = (k0 + j) % n;
      if (!Usable(k)) continue;
      if (j > 0 && !clusters.empty() && Connected((k + n - 1) % n, k)) {
        ++clusters.back().count;
      } else {
        clusters.push_back({k, 1});
      }
    }
    return clusters;
  }

  // Beyond the cluster's first (side 0) or last (side 1) beam.
  Neighbour Side(const Cluster& c, int side, double* neighbour_range) const {
    const std::size_t n = size();
    const std::size_t end = side == 0 ? c.start : Beam(c, c.count - 1);
    if (!full_ && ((side == 0 && c.start == 0) || (side == 1 && c.start + c.count == n))) {
      return Neighbour::kEdge;
    }
    if (c.count == n) return Neighbour::kEdge;
    const std::size_t nb = side == 0 ? (end + n - 1) % n : (end + 1) % n;
    const double r = Range(nb);
    *neighbour_range = r;
    if (!LaserScanRecord::IsReturn(r)) return Neighbour::kFarther;
    if (r < min_range_ || r < Range(end)) return Neighbour::kCloser;
    return Neighbour::kFarther;
  }

 private:
  bool Usable(std::size_t k) const {
    const double r = scan_.ranges[k];
    return LaserScanRecord::IsReturn(r) && r >= min_range_;
  }
  bool Connected(std::size_t a, std::size_t b) const {
    return Usable(a) && Usable(b) && std::abs(scan_.ranges[a] - scan_.ranges[b]) <= jump_;
  }

  const LaserScanRecord& scan_;
  double jump_;
  double min_range_;
  bool full_;
};

// Weighted least squares of a circle (centre c, radius R) to points p_i seen
// along unit beams b_i: residuals |p_i − c| − R with variances
// var_r·max((b_i·n_i)², floor), n_i the circle's normal at p_i.
// Levenberg–Marquardt from (c0, R0). Returns false when it fails.
bool FitCircle(const std::vector<Eigen::Vector2d>& p,
               const std::vector<Eigen::Vector2d>& b,
               double var_r,
               Eigen::Vector3d* theta,
               Eigen::Matrix3d* covariance,
               double* chi2) {
  auto evaluate = [&](const Eigen::Vector3d& t, Eigen::Matrix3d* H, Eigen::Vector3d* g) {
    double cost = 0.0;
    if (H) H->setZero();
    if (g) g->setZero();
    for (std::size_t i = 0; i < p.size(); ++i) {
      const Eigen::Vector2d d = p[i] - t.head<2>();
      const double dist = d.norm();
      if (!(dist > 1e-12)) return std::numeric_limits<double>::infinity();
      const Eigen::Vector2d n = d / dist;
      const double cos_incidence = b[i].dot(n);
      const double w = 1.0 / (var_r * std::max(cos_incidence * cos_incidence, kMinIncidence2));
      const double e = dist - t[2];
      cost += w * e * e;
      if (H) {
        const Eigen::Vector3d J(-n.x(), -n.y(), -1.0);
        *H += w * J * J.transpose();
        *g += w * J * e;
      }
    }
    return cost;
  };
  Eigen::Vector3d t = *theta;
  Eigen::Matrix3d H;
  Eigen::Vector3d g;
  double cost = evaluate(t, &H, &g);
  double lambda = 1e-3;
  bool converged = false;
  for (int iteration = 0; iteration < 50 && std::isfinite(cost); ++iteration) {
    Eigen::Matrix3d A = H;
    A.diagonal() *= 1.0 + lambda;
    const Eigen::Vector3d step = A.ldlt().solve(-g);
    if (!step.allFinite()) return false;
    const Eigen::Vector3d candidate = t + step;
    const double candidate_cost = evaluate(candidate, nullptr, nullptr);
    if (candidate_cost < cost) {
      t = candidate;
      const double previous = cost;
      cost = evaluate(t, &H, &g);
      lambda = std::max(lambda / 10, 1e-9);
      if (step.norm() < 1e-10 || previous - cost < 1e-12 * (1 + previous)) {
        converged = true;
        break;
      }
    } else {
      lambda *= 10;
      if (lambda > 1e8) {
        converged = true;  // No further decrease possible: at the minimum.
        break;
      }
    }
  }
  if (!converged || !std::isfinite(cost)) return false;
  const Eigen::LDLT<Eigen::Matrix3d> ldlt(H);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0)) return false;
  *covariance = ldlt.solve(Eigen::Matrix3d::Identity());
  *theta = t;
  *chi2 = cost;
  return covariance->allFinite();
}

// Weighted least squares of a line n·p = ρ, n = (cos α, sin α), to points seen
// along unit beams b: residuals n·p_i − ρ with variances var_r·max((n·b_i)²,
// floor). Gauss–Newton from the total-least-squares line.
bool FitLine(const std::vector<Eigen::Vector2d>& p,
             const std::vector<Eigen::Vector2d>& b,
             double var_r,
             LineSegment* line) {
  if (p.size() < 2) return false;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& q : p) mean += q;
  mean /= static_cast<double>(p.size());
  Eigen::Matrix2d scatter = Eigen::Matrix2d::Zero();
  for (const auto& q : p) scatter += (q - mean) * (q - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(scatter);
  const Eigen::Vector2d n0 = eig.eigenvectors().col(0);
  double alpha = std::atan2(n0.y(), n0.x());
  double rho = n0.dot(mean);
  Eigen::Matrix2d H = Eigen::Matrix2d::Zero();
  for (int iteration = 0; iteration < 10; ++iteration) {
    const Eigen::Vector2d n(std::cos(alpha), std::sin(alpha));
    const Eigen::Vector2d dn(-std::sin(alpha), std::cos(alpha));
    H.setZero();
    Eigen::Vector2d g = Eigen::Vector2d::Zero();
    for (std::size_t i = 0; i < p.size(); ++i) {
      const double c = n.dot(b[i]);
      const double w = 1.0 / (var_r * std::max(c * c, kMinIncidence2));
      const Eigen::Vector2d J(dn.dot(p[i]), -1.0);
      const double e = n.dot(p[i]) - rho;
      H += w * J * J.transpose();
      g += w * J * e;
    }
    const Eigen::Vector2d step = H.ldlt().solve(-g);
    if (!step.allFinite()) return false;
    alpha += step[0];
    rho += step[1];
    if (step.norm() < 1e-12) break;
  }
  if (rho < 0) {  // Hessian normal form: ρ ≥ 0.
    rho = -rho;
    alpha += kPi;
  }
  const Eigen::LDLT<Eigen::Matrix2d> ldlt(H);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0)) return false;
  line->alpha_rad = WrapAngle(alpha);
  line->rho = rho;
  line->covariance = ldlt.solve(Eigen::Matrix2d::Identity());
  const Eigen::Vector2d n(std::cos(line->alpha_rad), std::sin(line->alpha_rad));
  const Eigen::Vector2d d(-n.y(), n.x());
  double t_min = std::numeric_limits<double>::infinity();
  double t_max = -t_min;
  for (const auto& q : p) {
    t_min = std::min(t_min, d.dot(q));
    t_max = std::max(t_max, d.dot(q));
  }
  line->first = rho * n + t_min * d;
  line->last = rho * n + t_max * d;
  line->num_points = static_cast<int>(p.size());
  return line->covariance.allFinite();
}

double MeanRange(const Segmenter& s, const Cluster& c) {
  double sum = 0.0;
  for (std::size_t k = 0; k < c.count; ++k) sum += s.Range(s.Beam(c, k));
  return sum / static_cast<double>(c.count);
}

// The bearing halfway between a cluster's end beams (unwrapped across the seam).
double MiddleBearing(const LaserScanRecord& scan, const Cluster& c) {
  return WrapAngle(scan.Bearing(c.start) +
                   0.5 * static_cast<double>(c.count - 1) * scan.angle_increment_rad);
}

}  // namespace

std::vector<ExtractedLandmark> ExtractSpikes(const LaserScanRecord& scan,
                                             const SpikeOptions& options) {
  std::vector<ExtractedLandmark> out;
  const Segmenter segmenter(scan, options.cluster_jump, options.min_range);
  const double step = scan.angle_increment_rad;
  for (const Cluster& c : segmenter.Clusters()) {
    double before = 0, after = 0;
    const Neighbour n0 = segmenter.Side(c, 0, &before);
    const Neighbour n1 = segmenter.Side(c, 1, &after);
    if (n0 != Neighbour::kFarther || n1 != Neighbour::kFarther) continue;
    const double first = segmenter.Range(c.start);
    const double last = segmenter.Range(segmenter.Beam(c, c.count - 1));
    if (LaserScanRecord::IsReturn(before) && before - first < options.min_jump) continue;
    if (LaserScanRecord::IsReturn(after) && after - last < options.min_jump) continue;
    const double mean = MeanRange(segmenter, c);
    // Each beam covers one beam spacing of the object's angular width.
    const double width = mean * static_cast<double>(c.count) * step;
    if (width > options.max_width) continue;
    double nearest = std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < c.count; ++k) {
      nearest = std::min(nearest, segmenter.Range(segmenter.Beam(c, k)));
    }
    const double radius = 0.5 * width;
    // Variances: the range of the nearest reading, and the radius from the
    // width, whose two ends are each known to one beam spacing (uniform);
    // the middle bearing likewise to half a spacing at either end.
    const double var_width = 2.0 * (mean * step) * (mean * step) / 12.0;
    Eigen::Matrix2d polar = Eigen::Matrix2d::Zero();
    polar(0, 0) = scan.var_range + 0.25 * var_width;
    polar(1, 1) = 2.0 * step * step / 12.0 / 4.0;
    ExtractedLandmark l;
    l.range = nearest + radius;
    l.bearing_rad = MiddleBearing(scan, c);
    l.covariance = polar;
    l.descriptor = width;
    const Eigen::Vector2d u(std::cos(l.bearing_rad), std::sin(l.bearing_rad));
    l.position = l.range * u;
    Eigen::Matrix2d J;
    J << u.x(), -l.range * u.y(), u.y(), l.range * u.x();
    l.position_covariance = J * polar * J.transpose();
    out.push_back(l);
  }
  return out;
}

std::vector<ExtractedLandmark> ExtractTrees(const LaserScanRecord& scan,
                                            const TreeOptions& options) {
  std::vector<ExtractedLandmark> out;
  const Segmenter segmenter(scan, options.cluster_jump, options.min_range);
  for (const Cluster& c : segmenter.Clusters()) {
    if (c.count < static_cast<std::size_t>(std::max(options.min_points, 3))) continue;
    double before = 0, after = 0;
    if (segmenter.Side(c, 0, &before) != Neighbour::kFarther ||
        segmenter.Side(c, 1, &after) != Neighbour::kFarther) {
      continue;  // Occluded or cut by the field of view: the arc is not the whole visible face.
    }
    std::vector<Eigen::Vector2d> points, beams;
    points.reserve(c.count);
    beams.reserve(c.count);
    for (std::size_t k = 0; k < c.count; ++k) {
      const std::size_t beam = segmenter.Beam(c, k);
      beams.emplace_back(BeamDirection(scan, beam));
      points.emplace_back(segmenter.Range(beam) * beams.back());
    }
    const double chord = (points.back() - points.front()).norm();
    if (chord > 2 * options.max_diameter) continue;  // Too wide to be a trunk.
    // Start behind the middle of the arc, half the chord deep.
    const double r0 = std::max(0.5 * chord, 0.5 * options.min_diameter);
    const double middle = MiddleBearing(scan, c);
    const Eigen::Vector2d u(std::cos(middle), std::sin(middle));
    Eigen::Vector3d theta;
    theta << (MeanRange(segmenter, c) + r0) * u, r0;
    Eigen::Matrix3d covariance;
    double chi2 = 0.0;
    if (!FitCircle(points, beams, scan.var_range, &theta, &covariance, &chi2)) continue;
    const double diameter = 2.0 * theta[2];
    if (!(diameter >= options.min_diameter && diameter <= options.max_diameter)) continue;
    const int dof = static_cast<int>(c.count) - 3;
    if (dof > 0 && chi2 > ChiSquareQuantile(options.fit_probability, dof)) continue;
    // The centre lies behind the arc (a concave fit is a corner, not a trunk).
    if (theta.head<2>().norm() <= MeanRange(segmenter, c)) continue;
    ExtractedLandmark l = FromPosition(theta.head<2>(), covariance.topLeftCorner<2, 2>());
    l.descriptor = diameter;
    out.push_back(l);
  }
  return out;
}

namespace {

// A scan's returns as sensor-frame points, each with its beam's direction.
struct ScanPoints {
  std::vector<Eigen::Vector2d> points, beams;
};

ScanPoints ReturnsAsPoints(const LaserScanRecord& scan, double min_range) {
  ScanPoints out;
  for (std::size_t k = 0; k < scan.ranges.size(); ++k) {
    const double r = scan.ranges[k];
    if (!LaserScanRecord::IsReturn(r) || r < min_range) continue;
    out.beams.emplace_back(BeamDirection(scan, k));
    out.points.emplace_back(r * out.beams.back());
  }
  return out;
}

// FitLine over the points `indices`, in that order.
bool FitLineTo(const ScanPoints& scan_points,
               const std::vector<std::size_t>& indices,
               double var_range,
               LineSegment* line) {
  std::vector<Eigen::Vector2d> p, b;
  for (std::size_t k : indices) {
    p.push_back(scan_points.points[k]);
    b.push_back(scan_points.beams[k]);
  }
  return FitLine(p, b, var_range, line);
}

// The fewest points a segment may have (a line needs two).
std::size_t MinLinePoints(const LineOptions& options) {
  return static_cast<std::size_t>(std::max(options.min_points, 2));
}

// One RANSAC round: of `options.iterations` lines through two points drawn
// from `remaining`, the inliers (among `remaining`) of the one with most.
std::vector<std::size_t> MostSupportedSampledLine(const std::vector<Eigen::Vector2d>& points,
                                                  const std::vector<std::size_t>& remaining,
                                                  const LineOptions& options,
                                                  std::mt19937_64* rng) {
  std::vector<std::size_t> best;
  for (int it = 0; it < options.iterations; ++it) {
    const std::size_t i = remaining[(*rng)() % remaining.size()];
    const std::size_t j = remaining[(*rng)() % remaining.size()];
    const Eigen::Vector2d d = points[j] - points[i];
    if (i == j || d.norm() < 1e-9) continue;
    const Eigen::Vector2d n = Eigen::Vector2d(-d.y(), d.x()).normalized();
    const double rho = n.dot(points[i]);
    std::vector<std::size_t> inliers;
    for (std::size_t k : remaining) {
      if (std::abs(n.dot(points[k]) - rho) < options.inlier_threshold) inliers.push_back(k);
    }
    if (inliers.size() > best.size()) best = std::move(inliers);
  }
  return best;
}

// Takes the inliers of the refit `line` out of *remaining, as (position
// along the line, point index) sorted by position. Where the refit kept too
// few of them, the sample's inliers `sample` are taken instead.
std::vector<std::pair<double, std::size_t>> TakePointsAlong(
    const std::vector<Eigen::Vector2d>& points,
    const LineSegment& line,
    const std::vector<std::size_t>& sample,
    const LineOptions& options,
    std::vector<std::size_t>* remaining) {
  const Eigen::Vector2d n(std::cos(line.alpha_rad), std::sin(line.alpha_rad));
  const Eigen::Vector2d d(-n.y(), n.x());
  std::vector<std::pair<double, std::size_t>> along;
  std::vector<std::size_t> kept;
  for (std::size_t k : *remaining) {
    if (std::abs(n.dot(points[k]) - line.rho) < options.inlier_threshold) {
      along.emplace_back(d.dot(points[k]), k);
    } else {
      kept.push_back(k);
    }
  }
  if (along.size() < MinLinePoints(options)) {  // The refit lost the sample's support.
    along.clear();
    kept.clear();
    for (std::size_t k : *remaining) {
      if (std::find(sample.begin(), sample.end(), k) != sample.end()) {
        along.emplace_back(d.dot(points[k]), k);
      } else {
        kept.push_back(k);
      }
    }
  }
  *remaining = std::move(kept);
  std::sort(along.begin(), along.end());
  return along;
}

// Cuts the points along one line wherever consecutive ones lie more than
// max_gap apart (one wall's line may cross several walls); every piece with
// enough points and length is fitted and appended to *segments, its points
// to *members. Returns whether any piece became a segment.
bool AddSegmentsAlong(const ScanPoints& scan_points,
                      const std::vector<std::pair<double, std::size_t>>& along,
                      const LineOptions& options,
                      double var_range,
                      std::vector<LineSegment>* segments,
                      std::vector<std::vector<std::size_t>>* members) {
  const std::size_t min_points = MinLinePoints(options);
  bool any = false;
  std::size_t run_start = 0;
  for (std::size_t i = 1; i <= along.size(); ++i) {
    if (i < along.size() && along[i].first - along[i - 1].first <= options.max_gap) continue;
    if (i - run_start >= min_points &&
        along[i - 1].first - along[run_start].first >= options.min_length) {
      std::vector<std::size_t> run;
      for (std::size_t k = run_start; k < i; ++k) run.push_back(along[k].second);
      LineSegment segment;
      if (FitLineTo(scan_points, run, var_range, &segment)) {
        segments->push_back(segment);
        members->push_back(std::move(run));
        any = true;
      }
    }
    run_start = i;
  }
  return any;
}

// Sequential RANSAC: finds the best-supported line among the points not yet
// used, refits it, and splits its inliers into segments; stops when too few
// points remain, at max_lines, or after three rounds in a row that found no
// segment. Fills *members with the points of each segment.
void FindSegmentsByRansac(const ScanPoints& scan_points,
                          const LineOptions& options,
                          double var_range,
                          std::vector<LineSegment>* segments,
                          std::vector<std::vector<std::size_t>>* members) {
  const std::vector<Eigen::Vector2d>& points = scan_points.points;
  std::vector<std::size_t> remaining(points.size());
  for (std::size_t i = 0; i < remaining.size(); ++i) remaining[i] = i;
  // mt19937_64's sequence is fixed by the standard; the index mapping is ours.
  std::mt19937_64 rng(options.seed);
  const std::size_t min_points = MinLinePoints(options);
  int failures = 0;
  while (remaining.size() >= min_points && static_cast<int>(segments->size()) < options.max_lines &&
         failures < 3) {
    const std::vector<std::size_t> best =
        MostSupportedSampledLine(points, remaining, options, &rng);
    if (best.size() < min_points) break;
    // Refit on the inliers, take the inliers of the refit line, and split them
    // where they leave gaps.
    LineSegment line;
    if (!FitLineTo(scan_points, best, var_range, &line)) {
      ++failures;
      // Take the sample's inliers out anyway so that the loop moves on.
      for (std::size_t k : best) remaining.erase(std::find(remaining.begin(), remaining.end(), k));
      continue;
    }
    const std::vector<std::pair<double, std::size_t>> along =
        TakePointsAlong(points, line, best, options, &remaining);
    const bool any = AddSegmentsAlong(scan_points, along, options, var_range, segments, members);
    failures = any ? 0 : failures + 1;
  }
}

// The segment that fits `point` best: within the inlier threshold and
// within max_gap of the segment's extent. −1 where none does, or where a
// second segment fits it within `ambiguous` as well (a point at a corner).
int BestFittingSegment(const Eigen::Vector2d& point,
                       const std::vector<LineSegment>& segments,
                       const LineOptions& options,
                       double ambiguous) {
  int best = -1;
  int fits = 0;
  double best_e = options.inlier_threshold;
  for (std::size_t s = 0; s < segments.size(); ++s) {
    const LineSegment& seg = segments[s];
    const Eigen::Vector2d n(std::cos(seg.alpha_rad), std::sin(seg.alpha_rad));
    const Eigen::Vector2d d(-n.y(), n.x());
    const double t = d.dot(point);
    const double t0 = std::min(d.dot(seg.first), d.dot(seg.last));
    const double t1 = std::max(d.dot(seg.first), d.dot(seg.last));
    const double e = std::abs(n.dot(point) - seg.rho);
    if (t < t0 - options.max_gap || t > t1 + options.max_gap) continue;
    fits += e < ambiguous ? 1 : 0;
    if (e < best_e) {
      best = static_cast<int>(s);
      best_e = e;
    }
  }
  return fits <= 1 ? best : -1;
}

// A line found first takes the points of its neighbours that lie within
// the threshold near a corner and is pulled by them: give every point to
// the segment it fits best (BestFittingSegment: none where a second segment
// fits it within 3σ of the range noise as well) and refit, twice.
void ReassignAndRefit(const ScanPoints& scan_points,
                      const LineOptions& options,
                      double var_range,
                      std::vector<LineSegment>* segments,
                      std::vector<std::vector<std::size_t>>* members) {
  const double ambiguous = 3.0 * std::sqrt(var_range);
  const std::size_t min_points = MinLinePoints(options);
  for (int round = 0; round < 2 && segments->size() > 1; ++round) {
    std::vector<std::vector<std::size_t>> assigned(segments->size());
    for (std::size_t k = 0; k < scan_points.points.size(); ++k) {
      const int best = BestFittingSegment(scan_points.points[k], *segments, options, ambiguous);
      if (best >= 0) assigned[static_cast<std::size_t>(best)].push_back(k);
    }
    for (std::size_t s = 0; s < segments->size(); ++s) {
      if (assigned[s].size() < min_points || assigned[s] == (*members)[s]) continue;
      LineSegment refit;
      if (FitLineTo(scan_points, assigned[s], var_range, &refit)) {
        (*segments)[s] = refit;
        (*members)[s] = assigned[s];
      }
    }
  }
}

// The corner where two segments' lines cross, if it lies within
// options.corner_gap of an end of each, with its covariance from the lines'.
// The caller checks the angle between them.
std::optional<ExtractedLandmark> CornerOf(const LineSegment& s1,
                                          const LineSegment& s2,
                                          const LineOptions& options) {
  const Eigen::Vector2d n1(std::cos(s1.alpha_rad), std::sin(s1.alpha_rad));
  const Eigen::Vector2d n2(std::cos(s2.alpha_rad), std::sin(s2.alpha_rad));
  Eigen::Matrix2d N;
  N.row(0) = n1.transpose();
  N.row(1) = n2.transpose();
  const Eigen::Matrix2d N_inv = N.inverse();
  const Eigen::Vector2d x = N_inv * Eigen::Vector2d(s1.rho, s2.rho);
  auto near_end = [&](const LineSegment& s) {
    return std::min((x - s.first).norm(), (x - s.last).norm()) <= options.corner_gap;
  };
  if (!near_end(s1) || !near_end(s2)) return std::nullopt;
  // n_k(α_k)·x = ρ_k: dx = N⁻¹ [dρ₁ − (n₁′·x) dα₁; dρ₂ − (n₂′·x) dα₂].
  const Eigen::Vector2d dn1(-n1.y(), n1.x()), dn2(-n2.y(), n2.x());
  Eigen::Matrix<double, 2, 4> J = Eigen::Matrix<double, 2, 4>::Zero();
  J.col(0) = -N_inv.col(0) * dn1.dot(x);
  J.col(1) = N_inv.col(0);
  J.col(2) = -N_inv.col(1) * dn2.dot(x);
  J.col(3) = N_inv.col(1);
  Eigen::Matrix4d lines = Eigen::Matrix4d::Zero();
  lines.topLeftCorner<2, 2>() = s1.covariance;
  lines.bottomRightCorner<2, 2>() = s2.covariance;
  return FromPosition(x, J * lines * J.transpose());
}

// Corners: where two segments meet at a wide enough angle.
std::vector<ExtractedLandmark> Corners(const std::vector<LineSegment>& segments,
                                       const LineOptions& options) {
  std::vector<ExtractedLandmark> corners;
  const double min_sin = std::sin(std::clamp(options.min_corner_angle, 0.0, kPi / 2));
  for (std::size_t i = 0; i < segments.size(); ++i) {
    for (std::size_t j = i + 1; j < segments.size(); ++j) {
      const LineSegment& s1 = segments[i];
      const LineSegment& s2 = segments[j];
      if (std::abs(std::sin(s1.alpha_rad - s2.alpha_rad)) < min_sin) continue;
      if (std::optional<ExtractedLandmark> corner = CornerOf(s1, s2, options)) {
        corners.push_back(*corner);
      }
    }
  }
  return corners;
}

}  // namespace

LineExtraction ExtractLines(const LaserScanRecord& scan, const LineOptions& options) {
  LineExtraction out;
  const ScanPoints scan_points = ReturnsAsPoints(scan, options.min_range);
  std::vector<std::vector<std::size_t>> members;  // Points of each segment.
  FindSegmentsByRansac(scan_points, options, scan.var_range, &out.segments, &members);
  ReassignAndRefit(scan_points, options, scan.var_range, &out.segments, &members);
  out.corners = Corners(out.segments, options);
  return out;
}

ScanRecord ExtractObservations(const LaserScanRecord& scan, const ExtractorOptions& options) {
  std::vector<ExtractedLandmark> landmarks;
  switch (options.method) {
    case ExtractionMethod::kSpike:
      landmarks = ExtractSpikes(scan, options.spike);
      break;
    case ExtractionMethod::kTrees:
      landmarks = ExtractTrees(scan, options.trees);
      break;
    case ExtractionMethod::kLines:
      landmarks = ExtractLines(scan, options.lines).corners;
      break;
  }
  ScanRecord out;
  out.time_s = scan.time_s;
  out.var_range = scan.var_range;
  out.var_bearing = scan.angle_increment_rad * scan.angle_increment_rad;
  out.observations.reserve(landmarks.size());
  for (const ExtractedLandmark& l : landmarks) {
    Observation obs;
    obs.range = l.range;
    obs.bearing_rad = l.bearing_rad;
    obs.true_id = kUnknownId;
    obs.descriptor = l.descriptor;
    obs.covariance = l.covariance;
    out.observations.push_back(obs);
  }
  return out;
}

void LabelWithTruth(const Pose2& true_pose,
                    const std::map<int, Eigen::Vector2d>& landmarks,
                    double gate,
                    ScanRecord* scan) {
  for (Observation& obs : scan->observations) {
    const Eigen::Vector2d at = true_pose.TransformFrom(Eigen::Vector2d(
        obs.range * std::cos(obs.bearing_rad), obs.range * std::sin(obs.bearing_rad)));
    int best = kFalseDetection;
    double best_distance = gate;
    for (const auto& [id, p] : landmarks) {
      const double d = (p - at).norm();
      if (d <= best_distance) {
        best = id;
        best_distance = d;
      }
    }
    obs.true_id = best;
  }
}

}  // namespace fullslam
