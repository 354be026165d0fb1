// Running one shard, and the campaign folder: the spec, each shard's record
// (checksummed with CRC-32 from zlib, to tell a whole record from a torn or
// edited one) and its failed attempts.
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>

#include <nlohmann/json.hpp>

#include "campaign/files.h"
#include "campaign/json_text.h"
#include "fullslam/campaign/campaign.h"

namespace fullslam {
namespace {

using internal::MakeFolder;
using internal::ReadText;
using internal::WriteText;
using nlohmann::json;

std::string HostName() {
  char name[256] = {};
  if (::gethostname(name, sizeof name - 1) != 0) return "unknown";
  return name;
}

// What the checksum covers: the record's deterministic part, with the
// campaign's fingerprint (a record of another spec is not this one's).
json RecordBody(const ShardRecord& r, const std::string& campaign) {
  json body = {
      {"id", r.shard.id}, {"index", r.shard.index}, {"seed", r.shard.seed}, {"campaign", campaign}};
  if (r.sweep) {
    body["status"] = "ok";
    body["sweep"] = json::parse(r.sweep->ToJson());
  } else if (r.outcome.result) {
    body["status"] = "ok";
    body["result"] = json::parse(r.outcome.result->ToJson());
  } else {
    body["status"] = "run_failed";
    body["failure"] = r.outcome.failure;
  }
  return body;
}

std::string Checksum(const std::string& text) {
  const uLong crc = crc32(crc32(0L, nullptr, 0),
                          reinterpret_cast<const Bytef*>(text.data()),
                          static_cast<uInt>(text.size()));
  char hex[16];
  std::snprintf(hex, sizeof hex, "%08lx", static_cast<unsigned long>(crc));
  return hex;
}

Result<ShardRecord> ParseRecord(const std::string& text,
                                const Shard& shard,
                                const std::string& path,
                                const std::string& campaign) {
  auto parsed = internal::ParseJson(text, path);
  if (!parsed.ok()) return parsed.status();
  const json& j = *parsed;
  if (!j.is_object() || !j.contains("body") || !j.contains("checksum") ||
      !j["checksum"].is_string()) {
    return Status::ParseError(path + ": not a shard record");
  }
  const json& body = j["body"];
  if (Checksum(internal::DumpJson(body)) != j["checksum"].get<std::string>()) {
    return Status::ParseError(path + ": the checksum does not hold (a torn or edited record)");
  }
  if (body.value("id", "") != shard.id || body.value("seed", std::uint64_t{0}) != shard.seed) {
    return Status::ParseError(path + ": the record is of another shard");
  }
  if (body.value("campaign", "") != campaign) {
    return Status::ParseError(path + ": the record is of another campaign (its spec differs)");
  }
  ShardRecord r;
  r.shard = shard;
  r.outcome.run = shard.run;
  if (body.value("status", "") == "ok" && body.contains("sweep")) {
    auto sweep = SweepResult::FromJson(body["sweep"].dump());
    if (!sweep.ok()) return Status::ParseError(path + ": " + sweep.status().message());
    r.sweep = std::move(*sweep);
  } else if (body.value("status", "") == "ok" && body.contains("result")) {
    auto run = ConsistencyRun::FromJson(body["result"].dump());
    if (!run.ok()) return Status::ParseError(path + ": " + run.status().message());
    r.outcome.result = std::move(*run);
  } else {
    r.outcome.failure = body.value("failure", "");
  }
  r.time_s = j.value("time_s", 0.0);
  r.host = j.value("host", "");
  return r;
}

}  // namespace

Result<ShardRecord> RunShard(const CampaignSpec& spec,
                             const Shard& shard,
                             const std::function<bool()>& keep_going) {
  const std::vector<CampaignCell> cells = CampaignCells(spec);
  if (shard.cell < 0 || static_cast<std::size_t>(shard.cell) >= cells.size()) {
    return Status::InvalidArgument("shard " + shard.id + ": no cell " + std::to_string(shard.cell));
  }
  const CampaignCell& cell = cells[static_cast<std::size_t>(shard.cell)];
  const auto start = std::chrono::steady_clock::now();
  ShardRecord record;
  record.shard = shard;
  record.outcome.run = shard.run;
  if (spec.kind == CampaignKind::kSweep) {
    auto result = RunSweepSolve(spec.datasets[static_cast<std::size_t>(cell.dataset)],
                                spec.optimizers[static_cast<std::size_t>(cell.optimizer)]);
    // A file that cannot be read is this shard's failure (retried); one
    // that does not parse or solve is the result.
    if (!result.ok() && result.status().code() == StatusCode::kIoError) return result.status();
    if (result.ok()) {
      record.sweep = std::move(*result);
    } else {
      record.outcome.failure = result.status().message();
    }
    record.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    record.host = HostName();
    return record;
  }
  auto options = CellOptions(spec, cell);
  if (!options.ok()) return options.status();
  options->keep_going = keep_going;
  auto run = RunConsistencyRun(*options, shard.run);
  if (run.ok()) {
    record.outcome.result = std::move(*run);
  } else if (run.status().code() == StatusCode::kCancelled || (keep_going && !keep_going())) {
    return run.status();
  } else {
    // The run's own failure (a rank-deficient marginal): a result, as in
    // `fullslam consistency` — the same seed fails the same way again.
    record.outcome.failure = run.status().message();
  }
  record.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  record.host = HostName();
  return record;
}

Result<CampaignFolder> CampaignFolder::Create(const std::string& dir, const CampaignSpec& spec) {
  if (Status s = MakeFolder(dir); !s.ok()) return s;
  const std::string spec_path = dir + "/spec.json";
  const std::string text = spec.ToJson();
  struct stat st {};
  if (::stat(spec_path.c_str(), &st) == 0) {
    auto existing = ReadText(spec_path);
    if (!existing.ok()) return existing.status();
    if (*existing != text + "\n") {
      return Status::InvalidArgument("'" + dir +
                                     "' holds a campaign of another spec (its spec.json differs); "
                                     "resubmit the same spec or use a new folder");
    }
  } else if (Status s = WriteText(spec_path, text + "\n"); !s.ok()) {
    return s;
  }
  if (Status s = MakeFolder(dir + "/shards"); !s.ok()) return s;
  return Open(dir);
}

Result<CampaignFolder> CampaignFolder::Open(const std::string& dir) {
  const std::string spec_path = dir + "/spec.json";
  auto text = ReadText(spec_path);
  if (!text.ok())
    return Status::IoError("'" + dir + "' is not a campaign folder: " + text.status().message());
  auto spec = CampaignSpec::Parse(*text, spec_path);
  if (!spec.ok()) return spec.status();
  CampaignFolder folder;
  folder.dir_ = dir;
  folder.spec_ = *spec;
  folder.shards_ = CampaignShards(*spec);
  folder.fingerprint_ = Checksum(spec->ToJson());
  return folder;
}

Result<Shard> CampaignFolder::FindShard(const std::string& id_or_index) const {
  for (const Shard& s : shards_) {
    if (s.id == id_or_index || std::to_string(s.index) == id_or_index) return s;
  }
  return Status::InvalidArgument("the campaign in '" + dir_ + "' has no shard '" + id_or_index +
                                 "' (indices 0 to " + std::to_string(shards_.size() - 1) + ")");
}

Result<ShardRecord> CampaignFolder::ReadRecord(const Shard& shard) const {
  const std::string path = dir_ + "/shards/" + shard.id + ".json";
  auto text = ReadText(path);
  if (!text.ok()) return text.status();
  return ParseRecord(*text, shard, path, fingerprint_);
}

std::vector<Shard> CampaignFolder::Pending() const {
  std::vector<Shard> pending;
  for (const Shard& s : shards_) {
    if (!Done(s)) pending.push_back(s);
  }
  return pending;
}

Status CampaignFolder::RunAndStore(const Shard& shard,
                                   const std::function<bool()>& keep_going) const {
  if (Done(shard)) return Status::Ok();
  auto record = RunShard(spec_, shard, keep_going);
  Status stored = record.status();
  if (record.ok()) {
    const json body = RecordBody(*record, fingerprint_);
    const json file = {{"body", body},
                       {"checksum", Checksum(internal::DumpJson(body))},
                       {"time_s", record->time_s},
                       {"host", record->host}};
    stored = WriteText(dir_ + "/shards/" + shard.id + ".json", internal::DumpJson(file) + "\n");
  }
  if (!stored.ok()) {
    // Cancellation is not the shard's failure: it is run again next time.
    if (stored.code() != StatusCode::kCancelled) {
      if (Status s = RecordFailure(shard, stored.message()); !s.ok()) return s;
    }
    return Status(
        stored.code(),
        "shard " + shard.id + " (seed " + std::to_string(shard.seed) + "): " + stored.message());
  }
  std::remove((dir_ + "/shards/" + shard.id + ".failed.json").c_str());
  return Status::Ok();
}

Status CampaignFolder::RecordFailure(const Shard& shard, const std::string& error) const {
  const std::string path = dir_ + "/shards/" + shard.id + ".failed.json";
  json attempts = json::array();
  if (auto old = ReadText(path); old.ok()) {
    auto j = internal::ParseJson(*old, path);
    if (j.ok() && j->is_object() && j->contains("attempts") && (*j)["attempts"].is_array()) {
      attempts = (*j)["attempts"];
    }
  }
  attempts.push_back({{"error", error}, {"host", HostName()}});
  const json file = {{"id", shard.id}, {"seed", shard.seed}, {"attempts", attempts}};
  return WriteText(path, internal::DumpJson(file, 2) + "\n");
}

std::vector<std::string> CampaignFolder::Failures(const Shard& shard) const {
  auto text = ReadText(dir_ + "/shards/" + shard.id + ".failed.json");
  if (!text.ok()) return {};
  auto parsed = internal::ParseJson(*text, "failures");
  std::vector<std::string> errors;
  if (!parsed.ok() || !parsed->is_object() || !parsed->contains("attempts") ||
      !(*parsed)["attempts"].is_array()) {
    return errors;
  }
  for (const json& a : (*parsed)["attempts"]) {
    if (a.is_object() && a.contains("error") && a["error"].is_string()) {
      errors.push_back(a["error"].get<std::string>());
    }
  }
  return errors;
}

}  // namespace fullslam
