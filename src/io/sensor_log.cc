// Reader and writer of the sensor-log format (sensor_log.h).
#include "fullslam/io/sensor_log.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <istream>
#include <ostream>
#include <string_view>

#include "fullslam/io/atomic_file.h"
#include "fullslam/io/graph_io.h"
#include "io/input_file.h"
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

// The rules each record must follow, shared by the reader (which prefixes
// file:line) and the writer (which checks the whole log before writing a
// byte): one rule set, so that the tool never writes a log it then refuses.
// Each error names the record and the field.
std::string Field(const char* record, const char* field, double value) {
  return std::string(record) + " " + field + " " + FormatDouble(value);
}

Status Require(bool ok, const char* record, const char* field, double value, const char* what) {
  if (ok) return Status::Ok();
  return Status::InvalidArgument(Field(record, field, value) + ": expected " + what);
}

Status Finite(const char* record, const char* field, double value) {
  return Require(std::isfinite(value), record, field, value, "a finite number");
}

// Finite and >= 0 (a variance may be 0: an exact input), or > 0.
Status NonNegative(const char* record, const char* field, double value) {
  return Require(
      std::isfinite(value) && value >= 0.0, record, field, value, "a finite non-negative value");
}

Status Positive(const char* record, const char* field, double value) {
  return Require(
      std::isfinite(value) && value > 0.0, record, field, value, "a finite positive value");
}

Status FinitePose(const char* record, const Pose2& pose) {
  Status s = Finite(record, "x", pose.x());
  if (s.ok()) s = Finite(record, "y", pose.y());
  if (s.ok()) s = Finite(record, "theta", pose.theta());
  return s;
}

}  // namespace

Status ValidateStart(double time_s, const Pose2& pose) {
  Status s = Finite("START", "t", time_s);
  return s.ok() ? FinitePose("START", pose) : s;
}

Status ValidateLandmark(int id, const Eigen::Vector2d& position) {
  if (id < 0) {
    return Status::InvalidArgument("LANDMARK id " + std::to_string(id) + ": expected an id >= 0");
  }
  Status s = Finite("LANDMARK", "x", position.x());
  return s.ok() ? Finite("LANDMARK", "y", position.y()) : s;
}

Status ValidateRecord(const TruthRecord& r) {
  Status s = Finite("TRUTH", "t", r.time_s);
  return s.ok() ? FinitePose("TRUTH", r.pose) : s;
}

Status ValidateRecord(const PositionRecord& r) {
  Status s = Finite("POSITION", "t", r.time_s);
  if (s.ok()) s = Finite("POSITION", "x", r.position.x());
  if (s.ok()) s = Finite("POSITION", "y", r.position.y());
  return s;
}

Status ValidateRecord(const OdometryRecord& r) {
  Status s = Finite("ODOM", "t", r.time_s);
  if (s.ok()) s = FinitePose("ODOM", r.increment);
  if (s.ok() && !r.covariance.allFinite()) {
    return Status::InvalidArgument("ODOM covariance: expected finite entries");
  }
  // Written as its upper triangle; a negative variance is no covariance.
  if (s.ok() && !(r.covariance.diagonal().minCoeff() >= 0.0)) {
    return Status::InvalidArgument("ODOM covariance has a negative variance");
  }
  return s;
}

Status ValidateRecord(const VelocityRecord& r) {
  Status s = Finite("VEL", "t", r.time_s);
  if (s.ok()) s = Finite("VEL", "v", r.v);
  if (s.ok()) s = Finite("VEL", "omega", r.omega);
  if (s.ok()) s = NonNegative("VEL", "dt", r.dt_s);
  if (s.ok()) s = NonNegative("VEL", "var_v", r.var_v);
  if (s.ok()) s = NonNegative("VEL", "var_omega", r.var_omega);
  return s;
}

Status ValidateObservation(const Observation& obs) {
  Status s = NonNegative("OBS", "range", obs.range);
  if (s.ok()) s = Finite("OBS", "bearing", obs.bearing_rad);
  if (s.ok() && obs.true_id < kFalseDetection && obs.true_id != kUnknownId) {
    return Status::InvalidArgument("OBS id " + std::to_string(obs.true_id) +
                                   ": expected a landmark id >= 0, -1 (false detection) or "
                                   "unknown");
  }
  if (s.ok() && obs.descriptor) s = Finite("OBS", "descriptor", *obs.descriptor);
  if (s.ok() && obs.covariance) {
    const Eigen::Matrix2d& c = *obs.covariance;
    // Positive definite: both leading minors positive (and finite).
    if (!(c.allFinite() && c(0, 0) > 0.0 && c(0, 0) * c(1, 1) - c(0, 1) * c(0, 1) > 0.0)) {
      return Status::InvalidArgument("OBS covariance (" + FormatDouble(c(0, 0)) + " " +
                                     FormatDouble(c(0, 1)) + " " + FormatDouble(c(1, 1)) +
                                     ") is not positive definite");
    }
  }
  return s;
}

// The scan's own fields; its observations are checked one by one.
Status ValidateScanHeader(const ScanRecord& r) {
  Status s = Finite("SCAN", "t", r.time_s);
  if (s.ok()) s = Positive("SCAN", "var_range", r.var_range);
  if (s.ok()) s = Positive("SCAN", "var_bearing", r.var_bearing);
  return s;
}

Status ValidateRecord(const ScanRecord& r) {
  Status s = ValidateScanHeader(r);
  for (std::size_t i = 0; s.ok() && i < r.observations.size(); ++i) {
    s = ValidateObservation(r.observations[i]);
  }
  return s;
}

// The laser's own fields, without the readings.
Status ValidateLaserHeader(const LaserScanRecord& r) {
  Status s = Finite("LASER", "t", r.time_s);
  if (s.ok()) s = Finite("LASER", "angle_min", r.angle_min_rad);
  if (s.ok()) s = Positive("LASER", "angle_increment", r.angle_increment_rad);
  if (s.ok()) s = Positive("LASER", "max_range", r.max_range);
  if (s.ok()) s = Positive("LASER", "var_range", r.var_range);
  if (!s.ok()) return s;
  const std::size_t n = r.ranges.size();
  if (n > 0 && !(static_cast<double>(n - 1) * r.angle_increment_rad <= 2 * kPi + 1e-9)) {
    return Status::InvalidArgument("LASER beams span more than a full turn (" + std::to_string(n) +
                                   " beams of " + FormatDouble(r.angle_increment_rad) + " rad)");
  }
  return Status::Ok();
}

// Reading k (0-based): within [0, max_range], or +inf for no return.
Status ValidateLaserReading(const LaserScanRecord& r, std::size_t k) {
  const double range = r.ranges[k];
  if (range == std::numeric_limits<double>::infinity()) return Status::Ok();
  if (!(range >= 0.0 && range <= r.max_range)) {
    return Status::InvalidArgument("LASER reading " + std::to_string(k + 1) + " " +
                                   FormatDouble(range) + ": expected a range in [0, max_range " +
                                   FormatDouble(r.max_range) + "] (write '-' for no return)");
  }
  return Status::Ok();
}

Status ValidateRecord(const LaserScanRecord& r) {
  Status s = ValidateLaserHeader(r);
  for (std::size_t k = 0; s.ok() && k < r.ranges.size(); ++k) s = ValidateLaserReading(r, k);
  return s;
}

Status ValidateRecord(const LogRecord& record) {
  return std::visit([](const auto& r) { return ValidateRecord(r); }, record);
}

namespace {

// Times never go backwards: one rule for the reader and the writer.
Status CheckTimeOrder(double t, double* last) {
  if (t < *last) {
    return Status::InvalidArgument("time goes backwards: " + FormatDouble(t) + " s after " +
                                   FormatDouble(*last) + " s");
  }
  *last = t;
  return Status::Ok();
}

constexpr double kBeforeAnyTime = -1e300;

class LogParser {
 public:
  explicit LogParser(std::string name) : name_(std::move(name)) {}

  Status Line(std::string_view raw, std::size_t line_number);
  Result<SensorLog> Finish();

 private:
  Status Error(const std::string& what) const {
    return Status::ParseError(name_ + ":" + std::to_string(line_) + ": " + what);
  }
  // A rule's verdict (InvalidArgument, no place) as an error at this line.
  Status AtLine(const Status& s) const { return s.ok() ? s : Error(s.message()); }
  Status Count(std::size_t n, const char* layout) const {
    if (tokens_.size() == n) return Status::Ok();
    return Error(std::string(tokens_[0]) + " needs " + std::to_string(n - 1) + " values, found " +
                 std::to_string(tokens_.size() - 1) + "; expected '" + layout + "'");
  }
  Status TokenError(std::size_t i, const std::string& expected) const {
    return Error("token " + std::to_string(i + 1) + " " + internal::Quote(tokens_[i]) +
                 ": expected " + expected + " (" + std::string(tokens_[0]) + ")");
  }
  Status Number(std::size_t i, double* out) const {
    const internal::NumberError e = internal::ParseDouble(tokens_[i], out);
    if (e == internal::NumberError::kNone) return Status::Ok();
    return TokenError(i, internal::Describe(e));
  }
  Status Numbers(std::size_t first, int n, double* out) const {
    for (int k = 0; k < n; ++k) {
      Status s = Number(first + static_cast<std::size_t>(k), out + k);
      if (!s.ok()) return s;
    }
    return Status::Ok();
  }
  // A count of things on this or the next lines (LASER beams, SCAN OBS).
  Status CountToken(std::size_t i, std::size_t* out, const char* what) const {
    if (internal::ParseInteger(tokens_[i], out)) return Status::Ok();
    return TokenError(i, std::string("a count of ") + what);
  }
  Status Time(double t) { return AtLine(CheckTimeOrder(t, &last_time_)); }
  // Validates a parsed record, checks its time, and appends it.
  template <typename Record>
  Status Add(Record record) {
    Status s = AtLine(ValidateRecord(record));
    if (s.ok()) s = Time(record.time_s);
    if (s.ok()) log_.records.emplace_back(std::move(record));
    return s;
  }
  // One method per record type; each parses tokens_ (the current line).
  Status Header();
  Status Name(std::string_view raw);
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
  double last_time_ = kBeforeAnyTime;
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
  if (!s.ok()) return s;
  if (tokens_[3] == "-") {
    obs.true_id = kUnknownId;
  } else if (!internal::ParseInteger(tokens_[3], &obs.true_id) || obs.true_id < kFalseDetection) {
    return TokenError(3, "a landmark id >= 0, -1 (false detection) or '-' (unknown)");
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
    obs.covariance = covariance;
  }
  if (s = AtLine(ValidateObservation(obs)); !s.ok()) return s;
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
  if (Status s = CountToken(2, &n, "beams"); !s.ok()) return s;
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
  scan.ranges.resize(n);
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t at = 7 + k;
    if (tokens_[at] == "-") {
      scan.ranges[k] = std::numeric_limits<double>::infinity();
    } else if (s = Number(at, &scan.ranges[k]); !s.ok()) {
      return s;
    }
  }
  return Add(std::move(scan));
}

Status LogParser::Header() {
  const std::string_view tag = tokens_[0];
  if (tag != "FULLSLAM_LOG") {
    return Error("expected the header 'FULLSLAM_LOG " + std::to_string(kSensorLogVersion) +
                 "' as the first line, found " + internal::Quote(tag));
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

// The name is the rest of the raw line (it may hold blanks), trimmed. A
// carriage return inside it (not a CRLF ending) is refused, as the writer
// refuses it: the name could not be written back as one line.
Status LogParser::Name(std::string_view raw) {
  const std::size_t at = raw.find("NAME") + 4;
  std::string_view rest = raw.substr(at);
  while (!rest.empty() && internal::IsBlank(rest.front())) rest.remove_prefix(1);
  while (!rest.empty() && internal::IsBlank(rest.back())) rest.remove_suffix(1);
  if (rest.find('\r') != std::string_view::npos) return Error("NAME: a line break in the name");
  log_.name = std::string(rest);
  return Status::Ok();
}

Status LogParser::Start() {
  double v[4];
  if (!log_.records.empty()) {
    return Error("START must come before every timed record (it is the initial pose)");
  }
  if (log_.start) return Error("a second START line");
  Status s = Count(5, "START t x y theta");
  if (s.ok()) s = Numbers(1, 4, v);
  if (s.ok()) s = AtLine(ValidateStart(v[0], Pose2(v[1], v[2], v[3])));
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
  if (s.ok() && !internal::ParseInteger(tokens_[1], &id)) {
    return TokenError(1, "a landmark id >= 0");
  }
  if (s.ok()) s = Numbers(2, 2, v);
  if (s.ok()) s = AtLine(ValidateLandmark(id, Eigen::Vector2d(v[0], v[1])));
  if (s.ok() && !log_.landmarks.emplace(id, Eigen::Vector2d(v[0], v[1])).second) {
    return Error("duplicate LANDMARK id " + std::to_string(id));
  }
  return s;
}

Status LogParser::Truth() {
  double v[4];
  Status s = Count(5, "TRUTH t x y theta");
  if (s.ok()) s = Numbers(1, 4, v);
  return s.ok() ? Add(TruthRecord{v[0], Pose2(v[1], v[2], v[3])}) : s;
}

Status LogParser::Position() {
  double v[3];
  Status s = Count(4, "POSITION t x y");
  if (s.ok()) s = Numbers(1, 3, v);
  return s.ok() ? Add(PositionRecord{v[0], Eigen::Vector2d(v[1], v[2])}) : s;
}

Status LogParser::Odometry() {
  double v[10];
  Status s = Count(11, "ODOM t dx dy dtheta cxx cxy cxt cyy cyt ctt");
  if (s.ok()) s = Numbers(1, 10, v);
  if (!s.ok()) return s;
  OdometryRecord r;
  r.time_s = v[0];
  r.increment = Pose2(v[1], v[2], v[3]);
  r.covariance << v[4], v[5], v[6], v[5], v[7], v[8], v[6], v[8], v[9];
  return Add(r);
}

Status LogParser::Velocity() {
  double v[6];
  Status s = Count(7, "VEL t v omega dt var_v var_omega");
  if (s.ok()) s = Numbers(1, 6, v);
  return s.ok() ? Add(VelocityRecord{v[0], v[1], v[2], v[3], v[4], v[5]}) : s;
}

// A SCAN line opens a scan; the OBS lines it announces follow it.
Status LogParser::Scan() {
  Status s = Count(5, "SCAN t n var_range var_bearing");
  std::size_t n = 0;
  ScanRecord scan;
  if (s.ok()) s = CountToken(2, &n, "OBS lines");
  if (s.ok()) s = Number(1, &scan.time_s);
  if (s.ok()) s = Number(3, &scan.var_range);
  if (s.ok()) s = Number(4, &scan.var_bearing);
  if (!s.ok()) return s;
  // The count comes from the file: never reserve more than a scan could
  // plausibly hold (a hostile count must not allocate gigabytes).
  scan.observations.reserve(std::min<std::size_t>(n, 4096));
  if (s = Add(std::move(scan)); !s.ok()) return s;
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
                   ", found " + internal::Quote(tag));
    }
    return Observation();
  }
  if (tag == "NAME") return Name(raw);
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
      "unknown record type " + internal::Quote(tag) +
      "; expected one of NAME, START, LANDMARK, TRUTH, POSITION, ODOM, VEL, SCAN, OBS, LASER");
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
    if (++n == 1) internal::SkipByteOrderMark(&line);
    Status s = parser.Line(line, n);
    if (!s.ok()) return s;
  }
  if (in.bad()) return Status::IoError(name + ": read failed");
  return parser.Finish();
}

Result<SensorLog> ReadSensorLogFile(const std::string& path) {
  std::ifstream in;
  if (Status s = internal::OpenInput(path, &in); !s.ok()) return s;
  return ReadSensorLog(in, path);
}

Status ValidateSensorLog(const SensorLog& log) {
  if (log.name.find_first_of("\r\n") != std::string::npos) {
    return Status::InvalidArgument("NAME: a line break in the name");
  }
  double last = kBeforeAnyTime;
  if (log.start) {
    const double t = log.start_time_s.value_or(0.0);
    if (Status s = ValidateStart(t, *log.start); !s.ok()) return s;
    last = t;
  }
  for (const auto& [id, p] : log.landmarks) {
    if (Status s = ValidateLandmark(id, p); !s.ok()) return s;
  }
  for (std::size_t i = 0; i < log.records.size(); ++i) {
    Status s = ValidateRecord(log.records[i]);
    if (s.ok()) s = CheckTimeOrder(RecordTime(log.records[i]), &last);
    if (!s.ok()) {
      return Status::InvalidArgument("record " + std::to_string(i + 1) + ": " + s.message());
    }
  }
  return Status::Ok();
}

Status WriteSensorLog(const SensorLog& log, std::ostream& out) {
  // Checked before the first byte: a log the reader would refuse is never
  // written (simulate --speed 1e308 once wrote TRUTH inf).
  if (Status s = ValidateSensorLog(log); !s.ok()) return s;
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
  // Validated before the temporary file exists, so a refused log leaves nothing behind.
  if (Status s = ValidateSensorLog(log); !s.ok()) {
    return Status::InvalidArgument("writing '" + path + "': " + s.message());
  }
  AtomicFile file;
  Status s = file.Open(path);
  if (!s.ok()) return s;
  s = WriteSensorLog(log, file.stream());
  if (!s.ok()) return Status::IoError("writing '" + path + "': " + s.message());
  return file.Commit();
}

}  // namespace fullslam
