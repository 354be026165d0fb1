// The campaign spec: parsed strictly (every error names the key and what
// was expected), normalized, expanded into cells and shards.
#include <cctype>
#include <cmath>
#include <cstdio>
#include <set>
#include <utility>

#include <nlohmann/json.hpp>

#include "campaign/json_text.h"
#include "fullslam/backend/initialization.h"
#include "fullslam/campaign/campaign.h"
#include "fullslam/estimators/estimator_factory.h"
#include "fullslam/io/graph_io.h"

namespace fullslam {
namespace {

using nlohmann::json;

Status SpecError(const std::string& source, const std::string& key, const std::string& what) {
  return Status::InvalidArgument(source + ": '" + key + "': " + what);
}

// An integer in [lo, hi] (a JSON number without a fraction).
Result<long long> ReadInteger(
    const json& v, const std::string& source, const std::string& key, long long lo, long long hi) {
  const bool integral = v.is_number_integer() ||
                        (v.is_number_float() && std::floor(v.get<double>()) == v.get<double>() &&
                         std::fabs(v.get<double>()) < 9e15);
  if (!integral) return SpecError(source, key, "expected an integer, got " + internal::DumpJson(v));
  const long long x =
      v.is_number_unsigned() && v.get<unsigned long long>() > 9000000000000000000ULL
          ? hi + 1
          : (v.is_number_integer() ? v.get<long long>() : static_cast<long long>(v.get<double>()));
  if (x < lo || x > hi) {
    return SpecError(source,
                     key,
                     "expected an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) +
                         "], got " + internal::DumpJson(v));
  }
  return x;
}

Result<double> ReadReal(const json& v,
                        const std::string& source,
                        const std::string& key,
                        double lo,
                        double hi,
                        bool open_low) {
  if (!v.is_number())
    return SpecError(source, key, "expected a number, got " + internal::DumpJson(v));
  const double x = v.get<double>();
  if (!(open_low ? x > lo : x >= lo) || !(x <= hi)) {
    return SpecError(source,
                     key,
                     std::string("expected a number in ") + (open_low ? "(" : "[") +
                         FormatDouble(lo) + ", " + FormatDouble(hi) + "], got " +
                         internal::DumpJson(v));
  }
  return x;
}

// A non-empty list of strings (or one string).
Result<std::vector<std::string>> ReadNames(const json& v,
                                           const std::string& source,
                                           const std::string& key) {
  std::vector<std::string> names;
  const json list = v.is_string() ? json::array({v}) : v;
  if (!list.is_array() || list.empty()) {
    return SpecError(
        source, key, "expected a non-empty list of names, got " + internal::DumpJson(v));
  }
  for (const json& name : list) {
    if (!name.is_string())
      return SpecError(source, key, "expected names, got " + internal::DumpJson(name));
    names.push_back(name.get<std::string>());
  }
  return names;
}

Status ReadWorlds(const json& v, const std::string& source, CampaignSpec* spec) {
  auto names = ReadNames(v, source, "worlds");
  if (!names.ok()) return names.status();
  for (const std::string& name : *names) {
    auto world = WorldTypeFromString(name);
    if (!world.ok()) {
      return SpecError(
          source, "worlds", "unknown world '" + name + "' (uniform, manhattan, victoria)");
    }
    spec->worlds.push_back(*world);
  }
  return Status::Ok();
}

Status ReadEstimators(const json& v, const std::string& source, CampaignSpec* spec) {
  auto names = ReadNames(v, source, "estimators");
  if (!names.ok()) return names.status();
  std::set<std::string> seen;
  for (const std::string& name : *names) {
    if (name != "graph" && !EstimatorKindFromString(name).ok()) {
      return SpecError(source,
                       "estimators",
                       "unknown estimator '" + name + "' (" + EstimatorNames() + ", graph)");
    }
    if (!seen.insert(name).second) {
      return SpecError(source, "estimators", "'" + name + "' is listed twice");
    }
    spec->estimators.push_back(name);
  }
  return Status::Ok();
}

Status ReadSteps(const json& v, const std::string& source, CampaignSpec* spec) {
  const json list = v.is_array() ? v : json::array({v});
  if (list.empty()) return SpecError(source, "steps", "expected an integer or a non-empty list");
  for (const json& s : list) {
    auto steps = ReadInteger(s, source, "steps", 1, 100000000);
    if (!steps.ok()) return steps.status();
    spec->steps.push_back(static_cast<int>(*steps));
  }
  return Status::Ok();
}

Status ReadNoise(const json& v, const std::string& source, CampaignSpec* spec) {
  const json list = v.is_array() ? v : json::array({v});
  if (list.empty()) return SpecError(source, "noise", "expected a number or a non-empty list");
  spec->noise.clear();
  for (const json& s : list) {
    auto scale = ReadReal(s, source, "noise", 0.0, 1000.0, /*open_low=*/true);
    if (!scale.ok()) return scale.status();
    spec->noise.push_back(*scale);
  }
  return Status::Ok();
}

Status ReadOptional(const json& j, const std::string& source, CampaignSpec* spec) {
  if (j.contains("noise")) {
    if (Status s = ReadNoise(j["noise"], source, spec); !s.ok()) return s;
  }
  const std::pair<const char*, int*> integers[] = {{"solve_every", &spec->solve_every},
                                                   {"particles", &spec->particles},
                                                   {"seif_active", &spec->seif_active}};
  const long long lows[] = {1, 1, 0};
  for (int k = 0; k < 3; ++k) {
    if (!j.contains(integers[k].first)) continue;
    auto v = ReadInteger(j[integers[k].first], source, integers[k].first, lows[k], 1000000);
    if (!v.ok()) return v.status();
    *integers[k].second = static_cast<int>(*v);
  }
  if (j.contains("association")) {
    const json& a = j["association"];
    auto method = a.is_string() ? AssociationMethodFromString(a.get<std::string>())
                                : Result<AssociationMethod>(Status::InvalidArgument(""));
    if (!method.ok())
      return SpecError(
          source, "association", "expected known, nn or jcbb, got " + internal::DumpJson(a));
    spec->association = *method;
  }
  if (j.contains("probability")) {
    auto p = ReadReal(j["probability"], source, "probability", 0.0, 0.999999, true);
    if (!p.ok()) return p.status();
    spec->probability = *p;
  }
  if (j.contains("seif_exact")) {
    if (!j["seif_exact"].is_boolean()) {
      return SpecError(source,
                       "seif_exact",
                       "expected true or false, got " + internal::DumpJson(j["seif_exact"]));
    }
    spec->seif_exact = j["seif_exact"].get<bool>();
  }
  return Status::Ok();
}

// "%g" with enough digits to tell the scalings of one spec apart.
std::string NoiseName(double noise) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%.6g", noise);
  return buffer;
}

constexpr long long kMaxShards = 10000000;

Result<std::string> ReadString(const json& j, const std::string& source, const std::string& key) {
  if (!j.is_string())
    return SpecError(source, key, "expected a string, got " + internal::DumpJson(j));
  return j.get<std::string>();
}

// Every field of one optimizer object, checked as `fullslam optimize`
// checks its flags.
Result<SweepOptimizer> ReadOptimizer(const json& j, const std::string& source, std::size_t index) {
  const std::string where = "optimizers[" + std::to_string(index) + "]";
  if (!j.is_object())
    return SpecError(source, where, "expected an object, got " + internal::DumpJson(j));
  static const std::set<std::string> optimizer_keys = {"name",
                                                       "solver",
                                                       "linear_solver",
                                                       "max_iterations",
                                                       "init",
                                                       "outliers",
                                                       "robust",
                                                       "robust_on",
                                                       "gnc_starts"};
  for (const auto& item : j.items()) {
    if (optimizer_keys.count(item.key()) == 0) {
      return SpecError(source,
                       where + "." + item.key(),
                       "unknown key (an optimizer knows name, solver, linear_solver, "
                       "max_iterations, init, outliers, robust, robust_on, gnc_starts)");
    }
  }
  if (!j.contains("name")) return SpecError(source, where + ".name", "required key is missing");
  SweepOptimizer o;
  const std::pair<const char*, std::string*> strings[] = {{"name", &o.name},
                                                          {"solver", &o.solver},
                                                          {"linear_solver", &o.linear_solver},
                                                          {"init", &o.init},
                                                          {"outliers", &o.outliers},
                                                          {"robust", &o.robust},
                                                          {"robust_on", &o.robust_on}};
  for (const auto& [key, target] : strings) {
    if (!j.contains(key)) continue;
    auto v = ReadString(j[key], source, where + "." + key);
    if (!v.ok()) return v.status();
    *target = *v;
  }
  if (o.name.empty() ||
      o.name.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ"
                               "0123456789_.-") != std::string::npos) {
    return SpecError(
        source, where + ".name", "expected letters, digits, '_', '.' or '-', got '" + o.name + "'");
  }
  if (j.contains("max_iterations")) {
    auto v = ReadInteger(j["max_iterations"], source, where + ".max_iterations", 0, 1000000);
    if (!v.ok()) return v.status();
    o.max_iterations = static_cast<int>(*v);
  }
  if (j.contains("gnc_starts")) {
    auto v = ReadInteger(j["gnc_starts"], source, where + ".gnc_starts", 1, 2);
    if (!v.ok()) return v.status();
    o.gnc_starts = static_cast<int>(*v);
  }
  if (o.robust_on != "loops" && o.robust_on != "all") {
    return SpecError(
        source, where + ".robust_on", "expected loops or all, got '" + o.robust_on + "'");
  }
  if (auto options = SweepOptimizerOptions(o); !options.ok()) {
    return SpecError(source, where, options.status().message());
  }
  return o;
}

// The file's name without its folder and extension, in the characters of a shard id.
std::string FileStem(const std::string& path) {
  std::string name = path.substr(path.find_last_of('/') + 1);
  if (const auto dot = name.find('.'); dot != std::string::npos && dot > 0) name.resize(dot);
  for (char& c : name) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_' && c != '-') c = '_';
  }
  return name;
}

Status ParseSweep(const json& j,
                  const std::string& source,
                  const std::string& base_dir,
                  CampaignSpec* spec) {
  for (const auto& item : j.items()) {
    if (item.key() != "datasets" && item.key() != "optimizers") {
      return SpecError(source, item.key(), "unknown key (a sweep knows datasets and optimizers)");
    }
  }
  if (!j.contains("optimizers")) return SpecError(source, "optimizers", "required key is missing");
  auto names = ReadNames(j["datasets"], source, "datasets");
  if (!names.ok()) return names.status();
  for (const std::string& name : *names) {
    if (name.empty()) return SpecError(source, "datasets", "an empty path");
    spec->datasets.push_back(name[0] == '/' || base_dir.empty() ? name : base_dir + "/" + name);
  }
  const json& list = j["optimizers"];
  if (!list.is_array() || list.empty()) {
    return SpecError(source,
                     "optimizers",
                     "expected a non-empty list of objects, got " + internal::DumpJson(list));
  }
  for (std::size_t k = 0; k < list.size(); ++k) {
    auto o = ReadOptimizer(list[k], source, k);
    if (!o.ok()) return o.status();
    spec->optimizers.push_back(*o);
  }
  spec->kind = CampaignKind::kSweep;
  return Status::Ok();
}

Status CheckCellNames(const CampaignSpec& spec, const std::string& source) {
  std::set<std::string> names;
  for (const CampaignCell& cell : CampaignCells(spec)) {
    if (!names.insert(cell.name).second) {
      return SpecError(
          source,
          spec.kind == CampaignKind::kSweep ? "datasets/optimizers" : "worlds/steps/noise",
          "two cells are both named " + cell.name +
              " (an axis lists a value twice, or two files have the same name)");
    }
  }
  const int runs = spec.kind == CampaignKind::kSweep ? 1 : spec.runs;
  const long long shards = static_cast<long long>(names.size()) * runs;
  if (shards > kMaxShards) {
    return SpecError(source,
                     "runs",
                     "the campaign has " + std::to_string(shards) + " shards; at most " +
                         std::to_string(kMaxShards));
  }
  return Status::Ok();
}

}  // namespace

Result<Optimizer::Options> SweepOptimizerOptions(const SweepOptimizer& o) {
  Optimizer::Options options;
  auto minimizer = MinimizerTypeFromString(o.solver);
  if (!minimizer.ok()) return minimizer.status();
  options.minimizer = *minimizer;
  auto linear = LinearSolverChoiceFromString(o.linear_solver);
  if (!linear.ok()) return linear.status();
  options.linear_solver = *linear;
  auto outliers = OutlierMethodFromString(o.outliers);
  if (!outliers.ok()) return outliers.status();
  options.outliers = *outliers;
  if (auto init = InitMethodFromString(o.init); !init.ok()) return init.status();
  if (!o.robust.empty()) {
    if (auto robust = RobustLossFromString(o.robust); !robust.ok()) return robust.status();
  }
  options.max_iterations = o.max_iterations;
  options.gnc_starts = o.gnc_starts;
  options.num_threads = 1;  // The same bits in every process.
  if (Status s = options.Validate(); !s.ok()) return s;
  return options;
}

Result<CampaignSpec> CampaignSpec::Parse(const std::string& text,
                                         const std::string& source,
                                         const std::string& base_dir) {
  auto parsed = internal::ParseJson(text, source);
  if (!parsed.ok()) return parsed.status();
  json j = std::move(*parsed);
  if (!j.is_object()) {
    return Status::ParseError(source + ": expected a JSON object of the campaign's axes");
  }
  if (j.contains("datasets")) {
    CampaignSpec sweep;
    if (Status s = ParseSweep(j, source, base_dir, &sweep); !s.ok()) return s;
    if (Status s = CheckCellNames(sweep, source); !s.ok()) return s;
    return sweep;
  }
  static const std::set<std::string> known_keys = {"worlds",
                                                   "steps",
                                                   "estimators",
                                                   "runs",
                                                   "seed",
                                                   "noise",
                                                   "solve_every",
                                                   "association",
                                                   "probability",
                                                   "particles",
                                                   "seif_active",
                                                   "seif_exact"};
  for (const auto& item : j.items()) {
    if (known_keys.count(item.key()) == 0) {
      return SpecError(source,
                       item.key(),
                       "unknown key (a campaign knows worlds, steps, estimators, "
                       "runs, seed, noise, solve_every, association, "
                       "probability, particles, seif_active, seif_exact)");
    }
  }
  for (const char* key : {"worlds", "steps", "estimators", "runs", "seed"}) {
    if (!j.contains(key)) return SpecError(source, key, "required key is missing");
  }
  CampaignSpec spec;
  if (Status s = ReadWorlds(j["worlds"], source, &spec); !s.ok()) return s;
  if (Status s = ReadSteps(j["steps"], source, &spec); !s.ok()) return s;
  if (Status s = ReadEstimators(j["estimators"], source, &spec); !s.ok()) return s;
  auto runs = ReadInteger(j["runs"], source, "runs", 1, kMaxShards);
  if (!runs.ok()) return runs.status();
  spec.runs = static_cast<int>(*runs);
  auto seed = ReadInteger(j["seed"], source, "seed", 0, 1000000000000000000LL);
  if (!seed.ok()) return seed.status();
  spec.seed = static_cast<std::uint64_t>(*seed);
  if (Status s = ReadOptional(j, source, &spec); !s.ok()) return s;
  if (Status s = CheckCellNames(spec, source); !s.ok()) return s;
  return spec;
}

std::string CampaignSpec::ToJson() const {
  json j;
  if (kind == CampaignKind::kSweep) {
    j["datasets"] = datasets;
    j["optimizers"] = json::array();
    for (const SweepOptimizer& o : optimizers) {
      j["optimizers"].push_back({{"name", o.name},
                                 {"solver", o.solver},
                                 {"linear_solver", o.linear_solver},
                                 {"max_iterations", o.max_iterations},
                                 {"init", o.init},
                                 {"outliers", o.outliers},
                                 {"robust", o.robust},
                                 {"robust_on", o.robust_on},
                                 {"gnc_starts", o.gnc_starts}});
    }
    return internal::DumpJson(j, 2);
  }
  j["worlds"] = json::array();
  for (WorldType w : worlds) j["worlds"].push_back(ToString(w));
  j["steps"] = steps;
  j["noise"] = noise;
  j["estimators"] = estimators;
  j["runs"] = runs;
  j["seed"] = seed;
  j["solve_every"] = solve_every;
  j["association"] = ToString(association);
  j["probability"] = probability;
  j["particles"] = particles;
  j["seif_active"] = seif_active;
  j["seif_exact"] = seif_exact;
  return internal::DumpJson(j, 2);
}

std::vector<CampaignCell> CampaignCells(const CampaignSpec& spec) {
  std::vector<CampaignCell> cells;
  for (std::size_t d = 0; d < spec.datasets.size(); ++d) {
    for (std::size_t o = 0; o < spec.optimizers.size(); ++o) {
      CampaignCell cell;
      cell.dataset = static_cast<int>(d);
      cell.optimizer = static_cast<int>(o);
      cell.name = FileStem(spec.datasets[d]) + "-" + spec.optimizers[o].name;
      cells.push_back(cell);
    }
  }
  for (WorldType world : spec.worlds) {
    for (int steps : spec.steps) {
      for (double noise : spec.noise) {
        CampaignCell cell;
        cell.world = world;
        cell.steps = steps;
        cell.noise = noise;
        cell.name =
            std::string(ToString(world)) + "-s" + std::to_string(steps) + "-n" + NoiseName(noise);
        cells.push_back(cell);
      }
    }
  }
  return cells;
}

std::vector<Shard> CampaignShards(const CampaignSpec& spec) {
  std::vector<Shard> shards;
  const std::vector<CampaignCell> cells = CampaignCells(spec);
  const bool sweep = spec.kind == CampaignKind::kSweep;
  for (std::size_t c = 0; c < cells.size(); ++c) {
    for (int r = 0; r < (sweep ? 1 : spec.runs); ++r) {
      Shard shard;
      shard.index = static_cast<int>(shards.size());
      shard.cell = static_cast<int>(c);
      shard.run = r;
      shard.seed = sweep ? 0 : spec.seed + static_cast<std::uint64_t>(r);
      char run[16];
      std::snprintf(run, sizeof run, "-r%04d", r);
      shard.id = sweep ? cells[c].name : cells[c].name + run;
      shards.push_back(shard);
    }
  }
  return shards;
}

Result<CampaignOptions> CellOptions(const CampaignSpec& spec, const CampaignCell& cell) {
  if (spec.kind != CampaignKind::kConsistency) {
    return Status::InvalidArgument("a sweep has no consistency options");
  }
  CampaignOptions options;
  options.world = cell.world;
  options.runs = spec.runs;
  options.seed = spec.seed;
  options.steps = cell.steps;
  options.solve_every = spec.solve_every;
  options.association = spec.association;
  options.probability = spec.probability;
  options.noise_scale = cell.noise;
  for (const std::string& name : spec.estimators) {
    if (name == "graph") continue;
    auto kind = EstimatorKindFromString(name);
    if (!kind.ok()) return kind.status();
    options.filters.push_back(*kind);
  }
  options.filter_options.fastslam2.particles = spec.particles;
  options.filter_options.seif.max_active_landmarks = spec.seif_active;
  options.filter_options.seif.exact_recovery = spec.seif_exact;
  if (Status s = options.Validate(); !s.ok()) return s;
  return options;
}

}  // namespace fullslam
