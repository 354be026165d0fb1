#include "fullslam/io/data_lines.h"

#include <fstream>

#include "io/input_file.h"
#include "io/text_parsing.h"

namespace fullslam {

Status ForEachDataLine(
    const std::string& path,
    const std::function<Status(std::size_t number, const std::string& text)>& line) {
  std::ifstream in;
  if (Status s = internal::OpenInput(path, &in); !s.ok()) return s;
  std::string text;
  std::size_t number = 0;
  while (std::getline(in, text)) {
    if (++number == 1) internal::SkipByteOrderMark(&text);
    if (text.empty() || text[0] == '#') continue;
    if (Status s = line(number, text); !s.ok()) return s;
  }
  if (in.bad()) return Status::IoError(path + ": read failed after line " + std::to_string(number));
  return Status::Ok();
}

}  // namespace fullslam
