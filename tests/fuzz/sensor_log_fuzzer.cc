// Fuzz target for the sensor-log reader. Properties: reading never crashes,
// hangs or throws; a log it accepts writes and reads back to the same text.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>

#include "fullslam/io/sensor_log.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  auto log = fullslam::ReadSensorLog(in, "fuzz");
  if (!log.ok()) {
    if (log.status().message().empty()) std::abort();
    return 0;
  }
  std::ostringstream first;
  if (!fullslam::WriteSensorLog(*log, first).ok()) std::abort();
  std::istringstream again(first.str());
  auto back = fullslam::ReadSensorLog(again, "fuzz-roundtrip");
  if (!back.ok()) {
    std::fprintf(stderr, "%s\n", back.status().ToString().c_str());
    std::abort();
  }
  std::ostringstream second;
  if (!fullslam::WriteSensorLog(*back, second).ok() || second.str() != first.str()) std::abort();
  return 0;
}
