#include "fullslam/eval/association_score.h"

#include <map>
#include <unordered_map>
#include <utility>

#include <nlohmann/json.hpp>

namespace fullslam {
namespace {

// Per landmark: how many of its observations carry each true id.
using Counts = std::map<long long, std::map<int, std::size_t>>;

// The identity of each landmark: its most frequent true id (smaller on ties).
std::map<long long, int> Identities(const Counts& counts) {
  std::map<long long, int> out;
  for (const auto& [landmark, ids] : counts) {
    int best = -1;
    std::size_t most = 0;
    for (const auto& [id, n] : ids) {  // Ascending ids: the first maximum wins.
      if (n > most) {
        most = n;
        best = id;
      }
    }
    out[landmark] = best;
  }
  return out;
}

Counts CountTrueIds(const std::vector<AssignedObservation>& observations) {
  Counts counts;
  for (const auto& o : observations) {
    if (o.true_id >= -1 && o.landmark) ++counts[*o.landmark][o.true_id];
  }
  return counts;
}

}  // namespace

std::map<long long, int> LandmarkIdentities(const std::vector<AssignedObservation>& observations) {
  return Identities(CountTrueIds(observations));
}

std::optional<AssociationScore> ScoreAssociation(
    const std::vector<AssignedObservation>& observations) {
  AssociationScore score;
  const Counts counts = CountTrueIds(observations);
  std::map<int, std::size_t> of_true;  // True id → its observations.
  for (const auto& o : observations) {
    if (o.true_id < -1) continue;
    ++score.observations;
    if (o.true_id >= 0) ++of_true[o.true_id];
  }
  if (score.observations == 0) return std::nullopt;
  const std::map<long long, int> identity = Identities(counts);
  std::map<int, std::size_t> principal;  // True id → most of it on one landmark of its identity.
  for (const auto& [landmark, ids] : counts) {
    const int id = identity.at(landmark);
    for (const auto& [t, n] : ids) {
      score.assigned += n;
      if (t >= 0 && t == id) score.correct += n;
    }
    if (id >= 0) {
      auto it = ids.find(id);
      std::size_t& p = principal[id];
      if (it->second > p) p = it->second;
    }
  }
  for (const auto& [id, n] : of_true) {
    score.of_true += n;
    auto p = principal.find(id);
    if (p != principal.end()) score.recalled += p->second;
  }
  score.landmarks = counts.size();
  score.true_landmarks = of_true.size();
  if (score.assigned > 0) {
    score.precision = static_cast<double>(score.correct) / static_cast<double>(score.assigned);
  }
  if (score.of_true > 0) {
    score.recall = static_cast<double>(score.recalled) / static_cast<double>(score.of_true);
  }
  return score;
}

std::vector<AssignedObservation> FrontEndAssignments(const EkfFrontEnd& frontend) {
  std::unordered_map<int, bool> confirmed;
  for (const auto& l : frontend.landmarks()) confirmed.emplace(l.id, l.confirmed);
  std::vector<AssignedObservation> out;
  for (const auto& scan : frontend.scans()) {
    for (const auto& d : scan.decisions) {
      AssignedObservation a;
      a.true_id = d.true_id;
      auto c = confirmed.find(d.landmark_id);
      if (d.landmark_id >= 0 && c != confirmed.end() && c->second) a.landmark = d.landmark_id;
      out.push_back(a);
    }
  }
  return out;
}

std::string AssociationScore::ToJson() const {
  nlohmann::json j;
  j["precision"] = assigned > 0 ? nlohmann::json(precision) : nlohmann::json();
  j["recall"] = of_true > 0 ? nlohmann::json(recall) : nlohmann::json();
  j["observations"] = observations;
  j["assigned"] = assigned;
  j["correct"] = correct;
  j["recalled"] = recalled;
  j["landmarks"] = landmarks;
  j["true_landmarks"] = true_landmarks;
  return j.dump();
}

}  // namespace fullslam
