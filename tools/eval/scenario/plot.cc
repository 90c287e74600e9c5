#include "tools/eval/scenario/plot.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace semedge::eval {
namespace {

const cv::Scalar kWhite(255, 255, 255);
const cv::Scalar kBlack(0, 0, 0);
const cv::Scalar kAxis(90, 90, 90);
constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;

void Text(cv::Mat* image, const std::string& text, cv::Point at, double scale = 0.5,
          const cv::Scalar& colour = kBlack) {
  cv::putText(*image, text, at, kFont, scale, colour, 1, cv::LINE_AA);
}

absl::Status Write(const cv::Mat& image, const std::string& path) {
  try {
    if (!cv::imwrite(path, image)) return absl::InternalError(absl::StrCat(path, ": cannot write"));
  } catch (const cv::Exception& e) {
    return absl::InternalError(absl::StrCat(path, ": ", e.what()));
  }
  return absl::OkStatus();
}

// Axes of a chart: the plot area inside `image` and the mapping of values to pixels.
struct ChartFrame {
  cv::Rect area;
  double x_max = 1.0;
  double y_max = 1.0;
  cv::Point ToPixel(double x, double y) const {
    return {area.x + static_cast<int>(std::lround(area.width * std::clamp(x / x_max, 0.0, 1.0))),
            area.y + area.height - static_cast<int>(std::lround(area.height * std::clamp(y / y_max, 0.0, 1.0)))};
  }
};

ChartFrame DrawAxes(cv::Mat* image, double x_max, double y_max, const std::string& title, const std::string& x_label,
                    const std::string& y_label) {
  ChartFrame frame{cv::Rect(70, 40, image->cols - 100, image->rows - 100), x_max, y_max};
  cv::rectangle(*image, frame.area, kAxis, 1);
  for (int i = 0; i <= 5; ++i) {
    const double x = x_max * i / 5;
    const double y = y_max * i / 5;
    const cv::Point px = frame.ToPixel(x, 0);
    const cv::Point py = frame.ToPixel(0, y);
    cv::line(*image, px, px + cv::Point(0, 5), kAxis);
    cv::line(*image, py, py - cv::Point(5, 0), kAxis);
    Text(image, absl::StrFormat("%.3g", x), px + cv::Point(-12, 22), 0.45);
    Text(image, absl::StrFormat("%.3g", y), py + cv::Point(-60, 5), 0.45);
  }
  Text(image, title, cv::Point(70, 25), 0.6);
  Text(image, x_label, cv::Point(frame.area.x + frame.area.width / 2 - 60, image->rows - 20));
  Text(image, y_label, cv::Point(5, 30), 0.45);
  return frame;
}

}  // namespace

cv::Scalar ErrorColour(double error_m, double max_m) {
  const double t = std::clamp(max_m > 0 ? error_m / max_m : 0.0, 0.0, 1.0);
  // Green -> yellow -> red.
  const double red = t < 0.5 ? 2 * t : 1.0;
  const double green = t < 0.5 ? 1.0 : 2 * (1 - t);
  return cv::Scalar(0, 200 * green, 230 * red);
}

MapCanvas::MapCanvas(const Eigen::Vector2d& min_xy, const Eigen::Vector2d& max_xy, int width_px) : min_xy_(min_xy) {
  const Eigen::Vector2d extent = (max_xy - min_xy).cwiseMax(1.0);
  px_per_m_ = (width_px - 2 * margin_px_) / extent.x();
  const int height_px = static_cast<int>(std::ceil(extent.y() * px_per_m_)) + 2 * margin_px_;
  image_ = cv::Mat(std::clamp(height_px, 200, 8000), width_px, CV_8UC3, kWhite);
}

cv::Point MapCanvas::ToPixel(const Eigen::Vector2d& point) const {
  const Eigen::Vector2d p = (point - min_xy_) * px_per_m_;
  return {margin_px_ + static_cast<int>(std::lround(p.x())),
          image_.rows - margin_px_ - static_cast<int>(std::lround(p.y()))};
}

void MapCanvas::Polyline(const std::vector<Eigen::Vector2d>& points, const cv::Scalar& colour, int thickness,
                         bool closed) {
  if (points.size() < 2) return;
  std::vector<cv::Point> pixels;
  pixels.reserve(points.size());
  for (const Eigen::Vector2d& p : points) pixels.push_back(ToPixel(p));
  cv::polylines(image_, pixels, closed, colour, thickness, cv::LINE_AA);
}

void MapCanvas::Dot(const Eigen::Vector2d& point, const cv::Scalar& colour, int radius_px) {
  cv::circle(image_, ToPixel(point), radius_px, colour, cv::FILLED, cv::LINE_AA);
}

void MapCanvas::Title(const std::string& text) { Text(&image_, text, cv::Point(margin_px_, 25), 0.7); }

void MapCanvas::Legend(const std::vector<std::pair<std::string, cv::Scalar>>& entries) {
  int y = 50;
  for (const auto& [label, colour] : entries) {
    cv::rectangle(image_, cv::Rect(margin_px_, y - 10, 24, 10), colour, cv::FILLED);
    Text(&image_, label, cv::Point(margin_px_ + 32, y));
    y += 20;
  }
}

void MapCanvas::ErrorScale(double max_m, const std::string& label) {
  const int width = 200;
  const int x0 = image_.cols - margin_px_ - width;
  const int y0 = image_.rows - 30;
  for (int i = 0; i < width; ++i) {
    cv::line(image_, cv::Point(x0 + i, y0 - 12), cv::Point(x0 + i, y0), ErrorColour(max_m * i / width, max_m));
  }
  Text(&image_, "0", cv::Point(x0 - 4, y0 + 16), 0.45);
  Text(&image_, absl::StrFormat(">= %.2g m", max_m), cv::Point(x0 + width - 40, y0 + 16), 0.45);
  Text(&image_, label, cv::Point(x0, y0 - 18), 0.45);
}

absl::Status MapCanvas::Save(const std::string& path) const { return Write(image_, path); }

absl::Status SaveHistogram(const std::vector<double>& values, double max_value, int bins, const std::string& title,
                           const std::string& x_label, const std::string& path) {
  if (bins < 1 || !(max_value > 0)) return absl::InvalidArgumentError("histogram: need bins >= 1 and max_value > 0");
  std::vector<int> counts(bins, 0);
  for (double v : values) {
    const int bin = std::clamp(static_cast<int>(v / max_value * bins), 0, bins - 1);
    ++counts[bin];
  }
  const int peak = std::max(1, *std::max_element(counts.begin(), counts.end()));
  cv::Mat image(420, 720, CV_8UC3, kWhite);
  const ChartFrame frame = DrawAxes(&image, max_value, peak, title, x_label, "count");
  for (int b = 0; b < bins; ++b) {
    const cv::Point top_left = frame.ToPixel(max_value * b / bins, counts[b]);
    const cv::Point bottom_right = frame.ToPixel(max_value * (b + 1) / bins, 0);
    cv::rectangle(image, cv::Rect(top_left, bottom_right), cv::Scalar(180, 120, 60), cv::FILLED);
  }
  Text(&image, absl::StrFormat("n = %d (last bin holds everything >= its start)", values.size()),
       cv::Point(frame.area.x + frame.area.width - 330, frame.area.y + 20), 0.45);
  return Write(image, path);
}

absl::Status SaveCurves(const std::vector<Curve>& curves, double y_max, const std::string& title,
                        const std::string& x_label, const std::string& y_label, const std::string& path) {
  double x_max = 0.0;
  for (const Curve& c : curves) {
    for (double x : c.x) x_max = std::max(x_max, x);
  }
  if (!(x_max > 0) || !(y_max > 0)) return absl::InvalidArgumentError("curves: nothing to draw");
  cv::Mat image(420, 720, CV_8UC3, kWhite);
  const ChartFrame frame = DrawAxes(&image, x_max, y_max, title, x_label, y_label);
  int legend_y = frame.area.y + 20;
  for (const Curve& c : curves) {
    std::vector<cv::Point> pixels;
    for (size_t i = 0; i < c.x.size() && i < c.y.size(); ++i) pixels.push_back(frame.ToPixel(c.x[i], c.y[i]));
    cv::polylines(image, pixels, false, c.colour, 2, cv::LINE_AA);
    for (const cv::Point& p : pixels) cv::circle(image, p, 3, c.colour, cv::FILLED, cv::LINE_AA);
    cv::line(image, cv::Point(frame.area.x + 10, legend_y - 4), cv::Point(frame.area.x + 34, legend_y - 4), c.colour, 2);
    Text(&image, c.label, cv::Point(frame.area.x + 40, legend_y), 0.45);
    legend_y += 18;
  }
  return Write(image, path);
}

}  // namespace semedge::eval
