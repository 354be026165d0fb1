// Scan matchers (scan_matching.h): the reference (grid, normals), point-to-line
// ICP and the correlative branch-and-bound search.
#include "fullslam/frontend/scan_matching.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>
#include <tuple>
#include <utility>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "fullslam/geometry/angle.h"

namespace fullslam {

namespace {

// Coordinates beyond this [m] are refused: they are corrupt data, and grid
// indices computed from them would overflow.
constexpr double kMaxCoordinate = 1e7;
// The nearest-neighbour grid has at most this many cells (bigger extents get
// bigger cells: slower, never wrong).
constexpr double kMaxNeighbourCells = 4.0e6;
// Smallest squared cosine between a beam and a line normal in the noise
// model (incidence beyond ~77°): grazing points carry errors the range noise
// does not describe.
constexpr double kMinIncidence2 = 0.05;
// Neighbours a normal is fitted from, at most.
constexpr std::size_t kMaxNormalNeighbours = 32;

std::string Number(double value) {
  char text[64];
  std::snprintf(text, sizeof(text), "%g", value);
  return text;
}

// "icp.huber = -1: must be >= 0" when `ok` is false.
Status Check(bool ok, const char* field, double value, const char* rule) {
  if (ok) return Status::Ok();
  return Status::InvalidArgument(std::string(field) + " = " + Number(value) + ": must be " + rule);
}

using Rule = std::pair<bool, std::tuple<const char*, double, const char*>>;

template <std::size_t N>
Status CheckAll(const Rule (&rules)[N]) {
  for (const Rule& rule : rules) {
    Status s = Check(
        rule.first, std::get<0>(rule.second), std::get<1>(rule.second), std::get<2>(rule.second));
    if (!s.ok()) return s;
  }
  return Status::Ok();
}

bool Positive(double x) { return std::isfinite(x) && x > 0; }
bool NonNegative(double x) { return std::isfinite(x) && x >= 0; }

bool Usable(const Eigen::Vector2d& p) {
  return std::isfinite(p.x()) && std::isfinite(p.y()) && std::abs(p.x()) <= kMaxCoordinate &&
         std::abs(p.y()) <= kMaxCoordinate;
}

// The first unusable point of a set, named, or OK.
Status CheckPoints(const std::vector<Eigen::Vector2d>& points, const char* what) {
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!Usable(points[i])) {
      return Status::InvalidArgument(std::string(what) + " point " + std::to_string(i) + " (" +
                                     Number(points[i].x()) + ", " + Number(points[i].y()) +
                                     ") is not finite or lies beyond 1e7 m");
    }
  }
  return Status::Ok();
}

Status CheckInputs(const MatchReference& reference,
                   const std::vector<Eigen::Vector2d>& current,
                   const Pose2& initial) {
  if (!reference.status().ok()) {
    return Status::InvalidArgument("reference: " + reference.status().message());
  }
  if (reference.size() == 0) return Status::InvalidArgument("the reference has no points");
  if (current.empty()) return Status::InvalidArgument("the current scan has no points");
  if (Status s = CheckPoints(current, "current"); !s.ok()) return s;
  if (!Usable(initial.translation()) || !std::isfinite(initial.theta())) {
    return Status::InvalidArgument("the initial pose (" + Number(initial.x()) + ", " +
                                   Number(initial.y()) + ", " + Number(initial.theta()) +
                                   ") is not finite or lies beyond 1e7 m");
  }
  return Status::Ok();
}

// The options, then the inputs.
template <typename Options>
Status CheckCall(const Options& options,
                 const MatchReference& reference,
                 const std::vector<Eigen::Vector2d>& current,
                 const Pose2& initial) {
  if (Status s = options.Validate(); !s.ok()) return s;
  return CheckInputs(reference, current, initial);
}

ScanMatch Failed(std::string message) {
  ScanMatch match;
  match.ok = false;
  match.message = std::move(message);
  return match;
}

// Line fit of a neighbourhood: centroid, unit normal (smaller axis) and the
// scatter's eigenvalues (mean squared spread), smaller first.
struct LineFit {
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  Eigen::Vector2d normal = Eigen::Vector2d::Zero();
  double lambda_min = 0.0;
  double lambda_max = 0.0;
};

LineFit FitLine(const std::vector<Eigen::Vector2d>& points,
                const std::vector<int>& members,
                const std::vector<std::uint8_t>& keep) {
  LineFit fit;
  double count = 0;
  for (std::size_t k = 0; k < members.size(); ++k) {
    if (!keep[k]) continue;
    fit.centroid += points[static_cast<std::size_t>(members[k])];
    count += 1;
  }
  if (count == 0) return fit;
  fit.centroid /= count;
  double a = 0, b = 0, c = 0;
  for (std::size_t k = 0; k < members.size(); ++k) {
    if (!keep[k]) continue;
    const Eigen::Vector2d d = points[static_cast<std::size_t>(members[k])] - fit.centroid;
    a += d.x() * d.x();
    b += d.x() * d.y();
    c += d.y() * d.y();
  }
  a /= count;
  b /= count;
  c /= count;
  const double mean = 0.5 * (a + c);
  const double radius = std::hypot(0.5 * (a - c), b);
  fit.lambda_min = std::max(0.0, mean - radius);
  fit.lambda_max = mean + radius;
  const double phi = 0.5 * std::atan2(2 * b, a - c);  // The major axis.
  fit.normal = Eigen::Vector2d(-std::sin(phi), std::cos(phi));
  return fit;
}

}  // namespace

std::vector<Eigen::Vector2d> ScanToPoints(const LaserScanRecord& scan, double max_range_fraction) {
  std::vector<Eigen::Vector2d> points;
  if (!std::isfinite(max_range_fraction) || !std::isfinite(scan.max_range)) return points;
  const double limit = max_range_fraction * scan.max_range;
  points.reserve(scan.ranges.size());
  for (std::size_t k = 0; k < scan.ranges.size(); ++k) {
    const double r = scan.ranges[k];
    const double bearing = scan.Bearing(k);
    if (!std::isfinite(r) || r < 0 || r >= limit || !std::isfinite(bearing)) continue;
    points.emplace_back(r * std::cos(bearing), r * std::sin(bearing));
  }
  return points;
}

Status ReferenceOptions::Validate() const {
  const Rule rules[] = {
      {Positive(normal_radius), {"normal_radius", normal_radius, "> 0"}},
      {min_neighbours >= 2, {"min_neighbours", min_neighbours, ">= 2"}},
      {max_flatness > 0 && max_flatness <= 1, {"max_flatness", max_flatness, "in (0, 1]"}},
      {min_support > 0.5 && min_support <= 1, {"min_support", min_support, "in (0.5, 1]"}},
  };
  return CheckAll(rules);
}

MatchReference::MatchReference(std::vector<Eigen::Vector2d> points, double normal_radius)
    : points_(std::move(points)) {
  options_.normal_radius = normal_radius;
  viewpoints_.assign(points_.size(), Eigen::Vector2d::Zero());
  Build();
}

MatchReference::MatchReference(std::vector<Eigen::Vector2d> points, const ReferenceOptions& options)
    : options_(options), points_(std::move(points)) {
  viewpoints_.assign(points_.size(), Eigen::Vector2d::Zero());
  Build();
}

MatchReference::MatchReference(std::vector<Eigen::Vector2d> points,
                               std::vector<Eigen::Vector2d> viewpoints,
                               const ReferenceOptions& options)
    : options_(options), points_(std::move(points)), viewpoints_(std::move(viewpoints)) {
  Build();
}

MatchReference MatchReference::FromScans(const std::vector<Pose2>& poses,
                                         const std::vector<std::vector<Eigen::Vector2d>>& scans,
                                         const ReferenceOptions& options) {
  std::vector<Eigen::Vector2d> points, viewpoints;
  if (poses.size() != scans.size()) {
    MatchReference bad({}, options);
    bad.status_ = Status::InvalidArgument(std::to_string(poses.size()) + " poses for " +
                                          std::to_string(scans.size()) + " scans");
    return bad;
  }
  for (std::size_t s = 0; s < scans.size(); ++s) {
    for (const Eigen::Vector2d& p : scans[s]) {
      points.push_back(poses[s].TransformFrom(p));
      viewpoints.push_back(poses[s].translation());
    }
  }
  return MatchReference(std::move(points), std::move(viewpoints), options);
}

void MatchReference::Build() {
  normals_.assign(points_.size(), Eigen::Vector2d::Zero());
  has_normal_.assign(points_.size(), 0);
  centroids_.assign(points_.size(), Eigen::Vector2d::Zero());
  spreads_.assign(points_.size(), 0.0);
  support_start_.assign(points_.size() + 1, 0);
  status_ = options_.Validate();
  if (status_.ok() && viewpoints_.size() != points_.size()) {
    status_ = Status::InvalidArgument(std::to_string(viewpoints_.size()) + " viewpoints for " +
                                      std::to_string(points_.size()) + " points");
  }
  if (status_.ok()) status_ = CheckPoints(points_, "reference");
  if (status_.ok()) status_ = CheckPoints(viewpoints_, "viewpoint of reference");
  if (status_.ok() && points_.size() >= std::numeric_limits<std::uint32_t>::max()) {
    status_ = Status::InvalidArgument("too many reference points");
  }
  if (!status_.ok() || points_.empty()) return;
  min_ = max_ = points_.front();
  for (const Eigen::Vector2d& p : points_) {
    min_ = min_.cwiseMin(p);
    max_ = max_.cwiseMax(p);
  }
  BuildGrid();
  EstimateNormals();
}

void MatchReference::BuildGrid() {
  const Eigen::Vector2d extent = max_ - min_;
  cell_ = std::max(options_.normal_radius, 0.1);
  while ((extent.x() / cell_ + 1) * (extent.y() / cell_ + 1) > kMaxNeighbourCells) cell_ *= 2;
  nx_ = static_cast<long>(std::floor(extent.x() / cell_)) + 1;
  ny_ = static_cast<long>(std::floor(extent.y() / cell_)) + 1;
  const auto cells = static_cast<std::size_t>(nx_ * ny_);
  cell_start_.assign(cells + 1, 0);
  std::vector<std::uint32_t> cell_of(points_.size());
  for (std::size_t i = 0; i < points_.size(); ++i) {
    long cx = 0, cy = 0;
    CellOf(points_[i], &cx, &cy);
    cell_of[i] = static_cast<std::uint32_t>(cy * nx_ + cx);
    ++cell_start_[cell_of[i] + 1];
  }
  for (std::size_t c = 0; c < cells; ++c) cell_start_[c + 1] += cell_start_[c];
  cell_order_.resize(points_.size());
  std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (std::size_t i = 0; i < points_.size(); ++i) {
    cell_order_[fill[cell_of[i]]++] = static_cast<std::uint32_t>(i);
  }
}

// The cell of p, clamped to the grid; false when p lies outside it.
bool MatchReference::CellOf(const Eigen::Vector2d& p, long* cx, long* cy) const {
  const double fx = std::floor((p.x() - min_.x()) / cell_);
  const double fy = std::floor((p.y() - min_.y()) / cell_);
  const bool inside =
      fx >= 0 && fy >= 0 && fx < static_cast<double>(nx_) && fy < static_cast<double>(ny_);
  *cx = static_cast<long>(std::clamp(fx, 0.0, static_cast<double>(nx_ - 1)));
  *cy = static_cast<long>(std::clamp(fy, 0.0, static_cast<double>(ny_ - 1)));
  return inside;
}

int MatchReference::Nearest(const Eigen::Vector2d& p, double max_distance) const {
  if (nx_ == 0 || !Usable(p) || !(max_distance > 0)) return -1;
  max_distance = std::min(max_distance, (max_ - min_).norm() + 1.0 + 2 * cell_);
  if (p.x() < min_.x() - max_distance || p.y() < min_.y() - max_distance ||
      p.x() > max_.x() + max_distance || p.y() > max_.y() + max_distance) {
    return -1;
  }
  // The query's cell, unclamped (it may lie outside the grid).
  const auto qx = static_cast<long>(std::floor((p.x() - min_.x()) / cell_));
  const auto qy = static_cast<long>(std::floor((p.y() - min_.y()) / cell_));
  const long rings = static_cast<long>(std::ceil(max_distance / cell_));
  double best_d2 = max_distance * max_distance;
  int best = -1;
  auto visit = [&](long cx, long cy) {
    if (cx < 0 || cy < 0 || cx >= nx_ || cy >= ny_) return;
    const auto c = static_cast<std::size_t>(cy * nx_ + cx);
    for (std::uint32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
      const double d2 = (points_[cell_order_[k]] - p).squaredNorm();
      if (d2 <= best_d2) {
        best_d2 = d2;
        best = static_cast<int>(cell_order_[k]);
      }
    }
  };
  for (long ring = 0; ring <= rings; ++ring) {
    for (long cx = qx - ring; cx <= qx + ring; ++cx) {
      visit(cx, qy - ring);
      if (ring > 0) visit(cx, qy + ring);
    }
    for (long cy = qy - ring + 1; cy <= qy + ring - 1; ++cy) {
      visit(qx - ring, cy);
      visit(qx + ring, cy);
    }
    // Every point of the next ring is at least ring·cell away.
    const double reach = static_cast<double>(ring) * cell_;
    if (best >= 0 && best_d2 <= reach * reach) break;
  }
  return best;
}

void MatchReference::Within(const Eigen::Vector2d& p, double radius, std::vector<int>* out) const {
  out->clear();
  if (nx_ == 0 || !Usable(p) || !(radius >= 0) || !std::isfinite(radius)) return;
  long x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  const Eigen::Vector2d r(radius, radius);
  const Eigen::Vector2d lo = (p - r).cwiseMax(min_), hi = (p + r).cwiseMin(max_);
  if (lo.x() > hi.x() || lo.y() > hi.y()) return;
  CellOf(lo, &x0, &y0);
  CellOf(hi, &x1, &y1);
  const double r2 = radius * radius;
  for (long cy = y0; cy <= y1; ++cy) {
    for (long cx = x0; cx <= x1; ++cx) {
      const auto c = static_cast<std::size_t>(cy * nx_ + cx);
      for (std::uint32_t k = cell_start_[c]; k < cell_start_[c + 1]; ++k) {
        if ((points_[cell_order_[k]] - p).squaredNorm() <= r2) {
          out->push_back(static_cast<int>(cell_order_[k]));
        }
      }
    }
  }
}

namespace {

// 1.4826 · the median of |r|: a robust σ of residuals (exact while more
// than half of them are).
double RobustScale(std::vector<double>* abs_residuals) {
  auto middle = abs_residuals->begin() + static_cast<long>(abs_residuals->size() / 2);
  std::nth_element(abs_residuals->begin(), middle, abs_residuals->end());
  return 1.4826 * *middle;
}

// The least-median-of-squares line through `anchor` among the lines through
// it and each neighbour (at most 24, spread over the neighbourhood): its
// unit normal. Robust to a minority from another wall, scale-free.
Eigen::Vector2d LeastMedianNormal(const std::vector<Eigen::Vector2d>& points,
                                  const std::vector<int>& members,
                                  const Eigen::Vector2d& anchor,
                                  std::vector<double>* scratch) {
  Eigen::Vector2d best_normal = Eigen::Vector2d::Zero();
  double best = std::numeric_limits<double>::infinity();
  const std::size_t stride = std::max<std::size_t>(1, members.size() / 24);
  for (std::size_t c = 0; c < members.size(); c += stride) {
    const Eigen::Vector2d d = points[static_cast<std::size_t>(members[c])] - anchor;
    const double length = d.norm();
    if (!(length > 0)) continue;
    const Eigen::Vector2d normal(-d.y() / length, d.x() / length);
    scratch->clear();
    for (int m : members) {
      scratch->push_back(std::abs(normal.dot(points[static_cast<std::size_t>(m)] - anchor)));
    }
    // Only a candidate with more than half of its distances below the best
    // median so far can beat it: count before selecting.
    const double raw_best = best / 1.4826;
    const auto below = static_cast<std::size_t>(std::count_if(
        scratch->begin(), scratch->end(), [raw_best](double r) { return r < raw_best; }));
    if (2 * below <= scratch->size()) continue;
    const double median = RobustScale(scratch);
    if (median < best) {
      best = median;
      best_normal = normal;
    }
  }
  return best_normal;
}

}  // namespace

namespace {

// The distances of the members to a line, and the members within `gate`.
std::size_t Support(const std::vector<Eigen::Vector2d>& points,
                    const std::vector<int>& members,
                    const LineFit& line,
                    std::vector<double>* residuals,
                    std::vector<std::uint8_t>* keep,
                    double* gate,
                    double floor) {
  residuals->clear();
  for (int m : members) {
    residuals->push_back(
        std::abs(line.normal.dot(points[static_cast<std::size_t>(m)] - line.centroid)));
  }
  std::vector<double> scratch = *residuals;
  *gate = std::max(3 * RobustScale(&scratch), floor);
  keep->assign(members.size(), 0);
  std::size_t kept = 0;
  for (std::size_t k = 0; k < members.size(); ++k) {
    (*keep)[k] = (*residuals)[k] <= *gate ? 1 : 0;
    kept += (*keep)[k];
  }
  return kept;
}

}  // namespace

// The normal of point `self` from its neighbourhood `members`: the
// least-median-of-squares line through the point (scale-free, robust to a
// corner's minority wall), then three rounds of a PCA of the neighbours
// within 3 robust σ (1.4826 · median distance) of the line, so that the
// minority leaves the fit (on noise-free data the line becomes exact).
// Well defined when at least min_neighbours and a min_support share of the
// neighbourhood support the final line, the point itself among them, no
// neighbour lies just outside the support (between 1 and 3 gates: a second
// wall meeting this one), and the support is flat. Zero otherwise.
bool MatchReference::FitOf(std::size_t self,
                           const std::vector<int>& members,
                           Eigen::Vector2d* normal,
                           Eigen::Vector2d* centroid,
                           std::vector<std::uint8_t>* keep) const {
  const auto min_points = static_cast<std::size_t>(std::max(options_.min_neighbours, 2));
  if (members.size() < min_points) return false;
  std::vector<double> residuals;
  LineFit fit;
  fit.centroid = points_[self];
  fit.normal = LeastMedianNormal(points_, members, points_[self], &residuals);
  if (fit.normal.isZero()) return false;
  const double floor = 1e-9 * options_.normal_radius;
  double gate = 0;
  for (int round = 0; round < 3; ++round) {
    if (Support(points_, members, fit, &residuals, keep, &gate, floor) < min_points) return false;
    fit = FitLine(points_, members, *keep);
  }
  const std::size_t kept = Support(points_, members, fit, &residuals, keep, &gate, floor);
  if (kept < min_points ||
      static_cast<double>(kept) < options_.min_support * static_cast<double>(members.size())) {
    return false;
  }
  for (std::size_t k = 0; k < members.size(); ++k) {
    if (static_cast<std::size_t>(members[k]) == self && !(*keep)[k]) return false;
    if (residuals[k] > gate && residuals[k] <= 3 * gate) return false;
  }
  fit = FitLine(points_, members, *keep);
  if (!(fit.lambda_max > 0) || fit.lambda_min > options_.max_flatness * fit.lambda_max) {
    return false;
  }
  *normal = fit.normal;
  *centroid = fit.centroid;
  return true;
}

namespace {

// At most kMaxNormalNeighbours of a dense neighbourhood (a local map of many
// scans), evenly spread over it, the point itself among them: the fit's cost
// stays bounded and its accuracy hardly changes.
void ThinNeighbours(int self, std::vector<int>* members) {
  if (members->size() <= kMaxNormalNeighbours) return;
  const double stride = static_cast<double>(members->size()) / kMaxNormalNeighbours;
  std::vector<int> thinned{self};
  for (std::size_t k = 0; k < kMaxNormalNeighbours; ++k) {
    const int m = (*members)[static_cast<std::size_t>(static_cast<double>(k) * stride)];
    if (m != self) thinned.push_back(m);
  }
  members->swap(thinned);
}

}  // namespace

void MatchReference::EstimateNormals() {
  std::vector<int> members;
  std::vector<std::uint8_t> keep;
  centroids_.assign(points_.size(), Eigen::Vector2d::Zero());
  spreads_.assign(points_.size(), 0.0);
  support_start_.assign(points_.size() + 1, 0);
  support_.clear();
  for (std::size_t i = 0; i < points_.size(); ++i) {
    Within(points_[i], options_.normal_radius, &members);
    ThinNeighbours(static_cast<int>(i), &members);
    Eigen::Vector2d normal, centroid;
    if (FitOf(i, members, &normal, &centroid, &keep)) {
      normals_[i] = normal;
      centroids_[i] = centroid;
      has_normal_[i] = 1;
      ++num_normals_;
      const Eigen::Vector2d tangent(normal.y(), -normal.x());
      for (std::size_t k = 0; k < members.size(); ++k) {
        if (!keep[k]) continue;
        support_.push_back(static_cast<std::uint32_t>(members[k]));
        const double u = tangent.dot(points_[static_cast<std::size_t>(members[k])] - centroid);
        spreads_[i] += u * u;
      }
    }
    support_start_[i + 1] = static_cast<std::uint32_t>(support_.size());
  }
}

// ---------------------------------------------------------------------------
// Point-to-line ICP.

Status IcpOptions::Validate() const {
  const Rule rules[] = {
      {max_iterations >= 1, {"icp.max_iterations", max_iterations, ">= 1"}},
      {Positive(max_correspondence_distance),
       {"icp.max_correspondence_distance", max_correspondence_distance, "> 0"}},
      {NonNegative(huber), {"icp.huber", huber, ">= 0"}},
      {Positive(point_sigma), {"icp.point_sigma", point_sigma, "> 0"}},
      {Positive(inlier_gate), {"icp.inlier_gate", inlier_gate, "> 0"}},
      {Positive(inlier_distance), {"icp.inlier_distance", inlier_distance, "> 0"}},
      {min_correspondences >= 3,
       {"icp.min_correspondences", static_cast<double>(min_correspondences), ">= 3"}},
      {Positive(translation_tolerance),
       {"icp.translation_tolerance", translation_tolerance, "> 0"}},
      {Positive(rotation_tolerance), {"icp.rotation_tolerance", rotation_tolerance, "> 0"}},
  };
  return CheckAll(rules);
}

namespace {

// One current point against the line of its nearest reference point.
struct Pair {
  int ref = -1;
  std::size_t current = 0;                      // Index of the current point.
  Eigen::Vector3d J = Eigen::Vector3d::Zero();  // ∂e/∂(x, y, θ).
  double e = 0.0;                               // Signed point-to-line distance [m].
  double var_current = 0.0;                     // Of e, from the current point's range noise.
  double var_reference = 0.0;                   // Of e, from the reference points'.
  double u = 0.0;  // Along the reference line from its line point [m] (fitted lines).
  double Variance() const { return var_current + var_reference; }
};

double Incidence2(const Eigen::Vector2d& normal, const Eigen::Vector2d& beam) {
  const double length = beam.norm();
  if (!(length > 0)) return 1.0;
  const double c = normal.dot(beam) / length;
  return std::max(c * c, kMinIncidence2);
}

void FindPairs(const MatchReference& reference,
               const std::vector<Eigen::Vector2d>& current,
               const Pose2& T,
               const IcpOptions& options,
               const std::vector<std::uint8_t>* mask,
               std::vector<Pair>* pairs) {
  pairs->clear();
  const Eigen::Matrix2d R = T.rotation();
  const Eigen::Vector2d t = T.translation();
  const double var = options.point_sigma * options.point_sigma;
  for (std::size_t i = 0; i < current.size(); ++i) {
    if (mask != nullptr && !(*mask)[i]) continue;
    const Eigen::Vector2d Rp = R * current[i];
    const Eigen::Vector2d q = Rp + t;
    const int j = reference.Nearest(q, options.max_correspondence_distance);
    if (j < 0 || !reference.has_normal(static_cast<std::size_t>(j))) continue;
    const auto jj = static_cast<std::size_t>(j);
    const Eigen::Vector2d& n = reference.normal(jj);
    const Eigen::Vector2d& r = reference.points()[jj];
    // The line through the point itself, or its fitted line.
    const Eigen::Vector2d& anchor = options.line_through_point ? r : reference.line_point(jj);
    Pair pair;
    pair.ref = j;
    pair.current = i;
    pair.e = n.dot(q - anchor);
    pair.u = n.y() * (q - anchor).x() - n.x() * (q - anchor).y();
    pair.J = Eigen::Vector3d(n.x(), n.y(), n.x() * -Rp.y() + n.y() * Rp.x());
    pair.var_current = var * Incidence2(n, Rp);
    if (options.reference_noise) {
      // The line's offset at the pair: the point's noise, or the fit's
      // (a regression line's prediction variance, 1/k + u²/Σu²).
      const double share =
          options.line_through_point
              ? 1.0
              : 1.0 / static_cast<double>(reference.support_end(jj) - reference.support_begin(jj)) +
                    pair.u * pair.u / reference.support_spread(jj);
      pair.var_reference = var * Incidence2(n, r - reference.viewpoint(jj)) * share;
    }
    pairs->push_back(pair);
  }
}

// The weight of a pair: 1/σ², times Huber's IRLS factor while converging.
double Weight(const Pair& pair, const IcpOptions& options, bool robust) {
  const double var = pair.Variance();
  if (!robust) return 1.0 / var;
  const double a = std::abs(pair.e);
  const double huber = options.huber > 0 && a > options.huber ? options.huber / a : 1.0;
  return huber / var;
}

struct NormalEquations {
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  Eigen::Vector3d g = Eigen::Vector3d::Zero();
  std::size_t used = 0;
};

NormalEquations Accumulate(const std::vector<Pair>& pairs, const IcpOptions& options, bool robust) {
  NormalEquations eq;
  for (const Pair& pair : pairs) {
    const double w = Weight(pair, options, robust);
    if (w == 0) continue;
    eq.H.noalias() += w * pair.J * pair.J.transpose();
    eq.g += w * pair.e * pair.J;
    ++eq.used;
  }
  return eq;
}

// H with θ scaled by the current scan's RMS range, so that one threshold
// tells a rank-deficient geometry (a corridor, a single wall) for both units.
bool WellConditioned(const Eigen::Matrix3d& H, double length) {
  const Eigen::Vector3d scale(1.0, 1.0, 1.0 / std::max(length, 1e-3));
  const Eigen::Matrix3d Hs = scale.asDiagonal() * H * scale.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(Hs, Eigen::EigenvaluesOnly);
  if (eig.info() != Eigen::Success) return false;
  const Eigen::Vector3d& lambda = eig.eigenvalues();
  return std::isfinite(lambda(2)) && lambda(2) > 0 && lambda(0) > 1e-10 * lambda(2);
}

// The signed cosine between a beam and a normal, kept away from zero as
// Incidence2 is.
double Incidence(const Eigen::Vector2d& normal, const Eigen::Vector2d& beam) {
  const double length = beam.norm();
  if (!(length > 0)) return 1.0;
  const double c = normal.dot(beam) / length;
  const double floor = std::sqrt(kMinIncidence2);
  return std::abs(c) >= floor ? c : (c < 0 ? -floor : floor);
}

// B's reference part: each reference point's range noise η_l moves the
// offset of every line it supports; the gradient moves by Σ_l G_l η_l with
// G_l = Σ_pairs w J ∂e/∂η_l (∂e/∂η_l = −(n·b_l)·(1/k + u·u_l/Σu²) for a
// fitted line, −(n·b_l) for the line through the point l itself), so pairs
// that share reference points are correlated as they should be.
Eigen::Matrix3d ReferenceNoise(const MatchReference& reference,
                               const std::vector<Pair>& pairs,
                               const IcpOptions& options) {
  std::vector<Eigen::Vector3d> G(reference.size(), Eigen::Vector3d::Zero());
  std::vector<std::uint32_t> touched;
  for (const Pair& pair : pairs) {
    const auto j = static_cast<std::size_t>(pair.ref);
    const Eigen::Vector2d& n = reference.normal(j);
    const Eigen::Vector3d wj = Weight(pair, options, false) * pair.J;
    auto add = [&](std::uint32_t l, double share) {
      const Eigen::Vector2d& p = reference.points()[l];
      if (G[l].isZero()) touched.push_back(l);
      G[l] += share * Incidence(n, p - reference.viewpoint(l)) * wj;
    };
    if (options.line_through_point) {
      add(static_cast<std::uint32_t>(j), 1.0);
      continue;
    }
    const auto k = static_cast<double>(reference.support_end(j) - reference.support_begin(j));
    const Eigen::Vector2d tangent(n.y(), -n.x());
    for (const std::uint32_t* l = reference.support_begin(j); l != reference.support_end(j); ++l) {
      const double u_l = tangent.dot(reference.points()[*l] - reference.line_point(j));
      add(*l, 1.0 / k + pair.u * u_l / reference.support_spread(j));
    }
  }
  Eigen::Matrix3d B = Eigen::Matrix3d::Zero();
  for (std::uint32_t l : touched) B.noalias() += G[l] * G[l].transpose();
  return options.point_sigma * options.point_sigma * B;
}

// The covariance of the gated weighted least-squares estimate: H⁻¹ B H⁻¹,
// B the covariance of the gradient under both scans' range noise.
Eigen::Matrix3d Covariance(const MatchReference& reference,
                           const std::vector<Pair>& pairs,
                           const IcpOptions& options) {
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero(), B = Eigen::Matrix3d::Zero();
  for (const Pair& pair : pairs) {
    const double w = Weight(pair, options, /*robust=*/false);
    H.noalias() += w * pair.J * pair.J.transpose();
    B.noalias() += w * w * pair.var_current * pair.J * pair.J.transpose();
  }
  if (options.reference_noise) B += ReferenceNoise(reference, pairs, options);
  const Eigen::Matrix3d H_inv = H.ldlt().solve(Eigen::Matrix3d::Identity());
  const Eigen::Matrix3d C = H_inv * B * H_inv;
  return 0.5 * (C + C.transpose());
}

// Fraction of current points with a reference point within `distance`.
std::size_t CountInliers(const MatchReference& reference,
                         const std::vector<Eigen::Vector2d>& current,
                         const Pose2& T,
                         double distance) {
  std::size_t inliers = 0;
  for (const Eigen::Vector2d& p : current) {
    if (reference.Nearest(T.TransformFrom(p), distance) >= 0) ++inliers;
  }
  return inliers;
}

double RmsRange(const std::vector<Eigen::Vector2d>& points) {
  double sum = 0;
  for (const Eigen::Vector2d& p : points) sum += p.squaredNorm();
  return std::sqrt(sum / static_cast<double>(points.size()));
}

// A Gauss–Newton step, clamped to the correspondence distance and 0.3 rad.
Eigen::Vector3d Step(const NormalEquations& eq, const IcpOptions& options) {
  Eigen::Vector3d delta = -eq.H.ldlt().solve(eq.g);
  const double scale = std::max({1.0,
                                 delta.head<2>().norm() / options.max_correspondence_distance,
                                 std::abs(delta.z()) / 0.3});
  return delta / scale;
}

}  // namespace

namespace {

// Gauss–Newton with pairs re-found at every iteration, until a step is below
// the tolerances or 1% of a standard deviation (δᵀHδ < 10⁻⁴, H the
// information), or `budget` iterations, or steps below one standard
// deviation stop shrinking (a limit cycle: converged = false). Robust: Huber weights; `mask`: only
// those current points.
struct Iteration {
  Status status;
  bool converged = false;
  bool stalled = false;                                    // In a limit cycle (stopped halfway).
  double shift = std::numeric_limits<double>::infinity();  // δᵀHδ of the last step.
  Eigen::Vector3d delta = Eigen::Vector3d::Zero();
};

Iteration Iterate(const MatchReference& reference,
                  const std::vector<Eigen::Vector2d>& current,
                  const IcpOptions& options,
                  bool robust,
                  const std::vector<std::uint8_t>* mask,
                  int budget,
                  Pose2* T,
                  int* iterations) {
  Iteration out;
  std::vector<Pair> pairs;
  const double length = RmsRange(current);
  double smallest = std::numeric_limits<double>::infinity();
  int since_smallest = 0;
  double damping = 1.0;
  for (int k = 0; k < budget; ++k) {
    FindPairs(reference, current, *T, options, mask, &pairs);
    const NormalEquations eq = Accumulate(pairs, options, robust);
    if (eq.used < options.min_correspondences) {
      out.status =
          Status::InvalidArgument("only " + std::to_string(eq.used) + " point-to-line pairs (" +
                                  std::to_string(options.min_correspondences) +
                                  " needed) at iteration " + std::to_string(*iterations));
      return out;
    }
    if (!WellConditioned(eq.H, length)) {
      out.status = Status::InvalidArgument(
          "the pairs do not constrain x, y and theta (degenerate geometry)");
      return out;
    }
    // A step that turns back on the last one (pairs flipping, or a weakly
    // constrained direction) halves the step length; steps that go on
    // restore it.
    const Eigen::Vector3d full = Step(eq, options);
    damping = k > 0 && full.dot(eq.H * out.delta) < 0 ? std::max(0.5 * damping, 1.0 / 16)
                                                      : std::min(1.0, 2 * damping);
    out.delta = damping * full;
    *T = Pose2(T->x() + out.delta.x(), T->y() + out.delta.y(), T->theta() + out.delta.z());
    ++*iterations;
    out.shift = full.dot(eq.H * full);
    if ((out.delta.head<2>().norm() < options.translation_tolerance &&
         std::abs(out.delta.z()) < options.rotation_tolerance) ||
        out.shift < 1e-4) {
      out.converged = true;
      return out;
    }
    // Stalled within a standard deviation: pairs flipping back and forth
    // between a few poses, no step halving the smallest so far in six
    // iterations. Stop halfway back along the last step.
    if (out.shift < 0.5 * smallest) {
      smallest = out.shift;
      since_smallest = 0;
    } else if (++since_smallest >= 6 && out.shift < 1) {
      *T = Pose2(T->x() - 0.5 * out.delta.x(),
                 T->y() - 0.5 * out.delta.y(),
                 T->theta() - 0.5 * out.delta.z());
      out.stalled = true;
      return out;
    }
  }
  return out;
}

}  // namespace

// Two phases: Huber-weighted until it converges; then the pairs within
// inlier_gate σ are chosen once (so that no pair flips in and out) and solved
// by weighted least squares, whose covariance is reported.
ScanMatch MatchPointToLine(const MatchReference& reference,
                           const std::vector<Eigen::Vector2d>& current,
                           const Pose2& initial,
                           const IcpOptions& options) {
  if (Status s = CheckCall(options, reference, current, initial); !s.ok()) {
    return Failed(s.message());
  }
  if (reference.num_normals() == 0) return Failed("no reference point has a normal");
  ScanMatch match;
  Pose2 T = initial;
  const Iteration robust = Iterate(reference,
                                   current,
                                   options,
                                   options.huber > 0,
                                   nullptr,
                                   options.max_iterations,
                                   &T,
                                   &match.iterations);
  if (!robust.status.ok()) return Failed(robust.status.message());
  if (!robust.converged && !robust.stalled) {
    return Failed("no convergence in " + std::to_string(options.max_iterations) +
                  " iterations (last step " + Number(robust.delta.head<2>().norm()) + " m, " +
                  Number(robust.delta.z()) + " rad)");
  }
  std::vector<Pair> pairs;
  FindPairs(reference, current, T, options, nullptr, &pairs);
  std::vector<std::uint8_t> mask(current.size(), 0);
  const double gate2 = options.inlier_gate * options.inlier_gate;
  for (const Pair& pair : pairs) mask[pair.current] = pair.e * pair.e <= gate2 * pair.Variance();
  const Iteration gated = Iterate(reference,
                                  current,
                                  options,
                                  false,
                                  &mask,
                                  std::max(10, options.max_iterations - match.iterations),
                                  &T,
                                  &match.iterations);
  if (!gated.status.ok()) return Failed("gated least squares: " + gated.status.message());
  // A limit cycle between two pairings moves by a fraction of σ: accept it.
  if (!gated.converged) {
    if (!gated.stalled) {
      return Failed("no convergence of the gated least squares (last step " +
                    Number(std::sqrt(gated.shift)) + " standard deviations)");
    }
    match.message =
        "stopped in a limit cycle of " + Number(std::sqrt(gated.shift)) + " standard deviations";
  }
  FindPairs(reference, current, T, options, &mask, &pairs);
  match.covariance = Covariance(reference, pairs, options);
  if (!match.covariance.allFinite()) return Failed("the covariance is not finite");
  match.ok = true;
  match.relative = T;
  match.correspondences = pairs.size();
  match.inliers = CountInliers(reference, current, T, options.inlier_distance);
  match.score = static_cast<double>(match.inliers) / static_cast<double>(current.size());
  return match;
}

// ---------------------------------------------------------------------------
// Correlative matcher.

Status CorrelativeOptions::Validate() const {
  const Rule rules[] = {
      {NonNegative(search_xy), {"search_xy", search_xy, ">= 0"}},
      {search_theta >= 0 && search_theta <= kPi, {"search_theta", search_theta, "in [0, pi]"}},
      {Positive(resolution), {"resolution", resolution, "> 0"}},
      {levels >= 1 && levels <= 16, {"levels", levels, "in [1, 16]"}},
      {Positive(sigma), {"sigma", sigma, "> 0"}},
      {min_score >= 0 && min_score <= 1, {"min_score", min_score, "in [0, 1]"}},
      {Positive(inlier_distance), {"inlier_distance", inlier_distance, "> 0"}},
      {NonNegative(ambiguity_radius), {"ambiguity_radius", ambiguity_radius, ">= 0"}},
      {ambiguity_ratio > 0 && ambiguity_ratio <= 1,
       {"ambiguity_ratio", ambiguity_ratio, "in (0, 1]"}},
      {max_grid_cells >= 1, {"max_grid_cells", static_cast<double>(max_grid_cells), ">= 1"}},
      {max_candidates >= 1, {"max_candidates", static_cast<double>(max_candidates), ">= 1"}},
  };
  if (Status s = CheckAll(rules); !s.ok()) return s;
  return icp.Validate();
}

namespace {

// The likelihood grid and its max-pooled pyramid. Level h at cell (cx, cy)
// holds the largest likelihood of the finest cells [cx, cx + 2^h) ×
// [cy, cy + 2^h); every level is stored with `pad` = 2^(levels−1) − 1
// extra cells below, so blocks that start before the grid exist.
struct Pyramid {
  Eigen::Vector2d origin = Eigen::Vector2d::Zero();
  double resolution = 0.0;
  long nx = 0, ny = 0;  // Finest cells covering the reference.
  long pad = 0;
  long stride = 0;  // nx + pad.
  std::vector<std::vector<float>> levels;

  float At(int level, long cx, long cy) const {
    const long x = cx + pad, y = cy + pad;
    if (x < 0 || y < 0 || x >= stride || y >= ny + pad) return 0.0F;
    return levels[static_cast<std::size_t>(level)][static_cast<std::size_t>(y * stride + x)];
  }
};

Status BuildPyramid(const MatchReference& reference,
                    const CorrelativeOptions& options,
                    Pyramid* pyramid) {
  const double res = options.resolution;
  const double cut = 3 * options.sigma;
  const Eigen::Vector2d margin = Eigen::Vector2d::Constant(cut + 2 * res);
  pyramid->origin = reference.min_corner() - margin;
  pyramid->resolution = res;
  const Eigen::Vector2d extent = reference.max_corner() + margin - pyramid->origin;
  pyramid->pad = (1L << (options.levels - 1)) - 1;
  const double nx = std::ceil(extent.x() / res), ny = std::ceil(extent.y() / res);
  const double padded = (nx + static_cast<double>(pyramid->pad)) *
                        (ny + static_cast<double>(pyramid->pad)) * options.levels;
  if (padded > static_cast<double>(options.max_grid_cells)) {
    return Status::InvalidArgument("the likelihood grid would need " + Number(padded) +
                                   " cells (max_grid_cells " +
                                   Number(static_cast<double>(options.max_grid_cells)) +
                                   "): coarsen resolution or shrink the reference");
  }
  pyramid->nx = static_cast<long>(nx);
  pyramid->ny = static_cast<long>(ny);
  pyramid->stride = pyramid->nx + pyramid->pad;
  const auto cells = static_cast<std::size_t>(pyramid->stride * (pyramid->ny + pyramid->pad));
  pyramid->levels.assign(static_cast<std::size_t>(options.levels), std::vector<float>(cells, 0.F));
  // The finest level: the Gaussian of the distance to the nearest point.
  std::vector<float>& fine = pyramid->levels[0];
  const long reach = static_cast<long>(std::ceil(cut / res));
  const double inv_two_var = 1.0 / (2 * options.sigma * options.sigma);
  for (const Eigen::Vector2d& p : reference.points()) {
    const auto px = static_cast<long>(std::floor((p.x() - pyramid->origin.x()) / res));
    const auto py = static_cast<long>(std::floor((p.y() - pyramid->origin.y()) / res));
    for (long cy = std::max(0L, py - reach); cy <= std::min(pyramid->ny - 1, py + reach); ++cy) {
      for (long cx = std::max(0L, px - reach); cx <= std::min(pyramid->nx - 1, px + reach); ++cx) {
        const Eigen::Vector2d centre =
            pyramid->origin +
            res * Eigen::Vector2d(static_cast<double>(cx) + 0.5, static_cast<double>(cy) + 0.5);
        const double d2 = (centre - p).squaredNorm();
        if (d2 > cut * cut) continue;
        float& cell = fine[static_cast<std::size_t>((cy + pyramid->pad) * pyramid->stride + cx +
                                                    pyramid->pad)];
        cell = std::max(cell, static_cast<float>(std::exp(-d2 * inv_two_var)));
      }
    }
  }
  // Coarser levels by doubling: level h pools four blocks of level h − 1
  // (cells past the stored grid are 0).
  const long rows = pyramid->ny + pyramid->pad;
  for (int h = 1; h < options.levels; ++h) {
    const long half = 1L << (h - 1);
    const std::vector<float>& in = pyramid->levels[static_cast<std::size_t>(h - 1)];
    std::vector<float>& out = pyramid->levels[static_cast<std::size_t>(h)];
    auto at = [&](long x, long y) {
      return x < pyramid->stride && y < rows ? in[static_cast<std::size_t>(y * pyramid->stride + x)]
                                             : 0.0F;
    };
    for (long y = 0; y < rows; ++y) {
      for (long x = 0; x < pyramid->stride; ++x) {
        out[static_cast<std::size_t>(y * pyramid->stride + x)] = std::max(
            std::max(at(x, y), at(x + half, y)), std::max(at(x, y + half), at(x + half, y + half)));
      }
    }
  }
  return Status::Ok();
}

// A block of translations [i, i + 2^level) × [j, j + 2^level) (in cells from
// the initial translation) at one angle, with its score's upper bound.
struct Candidate {
  int angle = 0;
  long i = 0, j = 0;
  int level = 0;
  double score = 0.0;
};

struct Search {
  const Pyramid* pyramid = nullptr;
  // Per angle, the current points' finest cells at the initial translation.
  std::vector<std::vector<std::pair<long, long>>> cells;
  long n = 0;  // Translations in [−n, n] cells.
  Candidate best;
  std::size_t scored = 0;

  double Score(int angle, long i, long j, int level) {
    ++scored;
    double sum = 0;
    for (const auto& [cx, cy] : cells[static_cast<std::size_t>(angle)]) {
      sum += pyramid->At(level, cx + i, cy + j);
    }
    return sum / static_cast<double>(cells[static_cast<std::size_t>(angle)].size());
  }

  // The (up to four) blocks one level down, scored, best first.
  int Children(const Candidate& node, Candidate children[4]) {
    const long half = 1L << (node.level - 1);
    int count = 0;
    for (long di = 0; di <= half; di += half) {
      for (long dj = 0; dj <= half; dj += half) {
        if (node.i + di > n || node.j + dj > n) continue;
        Candidate& child = children[count++];
        child = {node.angle, node.i + di, node.j + dj, node.level - 1, 0.0};
        child.score = Score(child.angle, child.i, child.j, child.level);
      }
    }
    // Insertion sort of at most four.
    for (int k = 1; k < count; ++k) {
      for (int m = k; m > 0 && children[m].score > children[m - 1].score; --m) {
        std::swap(children[m], children[m - 1]);
      }
    }
    return count;
  }

  // Depth first, best child first; a block whose bound does not beat the
  // best finest candidate so far cannot hold a better one.
  void Branch(const Candidate& node) {
    if (node.score <= best.score) return;
    if (node.level == 0) {
      best = node;
      return;
    }
    Candidate children[4];
    const int count = Children(node, children);
    for (int k = 0; k < count; ++k) Branch(children[k]);
  }

  // The ambiguity search: is there a finest candidate scoring at least
  // `rival_threshold` whose translation is farther than the exclusion
  // radius (cells) from the best's? A block wholly inside the exclusion
  // disk, or whose bound is below the threshold, holds none.
  double exclusion2 = 0.0;
  double rival_threshold = 0.0;
  bool rival = false;

  bool InsideExclusion(const Candidate& node) const {
    const long last = (1L << node.level) - 1;
    const auto dx =
        static_cast<double>(std::max(std::abs(node.i - best.i), std::abs(node.i + last - best.i)));
    const auto dy =
        static_cast<double>(std::max(std::abs(node.j - best.j), std::abs(node.j + last - best.j)));
    return dx * dx + dy * dy <= exclusion2;
  }

  void Rival(const Candidate& node) {
    if (rival || node.score < rival_threshold || InsideExclusion(node)) return;
    if (node.level == 0) {
      rival = true;
      return;
    }
    Candidate children[4];
    const int count = Children(node, children);
    for (int k = 0; k < count && !rival; ++k) Rival(children[k]);
  }
};

}  // namespace

namespace {

// The branch-and-bound search of the window: the best finest-level pose.
Result<ScanMatch> SearchWindow(const MatchReference& reference,
                               const std::vector<Eigen::Vector2d>& current,
                               const Pose2& initial,
                               const CorrelativeOptions& options,
                               double* angle_step) {
  Pyramid pyramid;
  if (Status s = BuildPyramid(reference, options, &pyramid); !s.ok()) return s;
  const double res = options.resolution;
  double reach = 0;
  for (const Eigen::Vector2d& p : current) reach = std::max(reach, p.norm());
  const double step =
      reach > res ? std::acos(1 - res * res / (2 * reach * reach)) : options.search_theta;
  const double n_theta = step > 0 ? std::ceil(options.search_theta / step) : 0.0;
  const double n_xy = std::ceil(options.search_xy / res);
  const double top = std::pow(2.0, options.levels - 1);
  const double top_candidates = (2 * n_theta + 1) * std::pow(std::ceil((2 * n_xy + 1) / top), 2.0);
  if (top_candidates > static_cast<double>(options.max_candidates) ||
      (2 * n_theta + 1) * static_cast<double>(current.size()) > 1e8) {
    return Status::InvalidArgument("the search would score " + Number(top_candidates) +
                                   " top-level candidates (max_candidates " +
                                   Number(static_cast<double>(options.max_candidates)) +
                                   "): shrink the window or add levels");
  }
  Search search;
  search.pyramid = &pyramid;
  search.n = static_cast<long>(n_xy);
  const int angles = 2 * static_cast<int>(n_theta) + 1;
  const double dtheta = n_theta > 0 ? options.search_theta / n_theta : 0.0;
  *angle_step = n_theta > 0 ? dtheta : step;
  search.cells.resize(static_cast<std::size_t>(angles));
  for (int a = 0; a < angles; ++a) {
    const Pose2 T(initial.x(), initial.y(), initial.theta() + (a - n_theta) * dtheta);
    auto& cells = search.cells[static_cast<std::size_t>(a)];
    cells.reserve(current.size());
    for (const Eigen::Vector2d& p : current) {
      const Eigen::Vector2d q = (T.TransformFrom(p) - pyramid.origin) / res;
      cells.emplace_back(static_cast<long>(std::floor(q.x())),
                         static_cast<long>(std::floor(q.y())));
    }
  }
  const int level = options.levels - 1;
  const auto width = static_cast<long>(top);
  std::vector<Candidate> tops;
  for (int a = 0; a < angles; ++a) {
    for (long i = -search.n; i <= search.n; i += width) {
      for (long j = -search.n; j <= search.n; j += width) {
        tops.push_back({a, i, j, level, search.Score(a, i, j, level)});
      }
    }
  }
  std::stable_sort(tops.begin(), tops.end(), [](const Candidate& a, const Candidate& b) {
    return a.score > b.score;
  });
  search.best.score = 0.0;  // A pose that sees nothing of the reference is no match.
  search.best.level = -1;
  for (const Candidate& candidate : tops) {
    if (candidate.score <= search.best.score) break;
    search.Branch(candidate);
  }
  if (search.best.level != 0) return Status::InvalidArgument("no pose in the window overlaps");
  ScanMatch match;
  if (options.ambiguity_radius > 0) {
    const double radius_cells = options.ambiguity_radius / res;
    search.exclusion2 = radius_cells * radius_cells;
    search.rival_threshold = options.ambiguity_ratio * search.best.score;
    for (const Candidate& candidate : tops) {
      if (candidate.score < search.rival_threshold || search.rival) break;
      search.Rival(candidate);
    }
    match.ambiguous = search.rival;
  }
  match.relative = Pose2(initial.x() + static_cast<double>(search.best.i) * res,
                         initial.y() + static_cast<double>(search.best.j) * res,
                         initial.theta() + (search.best.angle - n_theta) * dtheta);
  match.correlation = search.best.score;
  match.candidates = search.scored;
  return match;
}

}  // namespace

// How far [cells, angle steps] the ICP refinement may move the grid's pose.
constexpr double kRefineCells = 4.0;

ScanMatch MatchCorrelative(const MatchReference& reference,
                           const std::vector<Eigen::Vector2d>& current,
                           const Pose2& initial,
                           const CorrelativeOptions& options) {
  if (Status s = CheckCall(options, reference, current, initial); !s.ok()) {
    return Failed(s.message());
  }
  double angle_step = 0;
  Result<ScanMatch> found = SearchWindow(reference, current, initial, options, &angle_step);
  if (!found.ok()) return Failed(found.status().message());
  ScanMatch match = std::move(found).value();
  const double res = options.resolution;
  match.covariance = Eigen::Vector3d(res * res, res * res, angle_step * angle_step).asDiagonal();
  const double coarse_score = static_cast<double>(CountInliers(
                                  reference, current, match.relative, options.inlier_distance)) /
                              static_cast<double>(current.size());
  if (options.refine) {
    const ScanMatch refined = MatchPointToLine(reference, current, match.relative, options.icp);
    const double refined_score =
        refined.ok ? static_cast<double>(CountInliers(
                         reference, current, refined.relative, options.inlier_distance)) /
                         static_cast<double>(current.size())
                   : 0.0;
    // The refinement must not lose what the grid found, nor leave it: ICP
    // polishes the grid's optimum; one that slides farther than a few cells
    // (along a corridor, into the next period of a periodic world) has left
    // the place the search chose.
    const double moved = (refined.relative.translation() - match.relative.translation()).norm();
    const double turned = std::abs(WrapAngle(refined.relative.theta() - match.relative.theta()));
    const bool stayed = moved <= kRefineCells * res && turned <= kRefineCells * angle_step;
    if (refined.ok && !stayed) {
      match.message = "refinement moved " + Number(moved) + " m, " + Number(turned) +
                      " rad from the grid pose; grid pose and covariance kept";
    } else if (refined.ok && refined_score >= coarse_score - 0.05) {
      match.relative = refined.relative;
      match.covariance = refined.covariance;
      match.iterations = refined.iterations;
      match.correspondences = refined.correspondences;
    } else {
      match.message = "refinement " +
                      (refined.ok ? "lost inliers (" + Number(refined_score) + " < " +
                                        Number(coarse_score) + ")"
                                  : "failed: " + refined.message) +
                      "; grid pose and covariance kept";
    }
  }
  match.inliers = CountInliers(reference, current, match.relative, options.inlier_distance);
  match.score = static_cast<double>(match.inliers) / static_cast<double>(current.size());
  match.ok = match.score >= options.min_score && !match.ambiguous;
  if (match.ambiguous) {
    match.message = "ambiguous: a pose more than " + Number(options.ambiguity_radius) +
                    " m from the best scores at least " + Number(options.ambiguity_ratio) +
                    " of its correlation" + (match.message.empty() ? "" : "; " + match.message);
  } else if (!match.ok) {
    match.message = "best score " + Number(match.score) + " below min_score " +
                    Number(options.min_score) + (match.message.empty() ? "" : "; " + match.message);
  }
  return match;
}

double ScoreAt(const MatchReference& reference,
               const std::vector<Eigen::Vector2d>& current,
               const Pose2& pose,
               double inlier_distance) {
  if (current.empty() || !reference.status().ok()) return 0.0;
  return static_cast<double>(CountInliers(reference, current, pose, inlier_distance)) /
         static_cast<double>(current.size());
}

}  // namespace fullslam
