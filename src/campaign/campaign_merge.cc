// The merge: shard records summed per cell in shard order (one code path
// for every executor and for `fullslam consistency`), and its outputs.
#include <nlohmann/json.hpp>

#include "campaign/json_text.h"
#include "fullslam/campaign/campaign.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/graph_io.h"

namespace fullslam {
namespace {

using nlohmann::json;

json MissingJson(const CampaignMerge::Missing& m) {
  json j = {{"id", m.shard.id},
            {"index", m.shard.index},
            {"seed", m.shard.seed},
            {"attempts", m.failures.size()}};
  if (!m.failures.empty()) j["error"] = m.failures.back();
  return j;
}

json CellJson(const CampaignCell& cell,
              const std::optional<ConsistencyCampaign>& result,
              int done,
              const std::string& error) {
  json j = {{"name", cell.name},
            {"world", ToString(cell.world)},
            {"steps", cell.steps},
            {"noise", cell.noise},
            {"shards_done", done}};
  if (result) {
    j["consistency"] = json::parse(result->ToJson(/*times=*/false));
  } else {
    j["error"] = error;
  }
  return j;
}

// A sweep's cell: the solve's figures or its error.
json SweepCellJson(const CampaignSpec& spec, const CampaignCell& cell, const ShardRecord* record) {
  json j = {{"name", cell.name},
            {"dataset", spec.datasets[static_cast<std::size_t>(cell.dataset)]},
            {"optimizer", spec.optimizers[static_cast<std::size_t>(cell.optimizer)].name}};
  if (record == nullptr) {
    j["status"] = "missing";
  } else if (record->sweep) {
    j["status"] = "ok";
    j["result"] = json::parse(record->sweep->ToJson());
  } else {
    j["status"] = "failed";
    j["error"] = record->outcome.failure;
  }
  return j;
}

}  // namespace

Result<CampaignMerge> MergeCampaign(const CampaignSpec& spec,
                                    const std::vector<std::optional<ShardRecord>>& records,
                                    const std::vector<std::vector<std::string>>& failures) {
  const std::vector<CampaignCell> cells = CampaignCells(spec);
  const std::vector<Shard> shards = CampaignShards(spec);
  if (records.size() != shards.size()) {
    return Status::InvalidArgument("the merge got " + std::to_string(records.size()) +
                                   " records for " + std::to_string(shards.size()) + " shards");
  }
  CampaignMerge merge;
  std::vector<std::vector<ConsistencyRunOutcome>> outcomes(cells.size());
  for (std::size_t k = 0; k < shards.size(); ++k) {
    if (records[k]) {
      outcomes[static_cast<std::size_t>(shards[k].cell)].push_back(records[k]->outcome);
      merge.records.push_back(*records[k]);
    } else {
      merge.missing.push_back(
          {shards[k], k < failures.size() ? failures[k] : std::vector<std::string>{}});
    }
  }
  json cells_json = json::array();
  for (std::size_t c = 0; c < cells.size() && spec.kind == CampaignKind::kSweep; ++c) {
    const ShardRecord* record = records[c] ? &*records[c] : nullptr;  // One shard per cell.
    cells_json.push_back(SweepCellJson(spec, cells[c], record));
    merge.cells.emplace_back();
  }
  for (std::size_t c = 0; c < cells.size() && spec.kind == CampaignKind::kConsistency; ++c) {
    std::string error = "no shard of the cell is done";
    std::optional<ConsistencyCampaign> result;
    if (!outcomes[c].empty()) {
      auto options = CellOptions(spec, cells[c]);
      if (!options.ok()) return options.status();
      auto summary = SummarizeConsistencyRuns(*options, outcomes[c]);
      if (summary.ok()) {
        result = std::move(*summary);
      } else {
        error = summary.status().message();
      }
    }
    cells_json.push_back(CellJson(cells[c], result, static_cast<int>(outcomes[c].size()), error));
    merge.cells.push_back(std::move(result));
  }
  json missing = json::array();
  for (const auto& m : merge.missing) missing.push_back(MissingJson(m));
  json j;
  j["format_version"] = 1;  // As every JSON file the fullslam program writes (docs/formats.md).
  j["spec"] = json::parse(spec.ToJson());
  j["complete"] = merge.missing.empty();
  j["shards"] = {{"total", shards.size()}, {"done", merge.records.size()}, {"missing", missing}};
  j["cells"] = cells_json;
  merge.json = internal::DumpJson(j, 2) + "\n";
  return merge;
}

Result<CampaignMerge> MergeCampaign(const CampaignFolder& folder) {
  std::vector<std::optional<ShardRecord>> records;
  std::vector<std::vector<std::string>> failures;
  for (const Shard& shard : folder.shards()) {
    auto record = folder.ReadRecord(shard);
    std::vector<std::string> errors = folder.Failures(shard);
    if (record.ok()) {
      records.emplace_back(std::move(*record));
    } else {
      records.emplace_back();
      // A record that is there but unreadable is reported with the rest.
      if (record.status().code() != StatusCode::kIoError)
        errors.push_back(record.status().message());
    }
    failures.push_back(std::move(errors));
  }
  return MergeCampaign(folder.spec(), records, failures);
}

}  // namespace fullslam
