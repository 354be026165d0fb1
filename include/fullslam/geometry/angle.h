// fullslam/geometry/angle.h
//
// Angle wrapping. WrapAngle maps any finite angle to (-pi, pi] (docs/design.md,
// "Conventions"); innovations and residuals wrap before any product.
// Thread-safety: pure functions; safe to call concurrently.
#ifndef FULLSLAM_GEOMETRY_ANGLE_H_
#define FULLSLAM_GEOMETRY_ANGLE_H_

#include <cmath>

namespace fullslam {

constexpr double kPi = 3.14159265358979323846;

// Returns the angle equal to `angle_rad` modulo 2*pi in (-pi, pi].
inline double WrapAngle(double angle_rad) {
  if (angle_rad > -kPi && angle_rad <= kPi) return angle_rad;  // Common case.
  double wrapped = std::fmod(angle_rad + kPi, 2.0 * kPi);
  if (wrapped <= 0.0) wrapped += 2.0 * kPi;
  return wrapped - kPi;
}

}  // namespace fullslam

#endif  // FULLSLAM_GEOMETRY_ANGLE_H_
