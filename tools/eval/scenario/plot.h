// Pictures of an evaluation, drawn with OpenCV: a top view of the map area and simple
// charts (histograms, curves), written as PNG.
//
//   MapCanvas canvas(min_xy, max_xy, 1600);
//   canvas.Polyline(points, cv::Scalar(160, 160, 160), 1);
//   canvas.Dot(p, ErrorColour(error_m, 0.5), 2);
//   canvas.Legend({{"ground truth", grey}, ...});
//   canvas.Save("map.png");

#pragma once

#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "absl/status/status.h"

namespace semedge::eval {

// Green (0) through yellow to red (>= max_m), BGR.
cv::Scalar ErrorColour(double error_m, double max_m);

class MapCanvas {
 public:
  // The area [min_xy, max_xy] (metres, x east, y north) fitted into `width_px` with margins.
  MapCanvas(const Eigen::Vector2d& min_xy, const Eigen::Vector2d& max_xy, int width_px);

  void Polyline(const std::vector<Eigen::Vector2d>& points, const cv::Scalar& colour, int thickness, bool closed);
  void Dot(const Eigen::Vector2d& point, const cv::Scalar& colour, int radius_px);
  void Title(const std::string& text);
  // Entries top-left, each a colour swatch and a label.
  void Legend(const std::vector<std::pair<std::string, cv::Scalar>>& entries);
  // A colour bar of ErrorColour from 0 to max_m, bottom-right.
  void ErrorScale(double max_m, const std::string& label);
  absl::Status Save(const std::string& path) const;

  cv::Point ToPixel(const Eigen::Vector2d& point) const;

 private:
  cv::Mat image_;
  Eigen::Vector2d min_xy_;
  double px_per_m_ = 1.0;
  int margin_px_ = 40;
};

// A histogram of `values` in `bins` bins over [0, max_value], with axis labels.
absl::Status SaveHistogram(const std::vector<double>& values,
                           double max_value,
                           int bins,
                           const std::string& title,
                           const std::string& x_label,
                           const std::string& path);

// Curves y(x) on shared axes, each with a label; y in [0, y_max].
struct Curve {
  std::string label;
  std::vector<double> x;
  std::vector<double> y;
  cv::Scalar colour;
};
absl::Status SaveCurves(const std::vector<Curve>& curves,
                        double y_max,
                        const std::string& title,
                        const std::string& x_label,
                        const std::string& y_label,
                        const std::string& path);

}  // namespace semedge::eval
