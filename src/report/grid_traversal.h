// Exact grid traversal of a segment (Amanatides & Woo, "A fast voxel
// traversal algorithm for ray tracing", 1987), in cell units: cell (i, j)
// covers [i, i + 1) × [j, j + 1). Private to the report module: the
// occupancy grid traces beams with it and the PNG preview draws the
// trajectory with it.
#ifndef FULLSLAM_SRC_REPORT_GRID_TRAVERSAL_H_
#define FULLSLAM_SRC_REPORT_GRID_TRAVERSAL_H_

#include <cmath>
#include <cstdint>
#include <limits>

#include <Eigen/Core>

namespace fullslam::internal {

// Calls visit(i, j) for every cell the segment from `a` to `b` passes
// through, in order from a's cell to b's: |Δi| + |Δj| + 1 cells, each
// sharing an edge with the one before (through an exact corner the x step
// comes first). Both points finite; the caller bounds their distance.
template <typename Visit>
void TraverseCells(const Eigen::Vector2d& a, const Eigen::Vector2d& b, Visit&& visit) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  auto i = static_cast<std::int64_t>(std::floor(a.x()));
  auto j = static_cast<std::int64_t>(std::floor(a.y()));
  const auto i_end = static_cast<std::int64_t>(std::floor(b.x()));
  const auto j_end = static_cast<std::int64_t>(std::floor(b.y()));
  const Eigen::Vector2d d = b - a;
  const int step_i = d.x() > 0 ? 1 : -1;
  const int step_j = d.y() > 0 ? 1 : -1;
  // t along the segment (0 at a, 1 at b) to the next cell edge in x and y,
  // and between two edges.
  const double delta_x = d.x() != 0 ? 1.0 / std::abs(d.x()) : kInf;
  const double delta_y = d.y() != 0 ? 1.0 / std::abs(d.y()) : kInf;
  double next_x = d.x() > 0   ? (static_cast<double>(i) + 1.0 - a.x()) * delta_x
                  : d.x() < 0 ? (a.x() - static_cast<double>(i)) * delta_x
                              : kInf;
  double next_y = d.y() > 0   ? (static_cast<double>(j) + 1.0 - a.y()) * delta_y
                  : d.y() < 0 ? (a.y() - static_cast<double>(j)) * delta_y
                              : kInf;
  visit(i, j);
  // The guards make it end in b's cell whatever the rounding of next_x/y.
  while (i != i_end || j != j_end) {
    const bool step_x = j == j_end || (i != i_end && next_x <= next_y);
    if (step_x) {
      i += step_i;
      next_x += delta_x;
    } else {
      j += step_j;
      next_y += delta_y;
    }
    visit(i, j);
  }
}

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_REPORT_GRID_TRAVERSAL_H_
