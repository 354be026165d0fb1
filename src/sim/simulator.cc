#include "fullslam/sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "sim/random.h"

namespace fullslam {

const char* ToString(WorldType world) {
  switch (world) {
    case WorldType::kUniform:
      return "uniform";
    case WorldType::kManhattan:
      return "manhattan";
    case WorldType::kVictoria:
      return "victoria";
  }
  return "unknown";
}

Result<WorldType> WorldTypeFromString(const std::string& name) {
  if (name == "uniform") return WorldType::kUniform;
  if (name == "manhattan") return WorldType::kManhattan;
  if (name == "victoria") return WorldType::kVictoria;
  return Status::InvalidArgument("unknown world '" + name +
                                 "'; expected one of uniform, manhattan, victoria");
}

const char* ToString(RouteType route) {
  switch (route) {
    case RouteType::kDefault:
      return "default";
    case RouteType::kLoop:
      return "loop";
    case RouteType::kFigureEight:
      return "figure8";
    case RouteType::kGridWalk:
      return "grid";
  }
  return "unknown";
}

Result<RouteType> RouteTypeFromString(const std::string& name) {
  if (name == "default") return RouteType::kDefault;
  if (name == "loop") return RouteType::kLoop;
  if (name == "figure8") return RouteType::kFigureEight;
  if (name == "grid") return RouteType::kGridWalk;
  return Status::InvalidArgument("unknown route '" + name +
                                 "'; expected one of default, loop, figure8, grid");
}

Status Simulator::Options::Validate() const {
  auto bad = [](const std::string& field, double value, const char* rule) {
    std::ostringstream out;
    out << field << " = " << value << " " << rule;
    return Status::InvalidArgument(out.str());
  };
  if (steps < 0) return bad("steps", steps, "must be >= 0");
  if (!(dt_s > 0)) return bad("dt_s", dt_s, "must be > 0");
  if (!(speed > 0)) return bad("speed", speed, "must be > 0");
  if (!(world_size >= 10)) return bad("world_size", world_size, "must be >= 10 m");
  if (num_landmarks < 0) return bad("num_landmarks", num_landmarks, "must be >= 0");
  if (!(odom_sigma_xy >= 0) || !(odom_sigma_theta >= 0)) {
    return bad("odom_sigma", odom_sigma_xy, "must be >= 0");
  }
  if (!(range_sigma >= 0)) return bad("range_sigma", range_sigma, "must be >= 0");
  if (!(bearing_sigma >= 0)) return bad("bearing_sigma", bearing_sigma, "must be >= 0");
  if (!(max_range > 0)) return bad("max_range", max_range, "must be > 0");
  if (!(field_of_view > 0 && field_of_view <= 2 * kPi)) {
    return bad("field_of_view", field_of_view, "must be in (0, 2 pi]");
  }
  if (!(detection_probability >= 0 && detection_probability <= 1)) {
    return bad("detection_probability", detection_probability, "must be in [0, 1]");
  }
  if (!(clutter_rate >= 0 && clutter_rate <= 100)) {
    return bad("clutter_rate", clutter_rate, "must be in [0, 100]");
  }
  if (ambiguous_pairs < 0) return bad("ambiguous_pairs", ambiguous_pairs, "must be >= 0");
  if (!(ambiguous_separation > 0)) {
    return bad("ambiguous_separation", ambiguous_separation, "must be > 0");
  }
  if (!(laser_resolution >= 1e-4 && laser_resolution <= 0.2)) {
    return bad("laser_resolution", laser_resolution, "must be in [1e-4, 0.2] rad");
  }
  if (!(laser_range_sigma >= 0)) {
    return bad("laser_range_sigma", laser_range_sigma, "must be >= 0");
  }
  return Status::Ok();
}

namespace {

using internal::SimRandom;

struct World {
  std::vector<Eigen::Vector2d> landmarks;
  std::vector<Eigen::Vector2d> waypoints;  // Followed in order, cyclically.
  World2d geometry;
};

constexpr double kPoleRadius = 0.15;  // [m]

// Manhattan buildings: the 12 m squares between the streets of 20 m blocks,
// whose corners are the landmarks 4 m diagonally off each intersection.
void AddBuildings(int n, double block, int num_landmarks, World2d* geometry) {
  // Landmark id of corner k (0: (+4,+4), 1: (−4,+4), 2: (−4,−4), 3: (+4,−4))
  // of intersection (i, j), as ManhattanLandmarks numbers them; −1 outside
  // the grid.
  auto corner = [&](int i, int j, int k) {
    if (std::abs(i) > n || std::abs(j) > n) return -1;
    const int id = (((i + n) * (2 * n + 1)) + (j + n)) * 4 + k;
    return id < num_landmarks ? id : -1;
  };
  const double inset = 4.0;
  for (int i = -n - 1; i <= n; ++i) {
    for (int j = -n - 1; j <= n; ++j) {
      const Eigen::Vector2d bl(i * block + inset, j * block + inset);
      const Eigen::Vector2d tr((i + 1) * block - inset, (j + 1) * block - inset);
      const Eigen::Vector2d br(tr.x(), bl.y()), tl(bl.x(), tr.y());
      const int c_bl = corner(i, j, 0), c_br = corner(i + 1, j, 1);
      const int c_tr = corner(i + 1, j + 1, 2), c_tl = corner(i, j + 1, 3);
      geometry->walls.push_back({bl, br, c_bl, c_br});
      geometry->walls.push_back({br, tr, c_br, c_tr});
      geometry->walls.push_back({tr, tl, c_tr, c_tl});
      geometry->walls.push_back({tl, bl, c_tl, c_bl});
    }
  }
}

std::vector<Eigen::Vector2d> LoopRoute(double half) {
  // A rounded rectangle, anticlockwise from its bottom edge.
  std::vector<Eigen::Vector2d> w;
  const double r = 0.3 * half;
  const int per_corner = 4;
  const Eigen::Vector2d centres[4] = {
      {half - r, -half + r}, {half - r, half - r}, {-half + r, half - r}, {-half + r, -half + r}};
  for (int c = 0; c < 4; ++c) {
    for (int k = 0; k <= per_corner; ++k) {
      const double a = -kPi / 2 + c * kPi / 2 + (kPi / 2) * k / per_corner;
      w.emplace_back(centres[c] + r * Eigen::Vector2d(std::cos(a), std::sin(a)));
    }
  }
  return w;
}

std::vector<Eigen::Vector2d> FigureEightRoute(double a) {
  std::vector<Eigen::Vector2d> w;
  const int n = 48;
  for (int k = 1; k <= n; ++k) {
    const double t = 2 * kPi * k / n;
    w.emplace_back(a * std::sin(t), a * std::sin(t) * std::cos(t));
  }
  return w;
}

// A random walk over the intersections of a grid of streets `block` apart,
// within ±half; `legs` intersections long.
std::vector<Eigen::Vector2d> GridWalkRoute(double half, double block, int legs, SimRandom* rng) {
  const int n = std::max(1, static_cast<int>(half / block));
  int x = 0, y = 0, dx = 1, dy = 0;
  std::vector<Eigen::Vector2d> w;
  for (int leg = 0; leg < legs; ++leg) {
    // Straight, left or right, never out of the grid, never straight back.
    const int choice = rng->Index(4);  // 0,1 straight; 2 left; 3 right.
    int ndx = dx, ndy = dy;
    if (choice == 2) {
      ndx = -dy;
      ndy = dx;
    } else if (choice == 3) {
      ndx = dy;
      ndy = -dx;
    }
    if (std::abs(x + ndx) > n || std::abs(y + ndy) > n) {
      // Turn left until the move stays inside.
      for (int turn = 0; turn < 4 && (std::abs(x + ndx) > n || std::abs(y + ndy) > n); ++turn) {
        const int t = ndx;
        ndx = -ndy;
        ndy = t;
      }
    }
    dx = ndx;
    dy = ndy;
    x += dx;
    y += dy;
    w.emplace_back(x * block, y * block);
  }
  return w;
}

std::vector<Eigen::Vector2d> UniformLandmarks(int n, double half, SimRandom* rng) {
  std::vector<Eigen::Vector2d> landmarks;
  for (int i = 0; i < n; ++i) {
    // One draw per statement: argument evaluation order is unspecified.
    const double x = rng->Uniform(-half, half);
    const double y = rng->Uniform(-half, half);
    landmarks.emplace_back(x, y);
  }
  return landmarks;
}

// Building corners 4 m diagonally off every intersection of `block`-sized
// blocks within ±half (n blocks each way), in the order AddBuildings
// numbers them.
std::vector<Eigen::Vector2d> ManhattanLandmarks(int n, double block) {
  std::vector<Eigen::Vector2d> landmarks;
  for (int i = -n; i <= n; ++i) {
    for (int j = -n; j <= n; ++j) {
      for (const auto& d : {Eigen::Vector2d(4, 4),
                            Eigen::Vector2d(-4, 4),
                            Eigen::Vector2d(-4, -4),
                            Eigen::Vector2d(4, -4)}) {
        landmarks.emplace_back(Eigen::Vector2d(i * block, j * block) + d);
      }
    }
  }
  return landmarks;
}

// A park twice the world size across: n trees in Gaussian clumps of about
// 20 around uniformly drawn centres.
std::vector<Eigen::Vector2d> VictoriaLandmarks(int n, double half, SimRandom* rng) {
  const int clumps = std::max(1, n / 20);
  std::vector<Eigen::Vector2d> centres;
  centres.reserve(static_cast<std::size_t>(clumps));
  for (int c = 0; c < clumps; ++c) {
    const double x = rng->Uniform(-1.6 * half, 1.6 * half);
    const double y = rng->Uniform(-1.6 * half, 1.6 * half);
    centres.emplace_back(x, y);
  }
  std::vector<Eigen::Vector2d> landmarks;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d& c = centres[static_cast<std::size_t>(rng->Index(clumps))];
    const double dx = rng->Normal(10.0);
    const double dy = rng->Normal(10.0);
    landmarks.emplace_back(c + Eigen::Vector2d(dx, dy));
  }
  return landmarks;
}

// The world's landmarks, and for the Manhattan world its buildings.
void AddLandmarks(const Simulator::Options& o, SimRandom* rng, World* world) {
  const double half = o.world_size / 2;
  switch (o.world) {
    case WorldType::kUniform:
      world->landmarks = UniformLandmarks(o.num_landmarks > 0 ? o.num_landmarks : 100, half, rng);
      break;
    case WorldType::kManhattan: {
      const double block = 20.0;
      const int n = std::max(1, static_cast<int>(half / block));
      world->landmarks = ManhattanLandmarks(n, block);
      if (o.num_landmarks > 0 && o.num_landmarks < static_cast<int>(world->landmarks.size())) {
        world->landmarks.resize(static_cast<std::size_t>(o.num_landmarks));
      }
      AddBuildings(n, block, static_cast<int>(world->landmarks.size()), &world->geometry);
      break;
    }
    case WorldType::kVictoria:
      world->landmarks = VictoriaLandmarks(o.num_landmarks > 0 ? o.num_landmarks : 300, half, rng);
      break;
  }
}

// Trees and poles (the Manhattan world's landmarks are building corners).
// Their diameters come from a stream of their own, so that the world and
// the noise stay those of a run without scans.
void AddLandmarkShapes(const Simulator::Options& o, World* world) {
  if (o.world == WorldType::kManhattan) return;
  SimRandom shape_rng(o.seed ^ 0x9E3779B97F4A7C15ULL);
  for (std::size_t i = 0; i < world->landmarks.size(); ++i) {
    const double radius =
        o.world == WorldType::kVictoria ? 0.5 * shape_rng.Uniform(0.2, 0.8) : kPoleRadius;
    world->geometry.circles.push_back({world->landmarks[i], radius, static_cast<int>(i)});
  }
}

// Ambiguous twins: poles ambiguous_separation from randomly chosen
// landmarks, to test association.
void AddAmbiguousTwins(const Simulator::Options& o, SimRandom* rng, World* world) {
  const int originals = static_cast<int>(world->landmarks.size());
  for (int k = 0; k < o.ambiguous_pairs && originals > 0; ++k) {
    const Eigen::Vector2d base = world->landmarks[static_cast<std::size_t>(rng->Index(originals))];
    const double a = rng->Uniform(0, 2 * kPi);
    world->landmarks.emplace_back(base + o.ambiguous_separation *
                                             Eigen::Vector2d(std::cos(a), std::sin(a)));
    world->geometry.circles.push_back(
        {world->landmarks.back(), kPoleRadius, static_cast<int>(world->landmarks.size()) - 1});
  }
}

// The route's waypoints; the default route is the world's own (grid walk
// in Manhattan, figure eight in Victoria, loop otherwise).
std::vector<Eigen::Vector2d> Waypoints(const Simulator::Options& o, SimRandom* rng) {
  const double half = o.world_size / 2;
  RouteType route = o.route;
  if (route == RouteType::kDefault) {
    route = o.world == WorldType::kManhattan  ? RouteType::kGridWalk
            : o.world == WorldType::kVictoria ? RouteType::kFigureEight
                                              : RouteType::kLoop;
  }
  std::vector<Eigen::Vector2d> waypoints;
  switch (route) {
    case RouteType::kDefault:
    case RouteType::kLoop:
      waypoints = LoopRoute(0.35 * o.world_size);
      break;
    case RouteType::kFigureEight: {
      const double scale = o.world == WorldType::kVictoria ? 1.4 * half : 0.8 * half;
      waypoints = FigureEightRoute(scale);
      // Victoria: alternate the figure eight with a lap around the park.
      if (o.world == WorldType::kVictoria) {
        for (const auto& p : LoopRoute(1.2 * half)) waypoints.push_back(p);
      }
      break;
    }
    case RouteType::kGridWalk: {
      const double block = 20.0;
      const int legs = std::max(8, static_cast<int>(o.steps * o.speed * o.dt_s / block) + 8);
      waypoints = GridWalkRoute(half, block, legs, rng);
      break;
    }
  }
  return waypoints;
}

// The world's draws from `rng` come in a fixed order — landmarks, twins,
// route — so that a seed gives the same world.
World MakeWorld(const Simulator::Options& o, SimRandom* rng) {
  World world;
  AddLandmarks(o, rng, &world);
  AddLandmarkShapes(o, &world);
  AddAmbiguousTwins(o, rng, &world);
  world.waypoints = Waypoints(o, rng);
  return world;
}

ScanRecord Sense(
    const Simulator::Options& o, const World& world, const Pose2& pose, double t, SimRandom* rng) {
  ScanRecord scan;
  scan.time_s = t;
  // A zero sigma still needs a positive variance in the log: use a tiny one.
  scan.var_range = std::max(o.range_sigma * o.range_sigma, 1e-12);
  scan.var_bearing = std::max(o.bearing_sigma * o.bearing_sigma, 1e-12);
  const bool full_circle = o.field_of_view >= 2 * kPi - 1e-12;
  for (std::size_t id = 0; id < world.landmarks.size(); ++id) {
    const Eigen::Vector2d d = world.landmarks[id] - pose.translation();
    const double range = d.norm();
    const double bearing = WrapAngle(std::atan2(d.y(), d.x()) - pose.theta());
    if (range > o.max_range || (!full_circle && std::abs(bearing) > o.field_of_view / 2)) continue;
    if (!rng->Bernoulli(o.detection_probability)) continue;
    Observation obs;
    obs.range = std::max(0.0, range + rng->Normal(o.range_sigma));
    obs.bearing_rad = WrapAngle(bearing + rng->Normal(o.bearing_sigma));
    obs.true_id = static_cast<int>(id);
    scan.observations.push_back(obs);
  }
  const int clutter = rng->Poisson(o.clutter_rate);
  for (int k = 0; k < clutter; ++k) {
    Observation obs;
    obs.range = rng->Uniform(0.5, o.max_range);
    obs.bearing_rad = full_circle ? rng->Uniform(-kPi, kPi)
                                  : rng->Uniform(-o.field_of_view / 2, o.field_of_view / 2);
    obs.true_id = kFalseDetection;
    scan.observations.push_back(obs);
  }
  // Shuffle (Fisher–Yates) so that the order says nothing about identity.
  for (std::size_t i = scan.observations.size(); i > 1; --i) {
    const auto j = static_cast<std::size_t>(rng->Index(static_cast<int>(i)));
    std::swap(scan.observations[i - 1], scan.observations[j]);
  }
  return scan;
}

// A laser scan with range noise; readings pushed past the maximum range
// become no-returns.
LaserScanRecord SenseLaser(const Simulator::Options& o,
                           const World2d& geometry,
                           const LaserOptions& laser,
                           const Pose2& pose,
                           double t,
                           SimRandom* rng) {
  LaserScanRecord scan = CastScan(geometry, pose, laser, t);
  for (double& r : scan.ranges) {
    if (!LaserScanRecord::IsReturn(r)) continue;
    r = std::max(0.0, r + rng->Normal(o.laser_range_sigma));
    if (r > laser.max_range) r = std::numeric_limits<double>::infinity();
  }
  return scan;
}

}  // namespace

LaserOptions Simulator::Laser() const {
  LaserOptions laser;
  const double fov = options_.field_of_view;
  const bool full_circle = fov >= 2 * kPi - 1e-12;
  laser.angle_increment_rad = options_.laser_resolution;
  const double span = full_circle ? 2 * kPi - options_.laser_resolution : fov;
  laser.beams = static_cast<int>(std::floor(span / options_.laser_resolution + 1e-9)) + 1;
  laser.angle_min_rad = full_circle ? -kPi : -fov / 2;
  laser.max_range = options_.max_range;
  laser.range_sigma = options_.laser_range_sigma;
  return laser;
}

Result<World2d> Simulator::Geometry() const {
  if (Status s = options_.Validate(); !s.ok()) return s;
  SimRandom rng(options_.seed);
  return MakeWorld(options_, &rng).geometry;
}

Result<SensorLog> Simulator::Run() const {
  if (Status s = options_.Validate(); !s.ok()) return s;
  const Options& o = options_;
  SimRandom rng(o.seed);
  const World world = MakeWorld(o, &rng);
  SensorLog log;
  std::ostringstream name;
  name << "fullslam simulate --world " << ToString(o.world) << " --route " << ToString(o.route)
       << " --steps " << o.steps << " --seed " << o.seed << (o.scans ? " --scans" : "");
  log.name = name.str();
  for (std::size_t i = 0; i < world.landmarks.size(); ++i) {
    log.landmarks.emplace(static_cast<int>(i), world.landmarks[i]);
  }
  // Start at the first waypoint's predecessor, heading to it: the route's start.
  Pose2 pose;
  {
    const Eigen::Vector2d from = world.waypoints.back();
    const Eigen::Vector2d to = world.waypoints.front();
    pose = Pose2(from.x(), from.y(), std::atan2(to.y() - from.y(), to.x() - from.x()));
  }
  log.start = pose;
  log.start_time_s = 0.0;
  SimRandom laser_rng(o.seed ^ 0xD1B54A32D192ED03ULL);
  const LaserOptions laser = Laser();
  // One scan: observations, or (with `scans`) a laser scan; the observations
  // are drawn either way so that both runs share their random numbers.
  auto sense = [&](const Pose2& at, double t) {
    ScanRecord observations = Sense(o, world, at, t, &rng);
    if (o.scans) {
      log.records.emplace_back(SenseLaser(o, world.geometry, laser, at, t, &laser_rng));
    } else {
      log.records.emplace_back(std::move(observations));
    }
  };
  log.records.emplace_back(TruthRecord{0.0, pose});
  sense(pose, 0.0);
  std::size_t target = 0;
  const double max_omega = 0.6;  // [rad/s]
  Eigen::Matrix3d covariance = Eigen::Vector3d(o.odom_sigma_xy * o.odom_sigma_xy,
                                               o.odom_sigma_xy * o.odom_sigma_xy,
                                               o.odom_sigma_theta * o.odom_sigma_theta)
                                   .asDiagonal();
  covariance.diagonal() = covariance.diagonal().cwiseMax(1e-12);
  for (int step = 1; step <= o.steps; ++step) {
    const double t = step * o.dt_s;
    // Steer to the current waypoint; move on once close to it.
    Eigen::Vector2d goal = world.waypoints[target];
    if ((goal - pose.translation()).norm() < std::max(2.0, 2 * o.speed * o.dt_s)) {
      target = (target + 1) % world.waypoints.size();
      goal = world.waypoints[target];
    }
    const double error =
        WrapAngle(std::atan2(goal.y() - pose.y(), goal.x() - pose.x()) - pose.theta());
    const double omega = std::clamp(1.5 * error, -max_omega, max_omega);
    const Pose2 increment = UnicycleIncrement(o.speed, omega, o.dt_s);
    pose = pose * increment;
    OdometryRecord odom;
    odom.time_s = t;
    const double noise_x = rng.Normal(o.odom_sigma_xy);
    const double noise_y = rng.Normal(o.odom_sigma_xy);
    const double noise_theta = rng.Normal(o.odom_sigma_theta);
    odom.increment =
        Pose2(increment.x() + noise_x, increment.y() + noise_y, increment.theta() + noise_theta);
    odom.covariance = covariance;
    log.records.emplace_back(odom);
    log.records.emplace_back(TruthRecord{t, pose});
    sense(pose, t);
  }
  return log;
}

}  // namespace fullslam
