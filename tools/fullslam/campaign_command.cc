// fullslam campaign SPEC.json -o DIR [--jobs N | --slurm ...]: a consistency
// campaign in shards (campaign/campaign.h): expands the spec into DIR, runs
// the pending shards with local processes or submits them to Slurm as an
// array job with a dependent merge (campaign/executors.h), and merges.
//   fullslam campaign merge DIR         sums the shards done into
//                                       campaign.json, CSV tables, report.html
//   fullslam campaign shard DIR SHARD   runs one shard (what executors start)
// Exit codes: 0 when every shard is done and merged; 1 when shards are
// missing after the retries (the merge is written and names them), or on
// an error; 2 on bad usage.
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <algorithm>
#include <climits>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>

#include <CLI/CLI.hpp>

#include "fullslam/campaign/campaign.h"
#include "fullslam/campaign/executors.h"
#include "fullslam/cli.h"
#include "fullslam/commands.h"
#include "fullslam/interrupt.h"
#include "fullslam/io/atomic_file.h"

namespace fullslam::tools {
namespace {

struct CampaignArgs {
  std::string spec_path;
  std::string output_dir;
  int jobs = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  int retries = 1;
  bool slurm = false;
  int shards_per_task = 1;
  std::string partition, time, mem;
  bool wait = false;
  bool quiet = false;
  // merge / shard.
  std::string dir;
  std::string shard;
};

// This executable, for the processes an executor starts.
Result<std::string> SelfPath() {
  char path[PATH_MAX + 1] = {};
  const ssize_t n = ::readlink("/proc/self/exe", path, PATH_MAX);
  if (n <= 0) return Status::IoError("cannot find this program's path (/proc/self/exe)");
  return std::string(path, static_cast<std::size_t>(n));
}

Result<CampaignSpec> ReadSpec(const std::string& path) {
  // A FIFO or a device would block or never end: a spec is a file.
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0)
    return Status::IoError("cannot read the spec '" + path + "': " + std::strerror(errno));
  if (!S_ISREG(st.st_mode)) return Status::IoError("the spec '" + path + "' is not a regular file");
  std::ifstream in(path);
  if (!in) return Status::IoError("cannot read the spec '" + path + "'");
  std::ostringstream text;
  text << in.rdbuf();
  // A sweep's relative paths are the spec's folder's; the folder keeps them absolute.
  char* real = ::realpath(path.c_str(), nullptr);
  std::string folder = real != nullptr ? real : path;
  std::free(real);
  folder = folder.substr(0, folder.find_last_of('/'));
  auto spec = CampaignSpec::Parse(text.str(), path, folder);
  if (!spec.ok()) return spec.status();
  for (const std::string& dataset : spec->datasets) {
    if (::stat(dataset.c_str(), &st) != 0 || !S_ISREG(st.st_mode) ||
        ::access(dataset.c_str(), R_OK) != 0) {
      return Status::IoError(path + ": 'datasets': '" + dataset + "' is not a readable file");
    }
  }
  return spec;
}

// Merges the folder and reports; kExitFailure when shards are missing.
int MergeAndReport(const CampaignFolder& folder, const Console& console) {
  auto merge = MergeCampaign(folder);
  if (!merge.ok()) return console.Error(merge.status());
  if (Status s = WriteCampaignOutputs(folder.spec(), *merge, folder.dir()); !s.ok()) {
    return console.Error(s);
  }
  for (const auto& m : merge->missing) {
    const std::string why =
        m.failures.empty()
            ? "it has not run, or its failures could not be recorded (logs/" + m.shard.id + ".out)"
            : m.failures.back();
    if (folder.spec().kind == CampaignKind::kSweep) {
      console.Result("shard %s is missing: %s", m.shard.id.c_str(), why.c_str());
    } else {
      console.Result("shard %s (seed %llu) is missing: %s",
                     m.shard.id.c_str(),
                     static_cast<unsigned long long>(m.shard.seed),
                     why.c_str());
    }
  }
  console.Result("campaign %s: %zu of %zu shards done, %zu cells -> %s/campaign.json",
                 merge->missing.empty() ? "complete" : "incomplete",
                 merge->records.size(),
                 folder.shards().size(),
                 merge->cells.size(),
                 folder.dir().c_str());
  return merge->missing.empty() ? kExitOk : kExitFailure;
}

int RunLocally(const CampaignFolder& folder, const CampaignArgs& args, const Console& console) {
  const std::vector<Shard> pending = folder.Pending();
  console.Progress("fullslam campaign: %zu of %zu shards to run, %d at once",
                   pending.size(),
                   folder.shards().size(),
                   args.jobs);
  LocalExecutorOptions options;
  // This very executable, even if a rebuild replaces the file meanwhile:
  // every shard of the run is computed by the same program.
  options.program = "/proc/self/exe";
  options.jobs = args.jobs;
  options.retries = args.retries;
  options.keep_going = [] { return !Interrupted(); };
  options.progress = [&console](const Shard& shard, bool ok, int done, int total) {
    console.Progress("fullslam campaign: %d/%d shard %s %s",
                     done,
                     total,
                     shard.id.c_str(),
                     ok ? "done" : "failed");
  };
  auto report = RunShardsLocally(folder, pending, options);
  if (!report.ok()) return console.Error(report.status());
  return MergeAndReport(folder, console);
}

SlurmOptions SlurmOptionsOf(const CampaignArgs& args) {
  SlurmOptions options;
  options.partition = args.partition;
  options.time = args.time;
  options.mem = args.mem;
  options.retries = args.retries;
  options.shards_per_task = args.shards_per_task;
  options.wait = args.wait;
  return options;
}

int Submit(const CampaignFolder& folder, const CampaignArgs& args, const Console& console) {
  auto self = SelfPath();
  if (!self.ok()) return console.Error(self.status());
  SlurmOptions options = SlurmOptionsOf(args);
  options.program = *self;
  const std::vector<Shard> pending = folder.Pending();
  if (pending.empty()) return MergeAndReport(folder, console);
  auto submission = SubmitToSlurm(folder, pending, options);
  if (!submission.ok()) return console.Error(submission.status());
  console.Result(
      "submitted %d shards in %d tasks as Slurm array job %s; the merge is job %s (after it)",
      submission->shards,
      submission->tasks,
      submission->array_job.c_str(),
      submission->merge_job.c_str());
  if (!args.wait) return kExitOk;
  // The merge job has ended: report what it wrote.
  return MergeAndReport(folder, console);
}

int RunCampaign(const CampaignArgs& args) {
  const Console console("campaign", args.quiet);
  EnableGracefulStop();
  if (args.spec_path.empty()) {
    return console.UsageError("expected SPEC.json -o DIR, or the subcommand merge or shard");
  }
  if (args.output_dir.empty()) return console.UsageError("-o,--output is required");
  if (!args.slurm && (!args.partition.empty() || !args.time.empty() || !args.mem.empty() ||
                      args.wait || args.shards_per_task != 1)) {
    return console.UsageError(
        "--partition, --time, --mem, --shards-per-task and --wait go with --slurm");
  }
  if (Status s = ValidateSlurmOptions(SlurmOptionsOf(args)); args.slurm && !s.ok()) {
    return console.UsageError(s);
  }
  auto spec = ReadSpec(args.spec_path);
  if (!spec.ok()) return console.ErrorOrUsage(spec.status());
  // The folder keeps its own normalized copy as spec.json: the user's spec
  // cannot be that file (it would be compared with itself, or replaced).
  auto given = IdentifyFile(args.spec_path);
  auto own = IdentifyFile(args.output_dir + "/spec.json");
  if (given.ok() && own.ok() && *given == *own) {
    return console.UsageError("the spec '" + args.spec_path + "' is " + args.output_dir +
                              "/spec.json, the campaign's own copy; keep the spec outside -o");
  }
  auto folder = CampaignFolder::Create(args.output_dir, *spec);
  if (!folder.ok()) return console.ErrorOrUsage(folder.status());
  return args.slurm ? Submit(*folder, args, console) : RunLocally(*folder, args, console);
}

int RunMerge(const CampaignArgs& args) {
  const Console console("campaign merge", args.quiet);
  auto folder = CampaignFolder::Open(args.dir);
  if (!folder.ok()) return console.Error(folder.status());
  return MergeAndReport(*folder, console);
}

int RunOneShard(const CampaignArgs& args) {
  const Console console("campaign shard", args.quiet);
  EnableGracefulStop();
  auto folder = CampaignFolder::Open(args.dir);
  if (!folder.ok()) return console.Error(folder.status());
  auto shard = folder->FindShard(args.shard);
  if (!shard.ok()) return console.UsageError(shard.status());
  if (Status s = folder->RunAndStore(*shard, [] { return !Interrupted(); }); !s.ok()) {
    return console.Error(s);
  }
  console.Progress("fullslam campaign shard: %s done", shard->id.c_str());
  return kExitOk;
}

void AddSubcommands(CLI::App* cmd,
                    std::function<int()>* run,
                    const std::shared_ptr<CampaignArgs>& args) {
  CLI::App* merge = cmd->add_subcommand(
      "merge", "Merge a campaign folder's shards into campaign.json, CSV tables and report.html");
  merge->add_option("DIR", args->dir, "Campaign folder")->required();
  AddQuietFlag(merge, &args->quiet);
  merge->callback([run, args] { *run = [args] { return RunMerge(*args); }; });
  CLI::App* shard = cmd->add_subcommand("shard", "Run one shard of a campaign folder");
  shard->add_option("DIR", args->dir, "Campaign folder")->required();
  shard->add_option("SHARD", args->shard, "Shard index or id")->required();
  AddQuietFlag(shard, &args->quiet);
  shard->callback([run, args] { *run = [args] { return RunOneShard(*args); }; });
}

}  // namespace

void AddCampaignCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<CampaignArgs>();
  CLI::App* cmd = app->add_subcommand(
      "campaign", "A consistency campaign in shards: local processes or a Slurm array job");
  cmd->add_option("SPEC",
                  args->spec_path,
                  "Campaign spec (JSON: worlds, steps, estimators, runs, seed; noise, ...)");
  cmd->add_option("-o,--output", args->output_dir, "Campaign folder (resumable: rerun to finish)");
  cmd->add_option("--jobs", args->jobs, "Local processes at once (default: the CPUs)")
      ->check(Integer(1, 4096))
      ->capture_default_str();
  cmd->add_option("--retries", args->retries, "Attempts after a shard's failure")
      ->check(Integer(0, 100))
      ->capture_default_str();
  cmd->add_flag("--slurm", args->slurm, "Submit to Slurm (sbatch --array) instead of running here");
  cmd->add_option("--partition", args->partition, "Slurm partition (--slurm)");
  cmd->add_option("--time", args->time, "Slurm time limit per task, e.g. 00:10:00 (--slurm)");
  cmd->add_option("--mem", args->mem, "Slurm memory per task, e.g. 1G (--slurm)");
  cmd->add_option(
         "--shards-per-task", args->shards_per_task, "Shards per Slurm array task (--slurm)")
      ->check(Integer(1, 1000000))
      ->capture_default_str();
  cmd->add_flag("--wait", args->wait, "Wait for the Slurm merge job to end (--slurm)");
  AddQuietFlag(cmd, &args->quiet);
  AddSubcommands(cmd, run, args);
  cmd->require_subcommand(0, 1);
  cmd->callback([run, args, cmd] {
    if (cmd->get_subcommands().empty()) *run = [args] { return RunCampaign(*args); };
  });
}

}  // namespace fullslam::tools
