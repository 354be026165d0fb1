#include "fullslam/eval/trajectory_file.h"

#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <istream>
#include <ostream>
#include <sstream>
#include <string>
#include <system_error>

namespace fullslam {
namespace {

// A token for an error message: a broken file may hold one of megabytes.
std::string Quote(const std::string& token) {
  if (token.size() <= 64) return "'" + token + "'";
  return "'" + token.substr(0, 64) + "'...(" + std::to_string(token.size()) + " bytes)";
}

}  // namespace

Result<std::vector<TimedPose>> ReadTum(std::istream& in, const std::string& name) {
  std::vector<TimedPose> poses;
  std::string line;
  std::size_t n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (n == 1 && line.compare(0, 3, "\xEF\xBB\xBF") == 0) line.erase(0, 3);  // UTF-8 BOM.
    std::istringstream fields(line);
    std::string first;
    if (!(fields >> first) || first[0] == '#') continue;
    double v[8];
    std::istringstream all(line);
    std::string token;
    int count = 0;
    while (all >> token) {
      if (count == 8) {
        return Status::ParseError(name + ":" + std::to_string(n) + ": extra token " + Quote(token) +
                                  "; expected 'timestamp tx ty tz qx qy qz qw'");
      }
      const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), v[count]);
      if (ec != std::errc() || end != token.data() + token.size() || !std::isfinite(v[count])) {
        return Status::ParseError(name + ":" + std::to_string(n) + ": token " +
                                  std::to_string(count + 1) + " " + Quote(token) +
                                  ": expected a finite number");
      }
      ++count;
    }
    if (count != 8) {
      return Status::ParseError(name + ":" + std::to_string(n) + ": expected 8 values " +
                                "'timestamp tx ty tz qx qy qz qw', found " + std::to_string(count));
    }
    TimedPose p;
    p.time_s = v[0];
    p.translation = Eigen::Vector3d(v[1], v[2], v[3]);
    p.rotation = Eigen::Quaterniond(v[7], v[4], v[5], v[6]);
    const double norm = p.rotation.norm();
    if (!(norm > 1e-9)) {
      return Status::ParseError(name + ":" + std::to_string(n) + ": zero quaternion");
    }
    p.rotation.coeffs() /= norm;
    if (!poses.empty() && p.time_s < poses.back().time_s) {
      return Status::ParseError(name + ":" + std::to_string(n) + ": time goes backwards");
    }
    poses.push_back(p);
  }
  if (poses.empty()) return Status::ParseError(name + ": no poses");
  return poses;
}

Result<std::vector<TimedPose>> ReadTumFile(const std::string& path) {
  std::error_code error;
  if (std::filesystem::is_directory(path, error)) {
    return Status::IoError(path + ": is a directory; expected a file");
  }
  std::ifstream in(path);
  if (!in) return Status::IoError("cannot open '" + path + "' for reading");
  return ReadTum(in, path);
}

void WriteTum(const std::vector<TimedPose>& poses, std::ostream& out) {
  char buffer[32];
  auto number = [&](double v) {
    const auto [end, ec] = std::to_chars(buffer, buffer + sizeof(buffer), v);
    (void)ec;
    out.write(buffer, end - buffer);
  };
  for (const auto& p : poses) {
    const double values[8] = {p.time_s,
                              p.translation.x(),
                              p.translation.y(),
                              p.translation.z(),
                              p.rotation.x(),
                              p.rotation.y(),
                              p.rotation.z(),
                              p.rotation.w()};
    for (int k = 0; k < 8; ++k) {
      if (k > 0) out << ' ';
      number(values[k]);
    }
    out << '\n';
  }
}

}  // namespace fullslam
