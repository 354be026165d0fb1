#include "fullslam/slam/graph_association.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <string>
#include <utility>

#include <Eigen/Dense>

#include "fullslam/geometry/angle.h"
#include "fullslam/geometry/range_bearing.h"
#include "fullslam/graph/factor_errors.h"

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
      if (s.enabled && !rival && s.chi2 <= new_gate && live.count(s.landmark) != 0 &&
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

}  // namespace

SightingReassociation::SightingReassociation(Options options) : options_(options) {}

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
  const std::vector<Sighting> sightings = CollectSightings(graph, switched_off_, bound, &summary);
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
      if (model.Mahalanobis2(j, z[m], R[m]) <= new_gate) {
        decisions[k][m] = s.enabled ? j : kAmbiguous;  // Kept; a switched-off one stays off.
      }
    }
  }
  for (std::size_t k = 0; k < scans.size(); ++k) {
    for (std::size_t m = 0; m < scans[k].sightings.size(); ++m) {
      const Sighting& s = sightings[scans[k].sightings[m]];
      const int d = decisions[k][m];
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
      const bool created = d < 0;
      const Factor f = graph.factors()[s.factor];  // A copy: adding may reallocate.
      Result<FactorId> to = mapper->AddRangeBearing(
          s.pose, target, s.z(0), s.z(1), f.information.topLeftCorner<2, 2>(), f.robust);
      if (!to.ok()) return to.status();
      if (Status st = mapper->RemoveFactor(s.factor); !st.ok()) return st;
      switched_off_.erase(s.factor);
      moved_to_[s.factor] = *to;
      moves_.push_back({s.factor, *to, s.landmark, target});
      ++(created ? summary.new_landmarks : summary.moved);
    }
  }
  summary.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  passes_.push_back(summary);
  return summary;
}

}  // namespace fullslam
