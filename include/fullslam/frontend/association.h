// fullslam/frontend/association.h
//
// Data association of one scan's observations to the EKF's map landmarks.
//  - Individual compatibility: D² = νᵀ S⁻¹ ν against the chi-square gate
//    χ²₂(p_gate).
//  - Nearest neighbour: each observation takes the compatible landmark of
//    smallest D² (a landmark is given to at most one observation: the
//    closer one wins).
//  - JCBB (Neira & Tardós, 2001): branch and bound over the observations for
//    the largest jointly compatible set (joint D² of the k pairs against
//    χ²_{2k}(p_gate)), ties broken by the smaller joint D²; bounded by a node
//    budget, after which the best set found is kept.
// Memory and time stay near-linear in the scan's observations: the gate
// keeps only the compatible (observation, landmark) pairs, and the joint
// quantities (JCBB's joint D², the support test's S and its inverse) cover
// at most `max_joint_observations` gated observations — the first ones in
// the scan's order; the gated ones past them are dropped as ambiguous and
// counted in AssociationResult::joint_limited (with a note).
// Every observation gets a decision: a landmark, "new" (D² beyond the
// new-landmark gate χ²₂(p_new) for every landmark) or "ambiguous" (between
// the gates: dropped, not guessed).
// Thread-safety: stateless functions that only read the model (an estimator);
// safe to call concurrently while no thread modifies it.
#ifndef FULLSLAM_FRONTEND_ASSOCIATION_H_
#define FULLSLAM_FRONTEND_ASSOCIATION_H_

#include <string>
#include <vector>

#include <Eigen/Core>

#include "fullslam/common/status.h"
#include "fullslam/estimators/online_estimator.h"

namespace fullslam {

enum class AssociationMethod { kKnown, kNearestNeighbour, kJcbb };
const char* ToString(AssociationMethod method);
Result<AssociationMethod> AssociationMethodFromString(const std::string& name);

struct AssociationOptions {
  double gate_probability = 0.99;            // Association gate χ²₂(p).
  double new_landmark_probability = 0.9999;  // Beyond χ²₂(p) of every landmark: new.
  long jcbb_node_budget = 200000;            // Branch-and-bound nodes per scan.
  // The support test (after NN or JCBB): a pairing is kept only if its
  // likelihood given the scan's other pairings, N(ν_i | ν_rest; S), is at
  // least `support_ratio` times the density of a landmark that is not in the
  // map — `unmapped_density` per m², r·ρ per m·rad at range r. Under a large
  // pose uncertainty a lone pairing is weak evidence (any tree in a gate of
  // metres matches) and is dropped; a pairing backed by others is sharp and
  // kept. 0 turns the test off.
  double unmapped_density = 0.1;  // [1/m²]
  double support_ratio = 1.0;
  // Most gated observations in one joint test (JCBB, the support test and so
  // the batch update's S): a joint test over k of them costs O(k²) memory
  // and JCBB O(k³) per node, so a scan of thousands of observations must
  // not reach it whole. Far above a normal scan (the data/ logs: ≤ 28).
  int max_joint_observations = 100;
  // Mutual exclusion (one scan sees a landmark once): an observation left
  // unpaired, whose every landmark inside the new-landmark gate was paired
  // with another observation of the scan, is new rather than ambiguous. Two
  // landmarks closer than the gate are otherwise mapped as one for good:
  // the second of each pair seen together is always dropped.
  bool mutual_exclusion = false;
};

// Decision for one observation.
constexpr int kNewLandmark = -1;
constexpr int kAmbiguous = -2;

struct AssociationResult {
  std::vector<int> landmark;  // Per observation: an index, kNewLandmark or kAmbiguous.
  long jcbb_nodes = 0;
  bool jcbb_budget_exhausted = false;
  int unsupported = 0;  // Pairings dropped by the support test (now kAmbiguous).
  // Unpaired observations made new by mutual exclusion (options.mutual_exclusion).
  int new_by_exclusion = 0;
  // Gated observations past `max_joint_observations`, dropped as ambiguous;
  // `note` says so for the caller to report (empty when none).
  int joint_limited = 0;
  std::string note;
};

// The chi-square quantile χ²_dof(p) (Boost.Math).
double ChiSquareQuantile(double p, int dof);

// What association asks of an estimator: the innovation of an observation
// against a landmark, alone and jointly. The filter's (EkfSlam: its state
// covariance) and the graph's (a scan's joint marginal,
// slam/graph_association.h) both implement it, so one gate, one JCBB and
// one support test serve the front end and the back end. Landmarks are the
// model's own small indices.
class InnovationModel {
 public:
  virtual ~InnovationModel() = default;
  // D² = νᵀ S⁻¹ ν of observation z (noise R) against `landmark`.
  virtual double Mahalanobis2(int landmark,
                              const Eigen::Vector2d& z,
                              const Eigen::Matrix2d& R) const = 0;
  // D² of every observation zs[i] (noise Rs[i]) against `landmark`, into
  // (*d2)[i]: the gate asks this once per landmark. By default Mahalanobis2
  // for each.
  virtual void Mahalanobis2All(int landmark,
                               const std::vector<Eigen::Vector2d>& zs,
                               const std::vector<Eigen::Matrix2d>& Rs,
                               std::vector<double>* d2) const;
  // The stacked innovation ν and its covariance S of the pairings
  // (landmarks[i], zs[i], Rs[i]).
  virtual void JointInnovation(const std::vector<int>& landmarks,
                               const std::vector<Eigen::Vector2d>& zs,
                               const std::vector<Eigen::Matrix2d>& Rs,
                               Eigen::VectorXd* nu,
                               Eigen::MatrixXd* S) const = 0;
};

// `candidates`: the landmark indices that may be matched (confirmed and
// tentative ones); z: (range, bearing) per observation, R its covariance.
AssociationResult Associate(const InnovationModel& model,
                            const std::vector<Eigen::Vector2d>& z,
                            const std::vector<Eigen::Matrix2d>& R,
                            const std::vector<int>& candidates,
                            AssociationMethod method,
                            const AssociationOptions& options);
// The same against an online estimator's state (estimators/online_estimator.h).
AssociationResult Associate(const OnlineEstimator& ekf,
                            const std::vector<Eigen::Vector2d>& z,
                            const std::vector<Eigen::Matrix2d>& R,
                            const std::vector<int>& candidates,
                            AssociationMethod method,
                            const AssociationOptions& options);

// Per observation, the candidates whose D² against the estimator's moments
// is below χ²₂(probability), nearest first: what an estimator that
// associates itself (OnlineEstimator::AssociatesItself) chooses from.
std::vector<std::vector<int>> GatedCandidates(const OnlineEstimator& estimator,
                                              const std::vector<Eigen::Vector2d>& z,
                                              const std::vector<Eigen::Matrix2d>& R,
                                              const std::vector<int>& candidates,
                                              double probability);

}  // namespace fullslam

#endif  // FULLSLAM_FRONTEND_ASSOCIATION_H_
