#include "tools/eval/metrics/coverage.h"

#include <algorithm>
#include <bitset>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>

#include "absl/strings/str_cat.h"
#include "absl/strings/string_view.h"
#include "tools/eval/metrics/edge.h"

namespace semedge::eval {
namespace {

constexpr int64_t kBlockCells = 64;

int64_t FloorDiv(int64_t a, int64_t b) {
  const int64_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}

uint64_t BlockKey(int64_t bx, int64_t by) {
  return (static_cast<uint64_t>(static_cast<uint32_t>(bx)) << 32) |
         static_cast<uint64_t>(static_cast<uint32_t>(by));
}

bool InRange(const Eigen::Vector2d& point_m) {
  return point_m.allFinite() && point_m.cwiseAbs().maxCoeff() <= kMaxAbsCoordinateM;
}

}  // namespace

Coverage Coverage::Everywhere() {
  Coverage coverage;
  coverage.everywhere_ = true;
  return coverage;
}

absl::StatusOr<Coverage> Coverage::Empty(double cell_size_m) {
  if (!(cell_size_m >= 0.01 && cell_size_m <= 1000.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("cell_size_m: ", cell_size_m, ", need 0.01 to 1000"));
  }
  Coverage coverage;
  coverage.cell_size_m_ = cell_size_m;
  return coverage;
}

absl::StatusOr<Coverage> Coverage::FromDisks(const std::vector<Eigen::Vector2d>& centres_m,
                                             double radius_m,
                                             double cell_size_m) {
  absl::StatusOr<Coverage> coverage = Empty(cell_size_m);
  if (!coverage.ok()) return coverage.status();
  if (absl::Status status = coverage->AddDisks(centres_m, radius_m); !status.ok()) return status;
  return coverage;
}

absl::StatusOr<Coverage> Coverage::FromPolygons(
    const std::vector<std::vector<Eigen::Vector2d>>& rings_m, double cell_size_m) {
  absl::StatusOr<Coverage> coverage = Empty(cell_size_m);
  if (!coverage.ok()) return coverage.status();
  for (size_t i = 0; i < rings_m.size(); ++i) {
    const std::string name = absl::StrCat("rings[", i, "]");
    if (absl::Status status = coverage->AddNamedPolygon(rings_m[i], name); !status.ok()) {
      return status;
    }
  }
  return coverage;
}

void Coverage::SetSpan(int64_t iy, int64_t ix0, int64_t ix1) {
  const int64_t by = FloorDiv(iy, kBlockCells);
  const int row = static_cast<int>(iy - by * kBlockCells);
  for (int64_t bx = FloorDiv(ix0, kBlockCells); bx <= FloorDiv(ix1, kBlockCells); ++bx) {
    const int64_t first = bx * kBlockCells;
    const int lo = static_cast<int>(std::max(ix0, first) - first);
    const int hi = static_cast<int>(std::min(ix1, first + kBlockCells - 1) - first);
    const uint64_t upto_hi = hi == 63 ? ~uint64_t{0} : ((uint64_t{1} << (hi + 1)) - 1);
    const uint64_t below_lo = (uint64_t{1} << lo) - 1;
    Block& block = blocks_.try_emplace(BlockKey(bx, by), Block{}).first->second;
    block[row] |= upto_hi & ~below_lo;
  }
}

absl::Status Coverage::AddDisks(const std::vector<Eigen::Vector2d>& centres_m, double radius_m) {
  if (everywhere_) return absl::OkStatus();
  if (!(radius_m > 0.0 && radius_m <= 1e4)) {
    return absl::InvalidArgumentError(absl::StrCat("radius_m: ", radius_m, ", need (0, 1e4]"));
  }
  const double c = cell_size_m_;
  for (size_t i = 0; i < centres_m.size(); ++i) {
    const Eigen::Vector2d& centre = centres_m[i];
    if (!InRange(centre)) {
      return absl::InvalidArgumentError(
          absl::StrCat("centres[", i, "]: not finite or beyond ", kMaxAbsCoordinateM, " m"));
    }
    const int64_t own_x = static_cast<int64_t>(std::floor(centre.x() / c));
    const int64_t own_y = static_cast<int64_t>(std::floor(centre.y() / c));
    SetSpan(own_y, own_x, own_x);
    // Rows whose cell centre (iy + 0.5) c lies within the disk's vertical extent; in each,
    // the run of cells whose centre lies within the chord.
    const int64_t iy0 = static_cast<int64_t>(std::ceil((centre.y() - radius_m) / c - 0.5));
    const int64_t iy1 = static_cast<int64_t>(std::floor((centre.y() + radius_m) / c - 0.5));
    for (int64_t iy = iy0; iy <= iy1; ++iy) {
      const double dy = (static_cast<double>(iy) + 0.5) * c - centre.y();
      const double half = std::sqrt(std::max(0.0, radius_m * radius_m - dy * dy));
      const int64_t ix0 = static_cast<int64_t>(std::ceil((centre.x() - half) / c - 0.5));
      const int64_t ix1 = static_cast<int64_t>(std::floor((centre.x() + half) / c - 0.5));
      if (ix0 <= ix1) SetSpan(iy, ix0, ix1);
    }
  }
  return absl::OkStatus();
}

absl::Status Coverage::AddPolygon(const std::vector<Eigen::Vector2d>& ring_m) {
  return AddNamedPolygon(ring_m, "ring");
}

absl::Status Coverage::AddNamedPolygon(const std::vector<Eigen::Vector2d>& ring_m,
                                       std::string_view name_view) {
  // This Abseil build has its own string_view type.
  const absl::string_view name(name_view.data(), name_view.size());
  if (everywhere_) return absl::OkStatus();
  if (ring_m.size() < 3) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": ", ring_m.size(), " vertices, need 3"));
  }
  Eigen::Vector2d lo = ring_m.front();
  Eigen::Vector2d hi = ring_m.front();
  for (size_t i = 0; i < ring_m.size(); ++i) {
    if (!InRange(ring_m[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, "[", i, "]: not finite or beyond ", kMaxAbsCoordinateM, " m"));
    }
    lo = lo.cwiseMin(ring_m[i]);
    hi = hi.cwiseMax(ring_m[i]);
  }
  const double c = cell_size_m_;
  const double cells =
      std::ceil((hi.x() - lo.x()) / c + 1.0) * std::ceil((hi.y() - lo.y()) / c + 1.0);
  if (cells > static_cast<double>(kMaxPolygonCells)) {
    return absl::ResourceExhaustedError(
        absl::StrCat(name, ": bounding box of ", cells, " cells, at most ", kMaxPolygonCells));
  }
  // Scanline fill with the even-odd rule at each row's cell-centre line; the half-open test
  // (a.y <= y) != (b.y <= y) counts a vertex on the line once.
  const int64_t iy0 = static_cast<int64_t>(std::ceil(lo.y() / c - 0.5));
  const int64_t iy1 = static_cast<int64_t>(std::floor(hi.y() / c - 0.5));
  std::vector<double> crossings;
  for (int64_t iy = iy0; iy <= iy1; ++iy) {
    const double y = (static_cast<double>(iy) + 0.5) * c;
    crossings.clear();
    for (size_t i = 0; i < ring_m.size(); ++i) {
      const Eigen::Vector2d& a = ring_m[i];
      const Eigen::Vector2d& b = ring_m[(i + 1) % ring_m.size()];
      if ((a.y() <= y) != (b.y() <= y)) {
        crossings.push_back(a.x() + (y - a.y()) * (b.x() - a.x()) / (b.y() - a.y()));
      }
    }
    std::sort(crossings.begin(), crossings.end());
    for (size_t k = 0; k + 1 < crossings.size(); k += 2) {
      // Cells whose centre x lies in [crossings[k], crossings[k + 1]).
      const int64_t ix0 = static_cast<int64_t>(std::ceil(crossings[k] / c - 0.5));
      const int64_t ix1 = static_cast<int64_t>(std::ceil(crossings[k + 1] / c - 0.5)) - 1;
      if (ix0 <= ix1) SetSpan(iy, ix0, ix1);
    }
  }
  return absl::OkStatus();
}

bool Coverage::Contains(const Eigen::Vector2d& point_m) const {
  if (everywhere_) return true;
  if (!InRange(point_m)) return false;
  const int64_t ix = static_cast<int64_t>(std::floor(point_m.x() / cell_size_m_));
  const int64_t iy = static_cast<int64_t>(std::floor(point_m.y() / cell_size_m_));
  const int64_t bx = FloorDiv(ix, kBlockCells);
  const int64_t by = FloorDiv(iy, kBlockCells);
  const auto it = blocks_.find(BlockKey(bx, by));
  if (it == blocks_.end()) return false;
  return (it->second[static_cast<size_t>(iy - by * kBlockCells)] >> (ix - bx * kBlockCells)) & 1;
}

int64_t Coverage::NumCells() const {
  int64_t count = 0;
  for (const auto& [key, block] : blocks_) {
    for (uint64_t row : block) count += static_cast<int64_t>(std::bitset<64>(row).count());
  }
  return count;
}

double Coverage::AreaM2() const {
  if (everywhere_) return std::numeric_limits<double>::infinity();
  return static_cast<double>(NumCells()) * cell_size_m_ * cell_size_m_;
}

}  // namespace semedge::eval
