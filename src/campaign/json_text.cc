#include "campaign/json_text.h"

#include <set>
#include <vector>

namespace fullslam::internal {

std::string DumpJson(const nlohmann::json& j, int indent) {
  return j.dump(indent, ' ', false, nlohmann::json::error_handler_t::replace);
}

Result<nlohmann::json> ParseJson(const std::string& text,
                                 const std::string& source,
                                 int max_depth) {
  using nlohmann::json;
  // The parser's callback sees every key and every nesting level first: a
  // key twice in one object, or too deep, stops it before the tree is built.
  std::vector<std::set<std::string>> keys;  // Per open object (or array: unused).
  std::string error;
  const json::parser_callback_t check = [&](int depth, json::parse_event_t event, json& parsed) {
    if (!error.empty()) return false;
    if (event == json::parse_event_t::object_start || event == json::parse_event_t::array_start) {
      if (depth >= max_depth) {
        error = "nested deeper than " + std::to_string(max_depth) + " levels";
        return false;
      }
      keys.emplace_back();
    } else if (event == json::parse_event_t::object_end ||
               event == json::parse_event_t::array_end) {
      if (!keys.empty()) keys.pop_back();
    } else if (event == json::parse_event_t::key && !keys.empty()) {
      const std::string key = parsed.get<std::string>();
      if (!keys.back().insert(key).second) {
        error = "the key '" + key + "' is given twice in one object";
        return false;
      }
    }
    return true;
  };
  json j;
  try {
    j = json::parse(text, check);
  } catch (const json::exception& e) {
    if (error.empty()) return Status::ParseError(source + ": not valid JSON: " + e.what());
  }
  if (!error.empty()) return Status::ParseError(source + ": " + error);
  return j;
}

}  // namespace fullslam::internal
