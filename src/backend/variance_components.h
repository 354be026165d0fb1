// The information matrix of variance components (REML; Koch & Kusche 2002):
// for a graph at its solution, with the noise of some factor components
// scaled by per-channel variance ratios v_c (Σ = D Σ₀ D, D = diag √v), the
// Fisher information of the ratios at v = 1,
//   I_cd = ½ tr(R Q_c R Q_d),  R = I − A (AᵀA)⁻¹ Aᵀ,  Q_c = U (∂Σ/∂v_c) Uᵀ,
// in the whitened space (A = U J stacked over the enabled factors, UᵀU = Ω
// per factor), with ∂Σ/∂v_c given per factor by the caller (½ (E_c Σ +
// Σ E_c) for a component scaled as D Σ D, the part itself for a part). Var(v̂) ≈ I⁻¹: the iterated
// Förstner estimate converges to the REML one, and ν_c = 2 / (I⁻¹)_cc is the channel's effective χ²
// degrees of freedom — below its redundancy r_c when the channels share the redundancy (a pose held
// by both odometry and sightings), equal to it when they do not. The traces are estimated with
// Rademacher probes (Hutchinson): zᵀ R Q_c R Q_d z = (Q_c R z)ᵀ (R Q_d z), six solves with one
// sparse LDLᵀ of AᵀA per probe; the relative error is about √(2 / (probes · r_c)). Robust kernels
// are not applied (weight 1). Covers Pose2 and Point2 variables and the factors between them (SE2
// between, range–bearing, pose–point, point–point, priors); anything else is an error (the caller
// falls back to ν_c = r_c).
// Thread-safety: a pure function of its arguments.
#ifndef FULLSLAM_SRC_BACKEND_VARIANCE_COMPONENTS_H_
#define FULLSLAM_SRC_BACKEND_VARIANCE_COMPONENTS_H_

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "fullslam/common/status.h"
#include "fullslam/graph/graph.h"

namespace fullslam::internal {

// ∂Σ/∂v_c of one factor for one channel (dim × dim, in the factor's error
// space).
struct ChannelBlock {
  std::size_t factor = 0;
  int channel = 0;
  Eigen::MatrixXd derivative;
};

constexpr int kVarianceChannels = 8;
using VarianceInformation = Eigen::Matrix<double, kVarianceChannels, kVarianceChannels>;

// `blocks` name enabled factors of `graph`; the probes' random signs come
// from mt19937_64(seed) (fixed by the standard), so the result is
// deterministic.
Result<VarianceInformation> VarianceComponentInformation(const Graph& graph,
                                                         const std::vector<ChannelBlock>& blocks,
                                                         int probes,
                                                         std::uint64_t seed);

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_BACKEND_VARIANCE_COMPONENTS_H_
