// The record loop every online pipeline (OnlineSlam, LaserSlam) runs: each
// record of the log in order, a progress call after each (false stops it:
// Status::Cancelled), then Finish().
// Thread-safety: as the pipeline's own Process/Finish.
#ifndef FULLSLAM_SRC_SLAM_RUN_RECORDS_H_
#define FULLSLAM_SRC_SLAM_RUN_RECORDS_H_

#include <cstddef>
#include <functional>
#include <string>

#include "fullslam/common/status.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam::internal {

template <class Pipeline>
Status RunRecords(Pipeline* pipeline,
                  const SensorLog& log,
                  const std::function<bool(std::size_t, std::size_t)>& progress) {
  const std::size_t total = log.records.size();
  for (std::size_t i = 0; i < total; ++i) {
    if (Status s = pipeline->Process(log.records[i]); !s.ok()) return s;
    if (progress && !progress(i + 1, total)) {
      return Status::Cancelled("run stopped after record " + std::to_string(i + 1));
    }
  }
  return pipeline->Finish();
}

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_SLAM_RUN_RECORDS_H_
