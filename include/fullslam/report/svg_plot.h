// fullslam/report/svg_plot.h
//
// SvgPlot: a small 2D plot written as a self-contained SVG file — axes with
// ticks, units and a title, a legend, and series drawn as lines, points,
// ellipses (e.g. 95% covariance ellipses) or a shaded band (e.g. chi-square
// bounds). Written here because no maintained C++ plotting library is in
// Debian's packages that writes SVG without a GUI toolkit; the output is
// plain SVG 1.1 that any browser or XML parser reads.
// Thread-safety: none while series are added; ToSvg and WriteFile are const
// and safe concurrently once the plot is built (WriteFile on different
// paths: atomic_file.h).
#ifndef FULLSLAM_REPORT_SVG_PLOT_H_
#define FULLSLAM_REPORT_SVG_PLOT_H_

#include <limits>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "fullslam/common/status.h"

namespace fullslam {

// `text` with & < > " as XML entities: for text and attribute values of
// SVG and HTML.
std::string XmlEscape(const std::string& text);

class SvgPlot {
 public:
  struct Options {
    std::string title;
    std::string x_label;  // With the unit, e.g. "x [m]".
    std::string y_label;
    int width = 900;
    int height = 700;
    bool equal_aspect = false;  // Same scale on both axes (maps).
    // The legend in a column right of the plot (the SVG is that much wider)
    // rather than over the data's top right corner.
    bool legend_outside = false;
    int legend_width = 240;  // With legend_outside.
    // When finite, the top of the y range (before the margin): what lies
    // above is clipped (a series much larger than the others).
    double y_max = std::numeric_limits<double>::quiet_NaN();
  };

  explicit SvgPlot(Options options) : options_(std::move(options)) {}

  void AddLine(const std::string& name,
               const std::vector<Eigen::Vector2d>& points,
               const std::string& color,
               double width = 1.5,
               bool dashed = false,
               double opacity = 1.0);
  void AddPoints(const std::string& name,
                 const std::vector<Eigen::Vector2d>& points,
                 const std::string& color,
                 double radius = 2.5);
  // Ellipses {p : (p − c)ᵀ Σ⁻¹ (p − c) = k²}, k² = χ²₂(0.95) = 5.991 for 95%.
  void AddEllipses(const std::string& name,
                   const std::vector<Eigen::Vector2d>& centres,
                   const std::vector<Eigen::Matrix2d>& covariances,
                   const std::string& color,
                   double k2 = 5.991464547107979);
  // A horizontal band between two y values over the whole x range.
  void AddBand(const std::string& name, double y_low, double y_high, const std::string& color);

  std::string ToSvg() const;
  Status WriteFile(const std::string& path) const;  // Atomic.

 private:
  struct Series {
    enum class Kind { kLine, kPoints, kEllipses, kBand } kind;
    std::string name, color;
    std::vector<Eigen::Vector2d> points;
    std::vector<Eigen::Matrix2d> covariances;
    double width = 1.5, radius = 2.5, k2 = 0, y_low = 0, y_high = 0;
    bool dashed = false;
    double opacity = 1.0;
  };
  // The data area and the map from data to SVG coordinates.
  struct Frame {
    double x0 = 0, x1 = 1, y0 = 0, y1 = 1;  // Data range.
    double left = 80, right = 30, top = 50, bottom = 60;
    double w = 0, h = 0, sx = 1, sy = 1;  // Area size [px], px per unit.
    double X(double x) const { return left + (x - x0) * sx; }
    double Y(double y) const { return top + h - (y - y0) * sy; }
  };
  Frame MakeFrame() const;
  void WriteAxes(const Frame& f, std::ostream& out) const;
  static void WriteSeries(const Series& s, const Frame& f, std::ostream& out);
  void WriteLegend(const Frame& f, std::ostream& out) const;

  Options options_;
  std::vector<Series> series_;
};

}  // namespace fullslam

#endif  // FULLSLAM_REPORT_SVG_PLOT_H_
