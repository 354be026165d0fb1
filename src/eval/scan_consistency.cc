#include "fullslam/eval/scan_consistency.h"

#include <cmath>
#include <string>

#include "fullslam/frontend/scan_matching.h"

namespace fullslam {
namespace {

Status CheckInput(const std::vector<std::vector<Eigen::Vector2d>>& scans,
                  const std::vector<std::vector<Pose2>>& trajectories,
                  const ScanConsistencyOptions& options) {
  if (!(options.inlier_distance > 0) || !std::isfinite(options.inlier_distance)) {
    return Status::InvalidArgument("scan consistency: inlier_distance must be finite and > 0");
  }
  // MatchReference's own bound: every scan is checked, the last one too.
  constexpr double kMaxCoordinate = 1e7;
  for (std::size_t k = 0; k < scans.size(); ++k) {
    for (const Eigen::Vector2d& p : scans[k]) {
      if (!p.allFinite() || p.cwiseAbs().maxCoeff() > kMaxCoordinate) {
        return Status::InvalidArgument("scan consistency: scan " + std::to_string(k) +
                                       " has a point that is not finite or beyond 1e7 m");
      }
    }
  }
  for (std::size_t t = 0; t < trajectories.size(); ++t) {
    if (trajectories[t].size() != scans.size()) {
      return Status::InvalidArgument("scan consistency: trajectory " + std::to_string(t) + " has " +
                                     std::to_string(trajectories[t].size()) + " poses for " +
                                     std::to_string(scans.size()) + " scans");
    }
    for (std::size_t k = 0; k < scans.size(); ++k) {
      const Pose2& p = trajectories[t][k];
      if (!std::isfinite(p.x()) || !std::isfinite(p.y()) || !std::isfinite(p.theta())) {
        return Status::InvalidArgument("scan consistency: trajectory " + std::to_string(t) +
                                       ", pose " + std::to_string(k) + " is not finite");
      }
    }
  }
  return Status::Ok();
}

}  // namespace

Result<std::vector<ScanConsistency>> ConsecutiveScanConsistency(
    const std::vector<std::vector<Eigen::Vector2d>>& scans,
    const std::vector<std::vector<Pose2>>& trajectories,
    const ScanConsistencyOptions& options) {
  if (Status s = CheckInput(scans, trajectories, options); !s.ok()) return s;
  std::vector<ScanConsistency> out(trajectories.size());
  for (std::size_t k = 0; k + 1 < scans.size(); ++k) {
    // The reference is scan k in its own frame: the same for every trajectory.
    const MatchReference reference(scans[k]);
    if (!reference.status().ok()) return reference.status();
    for (std::size_t t = 0; t < trajectories.size(); ++t) {
      const Pose2 relative = trajectories[t][k].Between(trajectories[t][k + 1]);
      out[t].pair_fraction.push_back(
          ScoreAt(reference, scans[k + 1], relative, options.inlier_distance));
    }
  }
  for (ScanConsistency& c : out) {
    double sum = 0.0;
    for (double f : c.pair_fraction) sum += f;
    c.mean = c.pair_fraction.empty() ? 0.0 : sum / static_cast<double>(c.pair_fraction.size());
  }
  return out;
}

std::size_t PairsTighter(const ScanConsistency& a, const ScanConsistency& b, double margin) {
  std::size_t n = 0;
  for (std::size_t k = 0; k < a.pair_fraction.size() && k < b.pair_fraction.size(); ++k) {
    if (a.pair_fraction[k] > b.pair_fraction[k] + margin) ++n;
  }
  return n;
}

}  // namespace fullslam
