#include "clients/vehicle_sim/sensors/polygon_raster.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace semedge::vehicle_sim {
namespace {

// First row whose centre lies at or below `y_px`, i.e. the smallest r with r + 0.5 >= y,
// clamped to [-1, height + 1] before the conversion so that far-off vertices (rings may
// extend beyond the image) do not overflow int.
int FirstRowAtOrBelow(double y_px, int height) {
  const double row = std::ceil(y_px - 0.5);
  return static_cast<int>(std::clamp(row, -1.0, height + 1.0));
}

}  // namespace

Ring3 ClipRingToHalfSpace(const Ring3& ring, const Eigen::Vector3d& normal, double offset) {
  Ring3 clipped;
  const size_t n = ring.size();
  if (n == 0) return clipped;
  clipped.reserve(n + 4);
  Eigen::Vector3d previous = ring[n - 1];
  double previous_distance = normal.dot(previous) - offset;
  for (const Eigen::Vector3d& current : ring) {
    const double distance = normal.dot(current) - offset;
    const bool current_inside = distance >= 0.0;
    const bool previous_inside = previous_distance >= 0.0;
    if (current_inside != previous_inside) {
      const double t = previous_distance / (previous_distance - distance);
      clipped.push_back(previous + t * (current - previous));
    }
    if (current_inside) clipped.push_back(current);
    previous = current;
    previous_distance = distance;
  }
  return clipped;
}

void FillRingsEvenOdd(const std::vector<Ring2>& rings, uint8_t value, cv::Mat* image) {
  const int height = image->rows;
  const int width = image->cols;
  if (height == 0 || width == 0) return;

  // Two passes over the edges: count the crossings of each row's centre line, then
  // store them in one flat array bucketed by row.
  std::vector<int> row_start(height + 1, 0);
  auto for_each_edge_rows = [&](auto&& visit) {
    for (const Ring2& ring : rings) {
      const size_t n = ring.size();
      if (n < 3) continue;
      for (size_t i = 0; i < n; ++i) {
        const Eigen::Vector2d& a = ring[i];
        const Eigen::Vector2d& b = ring[i + 1 == n ? 0 : i + 1];
        if (a.y() == b.y()) continue;
        // Garbage in, no undefined behaviour out (int conversion, sort with NaN).
        if (!std::isfinite(a.x()) || !std::isfinite(a.y()) || !std::isfinite(b.x()) ||
            !std::isfinite(b.y())) {
          continue;
        }
        const Eigen::Vector2d& top = a.y() < b.y() ? a : b;
        const Eigen::Vector2d& bottom = a.y() < b.y() ? b : a;
        // Rows whose centre y satisfies top.y <= y < bottom.y.
        const int row_begin = std::max(0, FirstRowAtOrBelow(top.y(), height));
        const int row_end = std::min(height, FirstRowAtOrBelow(bottom.y(), height));
        if (row_begin >= row_end) continue;
        visit(top, bottom, row_begin, row_end);
      }
    }
  };
  for_each_edge_rows([&](const Eigen::Vector2d&, const Eigen::Vector2d&, int row_begin, int row_end) {
    for (int row = row_begin; row < row_end; ++row) ++row_start[row + 1];
  });
  for (int row = 0; row < height; ++row) row_start[row + 1] += row_start[row];
  if (row_start[height] == 0) return;

  std::vector<double> crossings_x(row_start[height]);
  std::vector<int> fill_position(row_start.begin(), row_start.end() - 1);
  for_each_edge_rows([&](const Eigen::Vector2d& top, const Eigen::Vector2d& bottom, int row_begin,
                         int row_end) {
    const double dx_per_y = (bottom.x() - top.x()) / (bottom.y() - top.y());
    for (int row = row_begin; row < row_end; ++row) {
      crossings_x[fill_position[row]++] = top.x() + (row + 0.5 - top.y()) * dx_per_y;
    }
  });

  for (int row = 0; row < height; ++row) {
    double* const begin = crossings_x.data() + row_start[row];
    double* const end = crossings_x.data() + row_start[row + 1];
    if (end - begin < 2) continue;
    std::sort(begin, end);
    uint8_t* const pixels = image->ptr<uint8_t>(row);
    for (double* span = begin; span + 1 < end; span += 2) {
      // Columns whose centre x satisfies span[0] <= x < span[1].
      const double left = std::max(span[0], -1.0);
      const double right = std::min(span[1], width + 1.0);
      const int col_begin = std::max(0, static_cast<int>(std::ceil(left - 0.5)));
      const int col_end = std::min(width, static_cast<int>(std::ceil(right - 0.5)));
      if (col_begin < col_end) std::memset(pixels + col_begin, value, col_end - col_begin);
    }
  }
}

}  // namespace semedge::vehicle_sim
