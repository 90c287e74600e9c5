#include "clients/vehicle_sim/contours/contour_extractor.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_format.h"
#include "common/geo/douglas_peucker.h"
#include "clients/vehicle_sim/sensors/label_renderer.h"
#include "clients/vehicle_sim/world/geometry.h"

namespace semedge::vehicle_sim {
namespace {

using Point = Eigen::Vector2d;

// One transmitted class: the contour class and the range of label values that make up its
// segments (cv::inRange makes its mask, vectorized, in one pass over the image).
struct ClassSpec {
  submap::SemanticClass semantic_class;
  LabelClass first_label;
  LabelClass last_label;
};

constexpr bool Follows(LabelClass a, LabelClass b) {
  return static_cast<uint8_t>(b) == static_cast<uint8_t>(a) + 1;
}

std::vector<ClassSpec> TransmittedClasses() {
  // The drivable area is the road surface with everything painted on it.
  static_assert(Follows(LabelClass::kDrivable, LabelClass::kLaneMarking) &&
                    Follows(LabelClass::kLaneMarking, LabelClass::kCrosswalk) &&
                    Follows(LabelClass::kCrosswalk, LabelClass::kStopLine) &&
                    Follows(LabelClass::kStopLine, LabelClass::kArrow),
                "the drivable area's labels must form one range");
  return {
      {v1::SEMANTIC_CLASS_LANE_MARKING, LabelClass::kLaneMarking, LabelClass::kLaneMarking},
      {v1::SEMANTIC_CLASS_DRIVABLE_AREA, LabelClass::kDrivable, LabelClass::kArrow},
      {v1::SEMANTIC_CLASS_CROSSWALK, LabelClass::kCrosswalk, LabelClass::kCrosswalk},
      {v1::SEMANTIC_CLASS_STOP_LINE, LabelClass::kStopLine, LabelClass::kStopLine},
      {v1::SEMANTIC_CLASS_ARROW, LabelClass::kArrow, LabelClass::kArrow},
  };
}

// A unit step along a pixel edge, in x-right, y-down pixel coordinates.
struct Step {
  int dx = 0;
  int dy = 0;
  bool operator==(const Step& other) const { return dx == other.dx && dy == other.dy; }
};

// The side on which the traced segment lies when walking along `d` (counterclockwise as
// displayed): rotating d by -90 degrees in display terms.
Step InsideOf(Step d) { return {d.dy, -d.dx}; }

// A directed pixel edge of the crack boundary: from corner (x, y) one step along d.
struct CrackEdge {
  int x = 0;
  int y = 0;
  Step d;
};

// Traces the outer crack boundary of the 8-connected region `filled` (CV_8UC1, nonzero
// inside, one pixel of zero padding on every side), counterclockwise as displayed. At a
// corner where the region touches itself diagonally the walk turns outwards, so diagonal
// neighbours stay one region as they are for OpenCV.
std::vector<CrackEdge> TraceCrackBoundary(const cv::Mat& filled) {
  auto inside = [&](int col, int row) {
    return col >= 0 && row >= 0 && col < filled.cols && row < filled.rows && filled.at<uint8_t>(row, col) != 0;
  };
  // Topmost row, leftmost pixel: its top edge, walked leftwards, starts the outline.
  int start_col = -1;
  int start_row = -1;
  for (int row = 0; row < filled.rows && start_row < 0; ++row) {
    const uint8_t* line = filled.ptr<uint8_t>(row);
    for (int col = 0; col < filled.cols; ++col) {
      if (line[col] != 0) {
        start_col = col;
        start_row = row;
        break;
      }
    }
  }
  std::vector<CrackEdge> edges;
  if (start_row < 0) return edges;
  const CrackEdge start{start_col + 1, start_row, {-1, 0}};
  CrackEdge edge = start;
  do {
    edges.push_back(edge);
    const int x = edge.x + edge.d.dx;
    const int y = edge.y + edge.d.dy;
    const Step d = edge.d;
    const Step in = InsideOf(d);
    // Pixels ahead of corner (x, y): on the inside and on the outside of the walk. A
    // pixel whose centre is corner + 0.5 * (a + b) has index corner + (a + b - 1) / 2.
    auto pixel_at = [&](Step a, Step b) {
      const int col = x + (a.dx + b.dx - 1) / 2;
      const int row = y + (a.dy + b.dy - 1) / 2;
      return inside(col, row);
    };
    const Step out{-in.dx, -in.dy};
    const bool ahead_inside = pixel_at(d, in);
    const bool ahead_outside = pixel_at(d, out);
    Step next;
    if (ahead_outside) {
      next = out;  // turn outwards (also at a diagonal touch)
    } else if (ahead_inside) {
      next = d;
    } else {
      next = in;
    }
    edge = CrackEdge{x, y, next};
  } while (!(edge.x == start.x && edge.y == start.y && edge.d == start.d));
  return edges;
}

// Shoelace area of the corner polygon of a crack boundary, in display orientation
// (negative for counterclockwise as displayed).
double SignedArea(const std::vector<CrackEdge>& edges) {
  double twice_area = 0.0;
  for (const CrackEdge& e : edges) {
    const double x1 = e.x + e.d.dx;
    const double y1 = e.y + e.d.dy;
    twice_area += static_cast<double>(e.x) * y1 - x1 * e.y;
  }
  return 0.5 * twice_area;
}

submap::Contour OpenContour(submap::SemanticClass semantic_class, bool start_cut, bool end_cut,
                            std::vector<Point> points) {
  submap::Contour contour;
  contour.semantic_class = semantic_class;
  contour.closed = false;
  contour.start_cut = start_cut;
  contour.end_cut = end_cut;
  contour.points_px = std::move(points);
  return contour;
}

// An outline point and whether it must be dropped (image border or occluder beside it).
struct OutlinePoint {
  Point position;
  bool dropped = false;
};

class OutlineBuilder {
 public:
  OutlineBuilder(const cv::Mat& labels, int offset_x, int offset_y)
      : labels_(labels), offset_x_(offset_x), offset_y_(offset_y) {}

  // Crack edges in ROI coordinates to image-coordinate outline points: edge midpoints,
  // and the corner between two straight runs of at least two edges each.
  std::vector<OutlinePoint> Build(const std::vector<CrackEdge>& edges) const {
    const size_t n = edges.size();
    std::vector<OutlinePoint> points;
    if (n == 0) return points;
    // Rotate so that edges[first] begins a straight run.
    size_t first = 0;
    for (size_t i = 0; i < n; ++i) {
      if (!(edges[i].d == edges[(i + n - 1) % n].d)) {
        first = i;
        break;
      }
    }
    std::vector<int> run_length(n, 0);  // per edge: the length of its run
    for (size_t k = 0; k < n;) {
      size_t length = 1;
      while (length < n && edges[(first + k + length) % n].d == edges[(first + k) % n].d) ++length;
      for (size_t j = 0; j < length; ++j) run_length[(first + k + j) % n] = static_cast<int>(length);
      k += length;
    }
    points.reserve(n + n / 4);
    for (size_t k = 0; k < n; ++k) {
      const size_t i = (first + k) % n;
      const CrackEdge& e = edges[i];
      points.push_back(EdgeMidpoint(e));
      const size_t next = (i + 1) % n;
      if (!(edges[next].d == e.d) && run_length[i] >= 2 && run_length[next] >= 2) {
        OutlinePoint corner;
        corner.position = Point(e.x + e.d.dx + offset_x_, e.y + e.d.dy + offset_y_);
        corner.dropped = points.back().dropped || EdgeMidpoint(edges[next]).dropped;
        points.push_back(corner);
      }
    }
    return points;
  }

 private:
  OutlinePoint EdgeMidpoint(const CrackEdge& e) const {
    const Step in = InsideOf(e.d);
    // Corner (x, y) plus half a step along d and half a step inwards is the inside
    // pixel's centre; the outside pixel is the one across the edge.
    const int in_col = e.x + offset_x_ + (e.d.dx + in.dx - 1) / 2;
    const int in_row = e.y + offset_y_ + (e.d.dy + in.dy - 1) / 2;
    const int out_col = in_col - in.dx;
    const int out_row = in_row - in.dy;
    OutlinePoint point;
    point.position = Point(e.x + offset_x_ + 0.5 * e.d.dx, e.y + offset_y_ + 0.5 * e.d.dy);
    point.dropped = !InImage(out_col, out_row) || OccluderNear(in_col, in_row);
    return point;
  }

  bool InImage(int col, int row) const { return col >= 0 && row >= 0 && col < labels_.cols && row < labels_.rows; }

  // An occluding label in the 8-neighbourhood of the pixel (or the pixel itself).
  bool OccluderNear(int col, int row) const {
    constexpr uint8_t kOccluder = static_cast<uint8_t>(LabelClass::kVehicle);
    for (int r = std::max(row - 1, 0); r <= std::min(row + 1, labels_.rows - 1); ++r) {
      const uint8_t* line = labels_.ptr<uint8_t>(r);
      for (int c = std::max(col - 1, 0); c <= std::min(col + 1, labels_.cols - 1); ++c) {
        if (line[c] == kOccluder) return true;
      }
    }
    return false;
  }

  const cv::Mat& labels_;
  int offset_x_;
  int offset_y_;
};

}  // namespace

std::string ContourSet::BriefReport() const {
  return absl::StrFormat(
      "%d contours (%d closed, %d open) from %d segments (%d below a_min); %d outline points dropped, %d short pieces",
      contours.size(), num_closed, num_open, num_segments, num_small_segments, num_points_dropped,
      num_short_pieces);
}

absl::Status ContourExtractor::Options::Validate() const {
  if (!(min_area_px >= 0.0) || !std::isfinite(min_area_px)) {
    return absl::InvalidArgumentError(absl::StrFormat("min_area_px: %g, need >= 0", min_area_px));
  }
  if (!(simplify_epsilon_px >= 0.0) || !std::isfinite(simplify_epsilon_px)) {
    return absl::InvalidArgumentError(absl::StrFormat("simplify_epsilon_px: %g, need >= 0", simplify_epsilon_px));
  }
  if (first_row_px < 0) return absl::InvalidArgumentError(absl::StrFormat("first_row_px: %d, need >= 0", first_row_px));
  if (!(min_open_length_px >= 0.0) || !std::isfinite(min_open_length_px)) {
    return absl::InvalidArgumentError(absl::StrFormat("min_open_length_px: %g, need >= 0", min_open_length_px));
  }
  return absl::OkStatus();
}

absl::StatusOr<ContourExtractor> ContourExtractor::Create(const Options& options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  return ContourExtractor(options);
}

absl::StatusOr<ContourSet> ContourExtractor::Extract(const cv::Mat& labels) const {
  if (labels.empty() || labels.type() != CV_8UC1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("labels: need a non-empty CV_8UC1 image, got %dx%d of type %d", labels.cols, labels.rows,
                        labels.empty() ? -1 : labels.type()));
  }
  ContourSet set;
  // Rows above first_row_px are not used: the contours run as if the image began there.
  const int first_row = std::clamp(options_.first_row_px, 0, labels.rows - 1);
  const cv::Mat used = labels.rowRange(first_row, labels.rows);
  cv::Mat mask;
  for (const ClassSpec& spec : TransmittedClasses()) {
    cv::inRange(used, cv::Scalar(static_cast<uint8_t>(spec.first_label)),
                cv::Scalar(static_cast<uint8_t>(spec.last_label)), mask);
    if (cv::countNonZero(mask) == 0) continue;
    std::vector<std::vector<cv::Point>> outer;
    cv::findContours(mask, outer, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
    for (size_t i = 0; i < outer.size(); ++i) {
      ++set.num_segments;
      // The segment with its holes filled, in a region of interest padded by one pixel.
      const cv::Rect box = cv::boundingRect(outer[i]);
      if (box.area() < options_.min_area_px) {
        ++set.num_small_segments;
        continue;
      }
      cv::Mat filled = cv::Mat::zeros(box.height + 2, box.width + 2, CV_8UC1);
      cv::drawContours(filled, outer, static_cast<int>(i), cv::Scalar(255), cv::FILLED, cv::LINE_8, cv::noArray(),
                       0, cv::Point(1 - box.x, 1 - box.y));
      const std::vector<CrackEdge> edges = TraceCrackBoundary(filled);
      if (-SignedArea(edges) < options_.min_area_px) {
        ++set.num_small_segments;
        continue;
      }
      const std::vector<OutlinePoint> outline = OutlineBuilder(used, box.x - 1, box.y - 1).Build(edges);
      const auto first_dropped =
          std::find_if(outline.begin(), outline.end(), [](const OutlinePoint& p) { return p.dropped; });
      if (first_dropped == outline.end()) {
        std::vector<Point> ring;
        ring.reserve(outline.size());
        for (const OutlinePoint& p : outline) ring.push_back(p.position);
        submap::Contour contour;
        contour.semantic_class = spec.semantic_class;
        contour.closed = true;
        contour.points_px = geo::SimplifyRing(ring, options_.simplify_epsilon_px);
        for (Point& p : contour.points_px) p.y() += first_row;
        set.contours.push_back(std::move(contour));
        ++set.num_closed;
        continue;
      }
      // Open pieces between dropped points, walking once around from a dropped point.
      const size_t n = outline.size();
      const size_t start = static_cast<size_t>(first_dropped - outline.begin());
      std::vector<Point> piece;
      auto flush = [&]() {
        if (piece.empty()) return;
        std::vector<Point> simple = geo::SimplifyPolyline(piece, options_.simplify_epsilon_px);
        piece.clear();
        if (simple.size() < 2 || PolylineLength(simple) < options_.min_open_length_px) {
          ++set.num_short_pieces;
          return;
        }
        for (Point& p : simple) p.y() += first_row;
        set.contours.push_back(OpenContour(spec.semantic_class, true, true, std::move(simple)));
        ++set.num_open;
      };
      for (size_t k = 0; k < n; ++k) {
        const OutlinePoint& p = outline[(start + k) % n];
        if (p.dropped) {
          ++set.num_points_dropped;
          flush();
        } else {
          piece.push_back(p.position);
        }
      }
      flush();
    }
  }
  return set;
}

std::vector<submap::Contour> KeepBelowRow(const std::vector<submap::Contour>& contours, int first_row_px,
                                          double min_open_length_px) {
  const double v_min = first_row_px + 0.5;
  const auto below = [&](const Point& p) { return p.y() >= v_min; };
  std::vector<submap::Contour> kept;
  kept.reserve(contours.size());
  for (const submap::Contour& contour : contours) {
    const std::vector<Point>& points = contour.points_px;
    const size_t n = points.size();
    const auto first_above = std::find_if_not(points.begin(), points.end(), below);
    if (first_above == points.end()) {
      kept.push_back(contour);
      continue;
    }
    // Walk from a point above the line (around once for a ring), starting a piece where the
    // contour comes down across the line and ending it where it goes up again.
    const size_t start = contour.closed ? static_cast<size_t>(first_above - points.begin()) : 0;
    const size_t steps = contour.closed ? n : n - 1;
    std::vector<Point> piece;
    bool piece_start_cut = true;
    auto flush = [&](bool end_cut) {
      if (piece.size() >= 2 && PolylineLength(piece) >= min_open_length_px) {
        kept.push_back(OpenContour(contour.semantic_class, piece_start_cut, end_cut, std::move(piece)));
      }
      piece.clear();
      piece_start_cut = true;
    };
    auto crossing = [&](const Point& a, const Point& b) {
      const double t = (v_min - a.y()) / (b.y() - a.y());
      return Point(a.x() + t * (b.x() - a.x()), v_min);
    };
    if (!contour.closed && below(points[0])) {
      piece.push_back(points[0]);
      piece_start_cut = contour.start_cut;
    }
    for (size_t k = 0; k < steps; ++k) {
      const Point& a = points[(start + k) % n];
      const Point& b = points[(start + k + 1) % n];
      if (below(a) && below(b)) {
        piece.push_back(b);
      } else if (!below(a) && below(b)) {
        const Point entry = crossing(a, b);
        piece.push_back(entry);
        if (b != entry) piece.push_back(b);
      } else if (below(a)) {
        const Point exit = crossing(a, b);
        if (piece.empty() || piece.back() != exit) piece.push_back(exit);
        flush(/*end_cut=*/true);
      }
    }
    flush(contour.closed || contour.end_cut);
  }
  return kept;
}

}  // namespace semedge::vehicle_sim
