#include "fullslam/graph/custom_factor.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>

#include <Eigen/Geometry>

#include "fullslam/common/check.h"

namespace fullslam {

CustomFactor::CustomFactor(std::vector<Key> keys, std::vector<VariableType> types, int residual_dim)
    : keys_(std::move(keys)), types_(std::move(types)), residual_dim_(residual_dim) {
  FULLSLAM_CHECK(!keys_.empty()) << "a custom factor needs at least one variable";
  FULLSLAM_CHECK(keys_.size() == types_.size())
      << keys_.size() << " keys but " << types_.size() << " types";
  FULLSLAM_CHECK(residual_dim_ >= 1) << "residual_dim = " << residual_dim_;
}

NumericCustomFactor::NumericCustomFactor(std::vector<Key> keys,
                                         std::vector<VariableType> types,
                                         int residual_dim,
                                         ResidualFunction residual)
    : CustomFactor(std::move(keys), std::move(types), residual_dim),
      residual_(std::move(residual)) {
  FULLSLAM_CHECK(static_cast<bool>(residual_)) << "NumericCustomFactor needs a function";
}

namespace {

// x ⊞ δ for one variable, in the tangent convention of custom_factor.h.
void Perturb(VariableType type, const double* x, int axis, double step, double* out) {
  const int ambient = AmbientSize(type);
  std::copy(x, x + ambient, out);
  if (type != VariableType::kPose3 || axis < 3) {
    out[axis] += step;
    return;
  }
  const Eigen::Quaterniond q(x[6], x[3], x[4], x[5]);
  const Eigen::Quaterniond p =
      (q * Eigen::Quaterniond(Eigen::AngleAxisd(step, Eigen::Vector3d::Unit(axis - 3))))
          .normalized();
  out[3] = p.x();
  out[4] = p.y();
  out[5] = p.z();
  out[6] = p.w();
}

}  // namespace

bool NumericCustomFactor::Evaluate(const double* const* values,
                                   double* residual,
                                   double* const* jacobians) const {
  if (!residual_(values, residual)) return false;
  if (jacobians == nullptr) return true;
  const int m = residual_dim();
  const std::size_t n = keys().size();
  std::vector<const double*> at(values, values + n);
  std::vector<double> plus(static_cast<std::size_t>(m)), minus(static_cast<std::size_t>(m));
  std::array<double, 7> shifted{};
  for (std::size_t k = 0; k < n; ++k) {
    if (jacobians[k] == nullptr) continue;
    const VariableType type = types()[k];
    const int tangent = TangentSize(type);
    for (int axis = 0; axis < tangent; ++axis) {
      // Central differences: a step of ε^(1/3) relative to the coordinate
      // balances truncation and rounding (error about ε^(2/3)).
      const double scale =
          type == VariableType::kPose3 && axis >= 3 ? 1.0 : std::abs(values[k][axis]);
      const double step = std::cbrt(std::numeric_limits<double>::epsilon()) * std::max(1.0, scale);
      at[k] = shifted.data();
      Perturb(type, values[k], axis, step, shifted.data());
      if (!residual_(at.data(), plus.data())) return false;
      Perturb(type, values[k], axis, -step, shifted.data());
      if (!residual_(at.data(), minus.data())) return false;
      at[k] = values[k];
      for (std::size_t r = 0; r < plus.size(); ++r) {
        jacobians[k][static_cast<int>(r) * tangent + axis] = (plus[r] - minus[r]) / (2.0 * step);
      }
    }
  }
  return true;
}

}  // namespace fullslam
