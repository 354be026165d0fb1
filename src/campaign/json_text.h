// JSON text for the campaign's files, as nlohmann-json handles it with two
// guards: text that is not UTF-8 (a file name, a parser's message quoting
// a binary file) is written with U+FFFD in place of its bad bytes rather
// than throwing, and a document nested deeper than a spec or a record can
// be is refused before anything recurses over it (nlohmann's dump
// recurses: 100 000 nested arrays overflowed the stack).
#ifndef FULLSLAM_SRC_CAMPAIGN_JSON_TEXT_H_
#define FULLSLAM_SRC_CAMPAIGN_JSON_TEXT_H_

#include <string>

#include <nlohmann/json.hpp>

#include "fullslam/common/status.h"

namespace fullslam::internal {

// j.dump(indent), invalid UTF-8 replaced.
std::string DumpJson(const nlohmann::json& j, int indent = -1);

// `text` parsed: an error naming `source` for a syntax error (with its
// line and column), a number out of range, a key given twice in one
// object, or nesting deeper than `max_depth`.
Result<nlohmann::json> ParseJson(const std::string& text,
                                 const std::string& source,
                                 int max_depth = 32);

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_CAMPAIGN_JSON_TEXT_H_
