// The executors: child processes started with posix_spawn (no shell), and
// Slurm's sbatch for a cluster.
#include "fullslam/campaign/executors.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstring>
#include <deque>
#include <map>
#include <sstream>
#include <thread>

#include "campaign/files.h"

namespace fullslam {
namespace {

// Starts `args` (args[0] found on PATH when it has no '/'); stdout and
// stderr go to `output_fd` when it is >= 0.
Result<pid_t> Spawn(const std::vector<std::string>& args, int output_fd) {
  std::vector<char*> argv;
  argv.reserve(args.size() + 1);
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  if (output_fd >= 0) {
    posix_spawn_file_actions_adddup2(&actions, output_fd, STDOUT_FILENO);
    posix_spawn_file_actions_adddup2(&actions, output_fd, STDERR_FILENO);
  }
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    return Status::IoError("cannot start '" + args[0] + "': " + std::strerror(rc));
  }
  return pid;
}

std::string DescribeExit(int status) {
  if (WIFSIGNALED(status)) {
    return std::string("killed by signal ") + std::to_string(WTERMSIG(status)) + " (" +
           strsignal(WTERMSIG(status)) + ")";
  }
  return "exit code " + std::to_string(WEXITSTATUS(status));
}

// Runs `args` to the end; returns its exit status and standard output.
Result<std::pair<int, std::string>> RunCapturingOutput(const std::vector<std::string>& args) {
  int fds[2];
  if (::pipe(fds) != 0) return Status::IoError(std::string("pipe: ") + std::strerror(errno));
  auto pid = Spawn(args, fds[1]);
  ::close(fds[1]);
  if (!pid.ok()) {
    ::close(fds[0]);
    return pid.status();
  }
  std::string output;
  char buffer[4096];
  for (;;) {
    const ssize_t n = ::read(fds[0], buffer, sizeof buffer);
    if (n > 0) {
      output.append(buffer, static_cast<std::size_t>(n));
    } else if (n == 0 || errno != EINTR) {
      break;
    }
  }
  ::close(fds[0]);
  int status = 0;
  while (::waitpid(*pid, &status, 0) < 0 && errno == EINTR) {
  }
  return std::make_pair(status, output);
}

std::string Quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

Result<std::string> AbsolutePath(const std::string& path) {
  char* real = ::realpath(path.c_str(), nullptr);
  if (real == nullptr) return Status::IoError("'" + path + "': " + std::strerror(errno));
  std::string out = real;
  std::free(real);
  return out;
}

struct Running {
  Shard shard;
  int attempt = 0;
  std::size_t failures_before = 0;  // Its recorded failures when it started.
};

// Starts one attempt of the shard, its output appended to its log.
Result<pid_t> StartShard(const CampaignFolder& folder,
                         const Shard& shard,
                         const LocalExecutorOptions& options) {
  const std::string log = folder.dir() + "/logs/" + shard.id + ".out";
  const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd < 0) return Status::IoError("cannot open '" + log + "': " + std::strerror(errno));
  auto pid = Spawn(
      {options.program, "campaign", "shard", folder.dir(), std::to_string(shard.index), "--quiet"},
      fd);
  ::close(fd);
  return pid;
}

void StopAll(const std::map<pid_t, Running>& running) {
  for (const auto& [pid, r] : running) ::kill(pid, SIGTERM);
  for (const auto& [pid, r] : running) {
    int status = 0;
    while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
  }
}

}  // namespace

Result<ExecutionReport> RunShardsLocally(const CampaignFolder& folder,
                                         const std::vector<Shard>& shards,
                                         const LocalExecutorOptions& options) {
  if (options.jobs < 1) return Status::InvalidArgument("--jobs must be >= 1");
  if (options.retries < 0) return Status::InvalidArgument("--retries must be >= 0");
  if (Status s = internal::MakeFolder(folder.dir() + "/logs"); !s.ok()) return s;
  // One executor per folder at a time: a second would run the same shards.
  const std::string lock_path = folder.dir() + "/campaign.lock";
  const int lock = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock < 0) return Status::IoError("cannot open '" + lock_path + "': " + std::strerror(errno));
  if (::flock(lock, LOCK_EX | LOCK_NB) != 0) {
    ::close(lock);
    return Status::InvalidArgument("another process runs the shards of '" + folder.dir() +
                                   "' now (it holds campaign.lock); wait for it, or stop it");
  }
  struct Unlock {
    int fd;
    ~Unlock() { ::close(fd); }
  } unlock{lock};
  ExecutionReport report;
  std::deque<Running> queue;
  for (const Shard& s : shards) queue.push_back({s, 0});
  std::map<pid_t, Running> running;
  const int total = static_cast<int>(shards.size());
  while (!queue.empty() || !running.empty()) {
    while (!queue.empty() && static_cast<int>(running.size()) < options.jobs) {
      auto pid = StartShard(folder, queue.front().shard, options);
      if (!pid.ok()) {
        StopAll(running);
        return pid.status();
      }
      queue.front().failures_before = folder.Failures(queue.front().shard).size();
      running[*pid] = queue.front();
      queue.pop_front();
      ++report.attempts;
    }
    if (options.keep_going && !options.keep_going()) {
      StopAll(running);
      return Status::Cancelled("interrupted; the shards that ended are stored");
    }
    bool reaped = false;
    for (auto it = running.begin(); it != running.end();) {
      int status = 0;
      if (::waitpid(it->first, &status, WNOHANG) != it->first) {
        ++it;
        continue;
      }
      reaped = true;
      Running r = it->second;
      it = running.erase(it);
      const bool ok = WIFEXITED(status) && WEXITSTATUS(status) == 0 && folder.Done(r.shard);
      // A shard that failed with an error has recorded it; a crash cannot.
      if (!ok && folder.Failures(r.shard).size() == r.failures_before) {
        (void)folder.RecordFailure(
            r.shard, DescribeExit(status) + " (its output: logs/" + r.shard.id + ".out)");
      }
      if (!ok && r.attempt < options.retries) {
        queue.push_back({r.shard, r.attempt + 1});
        continue;
      }
      ok ? ++report.succeeded : ++report.failed;
      if (options.progress) options.progress(r.shard, ok, report.succeeded + report.failed, total);
    }
    if (!reaped) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return report;
}

std::string SlurmArrayList(const std::vector<Shard>& shards) {
  std::ostringstream list;
  for (std::size_t i = 0; i < shards.size();) {
    std::size_t j = i;
    while (j + 1 < shards.size() && shards[j + 1].index == shards[j].index + 1) ++j;
    if (i > 0) list << ',';
    list << shards[i].index;
    if (j > i) list << '-' << shards[j].index;
    i = j + 1;
  }
  return list.str();
}

namespace {

// What Slurm takes literally in an output file name: % starts a pattern
// (%a, %j) and \\ escapes; both doubled.
std::string SlurmFilename(const std::string& path) {
  std::string out;
  for (char c : path) {
    if (c == '%' || c == '\\') out += c;
    out += c;
  }
  return out;
}

// A value of a directive: only the characters Slurm's values use, so that
// nothing can end the #SBATCH line or the option (a newline there would be
// a command in the script).
Status CheckDirective(const std::string& flag,
                      const std::string& value,
                      const char* allowed,
                      const char* what) {
  if (value.empty()) return Status::Ok();
  if (value.find_first_not_of(allowed) != std::string::npos) {
    return Status::InvalidArgument(flag + " '" + value + "': expected " + what);
  }
  return Status::Ok();
}

std::string Directives(const std::string& name, const SlurmOptions& options) {
  std::ostringstream s;
  s << "#SBATCH --job-name=" << name << "\n";
  if (!options.partition.empty()) s << "#SBATCH --partition=" << options.partition << "\n";
  if (!options.time.empty()) s << "#SBATCH --time=" << options.time << "\n";
  if (!options.mem.empty()) s << "#SBATCH --mem=" << options.mem << "\n";
  return s.str();
}

}  // namespace

int SlurmTasks(const std::vector<Shard>& shards, const SlurmOptions& options) {
  const auto k = static_cast<std::size_t>(std::max(options.shards_per_task, 1));
  return static_cast<int>((shards.size() + k - 1) / k);
}

std::string SlurmShardScript(const CampaignFolder& folder,
                             const std::vector<Shard>& shards,
                             const SlurmOptions& options) {
  const std::string& dir = folder.dir();
  const int k = std::max(options.shards_per_task, 1);
  std::ostringstream s;
  s << "#!/bin/bash\n"
    << "# A fullslam campaign: the pending shards as a Slurm array job. Written by\n"
    << "# `fullslam campaign --slurm`; the shards are those of " << dir << "/spec.json.\n"
    << Directives("fullslam-shards", options);
  if (k == 1) {
    s << "# One task per shard: the array index is the shard's index.\n"
      << "#SBATCH --array=" << SlurmArrayList(shards) << "\n";
  } else {
    s << "# " << k << " shards per task: task t runs lines t*" << k << "+1 to (t+1)*" << k
      << " of slurm/pending.txt.\n"
      << "#SBATCH --array=0-" << SlurmTasks(shards, options) - 1 << "\n";
  }
  s << "#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n"
    << "# (--chdir and --output are on sbatch's command line: a path may hold any character.)\n";
  if (k == 1) {
    s << "shards=$SLURM_ARRAY_TASK_ID\n";
  } else {
    s << "first=$((SLURM_ARRAY_TASK_ID * " << k << " + 1))\n"
      << "shards=$(sed -n \"${first},$((first + " << k - 1 << "))p\" "
      << Quote(dir + "/slurm/pending.txt") << ")\n";
  }
  s << "# Each shard is retried here, " << options.retries
    << " more time(s) after a failure, as the local executor does.\n"
    << "status=0\n"
    << "for shard in $shards; do\n"
    << "  done_=0\n"
    << "  for attempt in $(seq 0 " << options.retries << "); do\n"
    << "    if " << Quote(options.program) << " campaign shard " << Quote(dir)
    << " \"$shard\" --quiet; then done_=1; break; fi\n"
    << "  done\n"
    << "  [[ $done_ == 1 ]] || status=1\n"
    << "done\n"
    << "exit $status\n";
  return s.str();
}

std::string SlurmMergeScript(const CampaignFolder& folder, const SlurmOptions& options) {
  const std::string& dir = folder.dir();
  std::ostringstream s;
  s << "#!/bin/bash\n"
    << "# Merges the campaign once every shard task has ended (a dependent job).\n"
    << Directives("fullslam-merge", options) << "#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1\n"
    << "# (--chdir and --output are on sbatch's command line: a path may hold any character.)\n"
    << "exec " << Quote(options.program) << " campaign merge " << Quote(dir) << "\n";
  return s.str();
}

namespace {

Status WriteScript(const std::string& path, const std::string& text) {
  if (Status s = internal::WriteText(path, text); !s.ok()) return s;
  if (::chmod(path.c_str(), 0755) != 0) {
    return Status::IoError("chmod '" + path + "': " + std::strerror(errno));
  }
  return Status::Ok();
}

// sbatch --parsable ARGS SCRIPT → the job id.
Result<std::string> Sbatch(const SlurmOptions& options,
                           const std::vector<std::string>& args,
                           const std::string& script,
                           int* exit_code) {
  std::vector<std::string> command = {options.sbatch, "--parsable"};
  command.insert(command.end(), args.begin(), args.end());
  command.push_back(script);
  auto result = RunCapturingOutput(command);
  if (!result.ok()) return result.status();
  const auto& [status, output] = *result;
  std::string id = output.substr(0, output.find_first_of(";\n"));
  if (exit_code != nullptr && WIFEXITED(status)) *exit_code = WEXITSTATUS(status);
  if (id.empty() || id.find_first_not_of("0123456789_") != std::string::npos) {
    return Status::IoError("sbatch " + script + " failed (" + DescribeExit(status) +
                           "): " + output);
  }
  if (exit_code == nullptr && !(WIFEXITED(status) && WEXITSTATUS(status) == 0)) {
    return Status::IoError("sbatch " + script + " failed (" + DescribeExit(status) +
                           "): " + output);
  }
  return id;
}

}  // namespace

Status ValidateSlurmOptions(const SlurmOptions& options) {
  if (options.retries < 0) return Status::InvalidArgument("--retries must be >= 0");
  if (options.shards_per_task < 1) return Status::InvalidArgument("--shards-per-task must be >= 1");
  const char* alnum = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";
  if (Status s = CheckDirective("--partition",
                                options.partition,
                                (std::string(alnum) + "_.-,").c_str(),
                                "partition names (letters, digits, _ . - ,)");
      !s.ok()) {
    return s;
  }
  if (Status s = CheckDirective("--time",
                                options.time,
                                "0123456789:-",
                                "a Slurm time: minutes, MM:SS, HH:MM:SS or D-HH:MM:SS");
      !s.ok()) {
    return s;
  }
  if (Status s = CheckDirective(
          "--mem", options.mem, "0123456789KMGTkmgt", "a size: a number with K, M, G or T");
      !s.ok()) {
    return s;
  }
  return Status::Ok();
}

Result<SlurmSubmission> SubmitToSlurm(const CampaignFolder& folder,
                                      const std::vector<Shard>& pending,
                                      const SlurmOptions& options) {
  if (pending.empty()) {
    return Status::InvalidArgument("every shard of '" + folder.dir() +
                                   "' is done; nothing to submit (run `fullslam campaign merge`)");
  }
  if (Status s = ValidateSlurmOptions(options); !s.ok()) return s;
  auto dir = AbsolutePath(folder.dir());
  if (!dir.ok()) return dir.status();
  auto absolute = CampaignFolder::Open(*dir);
  if (!absolute.ok()) return absolute.status();
  if (Status s = internal::MakeFolder(*dir + "/slurm"); !s.ok()) return s;
  const std::string shard_script = *dir + "/slurm/shards.sh";
  const std::string merge_script = *dir + "/slurm/merge.sh";
  std::ostringstream list;
  for (const Shard& shard : pending) list << shard.index << "\n";
  if (Status s = WriteScript(*dir + "/slurm/pending.txt", list.str()); !s.ok()) return s;
  if (Status s = WriteScript(shard_script, SlurmShardScript(*absolute, pending, options)); !s.ok())
    return s;
  if (Status s = WriteScript(merge_script, SlurmMergeScript(*absolute, options)); !s.ok()) return s;
  SlurmSubmission submission;
  submission.tasks = SlurmTasks(pending, options);
  submission.shards = static_cast<int>(pending.size());
  const std::vector<std::string> where = {"--chdir=" + *dir};
  std::vector<std::string> array_args = where;
  array_args.push_back("--output=" + SlurmFilename(*dir) + "/slurm/task-%a.out");
  auto array = Sbatch(options, array_args, shard_script, nullptr);
  if (!array.ok()) return array.status();
  submission.array_job = *array;
  std::vector<std::string> merge_args = where;
  merge_args.push_back("--output=" + SlurmFilename(*dir) + "/slurm/merge.out");
  merge_args.push_back("--dependency=afterany:" + *array);
  if (options.wait) merge_args.emplace_back("--wait");
  auto merge = Sbatch(
      options, merge_args, merge_script, options.wait ? &submission.merge_exit_code : nullptr);
  if (!merge.ok()) return merge.status();
  submission.merge_job = *merge;
  return submission;
}

}  // namespace fullslam
