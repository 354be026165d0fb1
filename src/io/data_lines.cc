#include "fullslam/io/data_lines.h"

#include <fstream>

namespace fullslam {

Status ForEachDataLine(
    const std::string& path,
    const std::function<Status(std::size_t number, const std::string& text)>& line) {
  std::ifstream in(path);
  if (!in) return Status::IoError("cannot open '" + path + "' for reading");
  std::string text;
  std::size_t number = 0;
  while (std::getline(in, text)) {
    ++number;
    if (text.empty() || text[0] == '#') continue;
    if (Status s = line(number, text); !s.ok()) return s;
  }
  return Status::Ok();
}

}  // namespace fullslam
