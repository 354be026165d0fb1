// The pieces of the outlier-aware loop-closure methods (optimizer.h,
// OutlierMethod): dynamic covariance scaling as a Ceres loss, a settable
// weight for graduated non-convexity, and the switch variable and its prior
// of switchable constraints.
#ifndef FULLSLAM_SRC_BACKEND_OUTLIERS_H_
#define FULLSLAM_SRC_BACKEND_OUTLIERS_H_

#include <memory>

#include <ceres/ceres.h>

#include "fullslam/backend/optimizer.h"

namespace fullslam::internal {

// Dynamic covariance scaling (Agarwal et al., ICRA 2013): the residual is
// scaled by w = min(1, 2Φ/(Φ + χ²)), so ρ(χ²) = w² χ² (g2o's RobustKernelDCS:
// ρ' = w², ρ'' = 0, i.e. the reweighting of iteratively reweighted LS).
class DcsLoss final : public ceres::LossFunction {
 public:
  explicit DcsLoss(double phi) : phi_(phi) {}
  void Evaluate(double s, double rho[3]) const override;
  static double Weight(double chi2, double phi);

 private:
  double phi_;
};

// ρ(χ²) = w χ² with w set between solves (graduated non-convexity).
class WeightLoss final : public ceres::LossFunction {
 public:
  void Evaluate(double s, double rho[3]) const override;
  void set_weight(double w) { weight_ = w; }
  double weight() const { return weight_; }

 private:
  double weight_ = 1.0;
};

// The GNC weight of the truncated least-squares cost (Yang et al., RA-L
// 2020, eq. 14) for a residual χ², inlier bound c̄² and control μ.
double GncTlsWeight(double chi2, double cbar2, double mu);
// μ₀ = c̄² / (2 max χ² − c̄²) (non-positive: every residual is an inlier).
double GncInitialMu(double max_chi2, double cbar2);

// The one GNC outer loop of the library (the solver's and the robust
// chordal guess's), on a GncSchedule (optimizer.h): μ from the convex
// surrogate (or huge, at the TLS end, for a trusted start), weights of each
// round from the residuals at the last solution, μ ← factor · μ until the
// weights are binary and settled.
//   GncRound gnc(schedule, max_ratio, trusted);
//   while (gnc.Running()) { for each loop: w = gnc.Weight(w, ratio); solve;
//                           if (gnc.Settled()) break; }
class GncRound {
 public:
  // `max_ratio`: the largest χ²/c̄² at the start.
  GncRound(const GncSchedule& schedule, double max_ratio, bool trusted);
  bool Running() const { return mu_ > 0.0 && rounds_ < schedule_.max_rounds; }
  // The new weight of a residual at χ²/c̄² = `ratio` that had `old` (tracks
  // the round's largest change and whether every weight is binary).
  double Weight(double old, double ratio);
  // Ends the round: true when its weights were binary and changed less than
  // the tolerance (stop), else μ grows and the next round starts.
  bool Settled();
  int rounds() const { return rounds_; }

 private:
  GncSchedule schedule_;
  double mu_;
  int rounds_ = 0;
  double change_ = 0.0;
  bool binary_ = true;
};

// Switchable constraints (Sünderhauf & Protzel, IROS 2012): the residual of
// `inner` scaled by a switch s ∈ [0, 1], its last parameter block.
class SwitchedCost final : public ceres::CostFunction {
 public:
  explicit SwitchedCost(std::unique_ptr<ceres::CostFunction> inner);
  bool Evaluate(double const* const* parameters,
                double* residuals,
                double** jacobians) const override;

 private:
  std::unique_ptr<ceres::CostFunction> inner_;
};

// The switch prior: r = (1 − s) / σ.
class SwitchPriorCost final : public ceres::SizedCostFunction<1, 1> {
 public:
  explicit SwitchPriorCost(double sigma) : sigma_(sigma) {}
  bool Evaluate(double const* const* parameters,
                double* residuals,
                double** jacobians) const override;

 private:
  double sigma_;
};

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_BACKEND_OUTLIERS_H_
