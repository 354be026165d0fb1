#include "backend/landmark_merge.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <unordered_map>
#include <unordered_set>

#include <Eigen/Dense>

namespace fullslam::internal {

std::map<Key, Sightings> CollectSightings(const Graph& graph) {
  std::map<Key, Sightings> out;
  std::unordered_set<Key> excluded;  // Landmarks with a factor a merge cannot move.
  const auto& factors = graph.factors();
  for (std::size_t k = 0; k < factors.size(); ++k) {
    const Factor& f = factors[k];
    if (!f.enabled) continue;
    const bool sighting = f.type == FactorType::kRangeBearing2 || f.type == FactorType::kPosePoint2;
    for (int slot = 0; slot < f.num_keys(); ++slot) {
      const Variable& v = graph.variable(f.key(slot));
      if (v.type != VariableType::kPoint2) continue;
      if (!sighting || slot != 1 || v.fixed) {
        excluded.insert(v.id);
        continue;
      }
      Sightings& s = out[v.id];
      s.factors.push_back(k);
      s.poses.push_back(f.keys[0]);
    }
  }
  for (auto it = out.begin(); it != out.end();) {
    if (excluded.count(it->first) != 0) {
      it = out.erase(it);
      continue;
    }
    auto& poses = it->second.poses;
    std::sort(poses.begin(), poses.end());
    poses.erase(std::unique(poses.begin(), poses.end()), poses.end());
    ++it;
  }
  return out;
}

bool SightedTogether(const Sightings& a, const Sightings& b) {
  auto i = a.poses.begin(), j = b.poses.begin();
  while (i != a.poses.end() && j != b.poses.end()) {
    if (*i == *j) return true;
    if (*i < *j) {
      ++i;
    } else {
      ++j;
    }
  }
  return false;
}

namespace {

// A grid cell's key: two 32-bit cell indices in one word (cells beyond
// ±2³¹ radii would alias, which only adds candidates the distance test drops).
std::uint64_t CellKey(std::int64_t cx, std::int64_t cy) {
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(cx)) << 32) |
         static_cast<std::uint32_t>(cy);
}

}  // namespace

std::vector<std::pair<std::size_t, std::size_t>> NearPairs(
    const std::vector<Eigen::Vector2d>& points, double radius) {
  std::unordered_map<std::uint64_t, std::vector<std::size_t>> grid;
  std::vector<std::pair<std::int64_t, std::int64_t>> cell(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    cell[i] = {static_cast<std::int64_t>(std::floor(points[i].x() / radius)),
               static_cast<std::int64_t>(std::floor(points[i].y() / radius))};
    grid[CellKey(cell[i].first, cell[i].second)].push_back(i);
  }
  // A point's partners within `radius` lie in its cell or the eight around.
  std::vector<std::pair<std::size_t, std::size_t>> out;
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (std::int64_t dx = -1; dx <= 1; ++dx) {
      for (std::int64_t dy = -1; dy <= 1; ++dy) {
        auto it = grid.find(CellKey(cell[i].first + dx, cell[i].second + dy));
        if (it == grid.end()) continue;
        for (std::size_t j : it->second) {
          if (j > i && (points[i] - points[j]).norm() <= radius) out.emplace_back(i, j);
        }
      }
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());  // Aliased cells.
  return out;
}

double Chi2Bound2(double significance) { return -2.0 * std::log(significance); }

PairTest TestPair(const Eigen::Vector2d& xa,
                  const Eigen::Vector2d& xb,
                  const Eigen::MatrixXd& joint) {
  PairTest t;
  const Eigen::Matrix2d saa = joint.block<2, 2>(0, 0), sab = joint.block<2, 2>(0, 2),
                        sbb = joint.block<2, 2>(2, 2);
  const Eigen::Matrix2d sd = saa + sbb - sab - sab.transpose();
  const Eigen::LLT<Eigen::Matrix2d> llt(sd);
  if (llt.info() != Eigen::Success || !sd.allFinite()) return t;
  const Eigen::Vector2d d = xa - xb;
  const Eigen::Vector2d w = llt.solve(d);  // Σd⁻¹ d.
  t.d2 = d.dot(w);
  t.fused = xa - (saa - sab) * w;
  t.valid = std::isfinite(t.d2) && t.fused.allFinite();
  return t;
}

double D2LowerBound(const Eigen::Vector2d& xa,
                    const Eigen::Vector2d& xb,
                    const Eigen::MatrixXd& block_diagonal) {
  const Eigen::Matrix2d s =
      2.0 * (block_diagonal.block<2, 2>(0, 0) + block_diagonal.block<2, 2>(2, 2));
  const Eigen::LLT<Eigen::Matrix2d> llt(s);
  if (llt.info() != Eigen::Success || !s.allFinite()) return 0.0;
  const Eigen::Vector2d d = xa - xb;
  const double bound = d.dot(llt.solve(d));
  return std::isfinite(bound) ? bound : 0.0;
}

}  // namespace fullslam::internal
