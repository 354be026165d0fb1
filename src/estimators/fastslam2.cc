#include "fullslam/estimators/fastslam2.h"

#include <cmath>
#include <limits>
#include <unordered_set>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "fullslam/geometry/angle.h"

namespace fullslam {
namespace {

using Node = FastSlam2::Node;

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

void FastSlam2::Set(Particle* p, int landmark, const LandmarkEstimate& value) {
  p->map = SetLeaf(p->map, depth_, slot_of_[static_cast<std::size_t>(landmark)], value);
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

void FastSlam2::UpdateBatch(const std::vector<int>& landmarks,
                            const std::vector<Eigen::Vector2d>& z,
                            const std::vector<Eigen::Matrix2d>& R) {
  if (landmarks.empty()) return;
  const SlamModel& model = *options_.model;
  std::vector<double> log_likelihood(particles_.size(), 0.0);
  for (std::size_t k = 0; k < particles_.size(); ++k) {
    Particle& p = particles_[k];
    // The proposal: the pose Gaussian refined by each observation in turn;
    // the weight is the chain of their predictive likelihoods.
    for (std::size_t a = 0; a < landmarks.size(); ++a) {
      const LandmarkEstimate& l = Get(p, landmarks[a]);
      SlamModel::RobotJacobian H_R;
      Eigen::Matrix2d H_L;
      const Eigen::Vector2d nu =
          model.MeasurementDifference(z[a], model.Observe(p.pose, l.mean, &H_R, &H_L));
      const Eigen::Matrix2d Q_l = H_L * l.covariance * H_L.transpose() + R[a];
      const Eigen::Matrix2d S = H_R * p.pose_covariance * H_R.transpose() + Q_l;
      log_likelihood[k] += LogGaussian(nu, S);
      const Eigen::Matrix<double, 3, 2> K = p.pose_covariance * H_R.transpose() * S.inverse();
      p.pose = model.Normalize(p.pose + K * nu);
      const Eigen::Matrix3d P = (Eigen::Matrix3d::Identity() - K * H_R) * p.pose_covariance;
      p.pose_covariance = 0.5 * (P + P.transpose());
    }
    DrawPose(&p);
    // Each landmark's EKF at the drawn pose.
    for (std::size_t a = 0; a < landmarks.size(); ++a) {
      LandmarkEstimate l = Get(p, landmarks[a]);
      Eigen::Matrix2d H_L;
      const Eigen::Vector2d nu =
          model.MeasurementDifference(z[a], model.Observe(p.pose, l.mean, nullptr, &H_L));
      const Eigen::Matrix2d S = H_L * l.covariance * H_L.transpose() + R[a];
      const Eigen::Matrix2d K = l.covariance * H_L.transpose() * S.inverse();
      l.mean += K * nu;
      // Joseph form: stays symmetric positive definite.
      const Eigen::Matrix2d I_KH = Eigen::Matrix2d::Identity() - K * H_L;
      l.covariance = I_KH * l.covariance * I_KH.transpose() + K * R[a] * K.transpose();
      Set(&p, landmarks[a], l);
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
  const int index = num_landmarks() - 1;
  for (Particle& p : particles_) {
    DrawPose(&p);  // A landmark is placed from a drawn pose.
    Eigen::Matrix2d G_z;
    LandmarkEstimate l;
    l.mean = options_.model->Insert(p.pose, z, nullptr, &G_z);
    l.covariance = G_z * R * G_z.transpose();
    Set(&p, index, l);
  }
  return index;
}

void FastSlam2::RemoveLandmark(int index) { slot_of_.erase(slot_of_.begin() + index); }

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
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const Particle& p : particles_) mean += p.weight * Get(p, i).mean;
  return mean;
}

Eigen::Matrix2d FastSlam2::landmark_covariance(int i) const { return JointLandmarkCovariance({i}); }

Eigen::MatrixXd FastSlam2::JointLandmarkCovariance(const std::vector<int>& landmarks) const {
  const auto k = static_cast<Eigen::Index>(landmarks.size());
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(2 * k);
  for (Eigen::Index a = 0; a < k; ++a)
    mean.segment<2>(2 * a) = landmark(landmarks[static_cast<std::size_t>(a)]);
  // Within a particle the landmarks are independent; the mixture adds the
  // spread of the means, which correlates them.
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(2 * k, 2 * k);
  Eigen::VectorXd d(2 * k);
  for (const Particle& p : particles_) {
    for (Eigen::Index a = 0; a < k; ++a) {
      const LandmarkEstimate& l = Get(p, landmarks[static_cast<std::size_t>(a)]);
      d.segment<2>(2 * a) = l.mean - mean.segment<2>(2 * a);
      C.block<2, 2>(2 * a, 2 * a) += p.weight * l.covariance;
    }
    C.noalias() += p.weight * d * d.transpose();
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
  std::vector<Eigen::VectorXd> nus;
  nus.reserve(particles_.size());
  *nu = Eigen::VectorXd::Zero(2 * m);
  *S = Eigen::MatrixXd::Zero(2 * m, 2 * m);
  Eigen::MatrixXd H_R(2 * m, 3);
  for (const Particle& p : particles_) {
    Eigen::VectorXd nu_p(2 * m);
    for (Eigen::Index a = 0; a < m; ++a) {
      const auto ua = static_cast<std::size_t>(a);
      const LandmarkEstimate& l = Get(p, landmarks[ua]);
      SlamModel::RobotJacobian H_r;
      Eigen::Matrix2d H_L;
      nu_p.segment<2>(2 * a) =
          model.MeasurementDifference(z[ua], model.Observe(p.pose, l.mean, &H_r, &H_L));
      H_R.middleRows<2>(2 * a) = H_r;
      S->block<2, 2>(2 * a, 2 * a) += p.weight * (H_L * l.covariance * H_L.transpose() + R[ua]);
    }
    S->noalias() += p.weight * H_R * p.pose_covariance * H_R.transpose();
    *nu += p.weight * nu_p;
    nus.push_back(std::move(nu_p));
  }
  for (std::size_t k = 0; k < particles_.size(); ++k) {
    const Eigen::VectorXd d = nus[k] - *nu;
    S->noalias() += particles_[k].weight * d * d.transpose();
  }
}

FastSlam2::Innovation FastSlam2::ComputeInnovation(int landmark,
                                                   const Eigen::Vector2d& z,
                                                   const Eigen::Matrix2d& R) const {
  // The joint form for one pair, in one pass without allocation (the gate
  // asks this of every (observation, landmark) pair): S = E[S_p] + E[ν νᵀ] − ν̄ ν̄ᵀ.
  const SlamModel& model = *options_.model;
  Innovation out;
  Eigen::Matrix2d second = Eigen::Matrix2d::Zero();
  out.S = R;
  for (const Particle& p : particles_) {
    const LandmarkEstimate& l = Get(p, landmark);
    SlamModel::RobotJacobian H_R;
    Eigen::Matrix2d H_L;
    const Eigen::Vector2d nu =
        model.MeasurementDifference(z, model.Observe(p.pose, l.mean, &H_R, &H_L));
    out.nu += p.weight * nu;
    second += p.weight * nu * nu.transpose();
    out.S += p.weight *
             (H_L * l.covariance * H_L.transpose() + H_R * p.pose_covariance * H_R.transpose());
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
