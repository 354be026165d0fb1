// The map files of an occupancy grid: map.pgm + map.yaml (ROS map_server)
// and the PNG preview, written by hand with zlib (occupancy_grid.h).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include <zlib.h>

#include "fullslam/io/atomic_file.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/report/occupancy_grid.h"
#include "report/grid_traversal.h"

namespace fullslam {
namespace {

std::uint8_t PgmValue(CellState state) {
  switch (state) {
    case CellState::kFree:
      return kPgmFree;
    case CellState::kOccupied:
      return kPgmOccupied;
    case CellState::kUnknown:
      break;
  }
  return kPgmUnknown;
}

// The image row `row` (0 at the top) as PGM values.
void PgmRow(const OccupancyGrid& grid, int row, std::vector<std::uint8_t>* out) {
  const int iy = grid.height - 1 - row;
  out->resize(static_cast<std::size_t>(grid.width));
  for (int ix = 0; ix < grid.width; ++ix) {
    (*out)[static_cast<std::size_t>(ix)] = PgmValue(grid.State(ix, iy));
  }
}

Status StreamError(const char* what) {
  return Status::IoError(std::string("writing the ") + what + " failed");
}

// YAML plain scalars need no quotes when made of these.
bool PlainName(const std::string& name) {
  if (name.empty()) return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
           c == '_' || c == '-';
  });
}

std::string YamlString(const std::string& text) {
  if (PlainName(text)) return text;
  std::string out = "\"";
  for (const char c : text) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      constexpr char kHex[] = "0123456789abcdef";
      out += "\\x";
      out += kHex[(c >> 4) & 0xf];
      out += kHex[c & 0xf];
    } else {
      out += c;
    }
  }
  return out + "\"";
}

// ---- PNG ----

void PutU32(std::uint32_t v, std::string* out) {
  for (int shift = 24; shift >= 0; shift -= 8)
    out->push_back(static_cast<char>((v >> shift) & 0xff));
}

// One chunk: length, type, data, CRC-32 of type and data.
void WriteChunk(const char type[4], const std::string& data, std::ostream& out) {
  std::string chunk;
  PutU32(static_cast<std::uint32_t>(data.size()), &chunk);
  chunk.append(type, 4);
  chunk += data;
  const auto* bytes = reinterpret_cast<const Bytef*>(chunk.data());
  const uLong crc = crc32(crc32(0L, nullptr, 0), bytes + 4, static_cast<uInt>(chunk.size() - 4));
  PutU32(static_cast<std::uint32_t>(crc), &chunk);
  out.write(chunk.data(), static_cast<std::streamsize>(chunk.size()));
}

// The trajectory's pixels as indices row · width + column (row 0 at the
// top), sorted: each segment clipped to the image (Liang–Barsky), then
// traversed cell by cell.
std::vector<std::size_t> TrajectoryPixels(const OccupancyGrid& grid,
                                          const std::vector<Pose2>& trajectory) {
  const double w = grid.width, h = grid.height;
  std::vector<std::size_t> pixels;
  auto add = [&](std::int64_t i, std::int64_t j) {
    if (i < 0 || j < 0 || i >= grid.width || j >= grid.height) return;
    const auto row = static_cast<std::size_t>(grid.height - 1 - j);
    pixels.push_back(row * static_cast<std::size_t>(grid.width) + static_cast<std::size_t>(i));
  };
  for (std::size_t k = 0; k < trajectory.size(); ++k) {
    const Eigen::Vector2d a = (trajectory[k].translation() - grid.origin) / grid.resolution_m;
    const Eigen::Vector2d b =
        k + 1 < trajectory.size()
            ? Eigen::Vector2d((trajectory[k + 1].translation() - grid.origin) / grid.resolution_m)
            : a;
    const Eigen::Vector2d d = b - a;
    double t0 = 0.0, t1 = 1.0;
    const std::array<std::pair<double, double>, 4> sides = {
        {{-d.x(), a.x()}, {d.x(), w - a.x()}, {-d.y(), a.y()}, {d.y(), h - a.y()}}};
    bool inside = true;
    for (const auto& [p, q] : sides) {
      if (p == 0) {
        inside = inside && q >= 0;
      } else if (p < 0) {
        t0 = std::max(t0, q / p);
      } else {
        t1 = std::min(t1, q / p);
      }
    }
    if (!inside || t0 > t1) continue;
    internal::TraverseCells(a + t0 * d, a + t1 * d, add);
  }
  std::sort(pixels.begin(), pixels.end());
  pixels.erase(std::unique(pixels.begin(), pixels.end()), pixels.end());
  return pixels;
}

// Deflates the image rows into IDAT chunks of at most kChunk bytes.
class IdatWriter {
 public:
  static constexpr std::size_t kChunk = 1 << 20;
  explicit IdatWriter(std::ostream* out) : out_(out) {
    ok_ = deflateInit(&z_, Z_DEFAULT_COMPRESSION) == Z_OK;
    buffer_.resize(kChunk);
  }
  ~IdatWriter() { deflateEnd(&z_); }
  IdatWriter(const IdatWriter&) = delete;
  IdatWriter& operator=(const IdatWriter&) = delete;

  bool Add(const std::string& bytes) { return Deflate(bytes, Z_NO_FLUSH); }
  bool Finish() { return Deflate(std::string(), Z_FINISH); }

 private:
  bool Deflate(const std::string& bytes, int flush) {
    if (!ok_) return false;
    z_.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(bytes.data()));
    z_.avail_in = static_cast<uInt>(bytes.size());
    int result = Z_OK;
    do {
      z_.next_out = reinterpret_cast<Bytef*>(buffer_.data());
      z_.avail_out = static_cast<uInt>(buffer_.size());
      result = deflate(&z_, flush);
      const std::size_t produced = buffer_.size() - z_.avail_out;
      if (result == Z_STREAM_ERROR || (result == Z_BUF_ERROR && produced == 0)) return ok_ = false;
      if (produced > 0) WriteChunk("IDAT", buffer_.substr(0, produced), *out_);
    } while (z_.avail_out == 0 || (flush == Z_FINISH && result != Z_STREAM_END));
    return true;
  }

  std::ostream* out_;
  z_stream z_{};
  std::string buffer_;
  bool ok_ = false;
};

Status CheckTrajectory(const std::vector<Pose2>& trajectory) {
  for (std::size_t i = 0; i < trajectory.size(); ++i) {
    if (!trajectory[i].translation().allFinite()) {
      return Status::InvalidArgument("map trajectory: pose " + std::to_string(i) +
                                     " is not finite");
    }
  }
  return Status::Ok();
}

}  // namespace

Status WriteMapPgm(const OccupancyGrid& grid, std::ostream& out) {
  if (Status s = grid.Validate(); !s.ok()) return s;
  out << "P5\n# fullslam occupancy grid, " << FormatDouble(grid.resolution_m) << " m/cell\n"
      << grid.width << " " << grid.height << "\n255\n";
  std::vector<std::uint8_t> row;
  for (int r = 0; r < grid.height; ++r) {
    PgmRow(grid, r, &row);
    out.write(reinterpret_cast<const char*>(row.data()), static_cast<std::streamsize>(row.size()));
  }
  return out ? Status::Ok() : StreamError("PGM map");
}

Status WriteMapYaml(const OccupancyGrid& grid, const std::string& image_name, std::ostream& out) {
  if (Status s = grid.Validate(); !s.ok()) return s;
  out << "image: " << YamlString(image_name) << "\n"
      << "resolution: " << FormatDouble(grid.resolution_m) << "\n"
      << "origin: [" << FormatDouble(grid.origin.x()) << ", " << FormatDouble(grid.origin.y())
      << ", 0.0]\n"
      << "negate: 0\n"
      << "occupied_thresh: " << FormatDouble(kMapOccupiedThreshold) << "\n"
      << "free_thresh: " << FormatDouble(kMapFreeThreshold) << "\n";
  return out ? Status::Ok() : StreamError("map YAML");
}

Status WriteMapPng(const OccupancyGrid& grid,
                   const std::vector<Pose2>& trajectory,
                   std::ostream& out) {
  if (Status s = grid.Validate(); !s.ok()) return s;
  if (Status s = CheckTrajectory(trajectory); !s.ok()) return s;
  const std::vector<std::size_t> line = TrajectoryPixels(grid, trajectory);
  out.write("\x89PNG\r\n\x1a\n", 8);
  std::string ihdr;
  PutU32(static_cast<std::uint32_t>(grid.width), &ihdr);
  PutU32(static_cast<std::uint32_t>(grid.height), &ihdr);
  ihdr += std::string("\x08\x02\x00\x00\x00", 5);  // 8 bits, RGB, deflate, filter 0, no interlace.
  WriteChunk("IHDR", ihdr, out);
  IdatWriter idat(&out);
  const auto width = static_cast<std::size_t>(grid.width);
  std::vector<std::uint8_t> values;
  auto next = line.begin();
  std::string row;
  for (int r = 0; r < grid.height; ++r) {
    PgmRow(grid, r, &values);
    row.assign(1 + 3 * width, '\0');  // Filter type 0.
    for (std::size_t x = 0; x < width; ++x) {
      std::array<std::uint8_t, 3> rgb = {values[x], values[x], values[x]};
      if (next != line.end() && *next == static_cast<std::size_t>(r) * width + x) {
        rgb = {0xd6, 0x27, 0x28};
        ++next;
      }
      for (std::size_t c = 0; c < 3; ++c) row[1 + 3 * x + c] = static_cast<char>(rgb[c]);
    }
    if (!idat.Add(row)) return Status::IoError("PNG preview: deflate failed");
  }
  if (!idat.Finish()) return Status::IoError("PNG preview: deflate failed");
  WriteChunk("IEND", std::string(), out);
  return out ? Status::Ok() : StreamError("PNG preview");
}

Status WriteOccupancyMaps(const OccupancyGrid& grid,
                          const std::vector<Pose2>& trajectory,
                          const std::string& prefix) {
  if (Status s = grid.Validate(); !s.ok()) return s;
  if (Status s = CheckTrajectory(trajectory); !s.ok()) return s;
  const std::string pgm = prefix + ".pgm";
  const std::string image_name = pgm.substr(pgm.find_last_of('/') + 1);
  std::deque<AtomicFile> files(3);
  const std::string paths[] = {pgm, prefix + ".yaml", prefix + ".png"};
  for (std::size_t i = 0; i < 3; ++i) {
    if (Status s = files[i].Open(paths[i]); !s.ok()) return s;
  }
  if (Status s = WriteMapPgm(grid, files[0].stream()); !s.ok()) return s;
  if (Status s = WriteMapYaml(grid, image_name, files[1].stream()); !s.ok()) return s;
  if (Status s = WriteMapPng(grid, trajectory, files[2].stream()); !s.ok()) return s;
  for (AtomicFile& f : files) {
    if (Status s = f.Commit(); !s.ok()) return s;
  }
  return Status::Ok();
}

}  // namespace fullslam
