#include "fullslam/slam/graph_association.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <tuple>
#include <utility>

#include <Eigen/Dense>
#include <Eigen/Geometry>

#include "fullslam/geometry/angle.h"
#include "fullslam/geometry/range_bearing.h"
#include "fullslam/graph/factor_errors.h"
#include "fullslam/slam/motion_accumulator.h"

namespace fullslam {

Status SightingReassociation::Options::Validate() const {
  if (!(residual_significance > 0.0 && residual_significance < 1.0)) {
    return Status::InvalidArgument("reassociation.residual_significance = " +
                                   std::to_string(residual_significance) + " must be in (0, 1)");
  }
  if (!(gating_radius > 0.0 && std::isfinite(gating_radius))) {
    return Status::InvalidArgument("reassociation.gating_radius = " +
                                   std::to_string(gating_radius) + " must be finite and > 0");
  }
  for (const auto& [name, p] : {std::pair{"gate_probability", gates.gate_probability},
                                {"new_landmark_probability", gates.new_landmark_probability}}) {
    if (!(p > 0.0 && p < 1.0)) {
      return Status::InvalidArgument(std::string("reassociation.gates.") + name + " = " +
                                     std::to_string(p) + " must be in (0, 1)");
    }
  }
  const Visibility& v = visibility;
  if (v.enabled) {
    if (!(v.max_range > 0 && std::isfinite(v.max_range)) ||
        !(v.field_of_view > 0 && v.field_of_view <= 2 * kPi + 1e-12)) {
      return Status::InvalidArgument(
          "reassociation.visibility: max_range must be finite and > 0, field_of_view in (0, 2 pi]");
    }
    if (!(v.detection_probability > 0 && v.detection_probability < 1) ||
        !(v.significance > 0 && v.significance < 1) || v.window < 1) {
      return Status::InvalidArgument(
          "reassociation.visibility: detection_probability and significance must be in (0, 1), "
          "window >= 1");
    }
  }
  const Islands& i = islands;
  if (i.enabled && (!(i.gap_heading_sigma > 0 && std::isfinite(i.gap_heading_sigma)) ||
                    !(i.floor_sigma > 0 && std::isfinite(i.floor_sigma)) || i.min_objects < 2 ||
                    i.max_objects < i.min_objects || i.min_sightings < 1 || i.max_candidates < 1)) {
    return Status::InvalidArgument(
        "reassociation.islands: gap_heading_sigma and floor_sigma must be finite and > 0, "
        "min_objects >= 2 (two pairs define a motion), max_objects >= min_objects, "
        "min_sightings >= 1, max_candidates >= 1");
  }
  const Split& sp = split;
  if (sp.enabled &&
      (sp.min_pairs < 1 || !(sp.separation_probability > 0 && sp.separation_probability < 1) ||
       !(sp.min_separation_sigma >= 0 && std::isfinite(sp.min_separation_sigma)) ||
       !(sp.fit_fraction >= 0 && sp.fit_fraction <= 1) ||
       !(sp.floor_sigma > 0 && std::isfinite(sp.floor_sigma)))) {
    return Status::InvalidArgument(
        "reassociation.split: min_pairs must be >= 1, separation_probability in (0, 1), "
        "min_separation_sigma finite and >= 0, floor_sigma finite and > 0, fit_fraction in [0, 1]");
  }
  if (gates.new_landmark_probability < gates.gate_probability) {
    return Status::InvalidArgument(
        "reassociation.gates.new_landmark_probability must be >= gate_probability");
  }
  return Status::Ok();
}

namespace {

// One range–bearing sighting the pass looks at.
struct Sighting {
  FactorId factor = 0;
  Key pose = 0, landmark = 0;
  Eigen::Vector2d z = Eigen::Vector2d::Zero();
  Eigen::Matrix2d R = Eigen::Matrix2d::Identity();  // Ω⁻¹.
  bool enabled = true;
  bool examined = false;
  double chi2 = 0.0;  // eᵀ Ω e at the estimate.
  // A dropped observation (no factor, no landmark): its index among them.
  std::optional<std::size_t> dropped;
};

// One scan's examination: its pose, examined sightings and the candidate
// landmarks (the group of the joint marginal: pose first).
struct ScanExam {
  Key pose = 0;
  std::vector<std::size_t> sightings;  // Into the pass's sighting list.
  std::vector<Key> landmarks;          // Candidates, local index = position.
};

// The graph's innovations of one scan: x the pose, l_j the candidates, Σ
// their joint marginal (3 + 2k square, pose first).
class GraphScanInnovations final : public InnovationModel {
 public:
  GraphScanInnovations(const Pose2& pose,
                       std::vector<Eigen::Vector2d> landmarks,
                       const Eigen::MatrixXd& covariance)
      : pose_(pose), landmarks_(std::move(landmarks)), covariance_(covariance) {}

  double Mahalanobis2(int landmark,
                      const Eigen::Vector2d& z,
                      const Eigen::Matrix2d& R) const override {
    Eigen::VectorXd nu;
    Eigen::MatrixXd S;
    JointInnovation({landmark}, {z}, {R}, &nu, &S);
    const Eigen::LLT<Eigen::MatrixXd> llt(S);
    if (llt.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
    return nu.dot(llt.solve(nu));
  }

  void JointInnovation(const std::vector<int>& landmarks,
                       const std::vector<Eigen::Vector2d>& zs,
                       const std::vector<Eigen::Matrix2d>& Rs,
                       Eigen::VectorXd* nu,
                       Eigen::MatrixXd* S) const override {
    const auto n = static_cast<Eigen::Index>(landmarks.size());
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2 * n, covariance_.rows());
    nu->resize(2 * n);
    *S = Eigen::MatrixXd::Zero(2 * n, 2 * n);
    for (Eigen::Index i = 0; i < n; ++i) {
      const auto j = static_cast<std::size_t>(landmarks[static_cast<std::size_t>(i)]);
      Eigen::Matrix<double, 2, 3> J_x;
      Eigen::Matrix2d J_l;
      const Eigen::Vector2d e =
          RangeBearingError(pose_, landmarks_[j], zs[static_cast<std::size_t>(i)], &J_x, &J_l);
      nu->segment<2>(2 * i) = -e;
      H.block<2, 3>(2 * i, 0) = J_x;
      H.block<2, 2>(2 * i, 3 + 2 * static_cast<Eigen::Index>(j)) = J_l;
      S->block<2, 2>(2 * i, 2 * i) = Rs[static_cast<std::size_t>(i)];
    }
    *S += H * covariance_ * H.transpose();
  }

 private:
  Pose2 pose_;
  std::vector<Eigen::Vector2d> landmarks_;
  const Eigen::MatrixXd& covariance_;
};

bool IsSighting(const Factor& f, const Graph& graph) {
  if (f.type != FactorType::kRangeBearing2) return false;
  const Variable& l = graph.variable(f.keys[1]);
  return l.type == VariableType::kPoint2 && !l.fixed &&
         graph.variable(f.keys[0]).type == VariableType::kPose2;
}

// The sightings to look at: every enabled one and those switched off, each
// examined when switched off or when its residual test fails.
std::vector<Sighting> CollectSightings(const Graph& graph,
                                       const std::set<FactorId>& switched_off,
                                       double bound,
                                       SightingReassociation::Summary* summary) {
  std::vector<Sighting> out;
  const auto& factors = graph.factors();
  for (FactorId k = 0; k < factors.size(); ++k) {
    const Factor& f = factors[k];
    const bool off = switched_off.count(k) != 0;
    if ((!f.enabled && !off) || !IsSighting(f, graph)) continue;
    Sighting s;
    s.factor = k;
    s.pose = f.keys[0];
    s.landmark = f.keys[1];
    s.z = Eigen::Vector2d(f.measurement[0], f.measurement[1]);
    s.R = f.information.topLeftCorner<2, 2>().inverse();
    s.enabled = f.enabled;
    if (off) {
      s.examined = true;
      ++summary->reconsidered;
    } else if ((s.chi2 = FactorChi2(f, graph)) > bound) {
      s.examined = true;
      ++summary->flagged;
    }
    out.push_back(s);
  }
  summary->sightings = out.size();
  return out;
}

// Landmark estimates on a grid of cell `radius`, for candidate searches.
class LandmarkGrid {
 public:
  LandmarkGrid(const Graph& graph, const std::vector<Key>& landmarks, double radius)
      : graph_(graph), radius_(radius) {
    for (Key l : landmarks) cells_[Cell(graph.variable(l).AsPoint2())].push_back(l);
  }
  // Landmarks within `radius` of p.
  std::vector<Key> Near(const Eigen::Vector2d& p) const {
    std::vector<Key> out;
    const auto [cx, cy] = Cell(p);
    for (std::int64_t dx = -1; dx <= 1; ++dx) {
      for (std::int64_t dy = -1; dy <= 1; ++dy) {
        auto it = cells_.find({cx + dx, cy + dy});
        if (it == cells_.end()) continue;
        for (Key l : it->second) {
          if ((graph_.variable(l).AsPoint2() - p).norm() <= radius_) out.push_back(l);
        }
      }
    }
    return out;
  }

 private:
  std::pair<std::int64_t, std::int64_t> Cell(const Eigen::Vector2d& p) const {
    return {static_cast<std::int64_t>(std::floor(p.x() / radius_)),
            static_cast<std::int64_t>(std::floor(p.y() / radius_))};
  }
  const Graph& graph_;
  double radius_;
  std::map<std::pair<std::int64_t, std::int64_t>, std::vector<Key>> cells_;
};

// Whether `l` is inside the sensor's range and field of view from `x`.
bool Visible(const Pose2& x,
             const Eigen::Vector2d& l,
             const SightingReassociation::Options::Visibility& v) {
  const Eigen::Vector2d z = ObserveRangeBearing(x, l);
  return z(0) <= v.max_range && std::abs(z(1)) <= 0.5 * v.field_of_view;
}

// The visibility test of candidate `l` for the scan at `pose`: false when
// it was predicted visible and not sighted from so many poses of the window
// that (1 − P_D)^misses < significance.
bool PassesVisibility(const Graph& graph,
                      Key pose,
                      Key l,
                      const std::map<Key, std::set<Key>>& sighted_from,
                      const SightingReassociation::Options::Visibility& v) {
  const double log_bound = std::log(v.significance);
  const double log_miss = std::log(1.0 - v.detection_probability);
  const Eigen::Vector2d point = graph.variable(l).AsPoint2();
  double log_p = 0.0;
  for (Key q = pose - v.window; q <= pose + v.window; ++q) {
    if (q == pose) continue;
    const Variable* x = graph.FindVariable(q);
    if (x == nullptr || x->type != VariableType::kPose2 || !Visible(x->AsPose2(), point, v)) {
      continue;
    }
    auto seen = sighted_from.find(q);
    if (seen != sighted_from.end() && seen->second.count(l) != 0) continue;
    log_p += log_miss;
    if (log_p < log_bound) return false;
  }
  return true;
}

// The scans with an examined sighting, each with its candidate landmarks:
// live landmarks near where each examined sighting puts its own, and its
// current one if live, less those the scan's unexamined sightings hold.
std::vector<ScanExam> PlanScans(const Graph& graph,
                                const std::vector<Sighting>& sightings,
                                const SightingReassociation::Options& options,
                                SightingReassociation::Summary* summary) {
  const double radius = options.gating_radius;
  std::map<Key, std::size_t> live;  // Landmark → enabled sightings.
  for (const Sighting& s : sightings) {
    if (s.enabled) ++live[s.landmark];
  }
  std::vector<Key> live_keys;
  live_keys.reserve(live.size());
  for (const auto& [l, n] : live) live_keys.push_back(l);
  const LandmarkGrid grid(graph, live_keys, radius);
  std::map<Key, std::vector<std::size_t>> examined_by_pose;
  std::map<Key, std::set<Key>> held_by_pose, sighted_from;
  for (std::size_t i = 0; i < sightings.size(); ++i) {
    const Sighting& s = sightings[i];
    if (s.enabled) sighted_from[s.pose].insert(s.landmark);
    if (s.examined) {
      examined_by_pose[s.pose].push_back(i);
    } else {
      held_by_pose[s.pose].insert(s.landmark);
    }
  }
  std::vector<ScanExam> out;
  // An enabled sighting with no rival near it, within the new-landmark gate
  // of its own landmark, can only be kept (S ⪰ R, so its D² is at most its
  // χ²): it is settled without the marginals, which are what a pass costs.
  const double new_gate = ChiSquareQuantile(options.gates.new_landmark_probability, 2);
  for (const auto& [pose, all] : examined_by_pose) {
    ScanExam scan;
    scan.pose = pose;
    std::set<Key>& held = held_by_pose[pose];
    const Pose2 x = graph.variable(pose).AsPose2();
    std::vector<std::vector<Key>> near(all.size());
    std::vector<char> settled(all.size(), 0);
    for (std::size_t m = 0; m < all.size(); ++m) {
      const Sighting& s = sightings[all[m]];
      near[m] = grid.Near(InverseRangeBearing(x, s.z));
      const bool rival = std::any_of(near[m].begin(), near[m].end(), [&](Key l) {
        return l != s.landmark && held.count(l) == 0;
      });
      if (s.dropped && !rival) {
        settled[m] = 1;  // Nothing to give it: it stays dropped, without marginals.
      } else if (s.enabled && !rival && s.chi2 <= new_gate && live.count(s.landmark) != 0 &&
                 held.count(s.landmark) == 0) {
        settled[m] = 1;
        held.insert(s.landmark);
        ++summary->kept;
        ++summary->settled;
      }
    }
    std::set<Key> candidates, own;
    for (std::size_t m = 0; m < all.size(); ++m) {
      const Sighting& s = sightings[all[m]];
      if (settled[m]) continue;
      scan.sightings.push_back(all[m]);
      candidates.insert(near[m].begin(), near[m].end());
      if (live.count(s.landmark) != 0) {
        candidates.insert(s.landmark);
        own.insert(s.landmark);
      }
    }
    if (scan.sightings.empty()) continue;
    for (Key l : candidates) {
      if (held.count(l) != 0) continue;
      if (options.visibility.enabled && own.count(l) == 0 &&
          !PassesVisibility(graph, pose, l, sighted_from, options.visibility)) {
        ++summary->refused_by_visibility;
        continue;
      }
      scan.landmarks.push_back(l);
    }
    out.push_back(std::move(scan));
  }
  return out;
}

// A point fitted to sightings with their poses held at the estimates:
// Gauss–Newton on Σ eᵀ Ω e from the sightings' mean point; covariance
// (Σ Jᵀ Ω J)⁻¹.
struct PointFit {
  bool ok = false;
  Eigen::Vector2d point = Eigen::Vector2d::Zero();
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Identity();
};

PointFit FitPoint(const Graph& graph,
                  const std::vector<Sighting>& sightings,
                  const std::vector<std::size_t>& members) {
  PointFit fit;
  for (std::size_t m : members) {
    fit.point += InverseRangeBearing(graph.variable(sightings[m].pose).AsPose2(), sightings[m].z) /
                 static_cast<double>(members.size());
  }
  for (int iteration = 0; iteration < 10; ++iteration) {
    Eigen::Matrix2d H = Eigen::Matrix2d::Zero();
    Eigen::Vector2d g = Eigen::Vector2d::Zero();
    for (std::size_t m : members) {
      Eigen::Matrix2d J;
      const Eigen::Vector2d e = RangeBearingError(
          graph.variable(sightings[m].pose).AsPose2(), fit.point, sightings[m].z, nullptr, &J);
      const Eigen::Matrix2d omega = sightings[m].R.inverse();
      H += J.transpose() * omega * J;
      g += J.transpose() * omega * e;
    }
    const Eigen::LLT<Eigen::Matrix2d> llt(H);
    if (llt.info() != Eigen::Success) return fit;
    const Eigen::Vector2d step = -llt.solve(g);
    fit.point += step;
    fit.covariance = llt.solve(Eigen::Matrix2d::Identity());
    if (step.norm() < 1e-9) break;
  }
  fit.ok = fit.point.allFinite() && fit.covariance.allFinite();
  return fit;
}

// The covariance (world x, y, θ) of pose `to` given pose `from`, through the
// odometry chain between them at the estimates; empty when the chain is
// broken (a pose without its odometry factor).
std::optional<Eigen::Matrix3d> ChainCovariance(const Graph& graph,
                                               const std::map<Key, FactorId>& odometry_from,
                                               Key from,
                                               Key to) {
  // The chain's increment and covariance in `from`'s frame (the front end's
  // own accumulator), then turned into the world frame by from's heading.
  MotionAccumulator chain;
  for (Key k = from; k < to; ++k) {
    auto it = odometry_from.find(k);
    if (it == odometry_from.end()) return std::nullopt;
    const Factor& f = graph.factors()[it->second];
    chain.Add(0.0,
              Pose2(f.measurement[0], f.measurement[1], f.measurement[2]),
              f.information.topLeftCorner<3, 3>().inverse());
  }
  Eigen::Matrix3d G = Eigen::Matrix3d::Identity();
  G.topLeftCorner<2, 2>() = graph.variable(from).AsPose2().rotation();
  return Eigen::Matrix3d(G * chain.covariance() * G.transpose());
}

// A rigid motion of an island: p → R(θ) p + t.
struct Rigid {
  double theta = 0.0;
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
  Eigen::Matrix2d R() const { return Eigen::Rotation2Dd(theta).toRotationMatrix(); }
  Eigen::Vector2d Apply(const Eigen::Vector2d& p) const { return R() * p + t; }
};

// The motion that takes the segment (pa, pb) onto (qa, qb): its direction,
// then its midpoint.
Rigid FromTwoPoints(const Eigen::Vector2d& pa,
                    const Eigen::Vector2d& pb,
                    const Eigen::Vector2d& qa,
                    const Eigen::Vector2d& qb) {
  Rigid m;
  const Eigen::Vector2d dp = pb - pa, dq = qb - qa;
  m.theta = std::atan2(dq.y(), dq.x()) - std::atan2(dp.y(), dp.x());
  m.t = 0.5 * (qa + qb) - m.R() * (0.5 * (pa + pb));
  return m;
}

// The island's objects and the landmarks outside it, each a point fitted
// to its sightings, and per object the outside landmarks it may be.
struct IslandProblem {
  std::vector<PointFit> objects, outer;
  std::vector<std::vector<std::size_t>> candidates;
  double floor_variance = 0.0;  // Added to both points' covariances.
  double gate = 0.0;            // χ²₂ of one object on one landmark.
};

// Under motion m, each object on the outside landmark nearest by D² (under
// R Σ_p Rᵀ + Σ_q + floor) inside the gate, one object per landmark, the
// closer pairs first. paired[k]: index into outer, or −1.
struct Consensus {
  std::vector<int> paired;
  int count = 0;
  double d2 = 0.0;
};

Consensus ConsensusUnder(const IslandProblem& p, const Rigid& m) {
  const Eigen::Matrix2d R = m.R();
  std::vector<std::tuple<double, std::size_t, std::size_t>> pairs;
  for (std::size_t k = 0; k < p.objects.size(); ++k) {
    const Eigen::Vector2d x = m.Apply(p.objects[k].point);
    const Eigen::Matrix2d sx = R * p.objects[k].covariance * R.transpose();
    for (std::size_t j : p.candidates[k]) {
      const Eigen::Matrix2d S =
          sx + p.outer[j].covariance + p.floor_variance * Eigen::Matrix2d::Identity();
      const Eigen::Vector2d d = p.outer[j].point - x;
      const double d2 = d.dot(S.ldlt().solve(d));
      if (d2 <= p.gate) pairs.emplace_back(d2, k, j);
    }
  }
  std::sort(pairs.begin(), pairs.end());
  Consensus c;
  c.paired.assign(p.objects.size(), -1);
  std::vector<char> taken(p.outer.size(), 0);
  for (const auto& [d2, k, j] : pairs) {
    if (c.paired[k] >= 0 || taken[j]) continue;
    c.paired[k] = static_cast<int>(j);
    taken[j] = 1;
    ++c.count;
    c.d2 += d2;
  }
  return c;
}

// The best consensus over the motions two object–landmark pairs define,
// among those the gap's covariance allows (the motion's correction at the
// pivot, (t(pivot) − pivot, θ), inside χ²₃(prior_probability)).
Consensus BestConsensus(const IslandProblem& p,
                        const Eigen::Matrix3d& gap,
                        const Eigen::Vector2d& pivot,
                        double prior_probability,
                        double floor_sigma) {
  const Eigen::LDLT<Eigen::Matrix3d> gap_ldlt(gap);
  const double prior_gate = ChiSquareQuantile(prior_probability, 3);
  Consensus best;
  for (std::size_t a = 0; a < p.objects.size(); ++a) {
    for (std::size_t b = a + 1; b < p.objects.size(); ++b) {
      const Eigen::Vector2d pa = p.objects[a].point, pb = p.objects[b].point;
      const double span = (pb - pa).norm();
      if (span < 4.0 * floor_sigma) continue;  // Too short to fix a heading.
      for (std::size_t j : p.candidates[a]) {
        for (std::size_t k : p.candidates[b]) {
          const Eigen::Vector2d qa = p.outer[j].point, qb = p.outer[k].point;
          if (j == k || std::abs((qb - qa).norm() - span) > 3.0 * floor_sigma) continue;
          Rigid m = FromTwoPoints(pa, pb, qa, qb);
          m.theta = WrapAngle(m.theta);
          Eigen::Vector3d delta;
          delta << m.Apply(pivot) - pivot, m.theta;
          if (delta.dot(gap_ldlt.solve(delta)) > prior_gate) continue;
          Consensus c = ConsensusUnder(p, m);
          if (c.count > best.count || (c.count == best.count && c.d2 < best.d2)) {
            best = std::move(c);
          }
        }
      }
    }
  }
  return best;
}

// The stretches of sighted poses that the odometry ties only loosely to
// what came before: a sighted pose whose odometry chain from the previous
// sighted pose leaves a heading σ above `gap_heading_sigma` starts one.
// The stretch from the first pose is the map's own frame (it holds the
// gauge) and is not an island: each island is matched onto the rest, never
// the rest onto an island. Each island: its poses (sorted), the covariance
// of the gap before it and its first pose (the pivot of its correction).
struct Island {
  std::vector<Key> poses;
  Eigen::Matrix3d gap = Eigen::Matrix3d::Zero();
  Key pivot = 0;
};

std::vector<Island> FindIslands(const Graph& graph,
                                const std::vector<Sighting>& sightings,
                                double gap_heading_sigma) {
  std::map<Key, FactorId> odometry_from;
  for (FactorId k = 0; k < graph.factors().size(); ++k) {
    const Factor& f = graph.factors()[k];
    if (f.enabled && f.type == FactorType::kBetweenPose2 && f.role == FactorRole::kOdometry &&
        f.keys[1] == f.keys[0] + 1) {
      odometry_from.emplace(f.keys[0], k);
    }
  }
  std::set<Key> sighted;
  for (const Sighting& s : sightings) {
    if (s.enabled) sighted.insert(s.pose);
  }
  std::vector<Island> islands;
  std::optional<Key> previous;
  for (Key pose : sighted) {
    if (previous) {
      const auto sigma = ChainCovariance(graph, odometry_from, *previous, pose);
      if (sigma && std::sqrt((*sigma)(2, 2)) > gap_heading_sigma) {
        islands.emplace_back();
        islands.back().gap = *sigma;
        islands.back().pivot = pose;
      }
    }
    if (!islands.empty()) islands.back().poses.push_back(pose);
    previous = pose;
  }
  return islands;
}

// One island's re-association: the sightings (into the pass's list) of the
// object on `from` that move to `to` (a landmark, or a new one at `point`).
struct IslandMove {
  Key from = 0;
  std::optional<Key> to;
  Eigen::Vector2d point = Eigen::Vector2d::Zero();
  std::vector<std::size_t> sightings;
};

// The island test (header) of one island; empty when it keeps its decisions.
std::optional<std::vector<IslandMove>> PlanIsland(const Graph& graph,
                                                  const std::vector<Sighting>& sightings,
                                                  const Island& island,
                                                  const SightingReassociation::Options& options,
                                                  SightingReassociation::Summary* summary) {
  const auto& o = options.islands;
  const std::set<Key> poses(island.poses.begin(), island.poses.end());
  std::map<Key, std::vector<std::size_t>> inside, outside;
  for (std::size_t i = 0; i < sightings.size(); ++i) {
    if (sightings[i].enabled) {
      (poses.count(sightings[i].pose) ? inside : outside)[sightings[i].landmark].push_back(i);
    }
  }
  const auto enough = [&](const std::vector<std::size_t>& m) {
    return static_cast<int>(m.size()) >= o.min_sightings;
  };
  std::vector<Key> objects, outer_keys;
  std::vector<Eigen::Vector2d> z;
  std::vector<Eigen::Matrix2d> R;
  std::vector<PointFit> outer;
  for (const auto& [l, members] : inside) {
    const PointFit fit = enough(members) ? FitPoint(graph, sightings, members) : PointFit();
    if (!fit.ok) continue;
    objects.push_back(l);
    z.push_back(fit.point);
    R.push_back(fit.covariance);
  }
  if (static_cast<int>(objects.size()) < o.min_objects ||
      static_cast<int>(objects.size()) > o.max_objects) {
    return std::nullopt;
  }
  for (const auto& [l, members] : outside) {
    // A landmark the island sights without it being one of its objects
    // keeps those sightings: an object moved onto it would share a scan.
    const bool held =
        inside.count(l) != 0 && !std::binary_search(objects.begin(), objects.end(), l);
    const PointFit fit =
        enough(members) && !held ? FitPoint(graph, sightings, members) : PointFit();
    if (!fit.ok) continue;
    outer_keys.push_back(l);
    outer.push_back(fit);
  }
  ++summary->islands_tested;
  const auto is_outer = [&](Key l) {
    return std::binary_search(outer_keys.begin(), outer_keys.end(), l);
  };
  const auto before = std::count_if(objects.begin(), objects.end(), is_outer);
  // Candidates: the outside landmarks within 3σ of the gap's correction at
  // the object (position and heading about the pivot) plus the floor's.
  const Eigen::Vector2d pivot = graph.variable(island.pivot).AsPose2().translation();
  IslandProblem problem;
  problem.floor_variance = o.floor_sigma * o.floor_sigma;
  problem.gate = ChiSquareQuantile(options.gates.gate_probability, 2);
  problem.outer = std::move(outer);
  for (std::size_t k = 0; k < objects.size(); ++k) {
    PointFit fit;
    fit.point = z[k];
    fit.covariance = R[k];
    const Eigen::Vector2d d = z[k] - pivot;
    Eigen::Matrix<double, 2, 3> H;
    H << 1, 0, -d.y(), 0, 1, d.x();
    const Eigen::Matrix2d spread = H * island.gap * H.transpose();
    const double radius =
        3.0 * std::sqrt(Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(spread).eigenvalues()(1)) +
        3.0 * o.floor_sigma;
    std::vector<std::pair<double, std::size_t>> by_distance;
    for (std::size_t j = 0; j < problem.outer.size(); ++j) {
      const double distance = (problem.outer[j].point - z[k]).norm();
      if (distance <= radius) by_distance.emplace_back(distance, j);
    }
    std::sort(by_distance.begin(), by_distance.end());
    if (by_distance.size() > static_cast<std::size_t>(o.max_candidates)) {
      by_distance.resize(static_cast<std::size_t>(o.max_candidates));
    }
    std::vector<std::size_t> near;
    near.reserve(by_distance.size());
    for (const auto& [distance, j] : by_distance) near.push_back(j);
    problem.objects.push_back(fit);
    problem.candidates.push_back(std::move(near));
  }
  const Consensus best = BestConsensus(
      problem, island.gap, pivot, options.gates.new_landmark_probability, o.floor_sigma);
  const std::vector<int>& paired = best.paired;
  // More pairs than the island's own decisions, at least min_objects and
  // half its objects: a stretch mapping new ground after a gap (none of
  // its objects mapped, so `before` 0) must not move onto the map because
  // two or three of them fall near landmarks under some allowed motion.
  if (best.count <= before || best.count < o.min_objects ||
      2 * best.count < static_cast<int>(objects.size())) {
    return std::nullopt;
  }
  std::vector<IslandMove> moves;
  for (std::size_t k = 0; k < objects.size(); ++k) {
    IslandMove m{objects[k], std::nullopt, z[k], inside[objects[k]]};
    if (paired[k] >= 0) {
      m.to = outer_keys[static_cast<std::size_t>(paired[k])];
    } else if (!is_outer(objects[k])) {
      continue;  // The island's own landmark, matched to nothing: it stays.
    }
    if (m.to != objects[k]) moves.push_back(std::move(m));
  }
  return moves;
}

// Where one observation puts its object, at its pose's estimate, with the
// measurement's covariance there plus floor² per axis.
struct ObservedPoint {
  Eigen::Vector2d point = Eigen::Vector2d::Zero();
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Identity();
  double D2(const Eigen::Vector2d& c) const {
    const Eigen::Vector2d d = point - c;
    return d.dot(covariance.ldlt().solve(d));
  }
};

ObservedPoint PointOf(const Pose2& x,
                      const Eigen::Vector2d& z,
                      const Eigen::Matrix2d& R,
                      double floor_sigma) {
  Eigen::Matrix2d J;
  ObservedPoint p;
  p.point = InverseRangeBearing(x, z, nullptr, &J);
  p.covariance = J * R * J.transpose() + floor_sigma * floor_sigma * Eigen::Matrix2d::Identity();
  return p;
}

// One landmark's split problem: its enabled sightings (as points) and the
// dropped observations paired with some of them (same scan).
struct SplitProblem {
  Key landmark = 0;
  std::vector<std::size_t> sightings;  // Into the pass's sighting list.
  std::vector<ObservedPoint> points;   // Of `sightings`, in order.
  struct Pair {
    std::size_t slot = 0;     // Into `sightings`.
    std::size_t dropped = 0;  // Into the dropped list.
    ObservedPoint point;
  };
  std::vector<Pair> pairs;
};

// The two-centre fit: each sighting's side (0 or 1) and each pair's
// dropped observation on the side its sighting is not.
struct TwoCentres {
  Eigen::Vector2d centre[2];
  std::vector<int> side;  // Per sighting slot.
};

// The information-weighted mean of the points on `side`.
Eigen::Vector2d WeightedCentre(const SplitProblem& p, const TwoCentres& t, int side) {
  Eigen::Matrix2d info = Eigen::Matrix2d::Zero();
  Eigen::Vector2d sum = Eigen::Vector2d::Zero();
  const auto add = [&](const ObservedPoint& q) {
    const Eigen::Matrix2d w = q.covariance.inverse();
    info += w;
    sum += w * q.point;
  };
  for (std::size_t i = 0; i < p.points.size(); ++i) {
    if (t.side[i] == side) add(p.points[i]);
  }
  for (const auto& pair : p.pairs) {
    if (t.side[pair.slot] != side) add(pair.point);
  }
  if (info.determinant() <= 0.0) return t.centre[side];
  return info.ldlt().solve(sum);
}

// Alternates assignment (a pair's members on opposite sides, the cheaper
// way round; a single sighting to the nearer centre) and centres, from the
// pairs' sightings against their dropped observations.
TwoCentres FitTwoCentres(const SplitProblem& p) {
  // The start: each pair's difference (dropped − sighting) is ±(c₁ − c₀)
  // plus noise, whatever its pose's error, so the principal axis of the
  // differences orients every pair; the centres are the two sides' means.
  Eigen::Matrix2d scatter = Eigen::Matrix2d::Zero();
  for (const auto& pair : p.pairs) {
    const Eigen::Vector2d v = pair.point.point - p.points[pair.slot].point;
    scatter += v * v.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(scatter);
  const Eigen::Vector2d axis = eigen.eigenvectors().col(1);  // The larger eigenvalue's.
  TwoCentres t;
  t.centre[0] = t.centre[1] = Eigen::Vector2d::Zero();
  for (const auto& pair : p.pairs) {
    const Eigen::Vector2d& s = p.points[pair.slot].point;
    const bool straight = (pair.point.point - s).dot(axis) >= 0.0;
    t.centre[straight ? 0 : 1] += s / static_cast<double>(p.pairs.size());
    t.centre[straight ? 1 : 0] += pair.point.point / static_cast<double>(p.pairs.size());
  }
  t.side.assign(p.points.size(), -1);
  for (int iteration = 0; iteration < 20; ++iteration) {
    std::vector<int> side(p.points.size());
    for (std::size_t i = 0; i < p.points.size(); ++i) {
      side[i] = p.points[i].D2(t.centre[0]) <= p.points[i].D2(t.centre[1]) ? 0 : 1;
    }
    for (const auto& pair : p.pairs) {
      const ObservedPoint& s = p.points[pair.slot];
      const double straight = s.D2(t.centre[0]) + pair.point.D2(t.centre[1]);
      const double crossed = s.D2(t.centre[1]) + pair.point.D2(t.centre[0]);
      side[pair.slot] = straight <= crossed ? 0 : 1;
    }
    if (side == t.side) break;
    t.side = std::move(side);
    for (int k = 0; k < 2; ++k) t.centre[k] = WeightedCentre(p, t, k);
  }
  return t;
}

// The split problems: dropped observations paired with the sighting of the
// nearest landmark (within the gating radius) from their own scan.
std::vector<SplitProblem> PlanSplits(const Graph& graph,
                                     const std::vector<Sighting>& sightings,
                                     const std::vector<SightingReassociation::Dropped>& dropped,
                                     const SightingReassociation::Options& options) {
  std::map<Key, std::map<Key, std::size_t>> on_pose;  // pose → landmark → sighting.
  std::map<Key, std::vector<std::size_t>> of_landmark;
  for (std::size_t i = 0; i < sightings.size(); ++i) {
    if (!sightings[i].enabled) continue;
    on_pose[sightings[i].pose][sightings[i].landmark] = i;
    of_landmark[sightings[i].landmark].push_back(i);
  }
  std::vector<Key> landmarks;
  landmarks.reserve(of_landmark.size());
  for (const auto& entry : of_landmark) landmarks.push_back(entry.first);
  const LandmarkGrid grid(graph, landmarks, options.gating_radius);
  const double floor = options.split.floor_sigma;
  std::map<Key, SplitProblem> problems;
  std::set<std::pair<Key, Key>> paired;  // (landmark, pose): one pair per scan.
  for (std::size_t d = 0; d < dropped.size(); ++d) {
    const Variable* x = graph.FindVariable(dropped[d].pose);
    auto scan = on_pose.find(dropped[d].pose);
    if (x == nullptr || x->type != VariableType::kPose2 || scan == on_pose.end()) continue;
    const Eigen::Vector2d z(dropped[d].range, dropped[d].bearing_rad);
    const ObservedPoint q = PointOf(x->AsPose2(), z, dropped[d].information.inverse(), floor);
    std::optional<Key> nearest;
    double best = std::numeric_limits<double>::infinity();
    for (Key l : grid.Near(q.point)) {
      const double distance = (graph.variable(l).AsPoint2() - q.point).norm();
      if (distance < best) best = distance, nearest = l;
    }
    if (!nearest || scan->second.count(*nearest) == 0) continue;
    if (!paired.insert({*nearest, dropped[d].pose}).second) continue;
    SplitProblem& p = problems[*nearest];
    p.landmark = *nearest;
    p.pairs.push_back({0, d, q});
    p.pairs.back().slot = scan->second.at(*nearest);  // A sighting index for now.
  }
  std::vector<SplitProblem> out;
  for (auto& [landmark, p] : problems) {
    std::map<std::size_t, std::size_t> slot_of;
    for (std::size_t i : of_landmark.at(landmark)) {
      const Sighting& s = sightings[i];
      slot_of[i] = p.sightings.size();
      p.sightings.push_back(i);
      p.points.push_back(PointOf(graph.variable(s.pose).AsPose2(), s.z, s.R, floor));
    }
    for (auto& pair : p.pairs) pair.slot = slot_of.at(pair.slot);
    out.push_back(std::move(p));
  }
  return out;
}

// What one split does: the landmark of the other side (none: a new one at
// `centre`), A's sightings that move there, and each adopted dropped
// observation with its landmark (none: the new one).
struct SplitPlan {
  Key landmark = 0;  // A.
  std::optional<Key> other;
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  std::vector<std::size_t> moves;  // Into the pass's sighting list.
  std::vector<std::pair<std::size_t, std::optional<Key>>> adoptions;
};

// The landmark other than `a` whose estimate is inside the gate of `c`
// (under `covariance`) and that no scan of `poses` sights; the nearest.
std::optional<Key> ExistingAt(const Graph& graph,
                              const LandmarkGrid& grid,
                              Key a,
                              const Eigen::Vector2d& c,
                              const Eigen::Matrix2d& covariance,
                              double gate,
                              const std::set<Key>& poses,
                              const std::map<Key, std::set<Key>>& sighted_from) {
  std::optional<Key> out;
  double best = gate;
  for (Key l : grid.Near(c)) {
    if (l == a) continue;
    const Eigen::Vector2d d = graph.variable(l).AsPoint2() - c;
    const double d2 = d.dot(covariance.ldlt().solve(d));
    if (d2 > best) continue;
    const bool seen_together = std::any_of(poses.begin(), poses.end(), [&](Key pose) {
      auto it = sighted_from.find(pose);
      return it != sighted_from.end() && it->second.count(l) != 0;
    });
    if (!seen_together) best = d2, out = l;
  }
  return out;
}

std::optional<SplitPlan> PlanSplit(const Graph& graph,
                                   const std::vector<Sighting>& sightings,
                                   const SplitProblem& p,
                                   const LandmarkGrid& grid,
                                   const std::map<Key, std::set<Key>>& sighted_from,
                                   const SightingReassociation::Options& options) {
  const TwoCentres t = FitTwoCentres(p);
  int count[2] = {0, 0};
  for (int side : t.side) ++count[side];
  const int keep = count[0] >= count[1] ? 0 : 1, other = 1 - keep;
  const double gate = ChiSquareQuantile(options.gates.gate_probability, 2);
  Eigen::Matrix2d mean_covariance = Eigen::Matrix2d::Zero();
  std::set<Key> pair_poses;
  std::size_t fitting = 0;
  for (const auto& pair : p.pairs) {
    const ObservedPoint& s = p.points[pair.slot];
    mean_covariance +=
        (s.covariance + pair.point.covariance) / (2.0 * static_cast<double>(p.pairs.size()));
    pair_poses.insert(sightings[p.sightings[pair.slot]].pose);
    const int side = t.side[pair.slot];
    if (s.D2(t.centre[side]) <= gate && pair.point.D2(t.centre[1 - side]) <= gate) ++fitting;
  }
  SplitPlan plan;
  plan.landmark = p.landmark;
  plan.centre = t.centre[other];
  plan.other = ExistingAt(
      graph, grid, p.landmark, plan.centre, mean_covariance, gate, pair_poses, sighted_from);
  if (!plan.other) {
    const Eigen::Vector2d d = t.centre[0] - t.centre[1];
    // The centres' difference, as the pairs estimate it: each pair adds
    // one look at both objects from one pose.
    const auto pairs = static_cast<double>(p.pairs.size());
    const double one_look = d.dot(mean_covariance.ldlt().solve(d));
    const double separation = one_look * pairs / 2.0;
    const double min_sigma = options.split.min_separation_sigma;
    if (static_cast<int>(p.pairs.size()) < options.split.min_pairs ||
        separation < ChiSquareQuantile(options.split.separation_probability, 2) ||
        one_look < min_sigma * min_sigma ||
        static_cast<double>(fitting) <
            options.split.fit_fraction * static_cast<double>(p.pairs.size())) {
      return std::nullopt;
    }
  }
  const Eigen::Vector2d target = plan.other ? graph.variable(*plan.other).AsPoint2() : plan.centre;
  // The poses that end up sighting each side: A's pose set less the moves.
  std::set<Key> on_a, on_other;
  for (std::size_t i = 0; i < p.points.size(); ++i) {
    const Key pose = sightings[p.sightings[i]].pose;
    const bool free = !plan.other || sighted_from.at(pose).count(*plan.other) == 0;
    if (t.side[i] == other && free && p.points[i].D2(target) <= gate) {
      plan.moves.push_back(p.sightings[i]);
      on_other.insert(pose);
    } else {
      on_a.insert(pose);
    }
  }
  for (const auto& pair : p.pairs) {
    const Key pose = sightings[p.sightings[pair.slot]].pose;
    const bool to_other = t.side[pair.slot] == keep;
    if (to_other && on_other.count(pose) == 0 && pair.point.D2(target) <= gate) {
      plan.adoptions.emplace_back(pair.dropped, plan.other);
    } else if (!to_other && on_a.count(pose) == 0 && pair.point.D2(t.centre[keep]) <= gate) {
      plan.adoptions.emplace_back(pair.dropped, p.landmark);
    }
  }
  if (plan.moves.empty() && plan.adoptions.empty()) return std::nullopt;
  return plan;
}

// The split test's part of the per-scan pass: every dropped observation is
// examined (JCBB may pair it with a landmark its scan does not hold), and
// so is every enabled sighting of a landmark a split made or cut.
// The split test's part of the per-scan pass: the sightings of split
// landmarks added since the last pass, and the due dropped observations
// whose point lies within `radius` of a split landmark (JCBB may pair them
// with a landmark their scan does not hold).
void AddSplitExaminations(const Graph& graph,
                          const std::vector<SightingReassociation::Dropped>& dropped,
                          const std::set<Key>& split_landmarks,
                          FactorId new_from,
                          double radius,
                          const std::vector<char>& due,
                          std::vector<Sighting>* sightings,
                          SightingReassociation::Summary* summary) {
  if (split_landmarks.empty()) return;
  for (Sighting& s : *sightings) {
    if (s.enabled && !s.examined && s.factor >= new_from &&
        split_landmarks.count(s.landmark) != 0) {
      s.examined = true;
      ++summary->split_examined;
    }
  }
  for (std::size_t d = 0; d < dropped.size(); ++d) {
    const Variable* x = graph.FindVariable(dropped[d].pose);
    if (!due[d] || x == nullptr || x->type != VariableType::kPose2) continue;
    const Eigen::Vector2d z(dropped[d].range, dropped[d].bearing_rad);
    const Eigen::Vector2d point = InverseRangeBearing(x->AsPose2(), z);
    const bool near_split = std::any_of(split_landmarks.begin(), split_landmarks.end(), [&](Key l) {
      return (graph.variable(l).AsPoint2() - point).norm() <= radius;
    });
    if (!near_split) continue;
    Sighting s;
    s.pose = dropped[d].pose;
    s.landmark = std::numeric_limits<Key>::max();
    s.z = z;
    s.R = dropped[d].information.inverse();
    s.enabled = false;
    s.examined = true;
    s.dropped = d;
    sightings->push_back(s);
  }
}

}  // namespace

SightingReassociation::SightingReassociation(Options options) : options_(options) {}

// The sighting `factor` onto landmark `to`: the factor is removed for good
// and a copy added there (the same measurement, information and kernel).
Status SightingReassociation::MoveSighting(Mapper* mapper, FactorId factor, Key to) {
  const Factor f = mapper->graph().factors()[factor];  // A copy: adding may reallocate.
  Result<FactorId> added = mapper->AddRangeBearing(f.keys[0],
                                                   to,
                                                   f.measurement[0],
                                                   f.measurement[1],
                                                   f.information.topLeftCorner<2, 2>(),
                                                   f.robust);
  if (!added.ok()) return added.status();
  if (Status s = mapper->RemoveFactor(factor); !s.ok()) return s;
  switched_off_.erase(factor);
  moved_to_[factor] = *added;
  moves_.push_back({factor, *added, f.keys[1], to});
  return Status::Ok();
}

// Island by island in log order, until one moves (header).
Status SightingReassociation::ReassociateIslands(Mapper* mapper,
                                                 const std::function<Key()>& new_landmark_key,
                                                 Summary* summary) {
  const Graph& graph = mapper->graph();
  Summary scratch;
  const double no_bound = std::numeric_limits<double>::infinity();
  const std::vector<Sighting> sightings =
      CollectSightings(graph, switched_off_, no_bound, &scratch);
  const std::vector<Island> islands =
      FindIslands(graph, sightings, options_.islands.gap_heading_sigma);
  summary->islands = islands.size();
  for (const Island& island : islands) {
    const auto moves = PlanIsland(graph, sightings, island, options_, summary);
    if (!moves || moves->empty()) continue;
    ++summary->islands_reassociated;
    for (const IslandMove& m : *moves) {
      Key to = m.to ? *m.to : new_landmark_key();
      if (!m.to) {
        if (Status s = mapper->AddPoint2(to, m.point); !s.ok()) return s;
      }
      for (std::size_t i : m.sightings) {
        if (Status st = MoveSighting(mapper, sightings[i].factor, to); !st.ok()) return st;
        ++summary->island_sightings_moved;
      }
    }
    // One island per pass: its poses are still in the old frame until the
    // next solve, and fits of the landmarks its sightings moved onto would
    // carry that frame into the next island's match.
    break;
  }
  return Status::Ok();
}

Status SightingReassociation::AddDropped(const Dropped& d) {
  const Eigen::LLT<Eigen::Matrix2d> llt(d.information);
  if (!(d.range > 0 && std::isfinite(d.range)) || !std::isfinite(d.bearing_rad) ||
      !d.information.allFinite() || llt.info() != Eigen::Success) {
    return Status::InvalidArgument("dropped observation of pose " + std::to_string(d.pose) +
                                   ": range must be finite and > 0, bearing and information "
                                   "finite, the information positive definite");
  }
  dropped_.push_back(d);
  dropped_due_.push_back(1);
  return Status::Ok();
}

// Dropped observation `d` as a sighting of `landmark` (its measurement,
// information and kernel), recorded as an adoption.
Status SightingReassociation::Adopt(Mapper* mapper, std::size_t d, Key landmark, Summary* summary) {
  const Dropped& o = dropped_[d];
  Result<FactorId> added =
      mapper->AddRangeBearing(o.pose, landmark, o.range, o.bearing_rad, o.information, o.robust);
  if (!added.ok()) return added.status();
  adopted_.emplace_back(o.tag, *added);
  adoption_of_[*added] = o;
  ++summary->dropped_adopted;
  return Status::Ok();
}

// Every landmark with a dropped observation paired to one of its
// sightings, split at one set of estimates, then applied (header).
Status SightingReassociation::SplitLandmarks(Mapper* mapper,
                                             const std::function<Key()>& new_landmark_key,
                                             Summary* summary) {
  const Graph& graph = mapper->graph();
  Summary scratch;
  const std::vector<Sighting> sightings =
      CollectSightings(graph, switched_off_, std::numeric_limits<double>::infinity(), &scratch);
  const std::vector<SplitProblem> problems = PlanSplits(graph, sightings, dropped_, options_);
  summary->split_candidates = problems.size();
  std::map<Key, std::set<Key>> sighted_from;
  std::vector<Key> landmarks;
  for (const Sighting& s : sightings) {
    if (!s.enabled) continue;
    sighted_from[s.pose].insert(s.landmark);
    landmarks.push_back(s.landmark);
  }
  std::sort(landmarks.begin(), landmarks.end());
  landmarks.erase(std::unique(landmarks.begin(), landmarks.end()), landmarks.end());
  const LandmarkGrid grid(graph, landmarks, options_.gating_radius);
  std::vector<SplitPlan> plans;
  for (const SplitProblem& p : problems) {
    // A landmark split once is left to the per-scan examinations.
    if (split_landmarks_.count(p.landmark) != 0) continue;
    if (auto plan = PlanSplit(graph, sightings, p, grid, sighted_from, options_)) {
      plans.push_back(std::move(*plan));
    }
  }
  std::vector<bool> adopted(dropped_.size(), false);
  // Plans were made at one state; applied one after another, a pose must
  // still not end with two sightings of one landmark (two plans may share
  // an existing landmark).
  const auto sights = [&](Key pose, Key landmark) {
    auto it = sighted_from.find(pose);
    return it != sighted_from.end() && it->second.count(landmark) != 0;
  };
  for (const SplitPlan& plan : plans) {
    Key other = 0;
    if (plan.other) {
      other = *plan.other;
      ++summary->splits_onto_existing;
    } else {
      other = new_landmark_key();
      if (Status s = mapper->AddPoint2(other, plan.centre); !s.ok()) return s;
    }
    ++summary->splits;
    std::fill(dropped_due_.begin(), dropped_due_.end(), 1);
    split_landmarks_.insert(other);
    split_landmarks_.insert(plan.landmark);
    for (std::size_t i : plan.moves) {
      const Key pose = sightings[i].pose;
      if (sights(pose, other)) continue;
      if (Status s = MoveSighting(mapper, sightings[i].factor, other); !s.ok()) return s;
      sighted_from[pose].erase(sightings[i].landmark);
      sighted_from[pose].insert(other);
      ++summary->split_sightings_moved;
    }
    for (const auto& [d, landmark] : plan.adoptions) {
      const Dropped& o = dropped_[d];
      const Key target = landmark ? *landmark : other;
      if (sights(o.pose, target)) continue;
      sighted_from[o.pose].insert(target);
      if (Status st = Adopt(mapper, d, target, summary); !st.ok()) return st;
      adopted[d] = true;
    }
  }
  ForgetAdopted(adopted);
  return Status::Ok();
}

void SightingReassociation::ForgetAdopted(const std::vector<bool>& adopted) {
  std::vector<Dropped> left;
  std::vector<char> due;
  for (std::size_t d = 0; d < dropped_.size(); ++d) {
    if (adopted[d]) continue;
    left.push_back(dropped_[d]);
    due.push_back(dropped_due_[d]);
  }
  dropped_ = std::move(left);
  dropped_due_ = std::move(due);
}

// A landmark whose every enabled sighting is an adoption has nothing of the
// front end's left (the sightings it was adopted beside moved away): its
// adoptions go back to the dropped list.
Status SightingReassociation::RevokeLoneAdoptions(Mapper* mapper, Summary* summary) {
  if (adoption_of_.empty()) return Status::Ok();
  const Graph& graph = mapper->graph();
  std::map<Key, std::pair<std::size_t, std::size_t>> count;  // Sightings, adoptions.
  const auto& factors = graph.factors();
  for (FactorId k = 0; k < factors.size(); ++k) {
    if (!factors[k].enabled || !IsSighting(factors[k], graph)) continue;
    auto& c = count[factors[k].keys[1]];
    ++c.first;
    if (adoption_of_.count(k) != 0) ++c.second;
  }
  std::vector<FactorId> revoke;
  for (const auto& [factor, dropped] : adoption_of_) {
    if (!factors[factor].enabled) continue;
    const Key landmark = factors[factor].keys[1];
    // A split's landmark may hold nothing but the pairs' observations.
    if (split_landmarks_.count(landmark) != 0) continue;
    auto c = count.find(landmark);
    if (c != count.end() && c->second.first == c->second.second) revoke.push_back(factor);
  }
  for (FactorId factor : revoke) {
    if (Status s = mapper->RemoveFactor(factor); !s.ok()) return s;
    dropped_.push_back(adoption_of_.at(factor));
    dropped_due_.push_back(1);
    adoption_of_.erase(factor);
    ++summary->adoptions_revoked;
  }
  return Status::Ok();
}

FactorId SightingReassociation::Current(FactorId factor) const {
  for (auto it = moved_to_.find(factor); it != moved_to_.end(); it = moved_to_.find(factor)) {
    factor = it->second;
  }
  return factor;
}

Result<SightingReassociation::Summary> SightingReassociation::Pass(
    Mapper* mapper, const std::function<Key()>& new_landmark_key) {
  const auto start = std::chrono::steady_clock::now();
  if (Status s = options_.Validate(); !s.ok()) return s;
  const Graph& graph = mapper->graph();
  Summary summary;
  const double bound = -2.0 * std::log(options_.residual_significance);
  std::vector<Sighting> sightings = CollectSightings(graph, switched_off_, bound, &summary);
  if (options_.split.enabled) {
    AddSplitExaminations(graph,
                         dropped_,
                         split_landmarks_,
                         split_examined_from_,
                         options_.gating_radius,
                         dropped_due_,
                         &sightings,
                         &summary);
  }
  const std::vector<ScanExam> scans = PlanScans(graph, sightings, options_, &summary);
  summary.scans = scans.size();
  std::vector<std::vector<Key>> groups;
  groups.reserve(scans.size());
  for (const ScanExam& scan : scans) {
    std::vector<Key> group{scan.pose};
    group.insert(group.end(), scan.landmarks.begin(), scan.landmarks.end());
    groups.push_back(std::move(group));
  }
  const auto covariance_start = std::chrono::steady_clock::now();
  Result<std::vector<Eigen::MatrixXd>> joint = mapper->JointMarginals(groups);
  if (!joint.ok()) return joint.status();
  // Examined: from here on the pass changes the graph (applying decisions
  // adds factors on variables that exist).
  for (const Sighting& s : sightings) {
    if (s.dropped) dropped_due_[*s.dropped] = 0;
  }
  split_examined_from_ = graph.factors().size();
  summary.covariance_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - covariance_start).count();
  // Decide every scan first, at one set of estimates, then apply. An
  // examined sighting the joint test leaves unpaired stays on its landmark
  // while it is within the new-landmark gate of it (a tail draw of a right
  // sighting is not evidence against it); past that gate it is a new
  // landmark if no candidate is within it either, else switched off.
  const double new_gate = ChiSquareQuantile(options_.gates.new_landmark_probability, 2);
  // The pass has its own rule for new landmarks (header): the front end's
  // mutual exclusion would make every examined sighting whose candidates
  // the scan holds a landmark of its own.
  AssociationOptions gates = options_.gates;
  gates.mutual_exclusion = false;
  std::vector<std::vector<int>> decisions(scans.size());
  for (std::size_t k = 0; k < scans.size(); ++k) {
    const ScanExam& scan = scans[k];
    std::vector<Eigen::Vector2d> points, z;
    std::vector<Eigen::Matrix2d> R;
    for (Key l : scan.landmarks) points.push_back(graph.variable(l).AsPoint2());
    for (std::size_t i : scan.sightings) {
      z.push_back(sightings[i].z);
      R.push_back(sightings[i].R);
    }
    std::vector<int> candidates(scan.landmarks.size());
    for (std::size_t j = 0; j < candidates.size(); ++j) candidates[j] = static_cast<int>(j);
    const GraphScanInnovations model(graph.variable(scan.pose).AsPose2(), points, (*joint)[k]);
    decisions[k] = Associate(model, z, R, candidates, AssociationMethod::kJcbb, gates).landmark;
    for (std::size_t m = 0; m < z.size(); ++m) {
      const Sighting& s = sightings[scan.sightings[m]];
      const auto own = std::find(scan.landmarks.begin(), scan.landmarks.end(), s.landmark);
      if (decisions[k][m] >= 0 || own == scan.landmarks.end()) continue;
      const int j = static_cast<int>(own - scan.landmarks.begin());
      // Not when another observation of the scan took it (a dropped one
      // JCBB preferred): one scan sees an object once.
      const bool taken =
          std::find(decisions[k].begin(), decisions[k].end(), j) != decisions[k].end();
      if (!taken && model.Mahalanobis2(j, z[m], R[m]) <= new_gate) {
        decisions[k][m] = s.enabled ? j : kAmbiguous;  // Kept; a switched-off one stays off.
      }
    }
  }
  std::vector<bool> adopted(dropped_.size(), false);
  for (std::size_t k = 0; k < scans.size(); ++k) {
    for (std::size_t m = 0; m < scans[k].sightings.size(); ++m) {
      const Sighting& s = sightings[scans[k].sightings[m]];
      const int d = decisions[k][m];
      if (s.dropped) {  // Given the landmark JCBB pairs it with; else it stays dropped.
        if (d < 0) continue;
        const Key target = scans[k].landmarks[static_cast<std::size_t>(d)];
        if (Status st = Adopt(mapper, *s.dropped, target, &summary); !st.ok()) return st;
        adopted[*s.dropped] = true;
        continue;
      }
      Key target = 0;
      if (d >= 0) {
        target = scans[k].landmarks[static_cast<std::size_t>(d)];
      } else if (d == kNewLandmark && new_landmark_key) {
        target = new_landmark_key();
      } else {  // Ambiguous, or new with no key to give it.
        if (s.enabled) {
          if (Status st = mapper->SetFactorEnabled(s.factor, false); !st.ok()) return st;
          switched_off_.insert(s.factor);
          ++summary.switched_off;
        }
        continue;
      }
      if (target == s.landmark) {
        if (!s.enabled) {
          if (Status st = mapper->SetFactorEnabled(s.factor, true); !st.ok()) return st;
          switched_off_.erase(s.factor);
          ++summary.restored;
        } else {
          ++summary.kept;
        }
        continue;
      }
      if (Status st = MoveSighting(mapper, s.factor, target); !st.ok()) return st;
      ++(d < 0 ? summary.new_landmarks : summary.moved);
    }
  }
  ForgetAdopted(adopted);
  if (options_.islands.enabled && new_landmark_key) {
    if (Status st = ReassociateIslands(mapper, new_landmark_key, &summary); !st.ok()) return st;
  }
  if (options_.split.enabled && new_landmark_key && !dropped_.empty()) {
    if (Status st = SplitLandmarks(mapper, new_landmark_key, &summary); !st.ok()) return st;
  }
  if (Status st = RevokeLoneAdoptions(mapper, &summary); !st.ok()) return st;
  summary.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  passes_.push_back(summary);
  return summary;
}

}  // namespace fullslam
