#include "fullslam/campaign/campaign.h"

#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "fullslam/campaign/executors.h"

namespace fullslam {
namespace {

using ::testing::HasSubstr;

const char kIssueSpec[] =
    R"({"worlds": ["uniform"], "steps": 200, "estimators": ["ekf", "graph"], "runs": 8, "seed": 777})";

// Small enough for a unit test: 2 cells × 3 runs of 40 steps.
const char kTinySpec[] =
    R"({"worlds": ["uniform"], "steps": 40, "noise": [1, 2], "estimators": ["ekf", "graph"],
        "runs": 3, "seed": 5})";

CampaignSpec Tiny() {
  auto spec = CampaignSpec::Parse(kTinySpec, "tiny.json");
  EXPECT_TRUE(spec.ok()) << spec.status().ToString();
  return *spec;
}

std::string TempDir(const std::string& name) {
  std::string dir =
      ::testing::TempDir() + "fullslam_campaign_" + name + "_" + std::to_string(::getpid());
  std::system(("rm -rf '" + dir + "'").c_str());
  return dir;
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(CampaignSpec, TheIssuesExampleParsesAndExpands) {
  auto spec = CampaignSpec::Parse(kIssueSpec, "spec.json");
  ASSERT_TRUE(spec.ok()) << spec.status().ToString();
  const std::vector<Shard> shards = CampaignShards(*spec);
  ASSERT_EQ(shards.size(), 8U);
  EXPECT_EQ(shards[3].id, "uniform-s200-n1-r0003");
  EXPECT_EQ(shards[3].seed, 780U);
  EXPECT_EQ(shards[3].index, 3);
  // Normalized: a reparse of the normalized text is the same spec.
  auto again = CampaignSpec::Parse(spec->ToJson(), "normalized");
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->ToJson(), spec->ToJson());
}

TEST(CampaignSpec, CellsAreWorldsThenStepsThenNoiseAndEveryRunIsAShard) {
  auto spec = CampaignSpec::Parse(
      R"({"worlds": ["uniform", "manhattan"], "steps": [50, 100], "noise": [0.5, 1],
          "estimators": ["ekf"], "runs": 2, "seed": 10})",
      "s");
  ASSERT_TRUE(spec.ok()) << spec.status().ToString();
  const auto cells = CampaignCells(*spec);
  ASSERT_EQ(cells.size(), 8U);
  EXPECT_EQ(cells[0].name, "uniform-s50-n0.5");
  EXPECT_EQ(cells[3].name, "uniform-s100-n1");
  EXPECT_EQ(cells[7].name, "manhattan-s100-n1");
  const auto shards = CampaignShards(*spec);
  ASSERT_EQ(shards.size(), 16U);
  EXPECT_EQ(shards[15].id, "manhattan-s100-n1-r0001");
  EXPECT_EQ(shards[15].seed, 11U);  // Every cell runs the same seeds.
  auto options = CellOptions(*spec, cells[0]);
  ASSERT_TRUE(options.ok());
  EXPECT_EQ(options->noise_scale, 0.5);
  EXPECT_EQ(options->filters.size(), 1U);
}

TEST(CampaignSpec, BadSpecsNameTheKeyAndWhatWasExpected) {
  const std::pair<const char*, const char*> cases[] = {
      {"{\"worlds\": [\"uniform\"],\n \"steps\": }", "line 2"},
      {"[1, 2]", "JSON object"},
      {R"({"steps": 10, "estimators": ["ekf"], "runs": 1, "seed": 1})", "'worlds': required"},
      {R"({"worlds": ["mars"], "steps": 10, "estimators": ["ekf"], "runs": 1, "seed": 1})",
       "unknown world 'mars'"},
      {R"({"worlds": "uniform", "steps": 0, "estimators": ["ekf"], "runs": 1, "seed": 1})",
       "'steps': expected an integer in [1"},
      {R"({"worlds": ["uniform"], "steps": 2.5, "estimators": ["ekf"], "runs": 1, "seed": 1})",
       "'steps': expected an integer"},
      {R"({"worlds": ["uniform"], "steps": 10, "estimators": ["kalman"], "runs": 1, "seed": 1})",
       "unknown estimator 'kalman'"},
      {R"({"worlds": ["uniform"], "steps": 10, "estimators": ["ekf", "ekf"], "runs": 1, "seed": 1})",
       "listed twice"},
      {R"({"worlds": ["uniform"], "steps": 10, "estimators": [], "runs": 1, "seed": 1})",
       "'estimators': expected a non-empty list"},
      {R"({"worlds": ["uniform"], "steps": 10, "estimators": ["ekf"], "runs": 0, "seed": 1})",
       "'runs': expected an integer in [1"},
      {R"({"worlds": ["uniform"], "steps": 10, "estimators": ["ekf"], "runs": 1, "seed": -3})",
       "'seed'"},
      {R"({"worlds": ["uniform"], "steps": 10, "estimators": ["ekf"], "runs": 1, "seed": 1,
           "noise": [-1]})",
       "'noise': expected a number in (0"},
      {R"({"worlds": ["uniform"], "steps": 10, "estimators": ["ekf"], "runs": 1, "seed": 1,
           "nosie": [2]})",
       "'nosie': unknown key"},
      {R"({"worlds": ["uniform", "uniform"], "steps": 10, "estimators": ["ekf"], "runs": 1,
           "seed": 1})",
       "two cells are both named uniform-s10-n1"},
      {R"({"worlds": ["uniform"], "steps": 10, "estimators": ["ekf"], "runs": 100000000,
           "seed": 1})",
       "'runs'"},
      {R"({"worlds": ["uniform"], "steps": 10, "estimators": ["ekf"], "runs": 1, "seed": 1,
           "association": 3})",
       "'association': expected known, nn or jcbb"},
      {R"({"worlds": ["uniform"], "steps": 10, "estimators": ["ekf"], "runs": 1, "seed": 1e400})",
       "number overflow"},
      {R"({"worlds": ["uniform"], "steps": 10, "estimators": ["ekf"], "runs": 1, "seed": 1, "seed": 2})",
       "the key 'seed' is given twice"},
  };
  for (const auto& [text, expected] : cases) {
    auto spec = CampaignSpec::Parse(text, "bad.json");
    ASSERT_FALSE(spec.ok()) << text;
    EXPECT_THAT(spec.status().message(), HasSubstr("bad.json")) << text;
    EXPECT_THAT(spec.status().message(), HasSubstr(expected)) << text;
  }
  // Nested 100 000 deep: refused before anything recurses over it.
  const std::string deep = R"({"worlds": ["uniform"], "steps": 10, "estimators": ["ekf"], "runs": 1,
      "seed": 1, "noise": )" +
                           std::string(100000, '[') + std::string(100000, ']') + "}";
  auto spec = CampaignSpec::Parse(deep, "deep.json");
  ASSERT_FALSE(spec.ok());
  EXPECT_THAT(spec.status().message(), HasSubstr("nested deeper than"));
}

TEST(ConsistencyRunRecord, JsonReadsBackToTheSameBitsNonFiniteIncluded) {
  ConsistencyRun run;
  run.ekf = {0.1, 1.0 / 3.0, 2.718281828459045, std::numeric_limits<double>::quiet_NaN()};
  run.graph = {std::numeric_limits<double>::infinity(), -0.0, 1e-300};
  run.times = {5.0, 10.0};
  run.graph_landmarks = {std::nextafter(1.0, 2.0)};
  run.filters.push_back({{1.5}, {2.25}, 3.125, 4, 0.1, 0.2, 0.3});
  run.graph_scores.ate = -std::numeric_limits<double>::infinity();
  auto back = ConsistencyRun::FromJson(run.ToJson());
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->ToJson(), run.ToJson());
  EXPECT_TRUE(std::isnan(back->ekf[3]));
  EXPECT_EQ(back->graph_landmarks[0], std::nextafter(1.0, 2.0));
  EXPECT_EQ(back->filters[0].joint_dof, 4);
  EXPECT_FALSE(ConsistencyRun::FromJson("{\"ekf\": [1]}").ok());
  EXPECT_FALSE(ConsistencyRun::FromJson("not json").ok());
}

// The merge of the records is the same whatever order the shards ran in,
// in this process or from the folder.
TEST(CampaignFolder, TheMergeIsTheSameBytesWhateverTheOrderTheShardsRan) {
  const CampaignSpec spec = Tiny();
  std::vector<std::optional<ShardRecord>> in_order;
  for (const Shard& s : CampaignShards(spec)) {
    auto r = RunShard(spec, s);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    in_order.emplace_back(*r);
  }
  auto expected = MergeCampaign(spec, in_order);
  ASSERT_TRUE(expected.ok()) << expected.status().ToString();
  EXPECT_TRUE(expected->missing.empty());

  const std::string dir = TempDir("order");
  auto folder = CampaignFolder::Create(dir, spec);
  ASSERT_TRUE(folder.ok()) << folder.status().ToString();
  const auto shards = folder->shards();
  for (auto it = shards.rbegin(); it != shards.rend(); ++it) {
    ASSERT_TRUE(folder->RunAndStore(*it).ok());
  }
  EXPECT_TRUE(folder->Pending().empty());
  auto merged = MergeCampaign(*folder);
  ASSERT_TRUE(merged.ok()) << merged.status().ToString();
  EXPECT_EQ(merged->json, expected->json);
  ASSERT_TRUE(WriteCampaignOutputs(spec, *merged, dir).ok());
  EXPECT_EQ(Slurp(dir + "/campaign.json"), expected->json);
  EXPECT_THAT(Slurp(dir + "/report.html"), HasSubstr("<svg"));
  EXPECT_THAT(Slurp(dir + "/cells.csv"), HasSubstr("uniform-s40-n2,uniform,40,2,graph,3,"));
  // The two noise levels are different campaigns of the same seeds.
  const auto j = nlohmann::json::parse(merged->json);
  ASSERT_EQ(j["cells"].size(), 2U);
  EXPECT_NE(j["cells"][0]["consistency"]["landmark_nees"],
            j["cells"][1]["consistency"]["landmark_nees"]);
  std::system(("rm -rf '" + dir + "'").c_str());
}

TEST(CampaignFolder, AnotherSpecInTheSameFolderIsRefused) {
  const std::string dir = TempDir("respec");
  ASSERT_TRUE(CampaignFolder::Create(dir, Tiny()).ok());
  CampaignSpec other = Tiny();
  other.seed = 6;
  auto again = CampaignFolder::Create(dir, other);
  ASSERT_FALSE(again.ok());
  EXPECT_THAT(again.status().message(), HasSubstr("another spec"));
  EXPECT_TRUE(CampaignFolder::Create(dir, Tiny()).ok());  // The same spec: a resubmission.
  std::system(("rm -rf '" + dir + "'").c_str());
}

// A shard whose record cannot be written fails, is recorded with its seed
// and error, the merge reports it missing; once the cause is gone only that
// shard runs again. A torn record does not count as done.
TEST(CampaignFolder, AFailedShardIsRecordedReportedAndRunAloneOnResubmission) {
  const std::string dir = TempDir("fail");
  auto folder = CampaignFolder::Create(dir, Tiny());
  ASSERT_TRUE(folder.ok());
  const Shard planted = folder->shards()[4];
  const std::string record = dir + "/shards/" + planted.id + ".json";
  ASSERT_EQ(::mkdir(record.c_str(), 0755), 0);  // Where the record should go: a folder.
  int failures = 0;
  for (const Shard& s : folder->shards()) failures += !folder->RunAndStore(s).ok();
  EXPECT_EQ(failures, 1);
  ASSERT_EQ(folder->Pending().size(), 1U);
  EXPECT_EQ(folder->Pending()[0].id, planted.id);
  ASSERT_EQ(folder->Failures(planted).size(), 1U);
  auto merged = MergeCampaign(*folder);
  ASSERT_TRUE(merged.ok());
  ASSERT_EQ(merged->missing.size(), 1U);
  const auto j = nlohmann::json::parse(merged->json);
  EXPECT_FALSE(j["complete"].get<bool>());
  EXPECT_EQ(j["shards"]["missing"][0]["id"], planted.id);
  EXPECT_EQ(j["shards"]["missing"][0]["seed"], planted.seed);
  EXPECT_EQ(j["cells"][1]["shards_done"], 2);

  ASSERT_EQ(::rmdir(record.c_str()), 0);
  ASSERT_TRUE(folder->RunAndStore(planted).ok());
  EXPECT_TRUE(folder->Pending().empty());
  EXPECT_TRUE(folder->Failures(planted).empty());

  // Torn: the record loses its tail; edited: a figure changes.
  const std::string text = Slurp(record);
  std::ofstream(record) << text.substr(0, text.size() / 2);
  EXPECT_FALSE(folder->Done(planted));
  std::string edited = text;
  const auto at = edited.find("\"ekf\":[") + 7;
  edited[at] = edited[at] == '1' ? '2' : '1';
  std::ofstream(record) << edited;
  auto read = folder->ReadRecord(planted);
  ASSERT_FALSE(read.ok());
  EXPECT_THAT(read.status().message(), HasSubstr("checksum"));
  std::system(("rm -rf '" + dir + "'").c_str());
}

// A record with the same id and seed from a campaign of another spec (other
// estimators, another solve interval) is not this campaign's.
TEST(CampaignFolder, ARecordOfAnotherCampaignIsNotTrusted) {
  const std::string a = TempDir("spec_a"), b = TempDir("spec_b");
  CampaignSpec other = Tiny();
  other.solve_every = 5;
  auto fa = CampaignFolder::Create(a, other);
  auto fb = CampaignFolder::Create(b, Tiny());
  ASSERT_TRUE(fa.ok() && fb.ok());
  const Shard shard = fa->shards()[0];
  ASSERT_TRUE(fa->RunAndStore(shard).ok());
  ASSERT_EQ(
      std::system(("cp '" + a + "/shards/" + shard.id + ".json' '" + b + "/shards/'").c_str()), 0);
  auto read = fb->ReadRecord(shard);
  ASSERT_FALSE(read.ok());
  EXPECT_THAT(read.status().message(), HasSubstr("another campaign"));
  EXPECT_EQ(fb->Pending().size(), fb->shards().size());
  std::system(("rm -rf '" + a + "' '" + b + "'").c_str());
}

TEST(CampaignFolder, OpenAndFindShardRefuseWhatIsNotThere) {
  EXPECT_FALSE(CampaignFolder::Open("/nonexistent/folder").ok());
  const std::string dir = TempDir("find");
  auto folder = CampaignFolder::Create(dir, Tiny());
  ASSERT_TRUE(folder.ok());
  EXPECT_TRUE(folder->FindShard("5").ok());
  EXPECT_TRUE(folder->FindShard("uniform-s40-n2-r0002").ok());
  EXPECT_FALSE(folder->FindShard("6").ok());
  EXPECT_FALSE(folder->FindShard("-1").ok());
  std::system(("rm -rf '" + dir + "'").c_str());
}

TEST(SlurmScripts, TheArrayListsThePendingIndicesAndTheScriptsUseAbsolutePaths) {
  const CampaignSpec spec = Tiny();
  std::vector<Shard> shards = CampaignShards(spec);
  EXPECT_EQ(SlurmArrayList(shards), "0-5");
  std::vector<Shard> some = {shards[0], shards[2], shards[3], shards[5]};
  EXPECT_EQ(SlurmArrayList(some), "0,2-3,5");
  const std::string dir = TempDir("slurm");
  auto folder = CampaignFolder::Create(dir, spec);
  ASSERT_TRUE(folder.ok());
  SlurmOptions options;
  options.program = "/opt/fullslam/bin/fullslam";
  options.partition = "debug";
  options.time = "00:05:00";
  options.mem = "1G";
  options.retries = 2;
  const std::string script = SlurmShardScript(*folder, some, options);
  EXPECT_THAT(script, HasSubstr("#SBATCH --array=0,2-3,5\n"));
  EXPECT_THAT(script, HasSubstr("#SBATCH --partition=debug\n"));
  EXPECT_THAT(script, HasSubstr("#SBATCH --time=00:05:00\n"));
  EXPECT_THAT(script, HasSubstr("#SBATCH --mem=1G\n"));
  EXPECT_THAT(script, HasSubstr("$(seq 0 2)"));
  EXPECT_THAT(script, HasSubstr("'/opt/fullslam/bin/fullslam' campaign shard"));
  EXPECT_THAT(SlurmMergeScript(*folder, options), HasSubstr("campaign merge"));
  options.shards_per_task = 3;
  EXPECT_EQ(SlurmTasks(some, options), 2);
  const std::string packed = SlurmShardScript(*folder, some, options);
  EXPECT_THAT(packed, HasSubstr("#SBATCH --array=0-1\n"));
  EXPECT_THAT(packed, HasSubstr("pending.txt"));
  options.shards_per_task = 1;
  // Nothing pending: nothing to submit.
  EXPECT_FALSE(SubmitToSlurm(*folder, {}, options).ok());
  // A value that could end its #SBATCH line is refused before anything is written.
  for (const auto& [partition, time, mem] :
       std::vector<std::tuple<std::string, std::string, std::string>>{
           {"debug\ntouch /tmp/x", "", ""},
           {"debug --mem=1", "", ""},
           {"", "1 2", ""},
           {"", "", "1G\n"},
           {"", "", "1G;x"}}) {
    SlurmOptions bad = options;
    bad.partition = partition;
    bad.time = time;
    bad.mem = mem;
    auto refused = SubmitToSlurm(*folder, some, bad);
    ASSERT_FALSE(refused.ok()) << partition << time << mem;
    EXPECT_EQ(refused.status().code(), StatusCode::kInvalidArgument);
  }
  // No sbatch: a clear error, not a hang.
  options.sbatch = "/nonexistent/sbatch";
  auto submitted = SubmitToSlurm(*folder, some, options);
  ASSERT_FALSE(submitted.ok());
  EXPECT_THAT(submitted.status().message(), HasSubstr("sbatch"));
  std::system(("rm -rf '" + dir + "'").c_str());
}

#ifdef FULLSLAM_CLI
// Local processes, two at once, give the merge of the in-process records;
// a program that fails every time is retried and every shard reported.
TEST(LocalExecutor, TwoProcessesGiveTheInProcessMergeAndFailuresAreRetried) {
  const CampaignSpec spec = Tiny();
  std::vector<std::optional<ShardRecord>> in_order;
  for (const Shard& s : CampaignShards(spec)) in_order.emplace_back(*RunShard(spec, s));
  auto expected = MergeCampaign(spec, in_order);
  ASSERT_TRUE(expected.ok());
  const std::string dir = TempDir("local");
  auto folder = CampaignFolder::Create(dir, spec);
  ASSERT_TRUE(folder.ok());

  LocalExecutorOptions failing;
  failing.program = "/bin/false";
  failing.jobs = 2;
  failing.retries = 2;
  auto failed = RunShardsLocally(*folder, folder->shards(), failing);
  ASSERT_TRUE(failed.ok()) << failed.status().ToString();
  EXPECT_EQ(failed->failed, 6);
  EXPECT_EQ(failed->attempts, 18);

  LocalExecutorOptions options;
  options.program = FULLSLAM_CLI;
  options.jobs = 2;
  int progress = 0;
  options.progress = [&](const Shard&, bool ok, int done, int total) {
    EXPECT_TRUE(ok);
    EXPECT_EQ(done, ++progress);
    EXPECT_EQ(total, 6);
  };
  auto report = RunShardsLocally(*folder, folder->Pending(), options);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  EXPECT_EQ(report->succeeded, 6);
  auto merged = MergeCampaign(*folder);
  ASSERT_TRUE(merged.ok());
  EXPECT_EQ(merged->json, expected->json);
  std::system(("rm -rf '" + dir + "'").c_str());
}
#endif

}  // namespace
}  // namespace fullslam

namespace fullslam {
namespace {

std::string SweepSpecText() {
  return R"({"datasets": ["loop2d.g2o", "loop3d.g2o", "duplicate_vertex.g2o"],
             "optimizers": [{"name": "gn"}, {"name": "lm-schur", "solver": "lm",
                             "linear_solver": "schur", "max_iterations": 50}]})";
}

TEST(SweepSpec, DatasetsAreTakenFromTheSpecsFolderAndOptimizersChecked) {
  auto spec = CampaignSpec::Parse(SweepSpecText(), "sweep.json", FULLSLAM_TEST_DATA_DIR);
  ASSERT_TRUE(spec.ok()) << spec.status().ToString();
  EXPECT_EQ(spec->kind, CampaignKind::kSweep);
  EXPECT_EQ(spec->datasets[0], std::string(FULLSLAM_TEST_DATA_DIR) + "/loop2d.g2o");
  const auto shards = CampaignShards(*spec);
  ASSERT_EQ(shards.size(), 6U);
  EXPECT_EQ(shards[1].id, "loop2d-lm-schur");
  EXPECT_EQ(shards[5].id, "duplicate_vertex-lm-schur");
  auto again = CampaignSpec::Parse(spec->ToJson(), "normalized");
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->ToJson(), spec->ToJson());

  const std::pair<const char*, const char*> cases[] = {
      {R"({"datasets": ["a.g2o"]})", "'optimizers': required"},
      {R"({"datasets": [], "optimizers": [{"name": "x"}]})", "'datasets': expected a non-empty"},
      {R"({"datasets": ["a.g2o"], "optimizers": [{"solver": "lm"}]})", "optimizers[0].name"},
      {R"({"datasets": ["a.g2o"], "optimizers": [{"name": "x", "solvr": "lm"}]})",
       "optimizers[0].solvr': unknown key"},
      {R"({"datasets": ["a.g2o"], "optimizers": [{"name": "x", "solver": "newton"}]})", "newton"},
      {R"({"datasets": ["a.g2o"], "optimizers": [{"name": "x", "max_iterations": -1}]})",
       "max_iterations"},
      {R"({"datasets": ["a.g2o"], "optimizers": [{"name": "a b"}]})", "letters, digits"},
      {R"({"datasets": ["a.g2o"], "optimizers": [{"name": "x"}, {"name": "x"}]})",
       "both named a-x"},
      {R"({"datasets": ["a.g2o"], "optimizers": [{"name": "x", "robust": "tukey:-1"}]})",
       "optimizers[0]"},
      {R"({"datasets": ["a.g2o"], "optimizers": [{"name": "x"}], "runs": 3})",
       "'runs': unknown key"},
  };
  for (const auto& [text, expected] : cases) {
    auto bad = CampaignSpec::Parse(text, "bad.json");
    ASSERT_FALSE(bad.ok()) << text;
    EXPECT_THAT(bad.status().message(), HasSubstr(expected)) << text;
  }
}

// Every solve ends where the optimizer ends on the file; a file that does
// not parse is a result (failed), a file gone is the shard's failure.
TEST(Sweep, EachCellIsTheOptimizersSolveAndAGoneFileFailsTheShard) {
  auto spec = CampaignSpec::Parse(SweepSpecText(), "sweep.json", FULLSLAM_TEST_DATA_DIR);
  ASSERT_TRUE(spec.ok());
  const std::string dir = TempDir("sweep");
  auto folder = CampaignFolder::Create(dir, *spec);
  ASSERT_TRUE(folder.ok());
  for (const Shard& s : folder->shards()) ASSERT_TRUE(folder->RunAndStore(s).ok()) << s.id;
  auto merged = MergeCampaign(*folder);
  ASSERT_TRUE(merged.ok()) << merged.status().ToString();
  ASSERT_TRUE(WriteCampaignOutputs(*spec, *merged, dir).ok());
  const auto j = nlohmann::json::parse(merged->json);
  EXPECT_TRUE(j["complete"].get<bool>());
  ASSERT_EQ(j["cells"].size(), 6U);
  for (int c = 0; c < 4; ++c) {
    const auto& r = j["cells"][c]["result"];
    EXPECT_EQ(j["cells"][c]["status"], "ok");
    EXPECT_LE(r["final_chi2"].get<double>(), r["initial_chi2"].get<double>());
    EXPECT_LT(r["final_chi2"].get<double>(), 1e-6);  // The fixtures are consistent loops.
    EXPECT_EQ(r["termination"], "converged");
  }
  EXPECT_EQ(j["cells"][4]["status"], "failed");
  EXPECT_THAT(j["cells"][4]["error"].get<std::string>(), HasSubstr("duplicate_vertex.g2o"));
  EXPECT_THAT(Slurp(dir + "/results.csv"), HasSubstr("loop3d-gn,"));
  EXPECT_THAT(Slurp(dir + "/report.html"), HasSubstr("Benchmark sweep"));

  EXPECT_THAT(Slurp(dir + "/shards.csv"), HasSubstr(",loop2d-gn,0,ok,"));

  // A binary file is a failed cell (its parse error quoted in valid JSON);
  // a comma in a file name is quoted in results.csv.
  std::string garbage(3000, '\0');
  for (std::size_t i = 0; i < garbage.size(); ++i)
    garbage[i] = static_cast<char>((i * 7919 + 13) % 256);
  std::ofstream(dir + "/com,ma.g2o", std::ios::binary) << garbage;
  auto binary = CampaignSpec::Parse(
      R"({"datasets": ["com,ma.g2o"], "optimizers": [{"name": "gn"}]})", "binary.json", dir);
  ASSERT_TRUE(binary.ok()) << binary.status().ToString();
  const std::string bdir = dir + "/binary";
  auto bfolder = CampaignFolder::Create(bdir, *binary);
  ASSERT_TRUE(bfolder.ok());
  ASSERT_TRUE(bfolder->RunAndStore(bfolder->shards()[0]).ok());
  auto bmerge = MergeCampaign(*bfolder);
  ASSERT_TRUE(bmerge.ok());
  EXPECT_TRUE(bmerge->missing.empty());
  EXPECT_EQ(nlohmann::json::parse(bmerge->json)["cells"][0]["status"], "failed");
  ASSERT_TRUE(WriteCampaignOutputs(*binary, *bmerge, bdir).ok());
  EXPECT_THAT(Slurp(bdir + "/results.csv"), HasSubstr(",\"" + dir + "/com,ma.g2o\","));

  CampaignSpec gone = *spec;
  gone.datasets[0] = dir + "/no_such.g2o";
  auto record = RunShard(gone, CampaignShards(gone)[0]);
  ASSERT_FALSE(record.ok());
  EXPECT_EQ(record.status().code(), StatusCode::kIoError);
  std::system(("rm -rf '" + dir + "'").c_str());
}

}  // namespace
}  // namespace fullslam
