// Seeded random numbers that are the same on every platform: the standard
// fixes mt19937_64's sequence, and the distributions are written here
// (the standard library's are implementation-defined).
#ifndef FULLSLAM_SRC_SIM_RANDOM_H_
#define FULLSLAM_SRC_SIM_RANDOM_H_

#include <cmath>
#include <cstdint>
#include <random>

#include "fullslam/geometry/angle.h"

namespace fullslam::internal {

class SimRandom {
 public:
  explicit SimRandom(std::uint64_t seed) : engine_(seed) {}
  // Uniform in [0, 1) with 53 random bits.
  double Uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Standard normal by Box–Muller (one of the pair; the other is dropped so
  // that each call consumes exactly two uniforms).
  double Normal() {
    const double u1 = 1.0 - Uniform();  // (0, 1]: log is finite.
    const double u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
  }
  double Normal(double sigma) { return sigma * Normal(); }
  // Poisson by Knuth's product of uniforms (fine for the small rates used).
  int Poisson(double mean) {
    if (mean <= 0.0) return 0;
    const double limit = std::exp(-mean);
    int k = 0;
    double p = Uniform();
    while (p > limit && k < 10000) {
      ++k;
      p *= Uniform();
    }
    return k;
  }
  // Uniform integer in [0, n).
  int Index(int n) { return static_cast<int>(Uniform() * n) % n; }
  bool Bernoulli(double p) { return Uniform() < p; }

 private:
  std::mt19937_64 engine_;
};

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_SIM_RANDOM_H_
