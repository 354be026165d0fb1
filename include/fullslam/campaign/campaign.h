// fullslam/campaign/campaign.h
//
// A campaign: a study too big for one process, of one of two kinds —
//  - consistency: a Monte Carlo study, worlds × steps × noise scalings ×
//    runs, every run scoring the same estimators (slam/consistency.h);
//  - sweep: a benchmark sweep, graph files × optimizer configurations, each
//    file read, initialised and solved as `fullslam optimize` does.
// A JSON spec names the axes; the campaign
// expands into shards, one simulated run (or one solve) each, with an id and a seed that
// depend on the spec alone; each shard's record is stored in the campaign
// folder, checksummed, by whichever process ran it (campaign/executors.h:
// local processes or a Slurm array job); the merge sums the records cell by
// cell in shard order, so campaign.json is the same bytes whatever ran the
// shards and in whatever order, and the same as `fullslam consistency` for
// the same seeds.
//
// The folder:
//   DIR/spec.json               the normalized spec (every key, defaults filled)
//   DIR/shards/<id>.json        a finished shard: its record and checksum
//   DIR/shards/<id>.failed.json the attempts that failed (error, host)
//   DIR/campaign.json …         what MergeCampaign's outputs write
// A shard counts as done only when its record reads back with a valid
// checksum and names this campaign (the CRC of the normalized spec); a
// resubmission runs the others.
//
// Thread-safety: the functions are stateless. Two processes may run
// different shards of one folder at once (each writes only its own files,
// atomically); running the same shard twice at once is not supported (the
// executors never do).
#ifndef FULLSLAM_CAMPAIGN_CAMPAIGN_H_
#define FULLSLAM_CAMPAIGN_CAMPAIGN_H_

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "fullslam/backend/optimizer.h"
#include "fullslam/common/status.h"
#include "fullslam/slam/consistency.h"

namespace fullslam {

// One optimizer configuration of a sweep, by the names and defaults of
// `fullslam optimize`'s flags (docs/optimize.md).
struct SweepOptimizer {
  std::string name;  // Unique in the spec: letters, digits, '_', '.', '-'.
  std::string solver = "gn";
  std::string linear_solver = "auto";
  int max_iterations = 100;
  std::string init = "auto";
  std::string outliers = "none";
  std::string robust;               // KERNEL[:SCALE]; empty: none.
  std::string robust_on = "loops";  // loops | all
  int gnc_starts = 2;
};

// The Optimizer options a configuration names (an error names what is wrong).
Result<Optimizer::Options> SweepOptimizerOptions(const SweepOptimizer& optimizer);

enum class CampaignKind { kConsistency, kSweep };

struct CampaignSpec {
  CampaignKind kind = CampaignKind::kConsistency;
  // A sweep: the graph files (absolute paths) and the configurations.
  std::vector<std::string> datasets;
  std::vector<SweepOptimizer> optimizers;
  // A consistency campaign.
  std::vector<WorldType> worlds;
  std::vector<int> steps;               // Per run; "steps": an integer or a list.
  std::vector<double> noise{1.0};       // Noise scalings (CampaignOptions::noise_scale).
  std::vector<std::string> estimators;  // As given: online estimators and "graph".
  int runs = 0;                         // Per cell; run r has seed `seed + r`.
  std::uint64_t seed = 0;
  int solve_every = 10;
  AssociationMethod association = AssociationMethod::kKnown;
  double probability = 0.95;
  int particles = 100;   // FastSLAM 2.0.
  int seif_active = 12;  // SEIF active landmarks (0: no sparsification).
  bool seif_exact = false;

  // A consistency campaign: required keys "worlds", "steps",
  // "estimators", "runs", "seed"; optional: "noise", "solve_every",
  // "association", "probability", "particles", "seif_active", "seif_exact".
  // A sweep: "datasets" (graph files; a relative path is taken from
  // `base_dir`) and "optimizers" (objects with "name" and any of
  // SweepOptimizer's fields). An unknown key, a wrong type or a value out
  // of range is an error naming `source`, the key and what was expected (a
  // JSON syntax error: its line and column).
  static Result<CampaignSpec> Parse(const std::string& text,
                                    const std::string& source,
                                    const std::string& base_dir = "");
  // Every key, defaults filled, in a fixed order: equal specs, equal text.
  std::string ToJson() const;
};

// One point of the grid: every run of it is one shard (a sweep: one shard
// per cell).
struct CampaignCell {
  std::string name;  // "uniform-s200-n1": world, steps, noise; a sweep: "<file stem>-<optimizer>".
  WorldType world = WorldType::kUniform;
  int steps = 0;
  double noise = 1.0;
  int dataset = -1, optimizer = -1;  // A sweep's.
};

struct Shard {
  std::string id;  // "<cell>-r0007".
  int index = 0;   // cell · runs + run: the Slurm array index.
  int cell = 0;
  int run = 0;
  std::uint64_t seed = 0;
};

// Worlds, then steps, then noise: the cells in campaign order.
std::vector<CampaignCell> CampaignCells(const CampaignSpec& spec);
// Cell by cell, run by run: shard k has index k.
std::vector<Shard> CampaignShards(const CampaignSpec& spec);
// What `fullslam consistency` would be given for the cell.
Result<CampaignOptions> CellOptions(const CampaignSpec& spec, const CampaignCell& cell);

// One solve of a sweep: the graph, the guess and what the optimizer reached.
struct SweepResult {
  std::size_t poses = 0, landmarks = 0, factors = 0;
  std::string init;  // The guess chosen (InitMethod).
  double initial_chi2 = 0.0, final_chi2 = 0.0;
  int iterations = 0;
  std::string termination;
  std::size_t outliers = 0;  // Loop closures classified outliers.

  std::string ToJson() const;  // Exact, as ConsistencyRun::ToJson.
  static Result<SweepResult> FromJson(const std::string& text);
};
// The graph file read, initialised and solved with the configuration as
// `fullslam optimize` would (one thread: the same bits everywhere). An
// unreadable file is an I/O error (the shard's failure); a file that does
// not parse, an invalid graph or a failed solve is a SweepResult-less
// outcome: the error, deterministic.
Result<SweepResult> RunSweepSolve(const std::string& path, const SweepOptimizer& optimizer);

// One shard's result as stored: the run's figures or why the run failed
// (a failed run is a result: the same seed fails the same way again).
struct ShardRecord {
  Shard shard;
  ConsistencyRunOutcome outcome;     // A sweep: outcome.failure only.
  std::optional<SweepResult> sweep;  // A sweep's solve that succeeded.
  double time_s = 0.0;               // Wall time; not part of the merge's figures.
  std::string host;
};

// Runs the shard in this process (no files).
Result<ShardRecord> RunShard(const CampaignSpec& spec,
                             const Shard& shard,
                             const std::function<bool()>& keep_going = {});

class CampaignFolder {
 public:
  // Creates DIR with spec.json, or opens DIR when it holds the same spec
  // (a resubmission); a folder holding another spec is an error.
  static Result<CampaignFolder> Create(const std::string& dir, const CampaignSpec& spec);
  // Opens DIR from its spec.json.
  static Result<CampaignFolder> Open(const std::string& dir);

  const std::string& dir() const { return dir_; }
  const CampaignSpec& spec() const { return spec_; }
  const std::vector<Shard>& shards() const { return shards_; }
  // The shard with this id or index ("12" or "uniform-s200-n1-r0012").
  Result<Shard> FindShard(const std::string& id_or_index) const;

  // Its stored record; an error when absent, unreadable or its checksum
  // does not hold.
  Result<ShardRecord> ReadRecord(const Shard& shard) const;
  bool Done(const Shard& shard) const { return ReadRecord(shard).ok(); }
  std::vector<Shard> Pending() const;  // Not Done, in index order.
  // Runs the shard unless it is done and stores its record atomically (and
  // removes its failure file); an error is appended to <id>.failed.json and
  // returned.
  Status RunAndStore(const Shard& shard, const std::function<bool()>& keep_going = {}) const;
  // Appends one failed attempt (what an executor saw: a crash, a signal).
  Status RecordFailure(const Shard& shard, const std::string& error) const;
  // The failed attempts' errors, oldest first (none: empty).
  std::vector<std::string> Failures(const Shard& shard) const;

 private:
  std::string dir_;
  CampaignSpec spec_;
  std::vector<Shard> shards_;
  std::string fingerprint_;  // CRC-32 of the normalized spec: every record carries it.
};

// The merge of a campaign's records.
struct CampaignMerge {
  std::string json;  // campaign.json: the same bytes for the same records.
  struct Missing {
    Shard shard;
    std::vector<std::string> failures;  // Its failed attempts, if any ran.
  };
  std::vector<Missing> missing;
  std::vector<ShardRecord> records;                       // The shards done, in index order.
  std::vector<std::optional<ConsistencyCampaign>> cells;  // Per cell; none when no run is done.
};
// `records[k]`: shard k's record, or none when it is missing.
Result<CampaignMerge> MergeCampaign(const CampaignSpec& spec,
                                    const std::vector<std::optional<ShardRecord>>& records,
                                    const std::vector<std::vector<std::string>>& failures = {});
// Reads every record of the folder and merges them.
Result<CampaignMerge> MergeCampaign(const CampaignFolder& folder);
// Writes campaign.json, cells.csv (a line per cell and estimator), nees.csv
// (average pose NEES per cell, estimator and sample time, with the bounds),
// shards.csv (per shard: status, seed, time, host), report.html (NEES
// bands per estimator, ATE distributions, times) and each cell's figures,
// <cell>_nees.svg and <cell>_ate.svg, into `dir`, each atomically. A
// sweep: campaign.json, results.csv, shards.csv and report.html.
Status WriteCampaignOutputs(const CampaignSpec& spec,
                            const CampaignMerge& merge,
                            const std::string& dir);

}  // namespace fullslam

#endif  // FULLSLAM_CAMPAIGN_CAMPAIGN_H_
