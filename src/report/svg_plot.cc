#include "fullslam/report/svg_plot.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <sstream>

#include <Eigen/Eigenvalues>

#include "fullslam/io/atomic_file.h"

namespace fullslam {

std::string XmlEscape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

namespace {

// A "nice" tick step (1, 2 or 5 × 10^k) giving about `target` ticks.
double TickStep(double span, int target) {
  if (!(span > 0)) return 1.0;
  const double raw = span / target;
  const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
  const double r = raw / magnitude;
  return magnitude * (r < 1.5 ? 1 : r < 3.5 ? 2 : r < 7.5 ? 5 : 10);
}

std::string Number(double v) {
  std::ostringstream s;
  s.precision(6);
  s << (std::abs(v) < 1e-12 ? 0.0 : v);
  return s.str();
}

}  // namespace

void SvgPlot::AddLine(const std::string& name,
                      const std::vector<Eigen::Vector2d>& points,
                      const std::string& color,
                      double width,
                      bool dashed,
                      double opacity) {
  Series s{Series::Kind::kLine, name, color, points, {}, width, 0, 0, 0, 0, dashed, opacity};
  series_.push_back(std::move(s));
}

void SvgPlot::AddPoints(const std::string& name,
                        const std::vector<Eigen::Vector2d>& points,
                        const std::string& color,
                        double radius) {
  Series s{Series::Kind::kPoints, name, color, points, {}, 0, radius, 0, 0, 0, false};
  series_.push_back(std::move(s));
}

void SvgPlot::AddEllipses(const std::string& name,
                          const std::vector<Eigen::Vector2d>& centres,
                          const std::vector<Eigen::Matrix2d>& covariances,
                          const std::string& color,
                          double k2) {
  Series s{Series::Kind::kEllipses, name, color, centres, covariances, 1.0, 0, k2, 0, 0, false};
  series_.push_back(std::move(s));
}

void SvgPlot::AddBand(const std::string& name,
                      double y_low,
                      double y_high,
                      const std::string& color) {
  Series s{Series::Kind::kBand, name, color, {}, {}, 0, 0, 0, y_low, y_high, false};
  series_.push_back(std::move(s));
}

SvgPlot::Frame SvgPlot::MakeFrame() const {
  // Data bounds (ellipses by their extent, bands by their y values).
  double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
  auto grow = [&](double x, double y) {
    if (!std::isfinite(x) || !std::isfinite(y)) return;
    x0 = std::min(x0, x);
    x1 = std::max(x1, x);
    y0 = std::min(y0, y);
    y1 = std::max(y1, y);
  };
  for (const auto& s : series_) {
    for (std::size_t i = 0; i < s.points.size(); ++i) {
      double rx = 0, ry = 0;
      if (s.kind == Series::Kind::kEllipses) {
        rx = std::sqrt(s.k2 * s.covariances[i](0, 0));
        ry = std::sqrt(s.k2 * s.covariances[i](1, 1));
      }
      grow(s.points[i].x() - rx, s.points[i].y() - ry);
      grow(s.points[i].x() + rx, s.points[i].y() + ry);
    }
  }
  for (const auto& s : series_) {
    if (s.kind == Series::Kind::kBand && std::isfinite(x0)) {
      grow(x0, s.y_low);
      grow(x0, s.y_high);
    }
  }
  if (!std::isfinite(x0)) x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  if (std::isfinite(options_.y_max) && options_.y_max > y0) y1 = options_.y_max;
  if (x1 - x0 < 1e-12) x0 -= 0.5, x1 += 0.5;
  if (y1 - y0 < 1e-12) y0 -= 0.5, y1 += 0.5;
  const double margin_x = 0.03 * (x1 - x0), margin_y = 0.03 * (y1 - y0);
  Frame f;
  f.x0 = x0 - margin_x, f.x1 = x1 + margin_x, f.y0 = y0 - margin_y, f.y1 = y1 + margin_y;
  f.w = options_.width - f.left - f.right, f.h = options_.height - f.top - f.bottom;
  f.sx = f.w / (f.x1 - f.x0), f.sy = f.h / (f.y1 - f.y0);
  if (options_.equal_aspect) {
    const double s = std::min(f.sx, f.sy);
    // Widen the smaller span so both axes share one scale, centred.
    const double cx = 0.5 * (f.x0 + f.x1), cy = 0.5 * (f.y0 + f.y1);
    f.x0 = cx - 0.5 * f.w / s, f.x1 = cx + 0.5 * f.w / s;
    f.y0 = cy - 0.5 * f.h / s, f.y1 = cy + 0.5 * f.h / s;
    f.sx = f.sy = s;
  }
  return f;
}

void SvgPlot::WriteAxes(const Frame& f, std::ostream& out) const {
  // Ticks and grid.
  const double step_x = TickStep(f.x1 - f.x0, 8), step_y = TickStep(f.y1 - f.y0, 8);
  const double top = f.top, left = f.left, w = f.w, h = f.h;
  out << "<g class=\"axes\" stroke=\"#dddddd\" stroke-width=\"1\">\n";
  for (double t = std::ceil(f.x0 / step_x) * step_x; t <= f.x1; t += step_x) {
    out << "<line x1=\"" << f.X(t) << "\" y1=\"" << top << "\" x2=\"" << f.X(t) << "\" y2=\""
        << top + h << "\"/>\n";
  }
  for (double t = std::ceil(f.y0 / step_y) * step_y; t <= f.y1; t += step_y) {
    out << "<line x1=\"" << left << "\" y1=\"" << f.Y(t) << "\" x2=\"" << left + w << "\" y2=\""
        << f.Y(t) << "\"/>\n";
  }
  out << "</g>\n<g class=\"ticks\" fill=\"#333333\">\n";
  for (double t = std::ceil(f.x0 / step_x) * step_x; t <= f.x1; t += step_x) {
    out << "<text x=\"" << f.X(t) << "\" y=\"" << top + h + 18 << "\" text-anchor=\"middle\">"
        << Number(t) << "</text>\n";
  }
  for (double t = std::ceil(f.y0 / step_y) * step_y; t <= f.y1; t += step_y) {
    out << "<text x=\"" << left - 8 << "\" y=\"" << f.Y(t) + 4 << "\" text-anchor=\"end\">"
        << Number(t) << "</text>\n";
  }
  out << "</g>\n<rect x=\"" << left << "\" y=\"" << top << "\" width=\"" << w << "\" height=\"" << h
      << "\" fill=\"none\" stroke=\"#333333\"/>\n"
      << "<text x=\"" << left + w / 2 << "\" y=\"" << options_.height - 15
      << "\" text-anchor=\"middle\">" << XmlEscape(options_.x_label) << "</text>\n"
      << "<text transform=\"translate(20," << top + h / 2
      << ") rotate(-90)\" text-anchor=\"middle\">" << XmlEscape(options_.y_label) << "</text>\n";
}

void SvgPlot::WriteSeries(const Series& s, const Frame& f, std::ostream& out) {
  switch (s.kind) {
    case Series::Kind::kBand:
      out << "<rect x=\"" << f.left << "\" y=\"" << f.Y(s.y_high) << "\" width=\"" << f.w
          << "\" height=\"" << f.Y(s.y_low) - f.Y(s.y_high) << "\" fill=\"" << s.color
          << "\" fill-opacity=\"0.25\"/>\n";
      break;
    case Series::Kind::kLine: {
      out << "<polyline fill=\"none\" stroke=\"" << s.color << "\" stroke-width=\"" << s.width
          << "\"" << (s.dashed ? " stroke-dasharray=\"6 4\"" : "");
      if (s.opacity < 1.0) out << " stroke-opacity=\"" << s.opacity << "\"";
      out << " points=\"";
      // Points closer than half a pixel to the last one written add
      // nothing visible (a 7000-pose run: megabytes); the last is kept.
      double last_x = std::numeric_limits<double>::quiet_NaN(), last_y = last_x;
      auto finite_left = static_cast<std::size_t>(
          std::count_if(s.points.begin(), s.points.end(), [](const Eigen::Vector2d& p) {
            return std::isfinite(p.x()) && std::isfinite(p.y());
          }));
      for (const auto& p : s.points) {
        if (!std::isfinite(p.x()) || !std::isfinite(p.y())) continue;
        const double px = f.X(p.x()), py = f.Y(p.y());
        --finite_left;
        if (finite_left > 0 && std::hypot(px - last_x, py - last_y) < 0.5) continue;
        out << px << ',' << py << ' ';
        last_x = px;
        last_y = py;
      }
      out << "\"/>\n";
      break;
    }
    case Series::Kind::kPoints: {
      // A point within half a pixel of the one before it (a dense GPS
      // track) is not drawn again.
      double last_x = std::numeric_limits<double>::quiet_NaN(), last_y = last_x;
      for (const auto& p : s.points) {
        const double px = f.X(p.x()), py = f.Y(p.y());
        if (std::hypot(px - last_x, py - last_y) < 0.5) continue;
        out << "<circle cx=\"" << px << "\" cy=\"" << py << "\" r=\"" << s.radius << "\" fill=\""
            << s.color << "\"/>\n";
        last_x = px;
        last_y = py;
      }
      break;
    }
    case Series::Kind::kEllipses:
      for (std::size_t i = 0; i < s.points.size(); ++i) {
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(s.covariances[i]);
        const Eigen::Vector2d l = eig.eigenvalues().cwiseMax(0.0);
        const Eigen::Vector2d v = eig.eigenvectors().col(1);
        const double angle = -std::atan2(v.y() * f.sy, v.x() * f.sx) * 180.0 / 3.14159265358979;
        const double cx = f.X(s.points[i].x()), cy = f.Y(s.points[i].y());
        out << "<ellipse cx=\"" << cx << "\" cy=\"" << cy << "\" rx=\""
            << std::sqrt(s.k2 * l[1]) * f.sx << "\" ry=\"" << std::sqrt(s.k2 * l[0]) * f.sy
            << "\" transform=\"rotate(" << angle << ' ' << cx << ' ' << cy
            << ")\" fill=\"none\" stroke=\"" << s.color << "\" stroke-width=\"" << s.width
            << "\"/>\n";
      }
      break;
  }
}

void SvgPlot::WriteLegend(const Frame& f, std::ostream& out) const {
  // Inside: over the data's top right corner; outside: a column right of it.
  const double box_x = options_.legend_outside ? f.left + f.w + f.right : f.left + f.w - 230;
  const double box_w = options_.legend_outside ? options_.legend_width - 10 : 222;
  double ly = f.top + 12;
  out << "<g class=\"legend\">\n<rect x=\"" << box_x << "\" y=\"" << f.top + 4 << "\" width=\""
      << box_w << "\" height=\"" << 20 * series_.size() + 8
      << "\" fill=\"white\" fill-opacity=\"0.85\" stroke=\"#999999\"/>\n";
  for (const auto& s : series_) {
    const double lx = box_x + 8;
    // Outside, each swatch is drawn as its series is (a line as a line,
    // dashes and opacity too); inside, a filled box as it always was.
    if (options_.legend_outside && s.kind == Series::Kind::kLine) {
      out << "<line x1=\"" << lx << "\" y1=\"" << ly << "\" x2=\"" << lx + 18 << "\" y2=\"" << ly
          << "\" stroke=\"" << s.color << "\" stroke-width=\"" << std::max(s.width, 1.5) << "\""
          << (s.dashed ? " stroke-dasharray=\"6 4\"" : "");
      if (s.opacity < 1.0) out << " stroke-opacity=\"" << s.opacity << "\"";
      out << "/>\n";
    } else if (options_.legend_outside && s.kind == Series::Kind::kPoints) {
      out << "<circle cx=\"" << lx + 9 << "\" cy=\"" << ly << "\" r=\"" << std::max(s.radius, 2.5)
          << "\" fill=\"" << s.color << "\"/>\n";
    } else if (options_.legend_outside && s.kind == Series::Kind::kEllipses) {
      out << "<ellipse cx=\"" << lx + 9 << "\" cy=\"" << ly << "\" rx=\"8\" ry=\"4\" fill=\"none\" "
          << "stroke=\"" << s.color << "\"/>\n";
    } else {
      out << "<rect x=\"" << lx << "\" y=\"" << ly - 4 << "\" width=\"18\" height=\"8\" fill=\""
          << s.color << "\"/>\n";
    }
    out << "<text x=\"" << lx + 26 << "\" y=\"" << ly + 4 << "\">" << XmlEscape(s.name)
        << "</text>\n";
    ly += 20;
  }
  out << "</g>\n";
}

std::string SvgPlot::ToSvg() const {
  const Frame f = MakeFrame();
  const int total_width = options_.width + (options_.legend_outside ? options_.legend_width : 0);
  std::ostringstream out;
  out.precision(7);
  out << "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
      << "<!-- Generated by fullslam (report/svg_plot); do not edit. -->\n"
      << "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"" << total_width
      << "\" height=\"" << options_.height << "\" viewBox=\"0 0 " << total_width << ' '
      << options_.height << "\" font-family=\"sans-serif\" font-size=\"13\">\n"
      << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
      << "<text x=\"" << options_.width / 2
      << "\" y=\"28\" text-anchor=\"middle\" font-size=\"17\">" << XmlEscape(options_.title)
      << "</text>\n";
  WriteAxes(f, out);
  // Series, clipped to the plot area; the clip id is unique to this plot so
  // that several plots can share one HTML page.
  const std::string clip_id =
      "area-" + std::to_string(std::hash<std::string>()(options_.title + options_.y_label));
  out << "<defs><clipPath id=\"" << clip_id << "\"><rect x=\"" << f.left << "\" y=\"" << f.top
      << "\" width=\"" << f.w << "\" height=\"" << f.h
      << "\"/></clipPath></defs>\n<g clip-path=\"url(#" << clip_id << ")\">\n";
  for (const auto& s : series_) {
    out << "<g class=\"series\" data-name=\"" << XmlEscape(s.name) << "\">\n";
    WriteSeries(s, f, out);
    out << "</g>\n";
  }
  out << "</g>\n";
  WriteLegend(f, out);
  out << "</svg>\n";
  return out.str();
}

Status SvgPlot::WriteFile(const std::string& path) const {
  AtomicFile file;
  if (Status s = file.Open(path); !s.ok()) return s;
  file.stream() << ToSvg();
  return file.Commit();
}

}  // namespace fullslam
