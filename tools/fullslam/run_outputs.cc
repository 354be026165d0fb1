#include "fullslam/run_outputs.h"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <variant>

#include "fullslam/cli.h"
#include "fullslam/eval/association_score.h"
#include "fullslam/eval/trajectory_file.h"
#include "fullslam/io/graph_io.h"

namespace fullslam::tools {

void AddFrontEndFlags(CLI::App* cmd, FrontEndArgs* args) {
  cmd->add_option("--association", args->association, "Data association")
      ->check(OneOf({"known", "nn", "jcbb"}))
      ->capture_default_str();
  cmd->add_flag("--fej,!--no-fej",
                args->fej,
                "First-Estimates Jacobians in the EKF (default on; --no-fej: off)");
  cmd->add_option("--gate", args->gate, "Association gate probability (chi-square)")
      ->check(Probability())
      ->capture_default_str();
  cmd->add_option("--new-gate",
                  args->new_gate,
                  "A new landmark only beyond this chi-square probability of every landmark")
      ->check(Probability())
      ->capture_default_str();
  cmd->add_option("--unmapped-density",
                  args->unmapped_density,
                  "Landmarks per m^2 not in the map, for the association's support test "
                  "(0 turns it off)")
      ->check(AtLeast(0))
      ->capture_default_str();
  cmd->add_flag("--mutual-exclusion,!--no-mutual-exclusion",
                args->mutual_exclusion,
                "An observation left unpaired whose every landmark inside the new-landmark gate "
                "was taken by another observation of its scan is a new landmark, not ambiguous "
                "(one scan sees a landmark once)");
  cmd->add_option("--confirm", args->confirm, "Sightings that confirm a tentative landmark")
      ->check(Integer(1, 1000))
      ->capture_default_str();
  // Checked by ApplyFrontEndArgs, whose error lists the valid names.
  cmd->add_option("--estimator", args->estimator, "Online filter: " + EstimatorNames())
      ->capture_default_str();
  cmd->add_option("--particles", args->particles, "FastSLAM 2.0 particles")
      ->check(Integer(1, 1000000))
      ->capture_default_str();
  cmd->add_option("--particle-seed", args->particle_seed, "FastSLAM 2.0 random seed")
      ->check(Integer(0, 1e18))
      ->capture_default_str();
  cmd->add_option(
         "--seif-active", args->seif_active, "SEIF active landmarks (0: no sparsification)")
      ->check(Integer(0, 100000))
      ->capture_default_str();
  cmd->add_flag("--particle-association",
                args->particle_association,
                "FastSLAM 2.0: each particle associates each observation itself (the paper's "
                "unknown data association) instead of NN/JCBB on the mixture; not with "
                "--association known");
}

Status ApplyFrontEndArgs(const FrontEndArgs& args, EkfFrontEnd::Options* options) {
  auto method = AssociationMethodFromString(args.association);
  if (!method.ok()) return method.status();
  options->association = *method;
  auto kind = EstimatorKindFromString(args.estimator);
  if (!kind.ok()) return Status(kind.status().code(), "--estimator: " + kind.status().message());
  options->estimator.kind = *kind;
  options->estimator.ekf.fej = args.fej;
  options->estimator.fastslam2.particles = args.particles;
  options->estimator.fastslam2.seed = args.particle_seed;
  options->estimator.seif.max_active_landmarks = args.seif_active;
  if (args.particle_association &&
      (*kind != EstimatorKind::kFastSlam2 || *method == AssociationMethod::kKnown)) {
    return Status::InvalidArgument(
        "--particle-association: needs --estimator fastslam2 and an association other than "
        "known (got --estimator " +
        args.estimator + ", --association " + args.association + ")");
  }
  options->estimator.fastslam2.per_particle_association = args.particle_association;
  if (args.mutual_exclusion &&
      (*method == AssociationMethod::kKnown || args.particle_association)) {
    return Status::InvalidArgument(
        "--mutual-exclusion: is a rule of nn and jcbb; --association known and "
        "--particle-association decide otherwise");
  }
  options->estimator.fastslam2.new_landmark_probability = args.new_gate;
  options->estimator.fastslam2.unmapped_density = args.unmapped_density;
  options->gates.gate_probability = args.gate;
  options->gates.new_landmark_probability = args.new_gate;
  options->gates.unmapped_density = args.unmapped_density;
  options->gates.mutual_exclusion = args.mutual_exclusion;
  options->confirm_sightings = args.confirm;
  return Status::Ok();
}

OutputFolder::~OutputFolder() {
  files_.clear();  // Discards what was not committed.
  // rmdir removes only an empty folder: never anything a user put there.
  if (created_ && !committed_) ::rmdir(dir_.c_str());
}

Status OutputFolder::Create(const std::string& dir) {
  dir_ = dir;
  struct stat st {};
  if (::stat(dir.c_str(), &st) == 0) {
    if (S_ISDIR(st.st_mode)) return Status::Ok();
    return Status::IoError("-o '" + dir + "' is not a folder");
  }
  if (::mkdir(dir.c_str(), 0755) != 0) {
    return Status::IoError("cannot create the output folder '" + dir +
                           "': " + std::strerror(errno));
  }
  created_ = true;
  return Status::Ok();
}

Result<std::ostream*> OutputFolder::Open(const std::string& name) {
  files_.emplace_back();
  if (Status s = files_.back().Open(dir_ + "/" + name); !s.ok()) {
    return Status(s.code(), "-o: " + s.message());
  }
  return static_cast<std::ostream*>(&files_.back().stream());
}

Status OutputFolder::Commit() {
  for (AtomicFile& f : files_) {
    if (Status s = f.Commit(); !s.ok()) return s;
  }
  files_.clear();
  committed_ = true;
  return Status::Ok();
}

TimedPose ToTimedPose(double time_s, const Pose2& pose) {
  return TimedPose2d(time_s, pose.x(), pose.y(), pose.theta());
}

std::vector<TimedPose> ReferencePoses(const SensorLog& log) {
  std::vector<TimedPose> truth, positions;
  for (const auto& r : log.records) {
    if (const auto* t = std::get_if<TruthRecord>(&r)) {
      truth.push_back(ToTimedPose(t->time_s, t->pose));
    } else if (const auto* g = std::get_if<PositionRecord>(&r)) {
      TimedPose p;  // A position without heading: the identity rotation.
      p.time_s = g->time_s;
      p.translation = Eigen::Vector3d(g->position.x(), g->position.y(), 0);
      positions.push_back(p);
    }
  }
  // The reference AteAgainstLog scores against: TRUTH where the log has it.
  return truth.empty() ? positions : truth;
}

Status CheckHasObservations(const SensorLog& log, const std::string& path) {
  if (log.NumLaserScans() == 0 || log.NumScans() > 0) return Status::Ok();
  return Status::InvalidArgument(path + ": " + std::to_string(log.NumLaserScans()) +
                                 " raw LASER scans and no observations; extract landmarks "
                                 "first: fullslam extract " +
                                 path + " --method spike|trees|lines -o OBS.log");
}

Status WriteTruth(const SensorLog& log, OutputFolder* out) {
  const std::vector<TimedPose> truth = ReferencePoses(log);
  if (!truth.empty()) {
    auto file = out->Open("truth.tum");
    if (!file.ok()) return file.status();
    const bool poses = std::any_of(log.records.begin(), log.records.end(), [](const auto& r) {
      return std::holds_alternative<TruthRecord>(r);
    });
    *file.value() << "# timestamp tx ty tz qx qy qz qw ("
                  << (poses ? "TRUTH poses" : "POSITION records: no heading") << ")\n";
    WriteTum(truth, *file.value());
  }
  if (!log.landmarks.empty()) {
    auto file = out->Open("truth_landmarks.txt");
    if (!file.ok()) return file.status();
    std::ostream& o = *file.value();
    o << "# id x y (truth)\n";
    for (const auto& [id, p] : log.landmarks) {
      o << id << ' ' << FormatDouble(p.x()) << ' ' << FormatDouble(p.y()) << '\n';
    }
  }
  return Status::Ok();
}

void WriteEkfMap(const EkfFrontEnd& frontend, std::ostream& map) {
  map << "# id x y cov_xx cov_xy cov_yy confirmed true_id\n";
  for (std::size_t k = 0; k < frontend.landmarks().size(); ++k) {
    const auto& l = frontend.landmarks()[k];
    const Eigen::Vector2d p = frontend.ekf().landmark(static_cast<int>(k));
    const Eigen::Matrix2d c = frontend.ekf().landmark_covariance(static_cast<int>(k));
    map << l.id << ' ' << FormatDouble(p.x()) << ' ' << FormatDouble(p.y()) << ' '
        << FormatDouble(c(0, 0)) << ' ' << FormatDouble(c(0, 1)) << ' ' << FormatDouble(c(1, 1))
        << ' ' << (l.confirmed ? 1 : 0) << ' ' << l.true_id << '\n';
  }
}

void WriteNeesSeries(const RunMetrics& metrics, std::ostream& series) {
  series << "time_s,nees_pose\n";
  for (const auto& [t, nees] : metrics.nees_pose) {
    series << FormatDouble(t) << ',' << FormatDouble(nees) << '\n';
  }
}

nlohmann::json Maybe(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json();
}

nlohmann::json EkfSummary(const EkfFrontEnd& frontend, const RunMetrics& metrics) {
  nlohmann::json j;
  j["ate_rmse"] = metrics.ate ? nlohmann::json(metrics.ate->rmse) : nlohmann::json();
  j["ate_reference"] = metrics.ate_reference;
  if (metrics.ate) j["ate"] = nlohmann::json::parse(metrics.ate->ToJson());
  j["landmarks"] = frontend.num_confirmed();
  j["landmarks_tentative"] =
      static_cast<int>(frontend.landmarks().size()) - frontend.num_confirmed();
  j["nees_pose_mean"] = Maybe(metrics.nees_pose_mean);
  j["nees_landmark_mean"] = Maybe(metrics.nees_landmark_mean);
  j["nis_mean"] = Maybe(metrics.nis_mean);
  // Where the observations ended (association_score.h), the definition the
  // graph's decisions are scored with too; and the figures at decision time.
  const auto score = ScoreAssociation(FrontEndAssignments(frontend));
  j["precision"] =
      score && score->assigned > 0 ? nlohmann::json(score->precision) : nlohmann::json();
  j["recall"] = score && score->of_true > 0 ? nlohmann::json(score->recall) : nlohmann::json();
  j["association"] = score ? nlohmann::json::parse(score->ToJson()) : nlohmann::json();
  j["decision_precision"] = Maybe(metrics.precision);
  j["decision_recall"] = Maybe(metrics.recall);
  j["associations"] = metrics.associations;
  j["ambiguous_dropped"] = metrics.ambiguous;
  j["scans"] = frontend.scans().size();
  j["jcbb_budget_exhausted_scans"] = frontend.jcbb_budget_exhaustions();
  j["unsupported_pairings_dropped"] = frontend.unsupported_pairings();
  j["new_by_exclusion"] = frontend.new_by_exclusion();
  return j;
}

}  // namespace fullslam::tools
