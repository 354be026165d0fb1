#include "backend/outliers.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace fullslam::internal {

double DcsLoss::Weight(double chi2, double phi) { return std::min(1.0, 2.0 * phi / (phi + chi2)); }

void DcsLoss::Evaluate(double s, double rho[3]) const {
  const double w = Weight(s, phi_);
  rho[0] = w * w * s;
  rho[1] = w * w;
  rho[2] = 0.0;
}

void WeightLoss::Evaluate(double s, double rho[3]) const {
  // A weight of exactly 0 would give ρ' = 0, which Ceres's corrector cannot
  // take: keep a vanishing floor (the factor's pull is then nil in practice).
  const double w = std::max(weight_, 1e-12);
  rho[0] = w * s;
  rho[1] = w;
  rho[2] = 0.0;
}

double GncTlsWeight(double chi2, double cbar2, double mu) {
  if (chi2 >= (mu + 1.0) / mu * cbar2) return 0.0;
  if (chi2 <= mu / (mu + 1.0) * cbar2) return 1.0;
  return std::sqrt(cbar2 / chi2) * std::sqrt(mu * (mu + 1.0)) - mu;
}

double GncInitialMu(double max_chi2, double cbar2) {
  const double denominator = 2.0 * max_chi2 - cbar2;
  return denominator > 0.0 ? cbar2 / denominator : -1.0;
}

GncRound::GncRound(const GncSchedule& schedule, double max_ratio, bool trusted)
    : schedule_(schedule), mu_(trusted ? 1e9 : GncInitialMu(max_ratio, 1.0)) {}

double GncRound::Weight(double old, double ratio) {
  const double w = GncTlsWeight(ratio, 1.0, mu_);
  change_ = std::max(change_, std::abs(w - old));
  binary_ = binary_ && (w < 1e-6 || w > 1.0 - 1e-6);
  return w;
}

bool GncRound::Settled() {
  ++rounds_;
  const bool settled = binary_ && change_ < schedule_.weight_tolerance;
  change_ = 0.0;
  binary_ = true;
  if (!settled) mu_ *= schedule_.mu_factor;
  return settled;
}

SwitchedCost::SwitchedCost(std::unique_ptr<ceres::CostFunction> inner) : inner_(std::move(inner)) {
  *mutable_parameter_block_sizes() = inner_->parameter_block_sizes();
  mutable_parameter_block_sizes()->push_back(1);
  set_num_residuals(inner_->num_residuals());
}

bool SwitchedCost::Evaluate(double const* const* parameters,
                            double* residuals,
                            double** jacobians) const {
  const auto blocks = inner_->parameter_block_sizes().size();
  const double s = parameters[blocks][0];
  if (!inner_->Evaluate(parameters, residuals, jacobians)) return false;
  const int n = num_residuals();
  if (jacobians != nullptr) {
    for (std::size_t b = 0; b < blocks; ++b) {
      if (jacobians[b] == nullptr) continue;
      const int size = n * inner_->parameter_block_sizes()[b];
      for (int k = 0; k < size; ++k) jacobians[b][k] *= s;
    }
    if (jacobians[blocks] != nullptr) {
      for (int k = 0; k < n; ++k) jacobians[blocks][k] = residuals[k];
    }
  }
  for (int k = 0; k < n; ++k) residuals[k] *= s;
  return true;
}

bool SwitchPriorCost::Evaluate(double const* const* parameters,
                               double* residuals,
                               double** jacobians) const {
  residuals[0] = (1.0 - parameters[0][0]) / sigma_;
  if (jacobians != nullptr && jacobians[0] != nullptr) jacobians[0][0] = -1.0 / sigma_;
  return true;
}

}  // namespace fullslam::internal
