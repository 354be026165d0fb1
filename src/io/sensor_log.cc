// Reader and writer of the sensor-log format (sensor_log.h).
#include "fullslam/io/sensor_log.h"

#include <algorithm>
#include <fstream>
#include <istream>
#include <ostream>
#include <string_view>

#include "fullslam/io/atomic_file.h"
#include "fullslam/io/graph_io.h"
#include "io/text_parsing.h"

namespace fullslam {

double RecordTime(const LogRecord& record) {
  return std::visit([](const auto& r) { return r.time_s; }, record);
}

std::size_t SensorLog::NumScans() const {
  std::size_t n = 0;
  for (const auto& r : records) n += std::holds_alternative<ScanRecord>(r) ? 1 : 0;
  return n;
}

std::size_t SensorLog::NumLaserScans() const {
  std::size_t n = 0;
  for (const auto& r : records) n += std::holds_alternative<LaserScanRecord>(r) ? 1 : 0;
  return n;
}

Eigen::Matrix2d ScanRecord::Covariance(std::size_t i) const {
  const Observation& obs = observations[i];
  if (obs.covariance) return *obs.covariance;
  return Eigen::Vector2d(var_range, var_bearing).asDiagonal();
}

std::size_t SensorLog::NumObservations() const {
  std::size_t n = 0;
  for (const auto& r : records) {
    if (const auto* scan = std::get_if<ScanRecord>(&r)) n += scan->observations.size();
  }
  return n;
}

std::size_t SensorLog::NumMotions() const {
  std::size_t n = 0;
  for (const auto& r : records) {
    n += std::holds_alternative<OdometryRecord>(r) || std::holds_alternative<VelocityRecord>(r);
  }
  return n;
}

namespace {

class LogParser {
 public:
  explicit LogParser(std::string name) : name_(std::move(name)) {}

  Status Line(std::string_view raw, std::size_t line_number);
  Result<SensorLog> Finish();

 private:
  Status Error(const std::string& what) const {
    return Status::ParseError(name_ + ":" + std::to_string(line_) + ": " + what);
  }
  Status Count(std::size_t n, const char* layout) const {
    if (tokens_.size() == n) return Status::Ok();
    return Error(std::string(tokens_[0]) + " needs " + std::to_string(n - 1) + " values, found " +
                 std::to_string(tokens_.size() - 1) + "; expected '" + layout + "'");
  }
  Status Number(std::size_t i, double* out) const {
    const internal::NumberError e = internal::ParseDouble(tokens_[i], out);
    if (e == internal::NumberError::kNone) return Status::Ok();
    return Error("token " + std::to_string(i + 1) + " '" + std::string(tokens_[i]) +
                 "': expected " + internal::Describe(e) + " (" + std::string(tokens_[0]) + ")");
  }
  Status Numbers(std::size_t first, int n, double* out) const {
    for (int k = 0; k < n; ++k) {
      Status s = Number(first + static_cast<std::size_t>(k), out + k);
      if (!s.ok()) return s;
    }
    return Status::Ok();
  }
  Status NonNegative(std::size_t i, double value) const {
    if (value >= 0.0) return Status::Ok();
    return Error("token " + std::to_string(i + 1) + " '" + std::string(tokens_[i]) +
                 "': expected a non-negative value (" + std::string(tokens_[0]) + ")");
  }
  Status Time(double t) {
    if (t < last_time_) {
      return Error("time goes backwards: " + FormatDouble(t) + " s after " +
                   FormatDouble(last_time_) + " s");
    }
    last_time_ = t;
    return Status::Ok();
  }
  // One method per record type; each parses tokens_ (the current line).
  Status Header();
  void Name(std::string_view raw);
  Status Start();
  Status Landmark();
  Status Truth();
  Status Position();
  Status Odometry();
  Status Velocity();
  Status Scan();
  Status Observation();
  Status LaserScan();

  std::string name_;
  std::size_t line_ = 0;
  std::vector<std::string_view> tokens_;
  SensorLog log_;
  bool header_ = false;
  double last_time_ = -1e300;
  std::size_t pending_observations_ = 0;  // OBS lines still due for the last SCAN.
  std::size_t scan_line_ = 0;
};

Status LogParser::Observation() {
  if (tokens_.size() != 4 && tokens_.size() != 5 && tokens_.size() != 8) {
    return Error("OBS needs 3, 4 or 7 values, found " + std::to_string(tokens_.size() - 1) +
                 "; expected 'OBS range bearing id [descriptor]' or 'OBS range bearing id "
                 "descriptor|- c_rr c_rb c_bb'");
  }
  fullslam::Observation obs;
  Status s = Number(1, &obs.range);
  if (s.ok()) s = Number(2, &obs.bearing_rad);
  if (s.ok()) s = NonNegative(1, obs.range);
  if (!s.ok()) return s;
  if (tokens_[3] == "-") {
    obs.true_id = kUnknownId;
  } else if (!internal::ParseInteger(tokens_[3], &obs.true_id) || obs.true_id < kFalseDetection) {
    return Error("token 4 '" + std::string(tokens_[3]) +
                 "': expected a landmark id >= 0, -1 (false detection) or '-' (unknown) (OBS)");
  }
  if (tokens_.size() >= 5 && !(tokens_.size() == 8 && tokens_[4] == "-")) {
    double d = 0;
    s = Number(4, &d);
    if (!s.ok()) return s;
    obs.descriptor = d;
  }
  if (tokens_.size() == 8) {
    double c[3];
    s = Numbers(5, 3, c);
    if (!s.ok()) return s;
    Eigen::Matrix2d covariance;
    covariance << c[0], c[1], c[1], c[2];
    // Positive definite: both leading minors positive.
    if (!(c[0] > 0.0 && c[0] * c[2] - c[1] * c[1] > 0.0)) {
      return Error("OBS covariance (" + std::string(tokens_[5]) + " " + std::string(tokens_[6]) +
                   " " + std::string(tokens_[7]) + ") is not positive definite");
    }
    obs.covariance = covariance;
  }
  std::get<ScanRecord>(log_.records.back()).observations.push_back(obs);
  --pending_observations_;
  return Status::Ok();
}

Status LogParser::LaserScan() {
  constexpr const char* kLayout =
      "LASER t n angle_min angle_increment max_range var_range r1 ... rn";
  if (tokens_.size() < 7) {
    return Error("LASER needs at least 6 values, found " + std::to_string(tokens_.size() - 1) +
                 "; expected '" + kLayout + "'");
  }
  std::size_t n = 0;
  if (!internal::ParseInteger(tokens_[2], &n)) {
    return Error("token 3 '" + std::string(tokens_[2]) + "': expected a count of beams (LASER)");
  }
  if (tokens_.size() - 7 != n) {
    return Error("LASER announces " + std::to_string(n) + " readings, found " +
                 std::to_string(tokens_.size() - 7) + "; expected '" + kLayout + "'");
  }
  LaserScanRecord scan;
  Status s = Number(1, &scan.time_s);
  if (s.ok()) s = Number(3, &scan.angle_min_rad);
  if (s.ok()) s = Number(4, &scan.angle_increment_rad);
  if (s.ok()) s = Number(5, &scan.max_range);
  if (s.ok()) s = Number(6, &scan.var_range);
  if (!s.ok()) return s;
  if (!(scan.angle_increment_rad > 0.0 && scan.max_range > 0.0 && scan.var_range > 0.0)) {
    return Error("LASER angle_increment, max_range and var_range must be positive");
  }
  if (n > 0 && !(static_cast<double>(n - 1) * scan.angle_increment_rad <= 2 * kPi + 1e-9)) {
    return Error("LASER beams span more than a full turn (" + std::to_string(n) + " beams of " +
                 std::string(tokens_[4]) + " rad)");
  }
  scan.ranges.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t at = 7 + k;
    if (tokens_[at] == "-") {
      scan.ranges[k] = std::numeric_limits<double>::infinity();
      continue;
    }
    s = Number(at, &scan.ranges[k]);
    if (s.ok()) s = NonNegative(at, scan.ranges[k]);
    if (!s.ok()) return s;
    if (scan.ranges[k] > scan.max_range) {
      return Error("token " + std::to_string(at + 1) + " '" + std::string(tokens_[at]) +
                   "': a reading beyond max_range " + std::string(tokens_[5]) +
                   " (write '-' for no return) (LASER)");
    }
  }
  s = Time(scan.time_s);
  if (!s.ok()) return s;
  log_.records.emplace_back(std::move(scan));
  return Status::Ok();
}

Status LogParser::Header() {
  const std::string_view tag = tokens_[0];
  if (tag != "FULLSLAM_LOG") {
    return Error("expected the header 'FULLSLAM_LOG " + std::to_string(kSensorLogVersion) +
                 "' as the first line, found '" + std::string(tag) + "'");
  }
  int version = 0;
  if (tokens_.size() != 2 || !internal::ParseInteger(tokens_[1], &version) ||
      version != kSensorLogVersion) {
    return Error("unsupported log version; expected 'FULLSLAM_LOG " +
                 std::to_string(kSensorLogVersion) + "'");
  }
  header_ = true;
  return Status::Ok();
}

// The name is the rest of the raw line (it may hold blanks), trimmed.
void LogParser::Name(std::string_view raw) {
  const std::size_t at = raw.find("NAME") + 4;
  std::string_view rest = raw.substr(at);
  while (!rest.empty() && internal::IsBlank(rest.front())) rest.remove_prefix(1);
  while (!rest.empty() && internal::IsBlank(rest.back())) rest.remove_suffix(1);
  log_.name = std::string(rest);
}

Status LogParser::Start() {
  double v[4];
  if (!log_.records.empty()) {
    return Error("START must come before every timed record (it is the initial pose)");
  }
  if (log_.start) return Error("a second START line");
  Status s = Count(5, "START t x y theta");
  if (s.ok()) s = Numbers(1, 4, v);
  if (s.ok()) s = Time(v[0]);
  if (s.ok()) {
    log_.start = Pose2(v[1], v[2], v[3]);
    log_.start_time_s = v[0];
  }
  return s;
}

Status LogParser::Landmark() {
  int id = 0;
  double v[2];
  Status s = Count(4, "LANDMARK id x y");
  if (s.ok() && (!internal::ParseInteger(tokens_[1], &id) || id < 0)) {
    return Error("token 2 '" + std::string(tokens_[1]) + "': expected a landmark id >= 0");
  }
  if (s.ok()) s = Numbers(2, 2, v);
  if (s.ok() && !log_.landmarks.emplace(id, Eigen::Vector2d(v[0], v[1])).second) {
    return Error("duplicate LANDMARK id " + std::to_string(id));
  }
  return s;
}

Status LogParser::Truth() {
  double v[4];
  Status s = Count(5, "TRUTH t x y theta");
  if (s.ok()) s = Numbers(1, 4, v);
  if (s.ok()) s = Time(v[0]);
  if (s.ok()) log_.records.emplace_back(TruthRecord{v[0], Pose2(v[1], v[2], v[3])});
  return s;
}

Status LogParser::Position() {
  double v[3];
  Status s = Count(4, "POSITION t x y");
  if (s.ok()) s = Numbers(1, 3, v);
  if (s.ok()) s = Time(v[0]);
  if (s.ok()) log_.records.emplace_back(PositionRecord{v[0], Eigen::Vector2d(v[1], v[2])});
  return s;
}

Status LogParser::Odometry() {
  double v[10];
  Status s = Count(11, "ODOM t dx dy dtheta cxx cxy cxt cyy cyt ctt");
  if (s.ok()) s = Numbers(1, 10, v);
  if (s.ok()) s = Time(v[0]);
  if (!s.ok()) return s;
  OdometryRecord r;
  r.time_s = v[0];
  r.increment = Pose2(v[1], v[2], v[3]);
  r.covariance << v[4], v[5], v[6], v[5], v[7], v[8], v[6], v[8], v[9];
  if (!(r.covariance.diagonal().minCoeff() >= 0.0)) {
    return Error("ODOM covariance has a negative variance");
  }
  log_.records.emplace_back(r);
  return Status::Ok();
}

Status LogParser::Velocity() {
  double v[6];
  Status s = Count(7, "VEL t v omega dt var_v var_omega");
  if (s.ok()) s = Numbers(1, 6, v);
  if (s.ok()) s = NonNegative(4, v[3]);
  if (s.ok()) s = NonNegative(5, v[4]);
  if (s.ok()) s = NonNegative(6, v[5]);
  if (s.ok()) s = Time(v[0]);
  if (s.ok()) log_.records.emplace_back(VelocityRecord{v[0], v[1], v[2], v[3], v[4], v[5]});
  return s;
}

// A SCAN line opens a scan; the OBS lines it announces follow it.
Status LogParser::Scan() {
  double v[4];
  Status s = Count(5, "SCAN t n var_range var_bearing");
  std::size_t n = 0;
  if (s.ok() && !internal::ParseInteger(tokens_[2], &n)) {
    return Error("token 3 '" + std::string(tokens_[2]) + "': expected a count of OBS lines");
  }
  if (s.ok()) s = Number(1, &v[0]);
  if (s.ok()) s = Number(3, &v[2]);
  if (s.ok()) s = Number(4, &v[3]);
  if (s.ok() && !(v[2] > 0.0 && v[3] > 0.0)) {
    return Error("SCAN variances must be positive");
  }
  if (s.ok()) s = Time(v[0]);
  if (!s.ok()) return s;
  ScanRecord scan;
  scan.time_s = v[0];
  scan.var_range = v[2];
  scan.var_bearing = v[3];
  // The count comes from the file: never reserve more than a scan could
  // plausibly hold (a hostile count must not allocate gigabytes).
  scan.observations.reserve(std::min<std::size_t>(n, 4096));
  log_.records.emplace_back(std::move(scan));
  pending_observations_ = n;
  scan_line_ = line_;
  return Status::Ok();
}

Status LogParser::Line(std::string_view raw, std::size_t line_number) {
  line_ = line_number;
  internal::Tokenize(raw, &tokens_);
  if (tokens_.empty() || tokens_[0][0] == '#') return Status::Ok();
  if (!header_) return Header();
  const std::string_view tag = tokens_[0];
  // A SCAN's OBS lines come right after it, before any other record.
  if (pending_observations_ > 0) {
    if (tag != "OBS") {
      return Error("expected " + std::to_string(pending_observations_) +
                   " more OBS lines for the SCAN on line " + std::to_string(scan_line_) +
                   ", found '" + std::string(tag) + "'");
    }
    return Observation();
  }
  if (tag == "NAME") {
    Name(raw);
    return Status::Ok();
  }
  if (tag == "START") return Start();
  if (tag == "LANDMARK") return Landmark();
  if (tag == "TRUTH") return Truth();
  if (tag == "POSITION") return Position();
  if (tag == "ODOM") return Odometry();
  if (tag == "VEL") return Velocity();
  if (tag == "SCAN") return Scan();
  if (tag == "LASER") return LaserScan();
  if (tag == "OBS") return Error("OBS outside a SCAN (or more OBS lines than the SCAN's count)");
  return Error(
      "unknown record type '" + std::string(tag) +
      "'; expected one of NAME, START, LANDMARK, TRUTH, POSITION, ODOM, VEL, SCAN, OBS, LASER");
}

Result<SensorLog> LogParser::Finish() {
  if (!header_) return Status::ParseError(name_ + ": empty log; expected 'FULLSLAM_LOG 1'");
  if (pending_observations_ > 0) {
    return Status::ParseError(name_ + ":" + std::to_string(line_) + ": the SCAN on line " +
                              std::to_string(scan_line_) + " is missing " +
                              std::to_string(pending_observations_) + " OBS lines");
  }
  return std::move(log_);
}

void WriteNumbers(std::ostream& out, std::initializer_list<double> values) {
  for (double v : values) out << ' ' << FormatDouble(v);
}

}  // namespace

Result<SensorLog> ReadSensorLog(std::istream& in, const std::string& name) {
  LogParser parser(name);
  std::string line;
  std::size_t n = 0;
  while (std::getline(in, line)) {
    Status s = parser.Line(line, ++n);
    if (!s.ok()) return s;
  }
  if (in.bad()) return Status::IoError(name + ": read failed");
  return parser.Finish();
}

Result<SensorLog> ReadSensorLogFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::IoError("cannot open '" + path + "' for reading");
  return ReadSensorLog(in, path);
}

Status WriteSensorLog(const SensorLog& log, std::ostream& out) {
  out << "FULLSLAM_LOG " << kSensorLogVersion << '\n';
  if (!log.name.empty()) out << "NAME " << log.name << '\n';
  if (log.start) {
    out << "START";
    WriteNumbers(
        out, {log.start_time_s.value_or(0.0), log.start->x(), log.start->y(), log.start->theta()});
    out << '\n';
  }
  for (const auto& [id, p] : log.landmarks) {
    out << "LANDMARK " << id;
    WriteNumbers(out, {p.x(), p.y()});
    out << '\n';
  }
  for (const auto& record : log.records) {
    if (const auto* o = std::get_if<OdometryRecord>(&record)) {
      const Eigen::Matrix3d& c = o->covariance;
      out << "ODOM";
      WriteNumbers(out,
                   {o->time_s,
                    o->increment.x(),
                    o->increment.y(),
                    o->increment.theta(),
                    c(0, 0),
                    c(0, 1),
                    c(0, 2),
                    c(1, 1),
                    c(1, 2),
                    c(2, 2)});
    } else if (const auto* v = std::get_if<VelocityRecord>(&record)) {
      out << "VEL";
      WriteNumbers(out, {v->time_s, v->v, v->omega, v->dt_s, v->var_v, v->var_omega});
    } else if (const auto* t = std::get_if<TruthRecord>(&record)) {
      out << "TRUTH";
      WriteNumbers(out, {t->time_s, t->pose.x(), t->pose.y(), t->pose.theta()});
    } else if (const auto* p = std::get_if<PositionRecord>(&record)) {
      out << "POSITION";
      WriteNumbers(out, {p->time_s, p->position.x(), p->position.y()});
    } else if (const auto* scan = std::get_if<ScanRecord>(&record)) {
      out << "SCAN " << FormatDouble(scan->time_s) << ' ' << scan->observations.size();
      WriteNumbers(out, {scan->var_range, scan->var_bearing});
      for (const auto& obs : scan->observations) {
        out << "\nOBS";
        WriteNumbers(out, {obs.range, obs.bearing_rad});
        if (obs.true_id == kUnknownId) {
          out << " -";
        } else {
          out << ' ' << obs.true_id;
        }
        if (obs.covariance) {
          if (obs.descriptor) {
            WriteNumbers(out, {*obs.descriptor});
          } else {
            out << " -";
          }
          const Eigen::Matrix2d& c = *obs.covariance;
          WriteNumbers(out, {c(0, 0), c(0, 1), c(1, 1)});
        } else if (obs.descriptor) {
          WriteNumbers(out, {*obs.descriptor});
        }
      }
    } else if (const auto* laser = std::get_if<LaserScanRecord>(&record)) {
      out << "LASER " << FormatDouble(laser->time_s) << ' ' << laser->ranges.size();
      WriteNumbers(
          out,
          {laser->angle_min_rad, laser->angle_increment_rad, laser->max_range, laser->var_range});
      for (double r : laser->ranges) {
        if (LaserScanRecord::IsReturn(r)) {
          WriteNumbers(out, {r});
        } else {
          out << " -";
        }
      }
    }
    out << '\n';
  }
  if (!out) return Status::IoError("write failed");
  return Status::Ok();
}

Status WriteSensorLogFile(const SensorLog& log, const std::string& path) {
  AtomicFile file;
  Status s = file.Open(path);
  if (!s.ok()) return s;
  s = WriteSensorLog(log, file.stream());
  if (!s.ok()) return Status::IoError("writing '" + path + "': " + s.message());
  return file.Commit();
}

}  // namespace fullslam
