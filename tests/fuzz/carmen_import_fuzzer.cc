// Fuzz target for the CARMEN importer (dataset_import.h), fed as plain
// text. Properties: importing never crashes, hangs or throws; a log it
// accepts has finite values and consistent counts (a TRUTH pose per laser
// scan, every scan with at least two beams and readings in [0, max_range]
// or no return), passes the sensor-log rules, and writes and reads back.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>

#include "fullslam/io/dataset_import.h"
#include "fullslam/io/sensor_log.h"

namespace {

[[noreturn]] void Fail(const char* what, const fullslam::Status& s = fullslam::Status::Ok()) {
  std::fprintf(stderr, "carmen_import_fuzzer: %s %s\n", what, s.ToString().c_str());
  std::abort();
}

void CheckCounts(const fullslam::SensorLog& log, const fullslam::CarmenOptions& options) {
  std::size_t truths = 0, lasers = 0;
  for (const auto& r : log.records) {
    if (std::holds_alternative<fullslam::TruthRecord>(r)) ++truths;
    if (const auto* scan = std::get_if<fullslam::LaserScanRecord>(&r)) {
      ++lasers;
      if (scan->ranges.size() < 2) Fail("a scan with fewer than two beams");
      for (double range : scan->ranges) {
        const bool no_return = range == std::numeric_limits<double>::infinity();
        if (!no_return && !(range >= 0.0 && range < options.max_range)) Fail("a bad reading");
      }
    }
  }
  if (truths != lasers || lasers != log.NumLaserScans() || lasers == 0) {
    Fail("TRUTH and LASER counts differ");
  }
  if (!log.start || !std::isfinite(log.start->x()) || !std::isfinite(log.start->y())) {
    Fail("no finite start");
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  const fullslam::CarmenOptions options;
  fullslam::ImportReport report;
  auto log = fullslam::ImportCarmen(in, "fuzz", options, &report);
  if (!log.ok()) {
    if (log.status().message().empty()) Fail("an error without a message");
    return 0;
  }
  CheckCounts(*log, options);
  if (fullslam::Status s = fullslam::ValidateSensorLog(*log); !s.ok()) Fail("invalid log", s);
  std::ostringstream written;
  if (fullslam::Status s = fullslam::WriteSensorLog(*log, written); !s.ok()) Fail("write", s);
  std::istringstream again(written.str());
  auto back = fullslam::ReadSensorLog(again, "fuzz-roundtrip");
  if (!back.ok()) Fail("read back", back.status());
  if (back->records.size() != log->records.size()) Fail("record count changed");
  return 0;
}
