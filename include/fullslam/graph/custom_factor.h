// fullslam/graph/custom_factor.h
//
// CustomFactor: a residual a pipeline writes itself (a range-only beacon, a
// GPS fix with a lever arm, a bearing-only sighting …) and adds to a Graph,
// an Optimizer or a Mapper without editing the library — the counterpart of
// GTSAM's CustomFactor and of a g2o edge class. It is plain C++ (no Ceres
// type): the back end wraps it in a cost function.
//
// What an implementation promises:
//  - Evaluate writes the WHITENED residual r (χ² = ‖r‖²: divide by σ, or
//    multiply by U with UᵀU = Ω, yourself) at the given values, in the order
//    of keys(), each in the layout of Variable::value (Pose2 x y θ; Pose3 tx
//    ty tz qx qy qz qw; points x y [z]);
//  - when `jacobians` is not null, every jacobians[k] that is not null gets
//    ∂r/∂δ_k, row-major, residual_dim() × TangentSize(type k), in the
//    variable's tangent as the back end perturbs it: Pose2 (δx, δy, δθ)
//    added to (x, y, θ); Pose3 δt added to t (world frame) and δθ on the
//    right, q ⊗ Exp(δθ); points added;
//  - returns false when r cannot be evaluated at these values (the solver
//    then shortens its step);
//  - Evaluate is const and may be called from several threads at once
//    (Optimizer::Options::num_threads > 1): keep no mutable state.
//
// NumericCustomFactor: the same from a residual function alone; Jacobians by
// central differences in the tangent (slower, and as accurate as the step
// allows: about ε^(2/3) ≈ 1e-10 relative). Thread-safety: as the function given.
#ifndef FULLSLAM_GRAPH_CUSTOM_FACTOR_H_
#define FULLSLAM_GRAPH_CUSTOM_FACTOR_H_

#include <functional>
#include <memory>
#include <vector>

#include "fullslam/graph/graph.h"

namespace fullslam {

class CustomFactor {
 public:
  // The variables it connects (at least one, all distinct), their types in
  // the same order, and the residual's dimension (≥ 1).
  CustomFactor(std::vector<Key> keys, std::vector<VariableType> types, int residual_dim);
  virtual ~CustomFactor() = default;
  CustomFactor(const CustomFactor&) = delete;
  CustomFactor& operator=(const CustomFactor&) = delete;

  const std::vector<Key>& keys() const { return keys_; }
  const std::vector<VariableType>& types() const { return types_; }
  int residual_dim() const { return residual_dim_; }

  virtual bool Evaluate(const double* const* values,
                        double* residual,
                        double* const* jacobians) const = 0;

 private:
  std::vector<Key> keys_;
  std::vector<VariableType> types_;
  int residual_dim_;
};

class NumericCustomFactor final : public CustomFactor {
 public:
  // residual(values, r): as CustomFactor::Evaluate without Jacobians.
  using ResidualFunction = std::function<bool(const double* const* values, double* residual)>;
  NumericCustomFactor(std::vector<Key> keys,
                      std::vector<VariableType> types,
                      int residual_dim,
                      ResidualFunction residual);
  bool Evaluate(const double* const* values,
                double* residual,
                double* const* jacobians) const override;

 private:
  ResidualFunction residual_;
};

}  // namespace fullslam

#endif  // FULLSLAM_GRAPH_CUSTOM_FACTOR_H_
