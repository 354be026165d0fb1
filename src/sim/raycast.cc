#include "fullslam/sim/raycast.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace fullslam {

namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// Distance along the unit ray p + t·d to circle c (the first crossing
// in front of p), or +∞.
double RayCircle(const Eigen::Vector2d& p, const Eigen::Vector2d& d, const Circle& c) {
  const Eigen::Vector2d m = p - c.centre;
  const double b = d.dot(m);
  const double q = m.squaredNorm() - c.radius * c.radius;
  const double disc = b * b - q;
  if (disc < 0.0) return kInfinity;
  const double t = -b - std::sqrt(disc);
  return t >= 0.0 ? t : kInfinity;
}

// Distance along the unit ray p + t·d to the segment, or +∞.
double RaySegment(const Eigen::Vector2d& p, const Eigen::Vector2d& d, const WallSegment& w) {
  const Eigen::Vector2d e = w.b - w.a;
  const double denom = d.x() * e.y() - d.y() * e.x();  // cross(d, e)
  if (std::abs(denom) < 1e-15) return kInfinity;       // Parallel.
  const Eigen::Vector2d ap = w.a - p;
  const double t = (ap.x() * e.y() - ap.y() * e.x()) / denom;
  const double s = (ap.x() * d.y() - ap.y() * d.x()) / denom;
  if (t < 0.0 || s < 0.0 || s > 1.0) return kInfinity;
  return t;
}

double PointSegmentDistance(const Eigen::Vector2d& p, const WallSegment& w) {
  const Eigen::Vector2d e = w.b - w.a;
  const double len2 = e.squaredNorm();
  const double s = len2 > 0.0 ? std::clamp((p - w.a).dot(e) / len2, 0.0, 1.0) : 0.0;
  return (w.a + s * e - p).norm();
}

}  // namespace

LaserScanRecord CastScan(const World2d& world,
                         const Pose2& sensor,
                         const LaserOptions& options,
                         double time_s,
                         std::vector<BeamHit>* hits) {
  LaserScanRecord scan;
  scan.time_s = time_s;
  scan.angle_min_rad = options.angle_min_rad;
  scan.angle_increment_rad = options.angle_increment_rad;
  scan.max_range = options.max_range;
  scan.var_range = std::max(options.range_sigma * options.range_sigma, 1e-12);
  const Eigen::Vector2d p = sensor.translation();
  // Only what could be in range.
  std::vector<int> circles;
  std::vector<int> walls;
  for (std::size_t i = 0; i < world.circles.size(); ++i) {
    const Circle& c = world.circles[i];
    const double distance = (c.centre - p).norm();
    if (distance > c.radius && distance - c.radius <= options.max_range) {
      circles.push_back(static_cast<int>(i));
    }
  }
  for (std::size_t i = 0; i < world.walls.size(); ++i) {
    if (PointSegmentDistance(p, world.walls[i]) <= options.max_range) {
      walls.push_back(static_cast<int>(i));
    }
  }
  const auto beams = static_cast<std::size_t>(std::max(options.beams, 0));
  scan.ranges.assign(beams, kInfinity);
  if (hits) hits->assign(beams, BeamHit{});
  for (std::size_t k = 0; k < beams; ++k) {
    const double angle = sensor.theta() + scan.Bearing(k);
    const Eigen::Vector2d d(std::cos(angle), std::sin(angle));
    double best = kInfinity;
    BeamHit hit;
    for (int i : circles) {
      const double t = RayCircle(p, d, world.circles[static_cast<std::size_t>(i)]);
      if (t < best) {
        best = t;
        hit.kind = BeamHit::Kind::kCircle;
        hit.index = i;
      }
    }
    for (int i : walls) {
      const double t = RaySegment(p, d, world.walls[static_cast<std::size_t>(i)]);
      if (t < best) {
        best = t;
        hit.kind = BeamHit::Kind::kWall;
        hit.index = i;
      }
    }
    if (best > options.max_range) continue;
    scan.ranges[k] = best;
    if (hits) {
      hit.point = p + best * d;
      (*hits)[k] = hit;
    }
  }
  return scan;
}

}  // namespace fullslam
