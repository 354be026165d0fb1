#include "fullslam/slam/consistency.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace fullslam {
namespace {

CampaignOptions Tiny() {
  CampaignOptions o;
  o.world = WorldType::kUniform;
  o.runs = 2;
  o.seed = 4;
  o.steps = 40;
  o.solve_every = 10;
  return o;
}

TEST(ConsistencyCampaign, ATinyCampaignHasASampleEverySolveAndBounds) {
  int progress_calls = 0;
  CampaignOptions options = Tiny();
  options.progress = [&](int done, int runs) {
    ++progress_calls;
    EXPECT_EQ(runs, 2);
    EXPECT_EQ(done, progress_calls);
  };
  auto c = RunConsistencyCampaign(options);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(progress_calls, 2);
  EXPECT_EQ(c->ekf_pose.average.size(), 4U);  // Every 10 of 40 steps.
  EXPECT_EQ(c->step_times_s.size(), 4U);
  EXPECT_LT(c->ekf_pose.lower, 3.0);
  EXPECT_GT(c->ekf_pose.upper, 3.0);
  EXPECT_GT(c->landmark_count, 0U);
  const nlohmann::json j = nlohmann::json::parse(c->ToJson());
  EXPECT_EQ(j["world"], "uniform");
  EXPECT_EQ(j["association"], "known");
  EXPECT_EQ(j["pose_nees"]["graph"]["average"].size(), 4U);
}

TEST(ConsistencyCampaign, BadOptionsAndCancellationAreErrors) {
  CampaignOptions bad = Tiny();
  bad.runs = 0;
  EXPECT_FALSE(RunConsistencyCampaign(bad).ok());
  CampaignOptions cancelled = Tiny();
  cancelled.keep_going = [] { return false; };
  auto c = RunConsistencyCampaign(cancelled);
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().message().rfind("run 0: ", 0), 0U) << c.status().message();
}

// Seed 389 of the Manhattan world with JCBB gives a rank-deficient graph
// marginal (one of seeds 100–399): it used to end the whole campaign with
// an error.
TEST(ConsistencyCampaign, AFailedRunIsRecordedAndTheOthersAreSummarised) {
  CampaignOptions options;
  options.world = WorldType::kManhattan;
  options.association = AssociationMethod::kJcbb;
  options.runs = 2;
  options.seed = 388;
  auto c = RunConsistencyCampaign(options);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  EXPECT_EQ(c->succeeded_runs, 1);
  ASSERT_EQ(c->failed_runs.size(), 1U);
  EXPECT_EQ(c->failed_runs[0].run, 1);
  EXPECT_EQ(c->failed_runs[0].seed, 389U);
  EXPECT_NE(c->failed_runs[0].reason.find("rank deficient"), std::string::npos);
  EXPECT_TRUE(std::isfinite(c->graph_pose.overall_average));
  EXPECT_GT(c->landmark_count, 0U);
  // Bounds for the one run that counts.
  EXPECT_EQ(c->ekf_pose.lower, ChiSquareBounds(3, 1, options.probability).first);
  const nlohmann::json j = nlohmann::json::parse(c->ToJson());
  EXPECT_EQ(j["succeeded_runs"], 1);
  EXPECT_EQ(j["failed_runs"]["count"], 1);
  EXPECT_EQ(j["failed_runs"]["runs"][0]["seed"], 389);

  options.runs = 1;
  options.seed = 389;
  auto none = RunConsistencyCampaign(options);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.status().message().find("every run failed; run 0 (seed 389)"), std::string::npos)
      << none.status().message();
}

#ifdef FULLSLAM_CLI
// Equal JSON: the same keys, strings, integers and array lengths, and the
// same floating-point numbers to 1e-9 relative. (The graph's marginals,
// Mapper::Marginals, can differ in their last bits between two processes
// with different memory layouts — the same binary run with another
// environment — so bit equality would test the heap, not the campaign.)
void ExpectNear(const nlohmann::json& a, const nlohmann::json& b, const std::string& path) {
  ASSERT_EQ(a.type(), b.type()) << path;
  if (a.is_object()) {
    ASSERT_EQ(a.size(), b.size()) << path;
    for (auto it = a.begin(); it != a.end(); ++it) {
      ASSERT_TRUE(b.contains(it.key())) << path << "." << it.key();
      ExpectNear(*it, b[it.key()], path + "." + it.key());
    }
  } else if (a.is_array()) {
    ASSERT_EQ(a.size(), b.size()) << path;
    for (std::size_t i = 0; i < a.size(); ++i) {
      ExpectNear(a[i], b[i], path + "[" + std::to_string(i) + "]");
    }
  } else if (a.is_number_float()) {
    const double x = a.get<double>(), y = b.get<double>();
    EXPECT_NEAR(x, y, 1e-9 * std::max(1.0, std::abs(x))) << path;
  } else {
    EXPECT_EQ(a, b) << path;
  }
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(ConsistencyCampaign, EqualsWhatTheCommandWrites) {
  const std::string dir = ::testing::TempDir() + "/consistency_campaign_cli";
  const std::string command = std::string(FULLSLAM_CLI) +
                              " consistency --world uniform --runs 2 --seed 4 --steps 40 "
                              "--solve-every 10 -q -o " +
                              dir + " > /dev/null 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0);
  auto c = RunConsistencyCampaign(Tiny());
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  nlohmann::json cli = nlohmann::json::parse(Slurp(dir + "/consistency.json"));
  ASSERT_TRUE(cli.contains("time_s"));
  cli.erase("time_s");  // The only figure that depends on the clock.
  ASSERT_EQ(cli.value("format_version", 0), 1);
  cli.erase("format_version");  // Added by the tool to every JSON output (docs/cli.md).
  const nlohmann::json library = nlohmann::json::parse(c->ToJson());
  ExpectNear(cli, library, "");
  // The EKF's figures do not go through the marginals: bit for bit.
  EXPECT_EQ(cli["pose_nees"]["ekf"].dump(), library["pose_nees"]["ekf"].dump());
  EXPECT_EQ(cli["landmark_nees"]["ekf"].dump(), library["landmark_nees"]["ekf"].dump());
  EXPECT_EQ(cli["step_times_s"].dump(), library["step_times_s"].dump());
  std::ostringstream csv;
  c->WriteCsv(csv);
  const std::string written = Slurp(dir + "/nees.csv");
  EXPECT_EQ(written.substr(0, written.find('\n')), "time_s,ekf_nees,graph_nees,lower,upper");
  const std::string expected = csv.str();
  EXPECT_EQ(std::count(written.begin(), written.end(), '\n'),
            std::count(expected.begin(), expected.end(), '\n'));
  // Bit for bit where the run does not go through the marginals: the times and the EKF column.
  auto column = [](const std::string& text, int k) {
    std::istringstream lines(text);
    std::string line, out;
    while (std::getline(lines, line)) {
      std::istringstream fields(line);
      std::string field;
      for (int i = 0; i <= k; ++i) std::getline(fields, field, ',');
      out += field + '\n';
    }
    return out;
  };
  EXPECT_EQ(column(written, 0), column(expected, 0));
  EXPECT_EQ(column(written, 1), column(expected, 1));
}

TEST(ConsistencyCampaign, TheCommandFailsOnlyWhenNoRunSucceeded) {
  const std::string dir = ::testing::TempDir() + "/consistency_failed_run";
  auto run = [&](const std::string& flags) {
    const std::string command = std::string(FULLSLAM_CLI) +
                                " consistency --world manhattan --association jcbb " + flags +
                                " -q -o " + dir + " > /dev/null 2>&1";
    return WEXITSTATUS(std::system(command.c_str()));
  };
  EXPECT_EQ(run("--runs 2 --seed 388"), 0);
  const nlohmann::json j = nlohmann::json::parse(Slurp(dir + "/consistency.json"));
  EXPECT_EQ(j["failed_runs"]["count"], 1);
  EXPECT_EQ(run("--runs 1 --seed 389"), 1);
  EXPECT_EQ(run("--runs 1 --seed -1"), 2);
}
#endif

}  // namespace
}  // namespace fullslam
