// Golden datasets (Ceres-style system tests): each public graph reaches the
// best final chi2 of REFERENCE.md (within 0.1%) with the default options.
// Compares chi2, not poses. Skips when the datasets are absent.
#include <gtest/gtest.h>

#include "fullslam/backend/initialization.h"
#include "fullslam/backend/optimizer.h"
#include "fullslam/io/graph_io.h"
#include "testing/datasets.h"

namespace fullslam {
namespace {

struct Golden {
  const char* path;
  double best_chi2;  // REFERENCE.md.
};

class GoldenDataset : public ::testing::TestWithParam<Golden> {};

TEST_P(GoldenDataset, ReachesReferenceChi2WithDefaultOptions) {
  const std::string dir = testing::DatasetsDir();
  FULLSLAM_SKIP_WITHOUT_DATASETS(dir);
  const Golden& golden = GetParam();
  auto doc = ReadGraphFile(dir + "/" + golden.path);
  ASSERT_TRUE(doc.ok()) << doc.status().ToString();
  Graph& graph = doc->graph;
  const Optimizer optimizer;
  auto init = Initialize(&graph, InitMethod::kAuto, ChooseGauge(graph, {}));
  ASSERT_TRUE(init.ok()) << init.status().ToString();
  const Optimizer::Summary summary = optimizer.Optimize(&graph);
  ASSERT_TRUE(summary.ok()) << summary.BriefReport();
  EXPECT_LE(summary.final_chi2, golden.best_chi2 * 1.001 + 1e-9) << summary.BriefReport();
  RecordProperty("final_chi2", std::to_string(summary.final_chi2));
}

INSTANTIATE_TEST_SUITE_P(
    Reference,
    GoldenDataset,
    ::testing::Values(Golden{"pose2d/carlone_via_cpl-slam/M3500.g2o", 137.912951},
                      Golden{"pose2d/se-sync/intel.g2o", 45.004696},
                      Golden{"pose2d/se-sync/MIT.g2o", 41.163269},
                      Golden{"pose2d/risam/csail.g2o", 38.956286},
                      Golden{"pose2d/risam/csail.toro", 38.956286},
                      Golden{"pose2d/carlone_via_cpl-slam/FR079.g2o", 37.598468},
                      Golden{"pose2d/se-sync/city10000.g2o", 511.985164},
                      Golden{"pose2d/se-sync/CSAIL.g2o", 40.555129},
                      Golden{"pose2d/se-sync/manhattan.g2o", 3549.03683},
                      Golden{"pose2d/se-sync/kitti_02.g2o", 78.764327},
                      Golden{"pose2d/se-sync/kitti_05.g2o", 157.104365},
                      Golden{"pose2d/vertigo/intel.g2o", 546.461112},
                      Golden{"pose2d/vertigo/ring/ring.g2o", 11.163101},
                      Golden{"pose2d/vertigo/ringCity/ringCity.g2o", 262.817533},
                      Golden{"landmark2d/victoria_park/victoriaPark.g2o", 30607.1901},
                      Golden{"landmark2d/cityTrees10000/cityTrees10000.g2o", 570.154837},
                      Golden{"pose3d/se-sync/sphere2500.g2o", 727.149253},
                      Golden{"pose3d/se-sync/torus3D.g2o", 14574.7465},
                      Golden{"pose3d/se-sync/parking-garage.g2o", 1.238684},
                      Golden{"pose3d/se-sync/smallGrid3D.g2o", 458.153795},
                      Golden{"pose3d/se-sync/tinyGrid3D.g2o", 6.727882},
                      Golden{"pose3d/gtsam/Klaus3.g2o", 0.009118}),
    [](const ::testing::TestParamInfo<Golden>& info) {
      std::string name = info.param.path;
      for (char& c : name) {
        if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
      }
      return name;
    });

}  // namespace
}  // namespace fullslam
