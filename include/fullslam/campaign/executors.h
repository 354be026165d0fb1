// fullslam/campaign/executors.h
//
// What runs a campaign's shards (campaign/campaign.h). No scheduler of our
// own: each shard is one process, `PROGRAM campaign shard DIR INDEX`, which
// runs the shard and stores its record (or records its failure) in the
// folder; an executor only starts those processes and retries a failed one.
//  - RunShardsLocally: up to `jobs` processes at once on this machine; a
//    process that fails (an error, a crash, a signal) is started again up
//    to `retries` more times; its output goes to DIR/logs/<id>.out.
//  - SubmitToSlurm: writes DIR/slurm/shards.sh, an array job with one task
//    per pending shard (the array indices are the shard indices) or, with
//    shards_per_task K > 1, one task per K of them (DIR/slurm/pending.txt
//    lists them: fewer, longer tasks for short shards, whose start-up on a
//    cluster would otherwise cost more than their run, and arrays within
//    Slurm's MaxArraySize), and
//    DIR/slurm/merge.sh, then submits both with Slurm's own sbatch — the
//    merge as a job that depends on the array (afterany), so it runs once
//    every task has ended, however it ended. Slurm does placement,
//    accounting and the node's limits (--partition, --time, --mem passed
//    through); the task retries the shard itself, like the local executor.
// RunShardsLocally holds DIR/campaign.lock (flock) while it runs: a second
// executor on the folder is refused rather than running the same shards.
// Thread-safety: the functions are stateless; RunShardsLocally waits for
// its children and must not run beside another caller of waitpid(-1).
#ifndef FULLSLAM_CAMPAIGN_EXECUTORS_H_
#define FULLSLAM_CAMPAIGN_EXECUTORS_H_

#include <functional>
#include <string>
#include <vector>

#include "fullslam/campaign/campaign.h"
#include "fullslam/common/status.h"

namespace fullslam {

struct LocalExecutorOptions {
  std::string program;  // The fullslam executable.
  int jobs = 1;         // Processes at once.
  int retries = 1;      // Attempts after a shard's first failure.
  // Asked while waiting; false stops the children (SIGTERM) and returns kCancelled.
  std::function<bool()> keep_going;
  // After each shard's last attempt: (shard, succeeded, shards ended, shards).
  std::function<void(const Shard&, bool, int, int)> progress;
};

struct ExecutionReport {
  int succeeded = 0;
  int failed = 0;  // After every retry.
  int attempts = 0;
};

Result<ExecutionReport> RunShardsLocally(const CampaignFolder& folder,
                                         const std::vector<Shard>& shards,
                                         const LocalExecutorOptions& options);

struct SlurmOptions {
  std::string program;               // The fullslam executable, as the nodes see it.
  std::string partition, time, mem;  // sbatch's --partition, --time, --mem when set.
  int retries = 1;                   // Attempts after a shard's first failure, in its task.
  int shards_per_task = 1;           // Shards one array task runs, one after the other.
  bool wait = false;                 // Block until the merge job has ended (sbatch --wait).
  std::string sbatch = "sbatch";     // The sbatch command (found on PATH).
};

// "0-3,7,9-10": Slurm's --array list for the indices (ascending).
// Array tasks for the shards: ⌈shards / shards_per_task⌉.
int SlurmTasks(const std::vector<Shard>& shards, const SlurmOptions& options);
std::string SlurmArrayList(const std::vector<Shard>& shards);
// The two job scripts, as SubmitToSlurm writes them (paths absolute).
std::string SlurmShardScript(const CampaignFolder& folder,
                             const std::vector<Shard>& shards,
                             const SlurmOptions& options);
std::string SlurmMergeScript(const CampaignFolder& folder, const SlurmOptions& options);

struct SlurmSubmission {
  std::string array_job;  // Slurm's job ids.
  std::string merge_job;
  int tasks = 0;             // Array tasks …
  int shards = 0;            // … for this many shards.
  int merge_exit_code = -1;  // With `wait`: the merge job's exit code.
};
// --partition, --time and --mem hold only the characters of their Slurm
// values (nothing that could end a #SBATCH line: a newline there would be a
// command in the script); retries >= 0, shards_per_task >= 1.
Status ValidateSlurmOptions(const SlurmOptions& options);
// Nothing pending: an error (there is nothing to submit; merge instead).
Result<SlurmSubmission> SubmitToSlurm(const CampaignFolder& folder,
                                      const std::vector<Shard>& pending,
                                      const SlurmOptions& options);

}  // namespace fullslam

#endif  // FULLSLAM_CAMPAIGN_EXECUTORS_H_
