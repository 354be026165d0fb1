#include "fullslam/io/dataset_import.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <functional>
#include <istream>
#include <map>

#include <zlib.h>

#include "fullslam/io/graph_io.h"
#include "io/input_file.h"
#include "io/text_parsing.h"

namespace fullslam {
namespace {

struct Table {
  std::string path;
  std::vector<std::vector<double>> rows;
  std::vector<std::size_t> lines;  // Source line of each row.
};

// Column `col` of row `row` as an int id (barcodes, subjects, landmarks):
// the tables are read as doubles, and a cast would truncate 6.5 to 6 and
// make 1e10 undefined, so anything but a whole number in int's range is an
// error naming file, line and column.
Status IdColumn(const Table& t, std::size_t row, std::size_t col, int* out) {
  const double value = t.rows[row][col];
  if (internal::WholeNumberIn(value, out)) return Status::Ok();
  return Status::ParseError(t.path + ":" + std::to_string(t.lines[row]) + ": column " +
                            std::to_string(col + 1) + " " + FormatDouble(value) +
                            ": expected an integer id");
}

// Every import ends here: the log must pass the same rules as the log
// reader and writer (sensor_log.h), so that an import never hands on (or
// writes) a log the tool then refuses: e.g. CARMEN poses near 1e308 make
// non-finite increments.
Result<SensorLog> Checked(SensorLog log, const std::string& source) {
  if (Status s = ValidateSensorLog(log); !s.ok()) {
    return Status::ParseError(source +
                              ": the imported log breaks the sensor-log rules: " + s.message());
  }
  return log;
}

// A whitespace-separated numeric table: '#' lines and blank lines skipped,
// CR line endings and trailing blanks accepted, at least `columns` numbers
// per row (extra columns kept).
Result<Table> ReadTable(const std::string& path, std::size_t columns) {
  std::ifstream in;
  if (Status s = internal::OpenInput(path, &in); !s.ok()) return s;
  Table table;
  table.path = path;
  std::string line;
  std::vector<std::string_view> tokens;
  std::size_t n = 0;
  while (std::getline(in, line)) {
    if (++n == 1) internal::SkipByteOrderMark(&line);
    internal::Tokenize(line, &tokens);
    if (tokens.empty() || tokens[0][0] == '#' || tokens[0][0] == '%') continue;
    if (tokens.size() < columns) {
      return Status::ParseError(path + ":" + std::to_string(n) + ": expected " +
                                std::to_string(columns) + " columns, found " +
                                std::to_string(tokens.size()));
    }
    std::vector<double> row(tokens.size());
    for (std::size_t k = 0; k < tokens.size(); ++k) {
      const internal::NumberError e = internal::ParseDouble(tokens[k], &row[k]);
      if (e != internal::NumberError::kNone) {
        return Status::ParseError(path + ":" + std::to_string(n) + ": column " +
                                  std::to_string(k + 1) + " " + internal::Quote(tokens[k]) +
                                  ": expected " + internal::Describe(e));
      }
    }
    table.rows.push_back(std::move(row));
    table.lines.push_back(n);
  }
  if (in.bad()) return Status::IoError(path + ": read failed after line " + std::to_string(n));
  if (table.rows.empty()) return Status::ParseError(path + ": no data rows");
  return table;
}

Status CheckTimeOrder(const Table& t, const std::string& path) {
  for (std::size_t i = 1; i < t.rows.size(); ++i) {
    if (t.rows[i][0] < t.rows[i - 1][0]) {
      return Status::ParseError(path + ":" + std::to_string(t.lines[i]) + ": time goes backwards");
    }
  }
  return Status::Ok();
}

// Rows with one time stamp (column 0) form a group: its time and its rows
// [begin, end).
void GroupByTime(const Table& t,
                 std::vector<double>* times,
                 std::vector<std::pair<std::size_t, std::size_t>>* rows) {
  for (std::size_t i = 0; i < t.rows.size();) {
    std::size_t j = i;
    while (j < t.rows.size() && t.rows[j][0] == t.rows[i][0]) ++j;
    times->push_back(t.rows[i][0]);
    rows->emplace_back(i, j);
    i = j;
  }
}

std::vector<double> Times(const Table& t) {
  std::vector<double> times;
  times.reserve(t.rows.size());
  for (const auto& r : t.rows) times.push_back(r[0]);
  return times;
}

// Merges commands (each holding from its time to the next) with scans:
// emits motion(t0, t1, command index) for every interval, split at scan
// times, and scan(scan index) in time order. No motion before the first
// command.
void Schedule(const std::vector<double>& command_times,
              const std::vector<double>& scan_times,
              const std::function<void(double, double, std::size_t)>& motion,
              const std::function<void(std::size_t)>& scan) {
  std::size_t c = 0, s = 0;
  double now = command_times.empty() ? 0.0 : command_times.front();
  bool started = false;
  while (c < command_times.size() || s < scan_times.size()) {
    const bool next_is_scan =
        s < scan_times.size() && (c >= command_times.size() || scan_times[s] <= command_times[c]);
    const double t = next_is_scan ? scan_times[s] : command_times[c];
    if (started && t > now) motion(now, t, c - 1);
    if (t > now || !started) now = std::max(now, t);
    if (next_is_scan) {
      scan(s++);
    } else {
      started = true;
      ++c;
    }
  }
}

Eigen::Matrix3d PropagateCovariance(const std::function<Pose2(const Eigen::Vector2d&)>& f,
                                    const Eigen::Vector2d& u,
                                    const Eigen::Vector2d& sigma) {
  // Central differences of the motion over the inputs (smooth, cheap).
  Eigen::Matrix<double, 3, 2> J;
  for (int k = 0; k < 2; ++k) {
    Eigen::Vector2d d = Eigen::Vector2d::Zero();
    d[k] = 1e-6 * std::max(1.0, std::abs(u[k]));
    J.col(k) = f(u + d).Minus(f(u - d)) / (2 * d[k]);
  }
  Eigen::Matrix3d c = J * sigma.cwiseProduct(sigma).asDiagonal() * J.transpose();
  c.diagonal().array() += 1e-12;
  return c;
}

// The laser's pose increment over dt under the input u = (encoder speed
// v_e, steering α) of Victoria Park's car: the Ackermann model of
// dataset_import.h, v_c the speed at the rear axle's centre.
Pose2 VictoriaIncrement(const VictoriaParkOptions& o, double dt, const Eigen::Vector2d& u) {
  const double vc = u[0] / (1.0 - std::tan(u[1]) * o.H / o.L);
  const double omega = vc * std::tan(u[1]) / o.L;
  // The laser sits L + a ahead of the rear axle (info.txt's car drawing
  // measures a from the front axle; Guivant & Nebot's model uses 3.78 m)
  // and b to the left.
  return Pose2(dt * (vc - omega * o.b), dt * omega * (o.L + o.a), dt * omega);
}

// One scan's tree detections: measurements.dat rows [rows.first,
// rows.second) of (time, range, bearing with 0 = the scanner's right,
// diameter), bearings turned forward-x. Detections with a negative range
// are dropped and counted in *negative.
ScanRecord VictoriaScan(const Table& measurements,
                        std::pair<std::size_t, std::size_t> rows,
                        double time_s,
                        const VictoriaParkOptions& o,
                        std::size_t* negative) {
  ScanRecord scan;
  scan.time_s = time_s;
  scan.var_range = o.sigma_range * o.sigma_range;
  scan.var_bearing = o.sigma_bearing * o.sigma_bearing;
  for (std::size_t i = rows.first; i < rows.second; ++i) {
    const auto& m = measurements.rows[i];
    if (m[1] < 0) {
      ++*negative;
      continue;
    }
    Observation obs;
    obs.range = m[1];
    obs.bearing_rad = WrapAngle(m[2] - kPi / 2);
    obs.true_id = kUnknownId;
    obs.descriptor = m[3];
    scan.observations.push_back(obs);
  }
  return scan;
}

}  // namespace

Result<SensorLog> ImportVictoriaPark(const std::string& dir,
                                     const VictoriaParkOptions& o,
                                     ImportReport* report) {
  const std::string base = dir + "/rfs-slam_processed/";
  auto inputs = ReadTable(base + "inputs.dat", 3);
  if (!inputs.ok()) return inputs.status();
  auto measurements = ReadTable(base + "measurements.dat", 4);
  if (!measurements.ok()) return measurements.status();
  auto gps = ReadTable(base + "gps.dat", 3);
  if (!gps.ok()) return gps.status();
  for (const auto& [t, p] : {std::pair{&*inputs, "inputs.dat"},
                             {&*measurements, "measurements.dat"},
                             {&*gps, "gps.dat"}}) {
    if (Status s = CheckTimeOrder(*t, base + p); !s.ok()) return s;
  }
  SensorLog log;
  log.name = "Victoria Park (ACFR), imported by fullslam import victoria-park";
  log.start = Pose2();
  log.start_time_s = inputs->rows.front()[0];
  // Scans: measurements with one time stamp.
  std::vector<double> scan_times;
  std::vector<std::pair<std::size_t, std::size_t>> scan_rows;
  GroupByTime(*measurements, &scan_times, &scan_rows);
  const std::vector<double> command_times = Times(*inputs);
  auto increment = [&o](double dt) {
    return [&o, dt](const Eigen::Vector2d& u) { return VictoriaIncrement(o, dt, u); };
  };
  std::size_t gps_index = 0;
  auto flush_gps = [&](double until) {
    while (gps_index < gps->rows.size() && gps->rows[gps_index][0] <= until) {
      const auto& g = gps->rows[gps_index++];
      if (g[0] >= log.start_time_s.value()) {
        log.records.emplace_back(PositionRecord{g[0], Eigen::Vector2d(g[1], g[2])});
      }
    }
  };
  std::size_t early_scans = 0, negative = 0;
  Schedule(
      command_times,
      scan_times,
      [&](double t0, double t1, std::size_t c) {
        flush_gps(t1);
        const Eigen::Vector2d u(inputs->rows[c][1], inputs->rows[c][2]);
        const auto f = increment(t1 - t0);
        OdometryRecord r;
        r.time_s = t1;
        r.increment = f(u);
        r.covariance = PropagateCovariance(f, u, Eigen::Vector2d(o.sigma_speed, o.sigma_steering));
        log.records.emplace_back(r);
      },
      [&](std::size_t s) {
        if (scan_times[s] < log.start_time_s.value()) {
          ++early_scans;
          return;
        }
        flush_gps(scan_times[s]);
        log.records.emplace_back(
            VictoriaScan(*measurements, scan_rows[s], scan_times[s], o, &negative));
      });
  flush_gps(1e300);
  if (report != nullptr) {
    report->notes.push_back(std::to_string(inputs->rows.size()) + " inputs, " +
                            std::to_string(scan_times.size()) + " scans with " +
                            std::to_string(measurements->rows.size()) + " tree detections, " +
                            std::to_string(gps->rows.size()) + " GPS fixes");
    if (negative > 0) {
      report->notes.push_back(std::to_string(negative) +
                              " detections with a negative range dropped");
    }
    if (early_scans > 0) {
      report->notes.push_back(std::to_string(early_scans) +
                              " scans before the first input were dropped");
    }
  }
  return Checked(std::move(log), dir);
}

const char* ToString(MotionNoise model) {
  return model == MotionNoise::kWhite ? "white" : "per-record";
}

Result<SensorLog> ImportUtias(const std::string& dir, const UtiasOptions& o, ImportReport* report) {
  if (o.robot < 1 || o.robot > 5) {
    return Status::InvalidArgument("--robot " + std::to_string(o.robot) + ": expected 1..5");
  }
  const std::string robot = dir + "/Robot" + std::to_string(o.robot);
  auto odometry = ReadTable(robot + "_Odometry.dat", 3);
  if (!odometry.ok()) return odometry.status();
  auto measurements = ReadTable(robot + "_Measurement.dat", 4);
  if (!measurements.ok()) return measurements.status();
  auto barcodes = ReadTable(dir + "/Barcodes.dat", 2);
  if (!barcodes.ok()) return barcodes.status();
  auto landmarks = ReadTable(dir + "/Landmark_Groundtruth.dat", 3);
  if (!landmarks.ok()) return landmarks.status();
  if (Status s = CheckTimeOrder(*odometry, robot + "_Odometry.dat"); !s.ok()) return s;
  if (Status s = CheckTimeOrder(*measurements, robot + "_Measurement.dat"); !s.ok()) return s;
  std::map<int, int> subject_of_barcode;
  for (std::size_t i = 0; i < barcodes->rows.size(); ++i) {
    int subject = 0, barcode = 0;
    if (Status s = IdColumn(*barcodes, i, 0, &subject); !s.ok()) return s;
    if (Status s = IdColumn(*barcodes, i, 1, &barcode); !s.ok()) return s;
    subject_of_barcode[barcode] = subject;
  }
  std::vector<int> measured_barcode(measurements->rows.size());
  for (std::size_t i = 0; i < measurements->rows.size(); ++i) {
    if (Status s = IdColumn(*measurements, i, 1, &measured_barcode[i]); !s.ok()) return s;
  }
  SensorLog log;
  log.name =
      "UTIAS MRCLAM robot " + std::to_string(o.robot) + ", imported by fullslam import utias";
  log.start = Pose2();
  log.start_time_s = odometry->rows.front()[0];
  for (std::size_t i = 0; i < landmarks->rows.size(); ++i) {
    int id = 0;
    if (Status s = IdColumn(*landmarks, i, 0, &id); !s.ok()) return s;
    const auto& r = landmarks->rows[i];
    log.landmarks.emplace(id, Eigen::Vector2d(r[1], r[2]));
  }
  std::vector<double> scan_times;
  std::vector<std::pair<std::size_t, std::size_t>> scan_rows;
  GroupByTime(*measurements, &scan_times, &scan_rows);
  const std::vector<double> command_times = Times(*odometry);
  std::size_t robots_seen = 0, unknown = 0, early = 0, kept = 0, negative = 0;
  Schedule(
      command_times,
      scan_times,
      [&](double t0, double t1, std::size_t c) {
        const double dt = t1 - t0;
        // White noise: the mean of the error over dt has variance σ²/dt
        // (a record with dt = 0 moves nothing; σ² keeps its variance finite).
        const double per = o.motion_noise == MotionNoise::kWhite && dt > 0.0 ? 1.0 / dt : 1.0;
        log.records.emplace_back(VelocityRecord{t1,
                                                odometry->rows[c][1],
                                                odometry->rows[c][2],
                                                dt,
                                                o.sigma_v * o.sigma_v * per,
                                                o.sigma_omega * o.sigma_omega * per});
      },
      [&](std::size_t s) {
        if (scan_times[s] < log.start_time_s.value()) {
          early += scan_rows[s].second - scan_rows[s].first;
          return;
        }
        ScanRecord scan;
        scan.time_s = scan_times[s];
        scan.var_range = o.sigma_range * o.sigma_range;
        scan.var_bearing = o.sigma_bearing * o.sigma_bearing;
        for (std::size_t i = scan_rows[s].first; i < scan_rows[s].second; ++i) {
          const auto& m = measurements->rows[i];
          auto it = subject_of_barcode.find(measured_barcode[i]);
          if (it == subject_of_barcode.end()) {
            ++unknown;
            continue;
          }
          if (it->second <= 5) {
            ++robots_seen;
            continue;
          }
          if (m[2] < 0) {
            ++negative;
            continue;
          }
          Observation obs;
          obs.range = m[2];
          obs.bearing_rad = WrapAngle(m[3]);
          obs.true_id = it->second;
          scan.observations.push_back(obs);
          ++kept;
        }
        if (!scan.observations.empty()) log.records.emplace_back(std::move(scan));
      });
  if (report != nullptr) {
    report->notes.push_back(std::to_string(odometry->rows.size()) + " odometry rows, " +
                            std::to_string(kept) + " landmark observations kept");
    char noise[160];
    std::snprintf(noise,
                  sizeof noise,
                  "motion noise %s: sigma_v %g, sigma_omega %g%s",
                  ToString(o.motion_noise),
                  o.sigma_v,
                  o.sigma_omega,
                  o.motion_noise == MotionNoise::kWhite ? " per sqrt(s) (variance sigma^2/dt)"
                                                        : " per record");
    report->notes.emplace_back(noise);
    report->notes.push_back(std::to_string(robots_seen) +
                            " observations of other robots dropped (subjects 1-5)");
    report->notes.push_back(std::to_string(unknown) + " observations of unknown barcodes dropped");
    report->notes.push_back(std::to_string(negative) +
                            " observations with a negative range dropped");
    report->notes.push_back(std::to_string(early) +
                            " observations before the first odometry row dropped");
  }
  return Checked(std::move(log), robot);
}

Result<SensorLog> ImportFreiburg(const std::string& dir,
                                 const FreiburgOptions& o,
                                 ImportReport* report) {
  auto world = ReadTable(dir + "/world.dat", 3);
  if (!world.ok()) return world.status();
  const std::string path = dir + "/sensor_data.dat";
  std::ifstream in;
  if (Status s = internal::OpenInput(path, &in); !s.ok()) return s;
  SensorLog log;
  log.name = "Freiburg EKF-SLAM simulation, imported by fullslam import freiburg";
  log.start = Pose2();
  log.start_time_s = 0.0;
  for (std::size_t i = 0; i < world->rows.size(); ++i) {
    int id = 0;
    if (Status s = IdColumn(*world, i, 0, &id); !s.ok()) return s;
    log.landmarks.emplace(id, Eigen::Vector2d(world->rows[i][1], world->rows[i][2]));
  }
  Eigen::Matrix3d covariance =
      Eigen::Vector3d(
          o.sigma_xy * o.sigma_xy, o.sigma_xy * o.sigma_xy, o.sigma_theta * o.sigma_theta)
          .asDiagonal();
  std::string line;
  std::vector<std::string_view> tokens;
  std::size_t n = 0, step = 0, negative = 0;
  ScanRecord* scan = nullptr;
  while (std::getline(in, line)) {
    if (++n == 1) internal::SkipByteOrderMark(&line);
    internal::Tokenize(line, &tokens);
    if (tokens.empty()) continue;
    double v[3];
    auto numbers = [&](std::size_t first) -> Status {
      if (tokens.size() != first + 3) {
        return Status::ParseError(path + ":" + std::to_string(n) + ": " + std::string(tokens[0]) +
                                  " needs 3 values, found " +
                                  std::to_string(tokens.size() - first));
      }
      for (std::size_t k = 0; k < 3; ++k) {
        if (internal::ParseDouble(tokens[first + k], &v[k]) != internal::NumberError::kNone) {
          return Status::ParseError(path + ":" + std::to_string(n) + ": token " +
                                    std::to_string(first + k + 1) + " " +
                                    internal::Quote(tokens[first + k]) + ": expected a number");
        }
      }
      return Status::Ok();
    };
    if (tokens[0] == "ODOMETRY") {
      if (Status s = numbers(1); !s.ok()) return s;
      ++step;
      OdometryRecord r;
      r.time_s = static_cast<double>(step);
      r.increment = Pose2(v[1] * std::cos(v[0]), v[1] * std::sin(v[0]), v[0] + v[2]);
      r.covariance = covariance;
      log.records.emplace_back(r);
      ScanRecord empty;
      empty.time_s = r.time_s;
      empty.var_range = o.sigma_range * o.sigma_range;
      empty.var_bearing = o.sigma_bearing * o.sigma_bearing;
      log.records.emplace_back(std::move(empty));
      scan = &std::get<ScanRecord>(log.records.back());
    } else if (tokens[0] == "SENSOR") {
      int id = 0;
      double range = 0, bearing = 0;
      if (tokens.size() != 4 || !internal::ParseInteger(tokens[1], &id) ||
          internal::ParseDouble(tokens[2], &range) != internal::NumberError::kNone ||
          internal::ParseDouble(tokens[3], &bearing) != internal::NumberError::kNone) {
        return Status::ParseError(path + ":" + std::to_string(n) +
                                  ": expected 'SENSOR id range bearing'");
      }
      if (scan == nullptr) {
        return Status::ParseError(path + ":" + std::to_string(n) +
                                  ": SENSOR before the first ODOMETRY");
      }
      if (range < 0) {  // Simulated noise past zero (a few in sensor_data.dat).
        ++negative;
        continue;
      }
      Observation obs;
      obs.range = range;
      obs.bearing_rad = WrapAngle(bearing);
      obs.true_id = id;
      scan->observations.push_back(obs);
    } else {
      return Status::ParseError(path + ":" + std::to_string(n) + ": unknown record " +
                                internal::Quote(tokens[0]) + "; expected ODOMETRY or SENSOR");
    }
  }
  if (in.bad()) return Status::IoError(path + ": read failed after line " + std::to_string(n));
  if (report != nullptr) {
    report->notes.push_back(std::to_string(step) + " steps, " +
                            std::to_string(log.NumObservations()) + " observations of " +
                            std::to_string(log.landmarks.size()) + " landmarks");
  }
  return Checked(std::move(log), path);
}

namespace {

// Reads a gzipped or plain text file line by line (zlib reads both).
class GzLines {
 public:
  explicit GzLines(const std::string& path) : file_(gzopen(path.c_str(), "rb")) {}
  ~GzLines() {
    if (file_) gzclose(file_);
  }
  GzLines(const GzLines&) = delete;
  GzLines& operator=(const GzLines&) = delete;
  bool ok() const { return file_ != nullptr; }
  // False at the end; *error set on a read error.
  bool Next(std::string* line, bool* error) {
    line->clear();
    char buffer[8192];
    while (gzgets(file_, buffer, sizeof buffer)) {
      line->append(buffer);
      if (!line->empty() && line->back() == '\n') {
        line->pop_back();
        return true;
      }
    }
    int code = 0;
    gzerror(file_, &code);
    *error = code != Z_OK && code != Z_STREAM_END;
    return !line->empty() && !*error;
  }

 private:
  gzFile file_;
};

}  // namespace

namespace {

// One CARMEN message the importer uses.
struct CarmenMessage {
  double time = 0.0;
  bool laser = false;
  bool anchor = false;  // An ODOM that re-anchors the odometry at the last scan's pose.
  Pose2 pose;           // Odometry (ODOM) or corrected (FLASER) pose.
  std::vector<double> ranges;
};

// The tokens of one line of a CARMEN log, with errors that name the line.
class CarmenLine {
 public:
  CarmenLine(const std::string& path, std::size_t line, const std::vector<std::string_view>& tokens)
      : path_(path), line_(line), tokens_(tokens) {}

  Status Fail(const std::string& what) const {
    return Status::ParseError(path_ + ":" + std::to_string(line_) + ": " + what);
  }
  Status Number(std::size_t i, double* out) const {
    const internal::NumberError e = internal::ParseDouble(tokens_[i], out);
    if (e == internal::NumberError::kNone) return Status::Ok();
    return Fail("token " + std::to_string(i + 1) + " " + internal::Quote(tokens_[i]) +
                ": expected " + internal::Describe(e) + " (" + std::string(tokens_[0]) + ")");
  }

  // ODOM x y theta tv rv accel timestamp host logger_timestamp. `previous`
  // is the message before it, if any (an ODOM right after a FLASER may be
  // an anchor). The fields are found by position, so a line with more or
  // fewer tokens than its layout is refused: read anyway, its pose and
  // stamp would come from the wrong fields.
  Status Odometry(const CarmenMessage* previous, CarmenMessage* m) const {
    if (tokens_.size() != 10) {
      return Fail("ODOM needs 9 values, found " + std::to_string(tokens_.size() - 1) +
                  "; expected 'ODOM x y theta tv rv accel timestamp host logger_timestamp'");
    }
    double v[4];
    for (std::size_t i = 1; i <= 3; ++i) {
      if (Status s = Number(i, &v[i - 1]); !s.ok()) return s;
    }
    if (Status s = Number(7, &v[3]); !s.ok()) return s;
    m->pose = Pose2(v[0], v[1], v[2]);
    m->time = v[3];
    // The corrected logs restart the odometry at each scan's corrected pose
    // with an ODOM right after the FLASER (stamped 0): a jump, not motion.
    if (previous != nullptr && previous->laser) {
      const Pose2& at = previous->pose;
      m->anchor = (at.translation() - m->pose.translation()).norm() < 1e-6 &&
                  std::abs(WrapAngle(at.theta() - m->pose.theta())) < 1e-6;
    }
    return Status::Ok();
  }

  // FLASER n r1..rn x y theta odom_x odom_y odom_theta timestamp host
  // logger_timestamp; readings at or beyond max_range are no return. The
  // pose and stamps follow the n readings, so the line must hold exactly
  // n + 10 values: a line announcing 5 beams but carrying 180 readings would
  // otherwise be a 5-beam scan posed at range readings.
  Status Laser(double max_range, CarmenMessage* m) const {
    std::size_t beams = 0;
    if (tokens_.size() < 2 || !internal::ParseInteger(tokens_[1], &beams) || beams < 2 ||
        beams > 100000) {
      return Fail("FLASER: token 2 " +
                  (tokens_.size() < 2 ? std::string("(missing)") : internal::Quote(tokens_[1])) +
                  ": expected a beam count in [2, 100000]");
    }
    if (tokens_.size() != beams + 11) {
      return Fail("FLASER with " + std::to_string(beams) + " beams needs " +
                  std::to_string(beams + 10) + " values, found " +
                  std::to_string(tokens_.size() - 1) +
                  "; expected 'FLASER n r1..rn x y theta odom_x odom_y odom_theta timestamp "
                  "host logger_timestamp'");
    }
    m->laser = true;
    m->ranges.resize(beams);
    for (std::size_t k = 0; k < beams; ++k) {
      if (Status s = Number(2 + k, &m->ranges[k]); !s.ok()) return s;
      if (m->ranges[k] < 0) return Fail("FLASER reading " + std::to_string(k + 1) + " is negative");
      if (m->ranges[k] >= max_range) m->ranges[k] = std::numeric_limits<double>::infinity();
    }
    double v[4];
    for (std::size_t i = 0; i < 3; ++i) {
      if (Status s = Number(2 + beams + i, &v[i]); !s.ok()) return s;
    }
    if (Status s = Number(2 + beams + 6, &v[3]); !s.ok()) return s;
    m->pose = Pose2(v[0], v[1], v[2]);
    m->time = v[3];
    return Status::Ok();
  }

 private:
  const std::string& path_;
  std::size_t line_;
  const std::vector<std::string_view>& tokens_;
};

// Reads the ODOM and FLASER messages in file order; counts every other
// line by its tag in *skipped.
// Gives the next line (without its '\n'); false at the end, with *error
// set on a read error.
using LineSource = std::function<bool(std::string* line, bool* error)>;

Status ReadCarmenMessages(const std::string& path,
                          const LineSource& next,
                          const CarmenOptions& options,
                          std::vector<CarmenMessage>* messages,
                          std::map<std::string, int>* skipped) {
  std::string line;
  std::vector<std::string_view> tokens;
  std::size_t n = 0;
  bool error = false;
  while (next(&line, &error)) {
    if (++n == 1) internal::SkipByteOrderMark(&line);
    internal::Tokenize(line, &tokens);
    if (tokens.empty()) continue;
    const CarmenLine parse(path, n, tokens);
    const std::string_view tag = tokens[0];
    CarmenMessage m;
    if (tag == "ODOM") {
      const CarmenMessage* previous = messages->empty() ? nullptr : &messages->back();
      if (Status s = parse.Odometry(previous, &m); !s.ok()) return s;
    } else if (tag == "FLASER") {
      if (Status s = parse.Laser(options.max_range, &m); !s.ok()) return s;
    } else {
      // Counted by tag for the report; a tag is kept short there too.
      ++(*skipped)[tag[0] == '#' ? std::string("comment") : std::string(tag.substr(0, 64))];
      continue;
    }
    messages->push_back(std::move(m));
  }
  if (error) return Status::IoError(path + ": read failed (a damaged gzip stream?)");
  return Status::Ok();
}

// The file's order is the messages' order; stamps that go backwards (IPC
// jitter, CSAIL's zeros) are held at the latest stamp so far. Returns how
// many were held, anchors not counted.
std::size_t HoldBackwardStamps(std::vector<CarmenMessage>* messages) {
  std::size_t held = 0;
  for (std::size_t i = 1; i < messages->size(); ++i) {
    CarmenMessage& m = (*messages)[i];
    if (m.time < (*messages)[i - 1].time) {
      m.time = (*messages)[i - 1].time;
      held += m.anchor ? 0 : 1;
    }
  }
  return held;
}

// Coarse stamps: spreads each run of equal times evenly up to the next
// distinct one; a run at the end, which has no next stamp, at the mean
// message interval of the log before it (from its first stamp above zero;
// none when there is no such interval).
struct Spread {
  std::size_t moved = 0;  // Messages whose stamp moved.
  bool end_run = false;   // The last run among them.
};
Spread SpreadEqualStamps(std::vector<CarmenMessage>* messages) {
  std::vector<CarmenMessage>& ms = *messages;
  Spread spread;
  std::size_t first_stamped = 0;  // The first message stamped above zero.
  while (first_stamped < ms.size() && !(ms[first_stamped].time > 0.0)) ++first_stamped;
  for (std::size_t i = 0; i < ms.size();) {
    std::size_t j = i + 1;
    while (j < ms.size() && ms[j].time == ms[i].time) ++j;
    const std::size_t run = j - i;
    double step = 0.0;
    if (run > 1 && j < ms.size()) {
      step = (ms[j].time - ms[i].time) / static_cast<double>(run);
    } else if (run > 1 && i > first_stamped) {
      step = (ms[i].time - ms[first_stamped].time) / static_cast<double>(i - first_stamped);
      spread.end_run = step > 0.0;
    }
    if (step > 0.0) {
      const double t0 = ms[i].time;
      for (std::size_t k = i; k < j; ++k) ms[k].time = t0 + step * static_cast<double>(k - i);
      spread.moved += run;
    }
    i = j;
  }
  return spread;
}

// The odometry increment between two ODOM poses, with the options' noise
// model (variances growing linearly with distance and turn: a random walk).
OdometryRecord CarmenOdometry(double time_s,
                              const Pose2& from,
                              const Pose2& to,
                              const CarmenOptions& options) {
  OdometryRecord o;
  o.time_s = time_s;
  o.increment = from.Inverse() * to;
  const double d = o.increment.translation().norm();
  const double turn = std::abs(o.increment.theta());
  const auto square = [](double v) { return v * v; };
  const double vxy = square(options.xy_per_sqrt_m) * d + square(options.xy_per_sqrt_rad) * turn +
                     square(options.xy_floor);
  const double vth = square(options.theta_per_sqrt_m) * d +
                     square(options.theta_per_sqrt_rad) * turn + square(options.theta_floor);
  o.covariance = Eigen::Vector3d(vxy, vxy, vth).asDiagonal();
  return o;
}

// A FLASER's readings as a laser scan: an odd beam count spans the field of
// view end to end, an even one leaves one spacing open.
LaserScanRecord CarmenLaserScan(const CarmenMessage& m, const CarmenOptions& options) {
  const std::size_t beams = m.ranges.size();
  LaserScanRecord scan;
  scan.time_s = m.time;
  scan.angle_increment_rad = beams % 2 == 1 ? options.fov / static_cast<double>(beams - 1)
                                            : options.fov / static_cast<double>(beams);
  scan.angle_min_rad = -options.fov / 2;
  scan.max_range = options.max_range;
  scan.var_range = options.sigma_range * options.sigma_range;
  scan.ranges = m.ranges;
  return scan;
}

}  // namespace

namespace {

Result<SensorLog> ImportCarmenLines(const std::string& path,
                                    const LineSource& next,
                                    const CarmenOptions& options,
                                    ImportReport* report) {
  ImportReport unused;
  if (report == nullptr) report = &unused;
  std::vector<CarmenMessage> messages;
  std::map<std::string, int> skipped;
  if (Status s = ReadCarmenMessages(path, next, options, &messages, &skipped); !s.ok()) return s;
  const auto first_laser = std::find_if(
      messages.begin(), messages.end(), [](const CarmenMessage& m) { return m.laser; });
  if (first_laser == messages.end()) return Status::ParseError(path + ": no FLASER message");
  if (const std::size_t held = HoldBackwardStamps(&messages); held > 0) {
    report->notes.push_back(std::to_string(held) +
                            " timestamps went backwards and were held at the latest one "
                            "(messages kept in file order)");
  }
  if (const Spread spread = SpreadEqualStamps(&messages); spread.moved > 0) {
    report->notes.push_back(
        std::to_string(spread.moved) + " of " + std::to_string(messages.size()) +
        " messages share their timestamp with others (held stamps, or stamps printed too "
        "coarsely); each such run is spread evenly up to the next stamp" +
        (spread.end_run ? " (the run at the end at the log's mean message interval)" : ""));
  }
  SensorLog log;
  log.name = "CARMEN log " + path;
  log.start = first_laser->pose;
  log.start_time_s = first_laser->time;
  // The log starts at the first scan: ODOM before it only sets the odometry
  // origin; an anchor resets the origin without motion.
  std::optional<Pose2> odometry;
  std::size_t dropped_odometry = 0, anchors = 0;
  for (auto it = messages.begin(); it != messages.end(); ++it) {
    const bool started = it >= first_laser;
    if (!it->laser) {
      if (!started) {
        ++dropped_odometry;
      } else if (it->anchor) {
        ++anchors;
      } else if (odometry) {
        log.records.emplace_back(CarmenOdometry(it->time, *odometry, it->pose, options));
      }
      odometry = it->pose;
      continue;
    }
    log.records.emplace_back(TruthRecord{it->time, it->pose});
    log.records.emplace_back(CarmenLaserScan(*it, options));
  }
  if (anchors > 0) {
    report->notes.push_back(std::to_string(anchors) +
                            " ODOM messages restart the odometry at a scan's corrected pose "
                            "(the corrected logs' re-anchoring): taken as a new origin, not as "
                            "motion");
  }
  if (dropped_odometry > 0) {
    report->notes.push_back(std::to_string(dropped_odometry) +
                            " ODOM messages before the first scan dropped");
  }
  for (const auto& [tag, count] : skipped) {
    report->notes.push_back("skipped " + std::to_string(count) + " " + tag + " lines");
  }
  return Checked(std::move(log), path);
}

}  // namespace

Result<SensorLog> ImportCarmen(const std::string& path,
                               const CarmenOptions& options,
                               ImportReport* report) {
  // zlib opens a directory and then fails to read it: probe first.
  if (Status s = internal::ProbeInput(path); !s.ok()) return s;
  GzLines in(path);
  if (!in.ok()) return Status::IoError("cannot open '" + path + "' for reading");
  return ImportCarmenLines(
      path,
      [&in](std::string* line, bool* error) { return in.Next(line, error); },
      options,
      report);
}

Result<SensorLog> ImportCarmen(std::istream& in,
                               const std::string& name,
                               const CarmenOptions& options,
                               ImportReport* report) {
  const LineSource next = [&in](std::string* line, bool* error) {
    if (std::getline(in, *line)) return true;
    *error = in.bad();
    return false;
  };
  return ImportCarmenLines(name, next, options, report);
}

}  // namespace fullslam
