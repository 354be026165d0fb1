#include "fullslam/estimators/fastslam2.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_set>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "fullslam/geometry/angle.h"

namespace fullslam {
namespace {

using Node = FastSlam2::Node;

// A particle's decision for one observation, besides a landmark index.
constexpr int kNewLandmarkChoice = -1;
constexpr int kDroppedChoice = -2;

// A copy of the path to `slot` with its leaf replaced: O(depth).
std::shared_ptr<const Node> SetLeaf(const std::shared_ptr<const Node>& node,
                                    int depth,
                                    int slot,
                                    const FastSlam2::LandmarkEstimate& value) {
  auto copy = node ? std::make_shared<Node>(*node) : std::make_shared<Node>();
  if (depth == 0) {
    copy->value = value;
    return copy;
  }
  const int bit = (slot >> (depth - 1)) & 1;
  copy->child[bit] = SetLeaf(copy->child[bit], depth - 1, slot, value);
  return copy;
}

void CountNodes(const Node* node, std::unordered_set<const Node*>* seen) {
  if (node == nullptr || !seen->insert(node).second) return;
  CountNodes(node->child[0].get(), seen);
  CountNodes(node->child[1].get(), seen);
}

// A draw of N(0, C) for a positive semi-definite C.
Eigen::Vector3d DrawGaussian(const Eigen::Matrix3d& C, std::mt19937_64* rng) {
  std::normal_distribution<double> n01(0.0, 1.0);
  const Eigen::Vector3d e(n01(*rng), n01(*rng), n01(*rng));
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(C);
  return eig.eigenvectors() * (eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal() * e);
}

double LogGaussian(const Eigen::Vector2d& nu, const Eigen::Matrix2d& S) {
  const Eigen::LLT<Eigen::Matrix2d> llt(S);
  const Eigen::Matrix2d L = llt.matrixL();
  return -0.5 * nu.dot(llt.solve(nu)) - std::log(L(0, 0) * L(1, 1)) - std::log(2 * kPi);
}

}  // namespace

FastSlam2::FastSlam2(const Pose2& start, const Eigen::Matrix3d& start_covariance, Options options)
    : options_(std::move(options)), rng_(options_.seed) {
  if (options_.model == nullptr) options_.model = RangeBearingModel();
  Particle p;
  p.pose = start.ToVector();
  p.pose_covariance = start_covariance;
  p.weight = 1.0 / std::max(options_.particles, 1);
  particles_.assign(static_cast<std::size_t>(std::max(options_.particles, 1)), p);
}

const FastSlam2::LandmarkEstimate& FastSlam2::Get(const Particle& p, int landmark) const {
  const int slot = slot_of_[static_cast<std::size_t>(landmark)];
  const Node* node = p.map.get();
  for (int d = depth_; d > 0; --d) node = node->child[(slot >> (d - 1)) & 1].get();
  return node->value;
}

const FastSlam2::LandmarkEstimate* FastSlam2::Find(const Particle& p, int landmark) const {
  const int slot = slot_of_[static_cast<std::size_t>(landmark)];
  const Node* node = p.map.get();
  for (int d = depth_; d > 0 && node != nullptr; --d)
    node = node->child[(slot >> (d - 1)) & 1].get();
  return node == nullptr ? nullptr : &node->value;
}

void FastSlam2::Set(Particle* p, int landmark, const LandmarkEstimate& value) {
  p->map = SetLeaf(p->map, depth_, slot_of_[static_cast<std::size_t>(landmark)], value);
}

int FastSlam2::AllocateLandmark() {
  if (next_slot_ == (1 << depth_)) {
    // Full: a new root above the old one doubles the slots.
    for (Particle& p : particles_) {
      auto root = std::make_shared<Node>();
      root->child[0] = p.map;
      p.map = root;
    }
    if (next_slot_ > 0) ++depth_;
  }
  slot_of_.push_back(next_slot_++);
  return num_landmarks() - 1;
}

std::vector<double> FastSlam2::HolderWeights(const std::vector<int>& landmarks) const {
  std::vector<double> w(particles_.size());
  for (std::size_t k = 0; k < particles_.size(); ++k) w[k] = particles_[k].weight;
  if (!partial_maps_) return w;  // Every particle holds every landmark.
  double total = 0.0;
  for (std::size_t k = 0; k < particles_.size(); ++k) {
    for (int l : landmarks) {
      if (Find(particles_[k], l) == nullptr) w[k] = 0.0;
    }
    total += w[k];
  }
  if (!(total > 0.0)) return {};
  for (double& x : w) x /= total;
  return w;
}

void FastSlam2::PredictOdometry(const Pose2& increment, const Eigen::Matrix3d& Q) {
  for (Particle& p : particles_) {
    Eigen::Matrix3d F, G;
    p.pose = options_.model->Move(p.pose, increment, &F, &G);
    p.pose_covariance = F * p.pose_covariance * F.transpose() + G * Q * G.transpose();
  }
}

void FastSlam2::DrawPose(Particle* p) {
  if (p->pose_covariance.isZero(0.0)) return;
  p->pose = options_.model->Normalize(p->pose + DrawGaussian(p->pose_covariance, &rng_));
  p->pose_covariance.setZero();
}

double FastSlam2::RefineProposal(Particle* p,
                                 const LandmarkEstimate& l,
                                 const Eigen::Vector2d& z,
                                 const Eigen::Matrix2d& R,
                                 double* d2) const {
  const SlamModel& model = *options_.model;
  SlamModel::RobotJacobian H_R;
  Eigen::Matrix2d H_L;
  const Eigen::Vector2d nu =
      model.MeasurementDifference(z, model.Observe(p->pose, l.mean, &H_R, &H_L));
  const Eigen::Matrix2d Q_l = H_L * l.covariance * H_L.transpose() + R;
  const Eigen::Matrix2d S = H_R * p->pose_covariance * H_R.transpose() + Q_l;
  const double log_likelihood = LogGaussian(nu, S);
  if (d2 != nullptr) *d2 = nu.dot(S.ldlt().solve(nu));
  const Eigen::Matrix<double, 3, 2> K = p->pose_covariance * H_R.transpose() * S.inverse();
  p->pose = model.Normalize(p->pose + K * nu);
  const Eigen::Matrix3d P = (Eigen::Matrix3d::Identity() - K * H_R) * p->pose_covariance;
  p->pose_covariance = 0.5 * (P + P.transpose());
  return log_likelihood;
}

FastSlam2::LandmarkEstimate FastSlam2::Corrected(const Particle& p,
                                                 LandmarkEstimate l,
                                                 const Eigen::Vector2d& z,
                                                 const Eigen::Matrix2d& R) const {
  const SlamModel& model = *options_.model;
  Eigen::Matrix2d H_L;
  const Eigen::Vector2d nu =
      model.MeasurementDifference(z, model.Observe(p.pose, l.mean, nullptr, &H_L));
  const Eigen::Matrix2d S = H_L * l.covariance * H_L.transpose() + R;
  const Eigen::Matrix2d K = l.covariance * H_L.transpose() * S.inverse();
  l.mean += K * nu;
  // Joseph form: stays symmetric positive definite.
  const Eigen::Matrix2d I_KH = Eigen::Matrix2d::Identity() - K * H_L;
  l.covariance = I_KH * l.covariance * I_KH.transpose() + K * R * K.transpose();
  return l;
}

FastSlam2::LandmarkEstimate FastSlam2::Started(const Particle& p,
                                               const Eigen::Vector2d& z,
                                               const Eigen::Matrix2d& R) const {
  Eigen::Matrix2d G_z;
  LandmarkEstimate l;
  l.mean = options_.model->Insert(p.pose, z, nullptr, &G_z);
  l.covariance = G_z * R * G_z.transpose();
  return l;
}

void FastSlam2::UpdateBatch(const std::vector<int>& landmarks,
                            const std::vector<Eigen::Vector2d>& z,
                            const std::vector<Eigen::Matrix2d>& R) {
  if (landmarks.empty()) return;
  std::vector<double> log_likelihood(particles_.size(), 0.0);
  for (std::size_t k = 0; k < particles_.size(); ++k) {
    Particle& p = particles_[k];
    // The proposal: the pose Gaussian refined by each observation in turn;
    // the weight is the chain of their predictive likelihoods.
    // (A particle without the landmark — per-particle association — skips it.)
    for (std::size_t a = 0; a < landmarks.size(); ++a) {
      if (partial_maps_ && Find(p, landmarks[a]) == nullptr) continue;
      log_likelihood[k] += RefineProposal(&p, Get(p, landmarks[a]), z[a], R[a]);
    }
    DrawPose(&p);
    // Each landmark's EKF at the drawn pose.
    for (std::size_t a = 0; a < landmarks.size(); ++a) {
      if (partial_maps_ && Find(p, landmarks[a]) == nullptr) continue;
      Set(&p, landmarks[a], Corrected(p, Get(p, landmarks[a]), z[a], R[a]));
    }
  }
  NormaliseAndResample(log_likelihood);
}

void FastSlam2::NormaliseAndResample(const std::vector<double>& log_likelihood) {
  double best = -std::numeric_limits<double>::infinity();
  for (double l : log_likelihood) best = std::max(best, l);
  double total = 0.0;
  for (std::size_t k = 0; k < particles_.size(); ++k) {
    particles_[k].weight *= std::exp(log_likelihood[k] - best);
    total += particles_[k].weight;
  }
  for (Particle& p : particles_) p.weight /= total;
  const auto M = static_cast<double>(particles_.size());
  if (effective_sample_size() >= options_.resample_threshold * M) return;
  // Systematic resampling: one uniform offset, M evenly spaced pointers.
  std::uniform_real_distribution<double> u01(0.0, 1.0 / M);
  double pointer = u01(rng_), cumulative = particles_[0].weight;
  std::vector<Particle> resampled;
  resampled.reserve(particles_.size());
  std::size_t k = 0;
  for (std::size_t m = 0; m < particles_.size(); ++m) {
    while (pointer > cumulative && k + 1 < particles_.size()) cumulative += particles_[++k].weight;
    resampled.push_back(particles_[k]);  // Shares the map: O(1).
    resampled.back().weight = 1.0 / M;
    pointer += 1.0 / M;
  }
  particles_.swap(resampled);
  ++resamplings_;
}

int FastSlam2::AddLandmark(const Eigen::Vector2d& z, const Eigen::Matrix2d& R) {
  const int index = AllocateLandmark();
  for (Particle& p : particles_) {
    DrawPose(&p);  // A landmark is placed from a drawn pose.
    Set(&p, index, Started(p, z, R));
  }
  return index;
}

void FastSlam2::RemoveLandmark(int index) {
  const int slot = slot_of_[static_cast<std::size_t>(index)];
  slot_of_.erase(slot_of_.begin() + index);
  partial_slots_.erase(std::remove(partial_slots_.begin(), partial_slots_.end(), slot),
                       partial_slots_.end());
}

double FastSlam2::DecideForParticle(Particle* p,
                                    const std::vector<Eigen::Vector2d>& z,
                                    const std::vector<Eigen::Matrix2d>& R,
                                    const std::vector<std::vector<int>>& candidates,
                                    std::vector<int>* choice,
                                    std::vector<double>* nis) const {
  const SlamModel& model = *options_.model;
  // χ²₂(p) in closed form: −2 ln(1 − p).
  const double gate = -2.0 * std::log1p(-options_.new_landmark_probability);
  const double density = std::max(options_.unmapped_density, 1e-12);
  choice->assign(z.size(), kNewLandmarkChoice);
  nis->assign(z.size(), 0.0);
  std::vector<int> used;
  double log_likelihood = 0.0;
  for (std::size_t a = 0; a < z.size(); ++a) {
    int best = kNewLandmarkChoice;
    double best_score = -std::numeric_limits<double>::infinity();
    for (int l : candidates[a]) {
      const LandmarkEstimate* e = Find(*p, l);
      if (e == nullptr || std::find(used.begin(), used.end(), l) != used.end()) continue;
      SlamModel::RobotJacobian H_R;
      Eigen::Matrix2d H_L;
      const Eigen::Vector2d nu =
          model.MeasurementDifference(z[a], model.Observe(p->pose, e->mean, &H_R, &H_L));
      const Eigen::Matrix2d S =
          H_R * p->pose_covariance * H_R.transpose() + H_L * e->covariance * H_L.transpose() + R[a];
      if (!(nu.dot(S.ldlt().solve(nu)) < gate)) continue;
      const double score = LogGaussian(nu, S);
      if (score > best_score) {
        best_score = score;
        best = l;
      }
    }
    // An unmapped landmark's density in measurement space, ρ·|det ∂x/∂z|
    // (ρ·r for range and bearing): the likelihood of "new" (the paper's p₀).
    Eigen::Matrix2d G_z;
    model.Insert(p->pose, z[a], nullptr, &G_z);
    const double log_new = std::log(density * std::max(std::abs(G_z.determinant()), 1e-12));
    if (best_score < log_new) best = kNewLandmarkChoice;
    (*choice)[a] = best;
    if (best >= 0) {
      used.push_back(best);
      log_likelihood += RefineProposal(p, *Find(*p, best), z[a], R[a], &(*nis)[a]);
    } else {
      log_likelihood += log_new;
    }
  }
  return log_likelihood;
}

OnlineEstimator::OwnAssociation FastSlam2::CorrectAssociating(
    const std::vector<Eigen::Vector2d>& z,
    const std::vector<Eigen::Matrix2d>& R,
    const std::vector<std::vector<int>>& candidates,
    int max_new) {
  OwnAssociation out;
  out.landmark.assign(z.size(), -1);
  out.created.assign(z.size(), false);
  if (z.empty()) return out;
  const std::size_t M = particles_.size();
  std::vector<std::vector<int>> choice(M);
  std::vector<std::vector<double>> nis(M);
  std::vector<double> log_likelihood(M, 0.0);
  std::vector<int> new_index(z.size(), -1);  // The landmark observation a started.
  for (std::size_t k = 0; k < M; ++k) {
    Particle& p = particles_[k];
    log_likelihood[k] = DecideForParticle(&p, z, R, candidates, &choice[k], &nis[k]);
    for (std::size_t a = 0; a < z.size(); ++a) {
      if (choice[k][a] != kNewLandmarkChoice || new_index[a] >= 0) continue;
      if (static_cast<int>(out.new_landmarks.size()) >= max_new) {
        choice[k][a] = kDroppedChoice;
        continue;
      }
      new_index[a] = AllocateLandmark();
      partial_maps_ = true;
      partial_slots_.push_back(slot_of_.back());
      out.new_landmarks.push_back(new_index[a]);
      out.created_by.push_back(static_cast<int>(a));
    }
    DrawPose(&p);
    for (std::size_t a = 0; a < z.size(); ++a) {
      const int c = choice[k][a];
      if (c >= 0) {
        Set(&p, c, Corrected(p, Get(p, c), z[a], R[a]));
      } else if (c == kNewLandmarkChoice) {
        Set(&p, new_index[a], Started(p, z[a], R[a]));
      }
    }
  }
  // The representative: the most likely particle after this scan.
  std::size_t best = 0;
  for (std::size_t k = 1; k < M; ++k) {
    if (std::log(particles_[k].weight) + log_likelihood[k] >
        std::log(particles_[best].weight) + log_likelihood[best]) {
      best = k;
    }
  }
  for (std::size_t a = 0; a < z.size(); ++a) {
    const int c = choice[best][a];
    out.landmark[a] = c >= 0 ? c : (c == kNewLandmarkChoice ? new_index[a] : -1);
    out.created[a] = c == kNewLandmarkChoice;
    if (c >= 0) out.nis.push_back(nis[best][a]);
  }
  const long resamplings_before = resamplings_;
  NormaliseAndResample(log_likelihood);
  if (resamplings_ != resamplings_before) out.orphaned = FindOrphans();
  return out;
}

std::vector<int> FastSlam2::FindOrphans() {
  std::vector<int> orphaned, still_partial;
  for (int slot : partial_slots_) {
    const auto it = std::find(slot_of_.begin(), slot_of_.end(), slot);
    if (it == slot_of_.end()) continue;
    const int index = static_cast<int>(it - slot_of_.begin());
    std::size_t holders = 0;
    for (const Particle& p : particles_) holders += Find(p, index) != nullptr ? 1 : 0;
    if (holders == 0) orphaned.push_back(index);
    // An orphan stays partial until RemoveLandmark: its moments are NaN.
    if (holders < particles_.size()) still_partial.push_back(slot);
  }
  partial_slots_.swap(still_partial);
  partial_maps_ = !partial_slots_.empty();
  std::sort(orphaned.begin(), orphaned.end());
  return orphaned;
}

double FastSlam2::effective_sample_size() const {
  double sum2 = 0.0;
  for (const Particle& p : particles_) sum2 += p.weight * p.weight;
  return 1.0 / sum2;
}

Eigen::Vector3d FastSlam2::MeanPose() const {
  const Eigen::Vector3d reference = particles_.front().pose;
  Eigen::Vector3d shift = Eigen::Vector3d::Zero();
  for (const Particle& p : particles_) {
    shift += p.weight * options_.model->StateDifference(p.pose, reference);
  }
  return options_.model->Normalize(reference + shift);
}

Pose2 FastSlam2::pose() const { return Pose2::FromVector(MeanPose()); }

Eigen::Matrix3d FastSlam2::pose_covariance() const {
  const Eigen::Vector3d mean = MeanPose();
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (const Particle& p : particles_) {
    const Eigen::Vector3d d = options_.model->StateDifference(p.pose, mean);
    C += p.weight * (p.pose_covariance + d * d.transpose());
  }
  return C;
}

Eigen::Vector2d FastSlam2::landmark(int i) const {
  const std::vector<double> w = HolderWeights({i});
  if (w.empty()) return Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (std::size_t k = 0; k < particles_.size(); ++k) {
    if (w[k] > 0.0 || !partial_maps_) mean += w[k] * Get(particles_[k], i).mean;
  }
  return mean;
}

Eigen::Matrix2d FastSlam2::landmark_covariance(int i) const { return JointLandmarkCovariance({i}); }

Eigen::MatrixXd FastSlam2::JointLandmarkCovariance(const std::vector<int>& landmarks) const {
  const auto k = static_cast<Eigen::Index>(landmarks.size());
  const std::vector<double> w = HolderWeights(landmarks);
  if (w.empty()) {
    // No particle holds them all (per-particle association): each one's own
    // moments, uncorrelated; NaN for a landmark no particle holds.
    Eigen::MatrixXd C = Eigen::MatrixXd::Zero(2 * k, 2 * k);
    if (k == 1) return Eigen::MatrixXd::Constant(2, 2, std::numeric_limits<double>::quiet_NaN());
    for (Eigen::Index a = 0; a < k; ++a) {
      C.block<2, 2>(2 * a, 2 * a) = landmark_covariance(landmarks[static_cast<std::size_t>(a)]);
    }
    return C;
  }
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(2 * k);
  for (std::size_t q = 0; q < particles_.size(); ++q) {
    if (w[q] == 0.0 && partial_maps_) continue;
    for (Eigen::Index a = 0; a < k; ++a) {
      mean.segment<2>(2 * a) +=
          w[q] * Get(particles_[q], landmarks[static_cast<std::size_t>(a)]).mean;
    }
  }
  // Within a particle the landmarks are independent; the mixture adds the
  // spread of the means, which correlates them.
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(2 * k, 2 * k);
  Eigen::VectorXd d(2 * k);
  for (std::size_t q = 0; q < particles_.size(); ++q) {
    if (w[q] == 0.0 && partial_maps_) continue;
    for (Eigen::Index a = 0; a < k; ++a) {
      const LandmarkEstimate& l = Get(particles_[q], landmarks[static_cast<std::size_t>(a)]);
      d.segment<2>(2 * a) = l.mean - mean.segment<2>(2 * a);
      C.block<2, 2>(2 * a, 2 * a) += w[q] * l.covariance;
    }
    C.noalias() += w[q] * d * d.transpose();
  }
  return C;
}

void FastSlam2::ComputeJointInnovation(const std::vector<int>& landmarks,
                                       const std::vector<Eigen::Vector2d>& z,
                                       const std::vector<Eigen::Matrix2d>& R,
                                       Eigen::VectorXd* nu,
                                       Eigen::MatrixXd* S) const {
  // Moment-matched over the particles: ν̄ = Σ w ν_p, S = Σ w (S_p + (ν_p − ν̄)(ν_p − ν̄)ᵀ).
  const SlamModel& model = *options_.model;
  const auto m = static_cast<Eigen::Index>(landmarks.size());
  *nu = Eigen::VectorXd::Zero(2 * m);
  *S = Eigen::MatrixXd::Zero(2 * m, 2 * m);
  const std::vector<double> w = HolderWeights(landmarks);
  if (w.empty()) {
    // No particle holds them all: each pair's own innovation, uncorrelated.
    for (Eigen::Index a = 0; a < m; ++a) {
      const auto ua = static_cast<std::size_t>(a);
      const Innovation one = ComputeInnovation(landmarks[ua], z[ua], R[ua]);
      nu->segment<2>(2 * a) = one.nu;
      S->block<2, 2>(2 * a, 2 * a) = one.S;
    }
    return;
  }
  std::vector<Eigen::VectorXd> nus(particles_.size());
  Eigen::MatrixXd H_R(2 * m, 3);
  for (std::size_t q = 0; q < particles_.size(); ++q) {
    if (w[q] == 0.0 && partial_maps_) continue;
    const Particle& p = particles_[q];
    Eigen::VectorXd nu_p(2 * m);
    for (Eigen::Index a = 0; a < m; ++a) {
      const auto ua = static_cast<std::size_t>(a);
      const LandmarkEstimate& l = Get(p, landmarks[ua]);
      SlamModel::RobotJacobian H_r;
      Eigen::Matrix2d H_L;
      nu_p.segment<2>(2 * a) =
          model.MeasurementDifference(z[ua], model.Observe(p.pose, l.mean, &H_r, &H_L));
      H_R.middleRows<2>(2 * a) = H_r;
      S->block<2, 2>(2 * a, 2 * a) += w[q] * (H_L * l.covariance * H_L.transpose() + R[ua]);
    }
    S->noalias() += w[q] * H_R * p.pose_covariance * H_R.transpose();
    *nu += w[q] * nu_p;
    nus[q] = std::move(nu_p);
  }
  for (std::size_t q = 0; q < particles_.size(); ++q) {
    if (w[q] == 0.0 && partial_maps_) continue;
    const Eigen::VectorXd d = nus[q] - *nu;
    S->noalias() += w[q] * d * d.transpose();
  }
}

FastSlam2::Innovation FastSlam2::ComputeInnovation(int landmark,
                                                   const Eigen::Vector2d& z,
                                                   const Eigen::Matrix2d& R) const {
  // The joint form for one pair, in one pass without allocation (the gate
  // asks this of every (observation, landmark) pair): S = E[S_p] + E[ν νᵀ] − ν̄ ν̄ᵀ.
  // With partial maps, over the particles holding the landmark.
  const SlamModel& model = *options_.model;
  Innovation out;
  double scale = 1.0;
  if (partial_maps_) {
    double total = 0.0;
    for (const Particle& p : particles_) total += Find(p, landmark) != nullptr ? p.weight : 0.0;
    if (!(total > 0.0)) {
      out.mahalanobis2 = std::numeric_limits<double>::infinity();
      return out;
    }
    scale = 1.0 / total;
  }
  Eigen::Matrix2d second = Eigen::Matrix2d::Zero();
  out.S = R;
  for (const Particle& p : particles_) {
    const LandmarkEstimate* l = partial_maps_ ? Find(p, landmark) : &Get(p, landmark);
    if (l == nullptr) continue;
    const double w = p.weight * scale;
    SlamModel::RobotJacobian H_R;
    Eigen::Matrix2d H_L;
    const Eigen::Vector2d nu =
        model.MeasurementDifference(z, model.Observe(p.pose, l->mean, &H_R, &H_L));
    out.nu += w * nu;
    second += w * nu * nu.transpose();
    out.S +=
        w * (H_L * l->covariance * H_L.transpose() + H_R * p.pose_covariance * H_R.transpose());
  }
  out.S += second - out.nu * out.nu.transpose();
  out.mahalanobis2 = out.nu.dot(out.S.ldlt().solve(out.nu));
  return out;
}

bool FastSlam2::IsFinite() const {
  for (const Particle& p : particles_) {
    if (!p.pose.allFinite() || !p.pose_covariance.allFinite() || !std::isfinite(p.weight)) {
      return false;
    }
  }
  return true;
}

long FastSlam2::CountMapNodes() const {
  std::unordered_set<const Node*> seen;
  for (const Particle& p : particles_) CountNodes(p.map.get(), &seen);
  return static_cast<long>(seen.size());
}

}  // namespace fullslam
