#include "fullslam/frontend/association.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <boost/math/distributions/chi_squared.hpp>

#include "fullslam/geometry/angle.h"

namespace fullslam {

const char* ToString(AssociationMethod method) {
  switch (method) {
    case AssociationMethod::kKnown:
      return "known";
    case AssociationMethod::kNearestNeighbour:
      return "nn";
    case AssociationMethod::kJcbb:
      return "jcbb";
  }
  return "unknown";
}

Result<AssociationMethod> AssociationMethodFromString(const std::string& name) {
  if (name == "known") return AssociationMethod::kKnown;
  if (name == "nn") return AssociationMethod::kNearestNeighbour;
  if (name == "jcbb") return AssociationMethod::kJcbb;
  return Status::InvalidArgument("unknown association '" + name +
                                 "'; expected one of known, nn, jcbb");
}

double ChiSquareQuantile(double p, int dof) {
  return boost::math::quantile(boost::math::chi_squared(dof), p);
}

namespace {

struct Candidate {
  int landmark;
  double d2;
};

// The filter's innovations: the online estimator's own.
class EkfInnovations final : public InnovationModel {
 public:
  explicit EkfInnovations(const OnlineEstimator& ekf) : ekf_(ekf) {}
  double Mahalanobis2(int landmark,
                      const Eigen::Vector2d& z,
                      const Eigen::Matrix2d& R) const override {
    return ekf_.ComputeInnovation(landmark, z, R).mahalanobis2;
  }
  void Mahalanobis2All(int landmark,
                       const std::vector<Eigen::Vector2d>& zs,
                       const std::vector<Eigen::Matrix2d>& Rs,
                       std::vector<double>* d2) const override {
    ekf_.ComputeInnovations(landmark, zs, Rs, &innovations_);
    d2->resize(zs.size());
    for (std::size_t i = 0; i < zs.size(); ++i) (*d2)[i] = innovations_[i].mahalanobis2;
  }
  void JointInnovation(const std::vector<int>& landmarks,
                       const std::vector<Eigen::Vector2d>& zs,
                       const std::vector<Eigen::Matrix2d>& Rs,
                       Eigen::VectorXd* nu,
                       Eigen::MatrixXd* S) const override {
    ekf_.ComputeJointInnovation(landmarks, zs, Rs, nu, S);
  }

 private:
  const OnlineEstimator& ekf_;
  // Scratch of Mahalanobis2All; this adapter lives for one Associate call.
  mutable std::vector<OnlineEstimator::Innovation> innovations_;
};

class Jcbb {
 public:
  Jcbb(const InnovationModel& ekf,
       const std::vector<Eigen::Vector2d>& z,
       const std::vector<Eigen::Matrix2d>& R,
       const std::vector<int>& observations,
       const std::vector<std::vector<Candidate>>& compatible,
       double gate_probability,
       long budget)
      : ekf_(ekf),
        z_(z),
        R_(R),
        observations_(observations),
        compatible_(compatible),
        gate_probability_(gate_probability),
        budget_(budget) {
    const auto k = observations.size();
    gates_.resize(k + 1);
    for (std::size_t n = 1; n <= k; ++n) {
      gates_[n] = ChiSquareQuantile(gate_probability_, 2 * static_cast<int>(n));
    }
    current_.assign(k, kAmbiguous);
    best_ = current_;
  }

  void Run() { Recurse(0, 0, 0.0); }
  const std::vector<int>& best() const { return best_; }
  long nodes() const { return nodes_; }
  bool exhausted() const { return nodes_ >= budget_; }

 private:
  // Joint D² of the current hypothesis, or +inf when it is not jointly compatible.
  double JointD2(std::size_t pairs) {
    std::vector<int> landmarks;
    std::vector<Eigen::Vector2d> zs;
    std::vector<Eigen::Matrix2d> Rs;
    for (std::size_t i = 0; i < current_.size(); ++i) {
      if (current_[i] >= 0) {
        landmarks.push_back(current_[i]);
        zs.push_back(z_[static_cast<std::size_t>(observations_[i])]);
        Rs.push_back(R_[static_cast<std::size_t>(observations_[i])]);
      }
    }
    Eigen::VectorXd nu;
    Eigen::MatrixXd S;
    ekf_.JointInnovation(landmarks, zs, Rs, &nu, &S);
    const Eigen::LLT<Eigen::MatrixXd> llt(S);
    if (llt.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
    const double d2 = nu.dot(llt.solve(nu));
    return d2 < gates_[pairs] ? d2 : std::numeric_limits<double>::infinity();
  }

  void Recurse(std::size_t i, std::size_t pairs, double d2) {
    if (++nodes_ >= budget_) return;
    if (i == current_.size()) {
      if (pairs > best_pairs_ || (pairs == best_pairs_ && d2 < best_d2_)) {
        best_ = current_;
        best_pairs_ = pairs;
        best_d2_ = d2;
      }
      return;
    }
    for (const Candidate& c : compatible_[i]) {
      if (std::find(current_.begin(), current_.end(), c.landmark) != current_.end()) continue;
      current_[i] = c.landmark;
      const double joint = JointD2(pairs + 1);
      if (joint < std::numeric_limits<double>::infinity()) Recurse(i + 1, pairs + 1, joint);
      current_[i] = kAmbiguous;
      if (nodes_ >= budget_) return;
    }
    // Leave observation i unpaired only if the rest could still match the best.
    if (pairs + (current_.size() - i - 1) >= best_pairs_) Recurse(i + 1, pairs, d2);
  }

  const InnovationModel& ekf_;
  const std::vector<Eigen::Vector2d>& z_;
  const std::vector<Eigen::Matrix2d>& R_;
  const std::vector<int>& observations_;
  const std::vector<std::vector<Candidate>>& compatible_;
  double gate_probability_;
  long budget_;
  std::vector<double> gates_;
  std::vector<int> current_, best_;
  std::size_t best_pairs_ = 0;
  double best_d2_ = std::numeric_limits<double>::infinity();
  long nodes_ = 0;
};

// The support test: drops, one at a time and the weakest first, every pairing
// whose likelihood given the others falls below `support_ratio` times the
// density of a landmark not in the map at its range. Returns the number dropped.
int DropUnsupportedPairings(const InnovationModel& ekf,
                            const std::vector<Eigen::Vector2d>& z,
                            const std::vector<Eigen::Matrix2d>& R,
                            const AssociationOptions& options,
                            std::vector<int>* landmark) {
  int dropped = 0;
  for (;;) {
    std::vector<std::size_t> paired;
    std::vector<int> landmarks;
    std::vector<Eigen::Vector2d> zs;
    std::vector<Eigen::Matrix2d> Rs;
    for (std::size_t i = 0; i < landmark->size(); ++i) {
      if ((*landmark)[i] < 0) continue;
      paired.push_back(i);
      landmarks.push_back((*landmark)[i]);
      zs.push_back(z[i]);
      Rs.push_back(R[i]);
    }
    if (paired.empty()) return dropped;
    Eigen::VectorXd nu;
    Eigen::MatrixXd S;
    ekf.JointInnovation(landmarks, zs, Rs, &nu, &S);
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(S);
    if (ldlt.info() != Eigen::Success || !ldlt.isPositive()) return dropped;  // Keep as is.
    const Eigen::MatrixXd information = ldlt.solve(Eigen::MatrixXd::Identity(S.rows(), S.cols()));
    const Eigen::VectorXd whitened = information * nu;
    double weakest = std::numeric_limits<double>::infinity();
    std::size_t weakest_k = 0;
    for (std::size_t k = 0; k < paired.size(); ++k) {
      // Pairing k given the others: N(ν_k − E[ν_k | rest]; 0, Λ_kk⁻¹), with
      // ν_k − E[ν_k | rest] = Λ_kk⁻¹ (Λν)_k.
      const auto b = static_cast<Eigen::Index>(2 * k);
      const Eigen::Matrix2d lambda = information.block<2, 2>(b, b);
      const Eigen::Vector2d w = whitened.segment<2>(b);
      const double d2 = w.dot(lambda.ldlt().solve(w));
      const double log_likelihood =
          -0.5 * d2 + 0.5 * std::log(lambda.determinant()) - std::log(2.0 * kPi);
      // A landmark not in the map: `unmapped_density` per m² is r of it per m·rad.
      const double range = std::max(z[paired[k]](0), 1e-3);
      const double log_ratio = log_likelihood - std::log(options.unmapped_density * range);
      if (!(log_ratio >= weakest)) {
        weakest = log_ratio;
        weakest_k = k;
      }
    }
    if (weakest >= std::log(options.support_ratio)) return dropped;
    (*landmark)[paired[weakest_k]] = kAmbiguous;
    ++dropped;
  }
}

// Individual compatibility of every (observation, landmark) pair: keeps only
// the gated pairs, nearest first, and starts each decision as "new" or
// "ambiguous" from the nearest D². `rivals` (when given) gets, per
// observation, the landmarks inside its new-landmark gate: those that make
// it ambiguous. Memory O(m + pairs inside the new-landmark gate).
std::vector<std::vector<Candidate>> GateObservations(const InnovationModel& ekf,
                                                     const std::vector<Eigen::Vector2d>& z,
                                                     const std::vector<Eigen::Matrix2d>& R,
                                                     const std::vector<int>& candidates,
                                                     const AssociationOptions& options,
                                                     std::vector<int>* landmark,
                                                     std::vector<std::vector<int>>* rivals) {
  const double gate = ChiSquareQuantile(options.gate_probability, 2);
  const double new_gate = ChiSquareQuantile(options.new_landmark_probability, 2);
  std::vector<std::vector<Candidate>> compatible(z.size());
  std::vector<double> nearest(z.size(), std::numeric_limits<double>::infinity());
  std::vector<double> d2;
  if (rivals != nullptr) rivals->assign(z.size(), {});
  // Landmark by landmark: an estimator's per-landmark work is done once for
  // the whole scan (InnovationModel::Mahalanobis2All).
  for (int l : candidates) {
    ekf.Mahalanobis2All(l, z, R, &d2);
    for (std::size_t i = 0; i < z.size(); ++i) {
      nearest[i] = std::min(nearest[i], d2[i]);
      if (d2[i] < gate) compatible[i].push_back({l, d2[i]});
      if (rivals != nullptr && d2[i] <= new_gate) (*rivals)[i].push_back(l);
    }
  }
  for (std::size_t i = 0; i < z.size(); ++i) {
    std::sort(compatible[i].begin(),
              compatible[i].end(),
              [](const Candidate& a, const Candidate& b) { return a.d2 < b.d2; });
    (*landmark)[i] = nearest[i] > new_gate ? kNewLandmark : kAmbiguous;
  }
  return compatible;
}

// The observations with a gated candidate, in the scan's order, at most
// `max_joint_observations` of them: the joint tests see only these. The
// gated ones past the limit keep their "ambiguous" decision, counted with a
// note in `result`.
std::vector<int> JointObservations(const std::vector<std::vector<Candidate>>& compatible,
                                   const AssociationOptions& options,
                                   AssociationResult* result) {
  std::vector<int> observations;
  const auto limit = static_cast<std::size_t>(std::max(options.max_joint_observations, 0));
  int gated = 0;
  for (std::size_t i = 0; i < compatible.size(); ++i) {
    if (compatible[i].empty()) continue;
    ++gated;
    if (observations.size() < limit) observations.push_back(static_cast<int>(i));
  }
  result->joint_limited = gated - static_cast<int>(observations.size());
  if (result->joint_limited > 0) {
    result->note = "scan with " + std::to_string(compatible.size()) +
                   " observations: joint test limited to the first " +
                   std::to_string(observations.size()) + " gated ones; the other " +
                   std::to_string(result->joint_limited) + " gated ones dropped as ambiguous";
  }
  return observations;
}

// Nearest neighbour, globally greedy by D² over the gated pairs of
// `observations`: each landmark to at most one observation.
void NearestNeighbour(const std::vector<std::vector<Candidate>>& compatible,
                      const std::vector<int>& observations,
                      std::vector<int>* landmark) {
  std::vector<std::tuple<double, int, int>> pairs;
  int most = -1;
  for (int i : observations) {
    for (const Candidate& c : compatible[static_cast<std::size_t>(i)]) {
      pairs.emplace_back(c.d2, i, c.landmark);
      most = std::max(most, c.landmark);
    }
  }
  std::sort(pairs.begin(), pairs.end());
  std::vector<char> taken_obs(landmark->size(), 0);
  std::vector<char> taken_landmarks(static_cast<std::size_t>(most + 1), 0);
  for (const auto& [d2, i, l] : pairs) {
    const auto ui = static_cast<std::size_t>(i);
    const auto ul = static_cast<std::size_t>(l);
    if (taken_obs[ui] || taken_landmarks[ul]) continue;
    taken_obs[ui] = 1;
    taken_landmarks[ul] = 1;
    (*landmark)[ui] = l;
  }
}

// Mutual exclusion: one scan sees a landmark once, so an observation the
// joint decision left unpaired is not of a landmark the scan's other
// observations took. When every landmark inside its new-landmark gate was
// taken, nothing in the map can explain it: it is new. Observations past the
// joint limit were never weighed and keep their decision. Returns how many
// it made new.
int NewByExclusion(const std::vector<std::vector<int>>& rivals,
                   const std::vector<char>& weighed,
                   std::vector<int>* landmark) {
  std::vector<int> taken;
  for (int l : *landmark) {
    if (l >= 0) taken.push_back(l);
  }
  std::sort(taken.begin(), taken.end());
  int made_new = 0;
  for (std::size_t i = 0; i < landmark->size(); ++i) {
    // No rival at all (a gate wider than the new-landmark gate): not this rule's.
    if ((*landmark)[i] != kAmbiguous || !weighed[i] || rivals[i].empty()) continue;
    const bool all_taken = std::all_of(rivals[i].begin(), rivals[i].end(), [&](int l) {
      return std::binary_search(taken.begin(), taken.end(), l);
    });
    if (all_taken) {
      (*landmark)[i] = kNewLandmark;
      ++made_new;
    }
  }
  return made_new;
}

}  // namespace

void InnovationModel::Mahalanobis2All(int landmark,
                                      const std::vector<Eigen::Vector2d>& zs,
                                      const std::vector<Eigen::Matrix2d>& Rs,
                                      std::vector<double>* d2) const {
  d2->resize(zs.size());
  for (std::size_t i = 0; i < zs.size(); ++i) (*d2)[i] = Mahalanobis2(landmark, zs[i], Rs[i]);
}

AssociationResult Associate(const OnlineEstimator& ekf,
                            const std::vector<Eigen::Vector2d>& z,
                            const std::vector<Eigen::Matrix2d>& R,
                            const std::vector<int>& candidates,
                            AssociationMethod method,
                            const AssociationOptions& options) {
  return Associate(EkfInnovations(ekf), z, R, candidates, method, options);
}

AssociationResult Associate(const InnovationModel& ekf,
                            const std::vector<Eigen::Vector2d>& z,
                            const std::vector<Eigen::Matrix2d>& R,
                            const std::vector<int>& candidates,
                            AssociationMethod method,
                            const AssociationOptions& options) {
  AssociationResult result;
  result.landmark.assign(z.size(), kNewLandmark);
  std::vector<std::vector<int>> rivals;
  const std::vector<std::vector<Candidate>> compatible =
      GateObservations(ekf,
                       z,
                       R,
                       candidates,
                       options,
                       &result.landmark,
                       options.mutual_exclusion ? &rivals : nullptr);
  const std::vector<int> observations = JointObservations(compatible, options, &result);
  if (observations.empty()) return result;
  if (method == AssociationMethod::kNearestNeighbour) {
    NearestNeighbour(compatible, observations, &result.landmark);
  } else {
    // JCBB over the (limited) observations that have a compatible landmark.
    std::vector<std::vector<Candidate>> reduced;
    reduced.reserve(observations.size());
    for (int i : observations) reduced.push_back(compatible[static_cast<std::size_t>(i)]);
    Jcbb jcbb(ekf, z, R, observations, reduced, options.gate_probability, options.jcbb_node_budget);
    jcbb.Run();
    result.jcbb_nodes = jcbb.nodes();
    result.jcbb_budget_exhausted = jcbb.exhausted();
    for (std::size_t k = 0; k < observations.size(); ++k) {
      result.landmark[static_cast<std::size_t>(observations[k])] =
          jcbb.best()[k];  // Unpaired: ambiguous.
    }
  }
  // The pairings are among `observations` only, so the support test's joint
  // S is at most (2·max_joint_observations)².
  if (options.unmapped_density > 0) {
    result.unsupported = DropUnsupportedPairings(ekf, z, R, options, &result.landmark);
  }
  if (options.mutual_exclusion) {
    // Weighed: those with no gated candidate and those the joint test saw.
    std::vector<char> weighed(z.size(), 0);
    for (std::size_t i = 0; i < z.size(); ++i) weighed[i] = compatible[i].empty() ? 1 : 0;
    for (int i : observations) weighed[static_cast<std::size_t>(i)] = 1;
    result.new_by_exclusion = NewByExclusion(rivals, weighed, &result.landmark);
  }
  return result;
}

std::vector<std::vector<int>> GatedCandidates(const OnlineEstimator& estimator,
                                              const std::vector<Eigen::Vector2d>& z,
                                              const std::vector<Eigen::Matrix2d>& R,
                                              const std::vector<int>& candidates,
                                              double probability) {
  AssociationOptions gates;
  gates.gate_probability = probability;
  gates.new_landmark_probability = probability;
  std::vector<int> unused(z.size());
  const std::vector<std::vector<Candidate>> compatible =
      GateObservations(EkfInnovations(estimator), z, R, candidates, gates, &unused, nullptr);
  std::vector<std::vector<int>> out(z.size());
  for (std::size_t i = 0; i < z.size(); ++i) {
    for (const Candidate& c : compatible[i]) out[i].push_back(c.landmark);
  }
  return out;
}

}  // namespace fullslam
