#include "services/reconstruct/reconstruct_core.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <unordered_map>

#include <ceres/ceres.h>
#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "common/geo/douglas_peucker.h"
#include "common/slam/solve.h"
#include "services/merge/tile_frame.h"
#include "services/reconstruct/refine_cost_functors.h"

namespace semedge::reconstruct {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

constexpr std::array<submap::SemanticClass, 5> kClasses = {
    v1::SEMANTIC_CLASS_LANE_MARKING,
    v1::SEMANTIC_CLASS_DRIVABLE_AREA,
    v1::SEMANTIC_CLASS_CROSSWALK,
    v1::SEMANTIC_CLASS_STOP_LINE,
    v1::SEMANTIC_CLASS_ARROW,
};

int ClassIndex(submap::SemanticClass semantic_class) {
  for (size_t i = 0; i < kClasses.size(); ++i) {
    if (kClasses[i] == semantic_class) return static_cast<int>(i);
  }
  return -1;
}

bool IsDrivable(int class_index) {
  return kClasses[class_index] == v1::SEMANTIC_CLASS_DRIVABLE_AREA;
}

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

double SignedArea(const std::vector<Eigen::Vector2d>& ring) {
  double area = 0.0;
  for (size_t i = 0; i < ring.size(); ++i) area += Cross(ring[i], ring[(i + 1) % ring.size()]);
  return 0.5 * area;
}

// One posed keyframe.
struct View {
  int submap_index = 0;
  int keyframe_index = 0;
  int session = 0;
  geo::Rigid3d tile_from_camera;
  geo::Rigid3d camera_from_tile;
  Intrinsics intrinsics;
  int width_px = 0;
  int height_px = 0;
  const std::vector<submap::Contour>* contours = nullptr;
};

// A lifted contour piece on the ground.
struct GroundPolyline {
  int class_index = 0;
  bool closed = false;
  bool start_cut = false;
  bool end_cut = false;
  // +1: the inside of the segment lies to the left of the direction of travel; -1: right.
  int inside_sign = 1;
  std::vector<Eigen::Vector2d> points;
};

// Vote counters of one cell.
struct CellVotes {
  uint16_t inside = 0;
  uint16_t outside = 0;
  // Keyframes whose band covered the cell (with or without a vote).
  uint16_t touched = 0;
  // Keyframes whose view footprint held the cell.
  uint16_t seen = 0;

  bool empty() const { return inside == 0 && outside == 0 && touched == 0 && seen == 0; }
};

constexpr int kBlockBits = 6;
constexpr int kBlockSize = 1 << kBlockBits;
using Block = std::array<CellVotes, kBlockSize * kBlockSize>;

uint16_t Increment(uint16_t v) { return v == std::numeric_limits<uint16_t>::max() ? v : v + 1; }

// A sparse grid of vote counters in blocks of 64 x 64 cells.
class VoteGrid {
 public:
  static int64_t Pack(int64_t bx, int64_t by) { return (bx << 32) ^ (by & 0xffffffff); }

  // The cell of (ix, iy) in its block.
  static size_t IndexInBlock(int64_t ix, int64_t iy) {
    return static_cast<size_t>((iy & (kBlockSize - 1)) * kBlockSize + (ix & (kBlockSize - 1)));
  }
  static CellVotes& InBlock(Block& block, int64_t ix, int64_t iy) { return block[IndexInBlock(ix, iy)]; }
  static const CellVotes& InBlock(const Block& block, int64_t ix, int64_t iy) { return block[IndexInBlock(ix, iy)]; }

  CellVotes* Cell(int64_t ix, int64_t iy, bool create) {
    Block* block = create ? BlockAt(ix >> kBlockBits, iy >> kBlockBits) : FindBlock(ix >> kBlockBits, iy >> kBlockBits);
    return block != nullptr ? &InBlock(*block, ix, iy) : nullptr;
  }
  // The block (bx, by), created empty if it was not there.
  Block* BlockAt(int64_t bx, int64_t by) {
    std::unique_ptr<Block>& block = blocks_[Pack(bx, by)];
    if (block == nullptr) block = std::make_unique<Block>();
    return block.get();
  }
  const CellVotes* Find(int64_t ix, int64_t iy) const {
    const auto it = blocks_.find(Pack(ix >> kBlockBits, iy >> kBlockBits));
    if (it == blocks_.end()) return nullptr;
    return &InBlock(*it->second, ix, iy);
  }
  Block* FindBlock(int64_t bx, int64_t by) {
    const auto it = blocks_.find(Pack(bx, by));
    return it == blocks_.end() ? nullptr : it->second.get();
  }
  // Block coordinates, sorted.
  std::vector<std::pair<int64_t, int64_t>> BlockCoordinates() const {
    std::vector<std::pair<int64_t, int64_t>> coordinates;
    for (const auto& [key, block] : blocks_) {
      coordinates.emplace_back(key >> 32, static_cast<int32_t>(key & 0xffffffff));
    }
    std::sort(coordinates.begin(), coordinates.end());
    return coordinates;
  }
  size_t num_blocks() const { return blocks_.size(); }

 private:
  std::unordered_map<int64_t, std::unique_ptr<Block>> blocks_;
};

// Nearest contour segment of one keyframe at a cell.
struct Nearest {
  float distance = std::numeric_limits<float>::infinity();
  float line_distance = 0.0f;
  bool inside = false;
  bool beyond_cut = false;
};

// A horizontal box of cell indices (inclusive).
struct CellBox {
  int64_t x0 = std::numeric_limits<int64_t>::min();
  int64_t y0 = std::numeric_limits<int64_t>::min();
  int64_t x1 = std::numeric_limits<int64_t>::max();
  int64_t y1 = std::numeric_limits<int64_t>::max();
  bool Contains(int64_t ix, int64_t iy) const { return ix >= x0 && ix <= x1 && iy >= y0 && iy <= y1; }
};

class Reconstruction {
 public:
  Reconstruction(const ReconstructCore::Options& options, const ReconstructRequest& request)
      : options_(options), request_(request), frame_(request.frame_origin) {}

  absl::StatusOr<ReconstructResult> Run() {
    const Clock::time_point start = Clock::now();
    if (absl::Status s = CollectViews(); !s.ok()) return s;
    Clock::time_point stage = Clock::now();
    if (absl::Status s = BuildMesh(); !s.ok()) return s;
    if (options_.crown_from_road_edges && EstimateCrowns() > 0) {
      if (absl::Status s = BuildMesh(); !s.ok()) return s;
    }
    summary_.mesh_seconds = SecondsSince(stage);

    stage = Clock::now();
    SetFusionBox();
    grids_.resize(kClasses.size());
    const bool far_fill = options_.far_range_m > options_.max_range_m;
    std::vector<VoteGrid> far_grids(far_fill ? kClasses.size() : 0);
    for (const View& view : views_) {
      const LiftedContours lifted = LiftContours(view, far_fill);
      VoteBands(view, lifted.near, /*far_pass=*/false, &grids_);
      if (far_fill) VoteBands(view, lifted.far, /*far_pass=*/true, &far_grids);
    }
    if (far_fill) {
      // The near views' footprints also claim the cells only far views voted on.
      for (size_t c = 0; c < kClasses.size(); ++c) {
        for (const auto& [bx, by] : far_grids[c].BlockCoordinates()) grids_[c].BlockAt(bx, by);
      }
      for (const View& view : views_) VoteFootprint(view, options_.far_range_m, &far_grids);
    }
    for (const View& view : views_) VoteFootprint(view, options_.max_range_m, &grids_);
    if (far_fill) FillFromFar(&far_grids);
    for (const VoteGrid& grid : grids_) {
      summary_.num_grid_blocks += static_cast<int64_t>(grid.num_blocks());
    }
    summary_.grid_bytes = summary_.num_grid_blocks * static_cast<int64_t>(sizeof(Block));
    summary_.fuse_seconds = SecondsSince(stage);

    stage = Clock::now();
    std::vector<ReconstructedEdge> edges;
    for (size_t c = 0; c < kClasses.size(); ++c) {
      if (absl::Status s = Extract(static_cast<int>(c), &edges); !s.ok()) return s;
    }
    summary_.extract_seconds = SecondsSince(stage);

    stage = Clock::now();
    Refine(&edges);
    summary_.refine_seconds = SecondsSince(stage);

    stage = Clock::now();
    ReconstructResult result;
    for (ReconstructedEdge& edge : edges) {
      if (request_.core.has_value()) {
        ClipToCore(edge, &result.edges);
      } else {
        result.edges.push_back(std::move(edge));
      }
    }
    for (ReconstructedEdge& edge : result.edges) {
      double sum = 0.0;
      for (const Eigen::Vector3d& p : edge.points_in_tile) sum += p.z();
      edge.mean_height_m = edge.points_in_tile.empty() ? 0.0 : sum / edge.points_in_tile.size();
    }
    summary_.clip_seconds = SecondsSince(stage);
    summary_.num_edges = static_cast<int>(result.edges.size());
    summary_.total_seconds = SecondsSince(start);
    result.summary = summary_;
    return result;
  }

 private:
  absl::Status CollectViews() {
    std::map<std::string, int> session_ids;
    for (size_t s = 0; s < request_.submaps.size(); ++s) {
      const submap::Submap* submap = request_.submaps[s];
      if (submap == nullptr) return absl::InvalidArgumentError(absl::StrCat("submaps[", s, "]: null"));
      ++summary_.num_submaps;
      const submap::CameraCalibration& calibration = submap->calibration;
      if (!(calibration.fx_px > 0) || !(calibration.fy_px > 0) || calibration.width_px <= 0 ||
          calibration.height_px <= 0) {
        return absl::InvalidArgumentError(absl::StrCat("submaps[", s, "].calibration: bad intrinsics"));
      }
      const int session =
          session_ids.emplace(submap->session_id, static_cast<int>(session_ids.size())).first->second;
      for (size_t k = 0; k < submap->keyframes.size(); ++k) {
        const auto it =
            request_.tile_from_vehicle.find(merge::KeyframeId{submap->submap_id, static_cast<int>(k)});
        if (it == request_.tile_from_vehicle.end()) {
          ++summary_.num_keyframes_skipped;
          continue;
        }
        if (!it->second.translation.allFinite() || !it->second.rotation.coeffs().allFinite()) {
          return absl::InvalidArgumentError(
              absl::StrCat("tile_from_vehicle[", it->first.ToString(), "]: not finite"));
        }
        View view;
        view.submap_index = static_cast<int>(s);
        view.keyframe_index = static_cast<int>(k);
        view.session = session;
        geo::Rigid3d pose = it->second;
        pose.rotation.normalize();
        view.tile_from_camera = pose * calibration.camera_from_vehicle.Inverse();
        view.camera_from_tile = view.tile_from_camera.Inverse();
        view.intrinsics = {calibration.fx_px, calibration.fy_px, calibration.cx_px, calibration.cy_px};
        view.width_px = calibration.width_px;
        view.height_px = calibration.height_px;
        view.contours = &submap->keyframes[k].contours;
        views_.push_back(view);
        samples_.push_back(GroundSampleFromPose(pose, calibration.camera_from_vehicle,
                                                calibration.camera_height_m, static_cast<int>(s)));
      }
    }
    summary_.num_keyframes = static_cast<int>(views_.size());
    if (views_.empty()) return absl::InvalidArgumentError("tile_from_vehicle: no keyframe of the submaps has a pose");
    return absl::OkStatus();
  }

  absl::Status BuildMesh() {
    absl::StatusOr<GroundMesh> mesh = GroundMesh::Build(samples_, options_.mesh);
    if (!mesh.ok()) return mesh.status();
    mesh_ = std::make_unique<GroundMesh>(std::move(*mesh));
    summary_.num_mesh_vertices = mesh_->num_vertices();
    summary_.num_mesh_triangles = mesh_->num_triangles();
    return absl::OkStatus();
  }

  // Step 1, the crown of two-way roads: the middle between the road edges seen across each
  // ground sample (the drivable-area contours of the views a little behind it on the same
  // drive, lifted onto the first mesh), where the road is about as wide as a street. The mesh
  // uses it only where the sample's slope rises towards it (GroundSample::crown_left_m).
  // Returns the number of samples given a crown.
  int EstimateCrowns() {
    const int drivable = ClassIndex(v1::SEMANTIC_CLASS_DRIVABLE_AREA);
    std::unordered_map<size_t, std::vector<GroundPolyline>> lifted;
    int num_crowns = 0;
    for (size_t v = 0; v < views_.size(); ++v) {
      GroundSample& sample = samples_[v];
      const Eigen::Vector2d xy = sample.point_in_tile.head<2>();
      Eigen::Vector2d forward = sample.forward_in_tile.head<2>();
      const Eigen::Vector3d left3 = sample.up_in_tile.cross(sample.forward_in_tile);
      Eigen::Vector2d left = left3.head<2>();
      if (forward.norm() < 1e-6 || left.norm() < 1e-6) continue;
      forward.normalize();
      left.normalize();
      std::vector<double> lefts;
      std::vector<double> rights;
      for (size_t u = v; u-- > 0 && lefts.size() < 3;) {
        if (views_[u].submap_index != views_[v].submap_index) break;
        const Eigen::Vector2d camera = views_[u].tile_from_camera.translation.head<2>();
        const double behind_m = (xy - camera).dot(forward);
        if (behind_m > options_.crown_view_max_m) break;
        if (behind_m < options_.crown_view_min_m) continue;
        auto it = lifted.find(u);
        if (it == lifted.end()) it = lifted.emplace(u, LiftContours(views_[u], /*with_far=*/false, drivable).near).first;
        // Crossings of the lateral line through the sample, nearest on either side.
        double left_m = std::numeric_limits<double>::infinity();
        double right_m = -std::numeric_limits<double>::infinity();
        for (const GroundPolyline& polyline : it->second) {
          const size_t n = polyline.points.size();
          const size_t segments = polyline.closed ? n : n - 1;
          for (size_t i = 0; i < segments; ++i) {
            const Eigen::Vector2d a = polyline.points[i] - xy;
            const Eigen::Vector2d b = polyline.points[(i + 1) % n] - xy;
            const double along_a = a.dot(forward);
            const double along_b = b.dot(forward);
            if ((along_a < 0.0) == (along_b < 0.0)) continue;
            const double f = along_a / (along_a - along_b);
            const double t = a.dot(left) + f * (b.dot(left) - a.dot(left));
            if (t > 0.5) left_m = std::min(left_m, t);
            if (t < -0.5) right_m = std::max(right_m, t);
          }
        }
        if (std::isfinite(left_m) && std::isfinite(right_m)) {
          lefts.push_back(left_m);
          rights.push_back(right_m);
        }
      }
      if (lefts.empty()) continue;
      std::sort(lefts.begin(), lefts.end());
      std::sort(rights.begin(), rights.end());
      const double left_m = lefts[lefts.size() / 2];
      const double right_m = rights[rights.size() / 2];
      const double width_m = left_m - right_m;
      if (width_m < options_.crown_min_road_width_m || width_m > options_.crown_max_road_width_m) continue;
      const double crown_m = 0.5 * (left_m + right_m);
      if (std::abs(crown_m) < options_.mesh.extend_step_m) continue;
      sample.crown_left_m = crown_m;
      ++num_crowns;
    }
    // A vehicle keeps its lane: where the edges were not both in view (in bends, next to
    // junctions), the crown offset of the nearest sample of the same drive that has one
    // holds, up to crown_carry_m away along the trace.
    std::vector<std::optional<double>> found(views_.size());
    for (size_t v = 0; v < views_.size(); ++v) found[v] = samples_[v].crown_left_m;
    for (size_t v = 0; v < views_.size(); ++v) {
      if (found[v].has_value()) continue;
      double best_m = options_.crown_carry_m;
      for (int direction : {-1, 1}) {
        double path_m = 0.0;
        for (size_t u = v; ;) {
          const size_t w = u + direction;
          if (w >= views_.size() || views_[w].submap_index != views_[v].submap_index) break;
          path_m += (samples_[w].point_in_tile - samples_[u].point_in_tile).head<2>().norm();
          if (path_m > best_m) break;
          u = w;
          if (found[u].has_value()) {
            best_m = path_m;
            samples_[v].crown_left_m = found[u];
            break;
          }
        }
      }
      if (samples_[v].crown_left_m.has_value()) ++num_crowns;
    }
    return num_crowns;
  }

  void SetFusionBox() {
    if (!request_.core.has_value()) return;
    const geo::LonLatBox& box = *request_.core;
    Eigen::Vector2d lo(std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity());
    Eigen::Vector2d hi = -lo;
    for (double lat : {box.min_latitude_deg, box.max_latitude_deg}) {
      for (double lon : {box.min_longitude_deg, box.max_longitude_deg}) {
        const Eigen::Vector2d xy = frame_.ToTile(geo::Wgs84{lat, lon, request_.frame_origin.altitude_m}).head<2>();
        lo = lo.cwiseMin(xy);
        hi = hi.cwiseMax(xy);
      }
    }
    lo -= Eigen::Vector2d::Constant(options_.core_margin_m);
    hi += Eigen::Vector2d::Constant(options_.core_margin_m);
    fusion_box_.x0 = CellIndex(lo.x());
    fusion_box_.y0 = CellIndex(lo.y());
    fusion_box_.x1 = CellIndex(hi.x());
    fusion_box_.y1 = CellIndex(hi.y());
  }

  int64_t CellIndex(double coordinate_m) const {
    return static_cast<int64_t>(std::floor(coordinate_m / options_.cell_m));
  }
  double CellCentre(int64_t index) const { return (static_cast<double>(index) + 0.5) * options_.cell_m; }

  // The ground point seen through a pixel, within `range_m` and not grazing.
  std::optional<Eigen::Vector3d> Lift(const View& view, const Eigen::Vector2d& px, double range_m) const {
    const Eigen::Vector3d ray_in_camera((px.x() - view.intrinsics.cx_px) / view.intrinsics.fx_px,
                                        (px.y() - view.intrinsics.cy_px) / view.intrinsics.fy_px, 1.0);
    const Eigen::Vector3d ray = (view.tile_from_camera.rotation * ray_in_camera).normalized();
    const Eigen::Vector3d& centre = view.tile_from_camera.translation;
    std::optional<GroundMesh::Hit> hit = mesh_->IntersectRay(centre, ray);
    if (!hit) return std::nullopt;
    if ((hit->point_in_tile - centre).head<2>().norm() > range_m) return std::nullopt;
    if (std::abs(ray.dot(hit->normal_in_tile)) < std::sin(options_.min_grazing_deg * M_PI / 180.0)) {
      return std::nullopt;
    }
    return hit->point_in_tile;
  }

  // +1 when the image-to-ground map keeps orientation near the bottom of the image, else -1.
  int OrientationSign(const View& view) const {
    const double u = 0.5 * view.width_px;
    const double v = view.height_px - 2.0;
    const std::optional<Eigen::Vector3d> a = Lift(view, {u, v}, options_.max_range_m);
    const std::optional<Eigen::Vector3d> b = Lift(view, {u + 40.0, v}, options_.max_range_m);
    const std::optional<Eigen::Vector3d> c = Lift(view, {u, v - 40.0}, options_.max_range_m);
    if (!a || !b || !c) return -1;  // a forward camera over the ground mirrors the image
    // In the image (x right, y down) a->b->c has negative shoelace area.
    return Cross((*b - *a).head<2>(), (*c - *a).head<2>()) < 0 ? 1 : -1;
  }

  // The lifted pieces of a view's contours: `near` within Options::max_range_m and, with
  // `with_far`, `far` within Options::far_range_m. Each point is lifted once, at the larger
  // range; a point beyond max_range_m ends the near pieces there as Lift's range would.
  // With `only_class` >= 0 only that class is lifted and the summary's counts stay as they are.
  struct LiftedContours {
    std::vector<GroundPolyline> near;
    std::vector<GroundPolyline> far;
  };
  LiftedContours LiftContours(const View& view, bool with_far, int only_class = -1) {
    LiftedContours result;
    const double range_m = with_far ? options_.far_range_m : options_.max_range_m;
    const Eigen::Vector2d camera = view.tile_from_camera.translation.head<2>();
    const bool count = only_class < 0;
    // Extractor outlines have negative shoelace area in the image: the inside lies to the
    // right of travel there (cross < 0), and the map to the ground may mirror that.
    const int open_inside_sign = -OrientationSign(view);
    std::vector<Eigen::Vector2d> dense;
    std::vector<std::optional<Eigen::Vector3d>> lifted;
    std::vector<std::optional<Eigen::Vector3d>> lifted_near;
    for (const submap::Contour& contour : *view.contours) {
      const int class_index = ClassIndex(contour.semantic_class);
      if (class_index < 0 || contour.points_px.size() < 2) continue;
      if (only_class >= 0 && class_index != only_class) continue;
      // Densify in the image so that the lifted polyline follows the mesh.
      dense.clear();
      const size_t n = contour.points_px.size();
      const size_t segments = contour.closed ? n : n - 1;
      for (size_t i = 0; i < segments; ++i) {
        const Eigen::Vector2d& a = contour.points_px[i];
        const Eigen::Vector2d& b = contour.points_px[(i + 1) % n];
        const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / options_.densify_px)));
        for (int k = 0; k < steps; ++k) dense.push_back(a + (b - a) * (static_cast<double>(k) / steps));
      }
      if (!contour.closed) dense.push_back(contour.points_px.back());
      if (count) summary_.num_contour_points += static_cast<int64_t>(contour.points_px.size());
      lifted.assign(dense.size(), std::nullopt);
      lifted_near.assign(dense.size(), std::nullopt);
      for (size_t i = 0; i < dense.size(); ++i) {
        lifted[i] = Lift(view, dense[i], range_m);
        if (lifted[i] && (lifted[i]->head<2>() - camera).norm() <= options_.max_range_m) lifted_near[i] = lifted[i];
        if (!count) continue;
        if (lifted_near[i]) {
          ++summary_.num_points_lifted;
        } else {
          ++summary_.num_points_rejected;
        }
      }
      AppendPieces(contour, class_index, open_inside_sign, lifted_near, &result.near);
      if (with_far) AppendPieces(contour, class_index, open_inside_sign, lifted, &result.far);
    }
    return result;
  }

  // The pieces of one contour whose points `lifted` holds: the whole outline where every point
  // of a closed contour lifted, else the runs of lifted points, a dropped point cutting them.
  static void AppendPieces(const submap::Contour& contour, int class_index, int open_inside_sign,
                           const std::vector<std::optional<Eigen::Vector3d>>& lifted,
                           std::vector<GroundPolyline>* pieces) {
    if (contour.closed && std::all_of(lifted.begin(), lifted.end(), [](const auto& p) { return p.has_value(); })) {
      GroundPolyline polyline;
      polyline.class_index = class_index;
      polyline.closed = true;
      for (const auto& p : lifted) polyline.points.push_back(p->head<2>());
      if (polyline.points.size() < 3) return;
      polyline.inside_sign = SignedArea(polyline.points) > 0 ? 1 : -1;
      pieces->push_back(std::move(polyline));
      return;
    }
    size_t first = 0;
    if (contour.closed) {
      while (first < lifted.size() && lifted[first]) ++first;  // start after a dropped point
    }
    GroundPolyline run;
    run.class_index = class_index;
    run.inside_sign = open_inside_sign;
    run.start_cut = contour.closed ? true : contour.start_cut;
    auto flush = [&](bool end_cut) {
      if (run.points.size() >= 2) {
        run.end_cut = end_cut;
        pieces->push_back(run);
      }
      run.points.clear();
      run.start_cut = true;
    };
    for (size_t k = 0; k < lifted.size(); ++k) {
      const size_t i = (first + k) % lifted.size();
      if (lifted[i]) {
        run.points.push_back(lifted[i]->head<2>());
      } else {
        flush(true);
      }
    }
    flush(contour.closed ? true : contour.end_cut);
  }

  // Step 3, band votes of one view's lifted pieces. In the far pass (`far_pass`, the pieces
  // lifted to Options::far_range_m), segments within max_range_m, which the near pass voted
  // on, are skipped.
  void VoteBands(const View& view, const std::vector<GroundPolyline>& polylines, bool far_pass,
                 std::vector<VoteGrid>* grids) {
    const double band = options_.band_m;
    const Eigen::Vector2d camera = view.tile_from_camera.translation.head<2>();
    for (size_t c = 0; c < kClasses.size(); ++c) {
      // The far views fill in markings only: the drivable area's far edges lie farther to
      // the side, where the poses' tilt errors move them most.
      if (far_pass && IsDrivable(static_cast<int>(c))) continue;
      // The box of this class' polylines, widened by the band.
      CellBox box{std::numeric_limits<int64_t>::max(), std::numeric_limits<int64_t>::max(),
                  std::numeric_limits<int64_t>::min(), std::numeric_limits<int64_t>::min()};
      bool any = false;
      for (const GroundPolyline& polyline : polylines) {
        if (polyline.class_index != static_cast<int>(c)) continue;
        for (const Eigen::Vector2d& p : polyline.points) {
          box.x0 = std::min(box.x0, CellIndex(p.x() - band));
          box.y0 = std::min(box.y0, CellIndex(p.y() - band));
          box.x1 = std::max(box.x1, CellIndex(p.x() + band));
          box.y1 = std::max(box.y1, CellIndex(p.y() + band));
          any = true;
        }
      }
      if (!any) continue;
      const int64_t width = box.x1 - box.x0 + 1;
      const int64_t height = box.y1 - box.y0 + 1;
      if (static_cast<size_t>(width * height) > nearest_.size()) nearest_.resize(width * height);
      touched_.clear();
      for (const GroundPolyline& polyline : polylines) {
        if (polyline.class_index != static_cast<int>(c)) continue;
        const size_t n = polyline.points.size();
        const size_t segments = polyline.closed ? n : n - 1;
        for (size_t s = 0; s < segments; ++s) {
          const Eigen::Vector2d& a = polyline.points[s];
          const Eigen::Vector2d& b = polyline.points[(s + 1) % n];
          // The far views' pass: this view voted on the band of a near segment already.
          if (far_pass && (a - camera).norm() <= options_.max_range_m && (b - camera).norm() <= options_.max_range_m) {
            continue;
          }
          const Eigen::Vector2d ab = b - a;
          const double length2 = ab.squaredNorm();
          const double length = std::sqrt(length2);
          const bool cut_before = !polyline.closed && s == 0 && polyline.start_cut;
          const bool cut_after = !polyline.closed && s + 1 == segments && polyline.end_cut;
          const int64_t x0 = CellIndex(std::min(a.x(), b.x()) - band);
          const int64_t x1 = CellIndex(std::max(a.x(), b.x()) + band);
          const int64_t y0 = CellIndex(std::min(a.y(), b.y()) - band);
          const int64_t y1 = CellIndex(std::max(a.y(), b.y()) + band);
          for (int64_t iy = y0; iy <= y1; ++iy) {
            const double y = CellCentre(iy);
            for (int64_t ix = x0; ix <= x1; ++ix) {
              const Eigen::Vector2d p(CellCentre(ix), y);
              const Eigen::Vector2d ap = p - a;
              double t = length2 > 1e-12 ? ap.dot(ab) / length2 : 0.0;
              const bool before = t < 0.0;
              const bool after = t > 1.0;
              t = std::clamp(t, 0.0, 1.0);
              const double distance = (ap - t * ab).norm();
              if (distance > band) continue;
              const double cross = length > 1e-9 ? Cross(ab, ap) / length : 0.0;
              Nearest& best = nearest_[(iy - box.y0) * width + (ix - box.x0)];
              const bool unset = !std::isfinite(best.distance);
              // At a shared vertex the segment whose line lies farther decides the side.
              if (!unset && (distance > best.distance + 1e-6 ||
                             (distance > best.distance - 1e-6 && std::abs(cross) <= best.line_distance))) {
                continue;
              }
              if (unset) touched_.push_back((iy - box.y0) * width + (ix - box.x0));
              best.distance = static_cast<float>(distance);
              best.line_distance = static_cast<float>(std::abs(cross));
              best.inside = cross * polyline.inside_sign > 0;
              best.beyond_cut = (before && cut_before) || (after && cut_after);
            }
          }
        }
      }
      VoteGrid& grid = (*grids)[c];
      // Cells in a row mostly share their block: look a block up once per run of them.
      int64_t block_x = std::numeric_limits<int64_t>::min();
      int64_t block_y = std::numeric_limits<int64_t>::min();
      Block* block = nullptr;
      for (int64_t index : touched_) {
        Nearest& best = nearest_[index];
        const int64_t ix = box.x0 + index % width;
        const int64_t iy = box.y0 + index / width;
        if (fusion_box_.Contains(ix, iy)) {
          if ((ix >> kBlockBits) != block_x || (iy >> kBlockBits) != block_y) {
            block_x = ix >> kBlockBits;
            block_y = iy >> kBlockBits;
            block = grid.BlockAt(block_x, block_y);
          }
          CellVotes* cell = &VoteGrid::InBlock(*block, ix, iy);
          cell->touched = Increment(cell->touched);
          if (!best.beyond_cut) {
            if (best.inside) {
              cell->inside = Increment(cell->inside);
            } else {
              cell->outside = Increment(cell->outside);
            }
          }
        }
        best = Nearest();
      }
    }
  }

  // The ground seen by a view: the lifted image below the horizon within `range_m`.
  std::vector<Eigen::Vector2d> Footprint(const View& view, double range_m) const {
    std::vector<Eigen::Vector2d> near_points;
    std::vector<Eigen::Vector2d> far_points;
    const double bottom = view.height_px - 0.5;
    const int columns = 16;
    for (int k = 0; k <= columns; ++k) {
      const double u = std::min(view.width_px * static_cast<double>(k) / columns, view.width_px - 0.5);
      const std::optional<Eigen::Vector3d> near = Lift(view, {u, bottom}, range_m);
      if (!near) continue;
      // The farthest row still within range (range grows towards the horizon).
      double lo = bottom;
      double hi = 0.0;
      for (int i = 0; i < 12; ++i) {
        const double mid = 0.5 * (lo + hi);
        if (Lift(view, {u, mid}, range_m)) {
          lo = mid;
        } else {
          hi = mid;
        }
      }
      const std::optional<Eigen::Vector3d> far = Lift(view, {u, lo}, range_m);
      if (!far) continue;
      near_points.push_back(near->head<2>());
      far_points.push_back(far->head<2>());
    }
    std::vector<Eigen::Vector2d> ring = near_points;
    ring.insert(ring.end(), far_points.rbegin(), far_points.rend());
    return ring;
  }

  // Step 3, the "seen" counts of the marking classes in the blocks that exist.
  void VoteFootprint(const View& view, double range_m, std::vector<VoteGrid>* grids) {
    const std::vector<Eigen::Vector2d> ring = Footprint(view, range_m);
    if (ring.size() < 3) return;
    double y_lo = ring[0].y();
    double y_hi = ring[0].y();
    for (const Eigen::Vector2d& p : ring) {
      y_lo = std::min(y_lo, p.y());
      y_hi = std::max(y_hi, p.y());
    }
    std::vector<double> crossings;
    // The blocks of the current block row, per class, looked up once per row of blocks.
    std::vector<std::vector<std::pair<int64_t, Block*>>> row_blocks(kClasses.size());
    int64_t block_row = std::numeric_limits<int64_t>::min();
    auto find_block = [&](size_t c, int64_t bx) {
      for (const auto& [x, block] : row_blocks[c]) {
        if (x == bx) return block;
      }
      Block* block = (*grids)[c].FindBlock(bx, block_row);
      row_blocks[c].emplace_back(bx, block);
      return block;
    };
    for (int64_t iy = CellIndex(y_lo); iy <= CellIndex(y_hi); ++iy) {
      if (iy < fusion_box_.y0 || iy > fusion_box_.y1) continue;
      if ((iy >> kBlockBits) != block_row) {
        block_row = iy >> kBlockBits;
        for (auto& blocks : row_blocks) blocks.clear();
      }
      const double y = CellCentre(iy);
      crossings.clear();
      for (size_t i = 0; i < ring.size(); ++i) {
        const Eigen::Vector2d& a = ring[i];
        const Eigen::Vector2d& b = ring[(i + 1) % ring.size()];
        if ((a.y() <= y) == (b.y() <= y)) continue;
        crossings.push_back(a.x() + (y - a.y()) / (b.y() - a.y()) * (b.x() - a.x()));
      }
      std::sort(crossings.begin(), crossings.end());
      for (size_t i = 0; i + 1 < crossings.size(); i += 2) {
        const int64_t x0 = std::max(fusion_box_.x0, CellIndex(crossings[i] + 0.5 * options_.cell_m));
        const int64_t x1 = std::min(fusion_box_.x1, CellIndex(crossings[i + 1] - 0.5 * options_.cell_m));
        for (size_t c = 0; c < kClasses.size(); ++c) {
          if (IsDrivable(static_cast<int>(c))) continue;
          for (int64_t bx = x0 >> kBlockBits; bx <= x1 >> kBlockBits; ++bx) {
            Block* block = find_block(c, bx);
            if (block == nullptr) continue;
            const int64_t from = std::max(x0, bx << kBlockBits);
            const int64_t to = std::min(x1, ((bx + 1) << kBlockBits) - 1);
            CellVotes* row = &(*block)[(iy & (kBlockSize - 1)) * kBlockSize];
            for (int64_t ix = from; ix <= to; ++ix) {
              CellVotes& cell = row[ix & (kBlockSize - 1)];
              cell.seen = Increment(cell.seen);
            }
          }
        }
      }
    }
  }

  // The far views' votes in the cells that no near view voted on or held in its footprint.
  // Frees `far_grids` as it goes. (No near block is left empty: a far block holds at least
  // one cell a far view touched, and that cell's votes fill the near one where it is empty.)
  void FillFromFar(std::vector<VoteGrid>* far_grids) {
    for (size_t c = 0; c < kClasses.size(); ++c) {
      VoteGrid& far_grid = (*far_grids)[c];
      for (const auto& [bx, by] : far_grid.BlockCoordinates()) {
        const Block& far = *far_grid.FindBlock(bx, by);
        Block& near = *grids_[c].BlockAt(bx, by);
        for (size_t i = 0; i < far.size(); ++i) {
          if (near[i].empty()) near[i] = far[i];
        }
      }
      far_grid = VoteGrid();
    }
  }

  bool Inside(int class_index, const CellVotes& cell) const {
    if (cell.inside < options_.min_inside_votes) return false;
    const double band_total = cell.inside + cell.outside;
    if (IsDrivable(class_index)) return cell.inside >= options_.inside_ratio * band_total;
    if (cell.inside >= options_.sure_inside_votes && cell.inside >= options_.sure_inside_ratio * band_total) {
      return true;
    }
    const double total = band_total + std::max(0, cell.seen - cell.touched);
    return cell.inside >= options_.inside_ratio * total;
  }
  bool KnownOutside(const CellVotes& cell) const { return cell.outside >= 1 && cell.outside > cell.inside; }

  // Outward offset of a polyline by `offset` (miter), the outside on the side given by
  // `outside_sign` (+1 left of travel).
  static void Offset(std::vector<Eigen::Vector2d>* points, bool closed, double offset, int outside_sign) {
    const size_t n = points->size();
    if (n < 2) return;
    std::vector<Eigen::Vector2d> normals(closed ? n : n - 1);
    for (size_t i = 0; i < normals.size(); ++i) {
      const Eigen::Vector2d d = ((*points)[(i + 1) % n] - (*points)[i]).normalized();
      normals[i] = outside_sign * Eigen::Vector2d(-d.y(), d.x());
    }
    std::vector<Eigen::Vector2d> moved(n);
    for (size_t i = 0; i < n; ++i) {
      Eigen::Vector2d n1;
      Eigen::Vector2d n2;
      if (closed) {
        n1 = normals[(i + n - 1) % n];
        n2 = normals[i];
      } else {
        n1 = normals[i == 0 ? 0 : i - 1];
        n2 = normals[std::min(i, normals.size() - 1)];
      }
      const double denominator = std::max(0.3, 1.0 + n1.dot(n2));
      moved[i] = (*points)[i] + offset * (n1 + n2) / denominator;
    }
    *points = std::move(moved);
  }

  Eigen::Vector3d OnMesh(const Eigen::Vector2d& xy) const {
    std::optional<double> z = mesh_->Height(xy);
    if (!z) {
      // Just off the mesh: the height of the nearest point on it towards a mesh vertex.
      double best = std::numeric_limits<double>::infinity();
      double best_z = 0.0;
      for (const Eigen::Vector3d& v : mesh_->vertices()) {
        const double d = (v.head<2>() - xy).squaredNorm();
        if (d < best) {
          best = d;
          best_z = v.z();
        }
      }
      z = best_z;
    }
    return Eigen::Vector3d(xy.x(), xy.y(), *z);
  }

  absl::Status Extract(int class_index, std::vector<ReconstructedEdge>* edges) {
    const VoteGrid& grid = grids_[class_index];
    const std::vector<std::pair<int64_t, int64_t>> blocks = grid.BlockCoordinates();
    if (blocks.empty()) return absl::OkStatus();
    int64_t bx0 = blocks[0].first, bx1 = bx0, by0 = blocks[0].second, by1 = by0;
    for (const auto& [bx, by] : blocks) {
      bx0 = std::min(bx0, bx);
      bx1 = std::max(bx1, bx);
      by0 = std::min(by0, by);
      by1 = std::max(by1, by);
    }
    // One padding cell around the blocks.
    const int64_t x0 = (bx0 << kBlockBits) - 1;
    const int64_t y0 = (by0 << kBlockBits) - 1;
    const int64_t width = ((bx1 - bx0 + 1) << kBlockBits) + 2;
    const int64_t height = ((by1 - by0 + 1) << kBlockBits) + 2;
    if (width * height > options_.max_mask_cells) {
      return absl::ResourceExhaustedError(absl::StrCat("class ", kClasses[class_index], ": mask of ", width, " x ",
                                                       height, " cells exceeds max_mask_cells"));
    }
    cv::Mat mask = cv::Mat::zeros(static_cast<int>(height), static_cast<int>(width), CV_8UC1);
    cv::Mat outside;
    const bool drivable = IsDrivable(class_index);
    if (drivable) outside = cv::Mat::zeros(mask.size(), CV_8UC1);
    for (const auto& [bx, by] : blocks) {
      for (int r = 0; r < kBlockSize; ++r) {
        const int64_t iy = (by << kBlockBits) + r;
        for (int q = 0; q < kBlockSize; ++q) {
          const int64_t ix = (bx << kBlockBits) + q;
          const CellVotes* cell = grid.Find(ix, iy);
          if (Inside(class_index, *cell)) mask.at<uint8_t>(static_cast<int>(iy - y0), static_cast<int>(ix - x0)) = 1;
          if (drivable && KnownOutside(*cell)) {
            outside.at<uint8_t>(static_cast<int>(iy - y0), static_cast<int>(ix - x0)) = 1;
          }
        }
      }
    }
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(mask, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
    summary_.num_regions += static_cast<int>(contours.size());
    auto to_tile = [&](const cv::Point& p) {
      return Eigen::Vector2d(CellCentre(p.x + x0), CellCentre(p.y + y0));
    };
    const double half_cell = 0.5 * options_.cell_m;
    for (const std::vector<cv::Point>& contour : contours) {
      const double area_m2 = cv::contourArea(contour) * options_.cell_m * options_.cell_m;
      std::vector<Eigen::Vector2d> ring;
      ring.reserve(contour.size());
      for (const cv::Point& p : contour) ring.push_back(to_tile(p));
      // Outside lies to the right of travel for a counterclockwise ring.
      const int outside_sign = SignedArea(ring) > 0 ? -1 : 1;
      if (!drivable) {
        if (area_m2 < options_.min_marking_area_m2 || ring.size() < 3) continue;
        std::vector<Eigen::Vector2d> simple = geo::SimplifyRing(ring, options_.simplify_epsilon_m);
        if (simple.size() < 3) continue;
        Offset(&simple, /*closed=*/true, half_cell, outside_sign);
        ReconstructedEdge edge;
        edge.semantic_class = kClasses[class_index];
        edge.closed = true;
        for (const Eigen::Vector2d& p : simple) edge.points_in_tile.push_back(OnMesh(p));
        edge.type = TypeOf(class_index, contour);
        edges->push_back(std::move(edge));
        continue;
      }
      // Drivable area: keep the boundary cells that face a cell voted outside.
      const size_t n = contour.size();
      std::vector<bool> keep(n, false);
      for (size_t i = 0; i < n; ++i) {
        for (int dy = -1; dy <= 1 && !keep[i]; ++dy) {
          for (int dx = -1; dx <= 1 && !keep[i]; ++dx) {
            const int x = contour[i].x + dx;
            const int y = contour[i].y + dy;
            if (x < 0 || y < 0 || x >= mask.cols || y >= mask.rows) continue;
            if (mask.at<uint8_t>(y, x) == 0 && outside.at<uint8_t>(y, x) != 0) keep[i] = true;
          }
        }
      }
      size_t start = 0;
      while (start < n && keep[start]) ++start;
      const bool all_kept = start == n;
      std::vector<std::vector<Eigen::Vector2d>> runs;
      std::vector<Eigen::Vector2d> run;
      for (size_t k = 0; k < n; ++k) {
        const size_t i = (start + k) % n;
        if (keep[i]) {
          run.push_back(ring[i]);
        } else if (!run.empty()) {
          runs.push_back(std::move(run));
          run.clear();
        }
      }
      if (!run.empty()) runs.push_back(std::move(run));
      for (std::vector<Eigen::Vector2d>& piece : runs) {
        const bool closed = all_kept;
        std::vector<Eigen::Vector2d> simple = closed ? geo::SimplifyRing(piece, options_.simplify_epsilon_m)
                                                     : geo::SimplifyPolyline(piece, options_.simplify_epsilon_m);
        double length = 0.0;
        for (size_t i = 0; i + 1 < simple.size(); ++i) length += (simple[i + 1] - simple[i]).norm();
        if (simple.size() < 2 || length < options_.min_boundary_length_m) continue;
        Offset(&simple, closed, half_cell, outside_sign);
        ReconstructedEdge edge;
        edge.semantic_class = kClasses[class_index];
        edge.type = "boundary";
        edge.closed = closed;
        for (const Eigen::Vector2d& p : simple) edge.points_in_tile.push_back(OnMesh(p));
        edges->push_back(std::move(edge));
      }
    }
    return absl::OkStatus();
  }

  std::string TypeOf(int class_index, const std::vector<cv::Point>& contour) const {
    switch (kClasses[class_index]) {
      case v1::SEMANTIC_CLASS_LANE_MARKING: {
        const cv::RotatedRect rect = cv::minAreaRect(contour);
        const double longer_m = std::max(rect.size.width, rect.size.height) * options_.cell_m;
        return longer_m <= options_.max_dash_length_m ? "dash" : "solid";
      }
      case v1::SEMANTIC_CLASS_CROSSWALK:
        return "crosswalk_bar";
      case v1::SEMANTIC_CLASS_STOP_LINE:
        return "stop_line";
      case v1::SEMANTIC_CLASS_ARROW:
        return "arrow";
      default:
        return "boundary";
    }
  }

  struct ImageBox {
    Eigen::Vector2d lo;
    Eigen::Vector2d hi;
  };

  // Image boxes of a view's contours, computed once.
  const std::vector<ImageBox>& ContourBoxes(int view_index) {
    std::vector<ImageBox>& boxes = contour_boxes_[view_index];
    if (boxes.empty() && !views_[view_index].contours->empty()) {
      for (const submap::Contour& contour : *views_[view_index].contours) {
        ImageBox box{Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity()),
                     Eigen::Vector2d::Constant(-std::numeric_limits<double>::infinity())};
        for (const Eigen::Vector2d& p : contour.points_px) {
          box.lo = box.lo.cwiseMin(p);
          box.hi = box.hi.cwiseMax(p);
        }
        boxes.push_back(box);
      }
    }
    return boxes;
  }

  // Step 4, and the observation counts of every edge.
  void Refine(std::vector<ReconstructedEdge>* edges) {
    // Views by camera position.
    const double cell = 20.0;
    std::unordered_map<int64_t, std::vector<int>> view_cells;
    auto key = [](int64_t ix, int64_t iy) { return (ix << 32) ^ (iy & 0xffffffff); };
    for (size_t v = 0; v < views_.size(); ++v) {
      const Eigen::Vector3d& c = views_[v].tile_from_camera.translation;
      view_cells[key(static_cast<int64_t>(std::floor(c.x() / cell)), static_cast<int64_t>(std::floor(c.y() / cell)))]
          .push_back(static_cast<int>(v));
    }
    double sum_before = 0.0;
    double sum_after = 0.0;
    int64_t count = 0;
    for (ReconstructedEdge& edge : *edges) {
      const size_t n = edge.points_in_tile.size();
      if (n < 2) continue;
      std::vector<std::array<double, 2>> xy(n);
      std::vector<Eigen::Vector3d> planes(n);
      Eigen::Vector2d lo = edge.points_in_tile[0].head<2>();
      Eigen::Vector2d hi = lo;
      for (size_t i = 0; i < n; ++i) {
        const Eigen::Vector3d& p = edge.points_in_tile[i];
        xy[i] = {p.x(), p.y()};
        lo = lo.cwiseMin(p.head<2>());
        hi = hi.cwiseMax(p.head<2>());
        planes[i] = mesh_->PlaneAt(p.head<2>()).value_or(Eigen::Vector3d(p.z(), 0.0, 0.0));
      }
      const size_t segments = edge.closed ? n : n - 1;
      // Candidate views: camera within range of the edge's box.
      std::vector<int> candidates;
      const double reach = options_.max_range_m;
      for (int64_t ix = static_cast<int64_t>(std::floor((lo.x() - reach) / cell));
           ix <= static_cast<int64_t>(std::floor((hi.x() + reach) / cell));
           ++ix) {
        for (int64_t iy = static_cast<int64_t>(std::floor((lo.y() - reach) / cell));
             iy <= static_cast<int64_t>(std::floor((hi.y() + reach) / cell));
             ++iy) {
          const auto it = view_cells.find(key(ix, iy));
          if (it != view_cells.end()) candidates.insert(candidates.end(), it->second.begin(), it->second.end());
        }
      }
      std::sort(candidates.begin(), candidates.end());
      const double min_cos = std::cos(options_.max_direction_deg * M_PI / 180.0);
      struct Association {
        int view;
        size_t segment;
        Eigen::Vector2d observed_px;
      };
      std::vector<Association> associations;
      std::set<int> observing_views;
      std::set<int> sessions;
      for (int v : candidates) {
        const View& view = views_[v];
        const Eigen::Vector3d& centre = view.tile_from_camera.translation;
        // Projections of the vertices within range.
        std::vector<std::optional<Eigen::Vector2d>> projected(n);
        bool any = false;
        for (size_t i = 0; i < n; ++i) {
          const Eigen::Vector3d& p = edge.points_in_tile[i];
          if ((p - centre).head<2>().norm() > options_.max_range_m) continue;
          const Eigen::Vector3d in_camera = view.camera_from_tile * p;
          if (in_camera.z() < 0.5) continue;
          const Eigen::Vector2d px(view.intrinsics.fx_px * in_camera.x() / in_camera.z() + view.intrinsics.cx_px,
                                   view.intrinsics.fy_px * in_camera.y() / in_camera.z() + view.intrinsics.cy_px);
          if (px.x() < -50 || px.y() < -50 || px.x() > view.width_px + 50 || px.y() > view.height_px + 50) continue;
          projected[i] = px;
          any = true;
        }
        if (!any) continue;
        // The projected edge's image box, widened by the gate: contours outside it are skipped.
        Eigen::Vector2d edge_lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
        Eigen::Vector2d edge_hi = -edge_lo;
        for (const auto& px : projected) {
          if (!px) continue;
          edge_lo = edge_lo.cwiseMin(*px);
          edge_hi = edge_hi.cwiseMax(*px);
        }
        edge_lo -= Eigen::Vector2d::Constant(options_.association_gate_px);
        edge_hi += Eigen::Vector2d::Constant(options_.association_gate_px);
        int used = 0;
        const std::vector<ImageBox>& boxes = ContourBoxes(v);
        for (size_t c = 0; c < view.contours->size(); ++c) {
          const submap::Contour& contour = (*view.contours)[c];
          if (contour.semantic_class != edge.semantic_class || contour.points_px.size() < 2) continue;
          if ((boxes[c].lo.array() > edge_hi.array()).any() || (boxes[c].hi.array() < edge_lo.array()).any()) continue;
          const size_t m = contour.points_px.size();
          const size_t contour_segments = contour.closed ? m : m - 1;
          for (size_t j = 0; j < contour_segments; ++j) {
            const Eigen::Vector2d& a = contour.points_px[j];
            const Eigen::Vector2d& b = contour.points_px[(j + 1) % m];
            const Eigen::Vector2d direction = (b - a).normalized();
            const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / options_.sample_spacing_px)));
            const double segment_px = (b - a).norm();
            for (int k = 0; k < steps; ++k) {
              const double along = (k + 0.5) / steps;
              // Points next to a vertex of the observed contour may belong to either side.
              if (std::min(along, 1.0 - along) * segment_px < options_.corner_skip_px) continue;
              const Eigen::Vector2d q = a + (b - a) * along;
              double best = options_.association_gate_px;
              size_t best_segment = segments;
              for (size_t s = 0; s < segments; ++s) {
                const auto& pa = projected[s];
                const auto& pb = projected[(s + 1) % n];
                if (!pa || !pb) continue;
                if (q.x() < std::min(pa->x(), pb->x()) - best || q.x() > std::max(pa->x(), pb->x()) + best ||
                    q.y() < std::min(pa->y(), pb->y()) - best || q.y() > std::max(pa->y(), pb->y()) + best) {
                  continue;
                }
                const Eigen::Vector2d ab = *pb - *pa;
                const double length2 = ab.squaredNorm();
                if (length2 < 1e-6) continue;
                const double t = (q - *pa).dot(ab) / length2;
                if (t < 0.0 || t > 1.0) continue;
                if (std::abs(direction.dot(ab) / std::sqrt(length2)) < min_cos) continue;
                const double d = std::abs(Cross(ab, q - *pa)) / std::sqrt(length2);
                if (d < best) {
                  best = d;
                  best_segment = s;
                }
              }
              if (best_segment < segments) {
                associations.push_back({v, best_segment, q});
                ++used;
              }
            }
          }
        }
        if (used >= 3) {
          observing_views.insert(v);
          sessions.insert(view.session);
        }
      }
      edge.observation_count = static_cast<int>(observing_views.size());
      edge.session_count = static_cast<int>(sessions.size());
      if (associations.empty()) continue;

      const Clock::time_point solve_start = Clock::now();
      // One loss for all the data residuals of the edge.
      ceres::HuberLoss huber(options_.huber_px);
      ceres::Problem::Options problem_options;
      problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
      ceres::Problem problem(problem_options);
      std::vector<ceres::ResidualBlockId> data_blocks;
      for (const Association& a : associations) {
        const View& view = views_[a.view];
        const size_t i = a.segment;
        const size_t j = (a.segment + 1) % n;
        data_blocks.push_back(problem.AddResidualBlock(
            ContourPointToSegmentCost::Create(view.camera_from_tile, view.intrinsics, a.observed_px, planes[i], planes[j]),
            &huber, xy[i].data(), xy[j].data()));
      }
      for (size_t i = 0; i < n; ++i) {
        problem.AddResidualBlock(PositionPriorCost::Create({xy[i][0], xy[i][1]}, options_.prior_px_per_m), nullptr,
                                 xy[i].data());
        if (!edge.closed && (i == 0 || i + 1 == n)) continue;
        if (n < 3) continue;
        const size_t previous = (i + n - 1) % n;
        const size_t next = (i + 1) % n;
        const Eigen::Vector2d reference(xy[previous][0] - 2.0 * xy[i][0] + xy[next][0],
                                        xy[previous][1] - 2.0 * xy[i][1] + xy[next][1]);
        problem.AddResidualBlock(SecondDifferenceCost::Create(reference, options_.smoothness_px_per_m), nullptr,
                                 xy[previous].data(), xy[i].data(), xy[next].data());
      }
      auto rms = [&]() {
        double sum = 0.0;
        for (ceres::ResidualBlockId id : data_blocks) {
          double cost = 0.0;
          problem.EvaluateResidualBlock(id, /*apply_loss_function=*/false, &cost, nullptr, nullptr);
          sum += 2.0 * cost;
        }
        return std::sqrt(sum / data_blocks.size());
      };
      const double before = rms();
      double after = before;
      if (options_.refine) {
        ceres::Solver::Options solver_options;
        solver_options.max_num_iterations = options_.refine_iterations;
        solver_options.linear_solver_type = n <= 4 ? ceres::DENSE_NORMAL_CHOLESKY : ceres::SPARSE_NORMAL_CHOLESKY;
        solver_options.num_threads = 1;
        solver_options.logging_type = ceres::SILENT;
        ceres::Solver::Summary solver_summary;
        slam::SolveOnCallingThread(solver_options, &problem, &solver_summary);
        after = rms();
        for (size_t i = 0; i < n; ++i) {
          const Eigen::Vector2d p(xy[i][0], xy[i][1]);
          edge.points_in_tile[i] = Eigen::Vector3d(p.x(), p.y(), planes[i](0) + planes[i](1) * p.x() + planes[i](2) * p.y());
        }
        summary_.num_refined_vertices += static_cast<int>(n);
      }
      summary_.refine_solve_seconds += SecondsSince(solve_start);
      summary_.num_refine_residuals += static_cast<int64_t>(data_blocks.size());
      sum_before += before * data_blocks.size();
      sum_after += after * data_blocks.size();
      count += static_cast<int64_t>(data_blocks.size());
      edge.residual_px = after;
      edge.confidence = (1.0 - std::exp(-edge.observation_count / 4.0)) / (1.0 + after * after / 4.0);
    }
    if (count > 0) {
      summary_.mean_residual_before_px = sum_before / count;
      summary_.mean_residual_after_px = sum_after / count;
    }
  }

  bool InCore(const Eigen::Vector3d& point_in_tile) const {
    const geo::Wgs84 p = frame_.ToWgs84(point_in_tile);
    const geo::LonLatBox& box = *request_.core;
    return p.longitude_deg >= box.min_longitude_deg && p.longitude_deg < box.max_longitude_deg &&
           p.latitude_deg >= box.min_latitude_deg && p.latitude_deg < box.max_latitude_deg;
  }

  // The point on [a, b] (a inside, b outside or the reverse) where it crosses the box.
  Eigen::Vector3d Crossing(const Eigen::Vector3d& inside, const Eigen::Vector3d& outside) const {
    Eigen::Vector3d lo = inside;
    Eigen::Vector3d hi = outside;
    for (int i = 0; i < 40; ++i) {
      const Eigen::Vector3d mid = 0.5 * (lo + hi);
      if (InCore(mid)) {
        lo = mid;
      } else {
        hi = mid;
      }
    }
    return 0.5 * (lo + hi);
  }

  // The mean of a small closed outline's vertices (the point that decides which tile keeps it
  // whole), or nothing for an open or a large edge.
  std::optional<Eigen::Vector3d> SmallOutlineCentre(const ReconstructedEdge& edge) const {
    if (!edge.closed || edge.points_in_tile.empty() || options_.whole_outline_radius_m <= 0.0) return std::nullopt;
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (const Eigen::Vector3d& p : edge.points_in_tile) centre += p;
    centre /= static_cast<double>(edge.points_in_tile.size());
    for (const Eigen::Vector3d& p : edge.points_in_tile) {
      if ((p - centre).head<2>().norm() > options_.whole_outline_radius_m) return std::nullopt;
    }
    return centre;
  }

  void ClipToCore(ReconstructedEdge& edge, std::vector<ReconstructedEdge>* out) {
    const std::vector<Eigen::Vector3d>& points = edge.points_in_tile;
    const size_t n = points.size();
    if (const std::optional<Eigen::Vector3d> centre = SmallOutlineCentre(edge); centre.has_value()) {
      if (!std::all_of(points.begin(), points.end(), [this](const Eigen::Vector3d& p) { return InCore(p); })) {
        ++summary_.num_outlines_across_seam;
      }
      if (InCore(*centre)) out->push_back(std::move(edge));
      return;
    }
    std::vector<bool> inside(n);
    size_t num_inside = 0;
    for (size_t i = 0; i < n; ++i) {
      inside[i] = InCore(points[i]);
      num_inside += inside[i] ? 1 : 0;
    }
    if (num_inside == n) {
      out->push_back(std::move(edge));
      return;
    }
    ++summary_.num_edges_clipped;
    if (num_inside == 0) return;
    // Walk from an outside vertex (closed) or from the start (open).
    size_t start = 0;
    if (edge.closed) {
      while (inside[start]) ++start;
    }
    const size_t steps = edge.closed ? n : n - 1;
    ReconstructedEdge piece = edge;
    piece.closed = false;
    piece.points_in_tile.clear();
    if (!edge.closed && inside[0]) piece.points_in_tile.push_back(points[0]);
    auto flush = [&]() {
      if (piece.points_in_tile.size() >= 2) out->push_back(piece);
      piece.points_in_tile.clear();
    };
    for (size_t k = 0; k < steps; ++k) {
      const size_t i = (start + k) % n;
      const size_t j = (i + 1) % n;
      if (inside[i] && inside[j]) {
        piece.points_in_tile.push_back(points[j]);
      } else if (inside[i] && !inside[j]) {
        piece.points_in_tile.push_back(Crossing(points[i], points[j]));
        flush();
      } else if (!inside[i] && inside[j]) {
        piece.points_in_tile.clear();
        piece.points_in_tile.push_back(Crossing(points[j], points[i]));
        piece.points_in_tile.push_back(points[j]);
      }
    }
    flush();
  }

  const ReconstructCore::Options& options_;
  const ReconstructRequest& request_;
  merge::TileFrame frame_;
  ReconstructSummary summary_;
  std::vector<View> views_;
  std::vector<GroundSample> samples_;
  std::unique_ptr<GroundMesh> mesh_;
  std::vector<VoteGrid> grids_;
  CellBox fusion_box_;
  std::vector<Nearest> nearest_;
  std::map<int, std::vector<ImageBox>> contour_boxes_;
  std::vector<int64_t> touched_;
};

}  // namespace

std::string ReconstructSummary::BriefReport() const {
  return absl::StrFormat(
      "submaps=%d keyframes=%d skipped=%d mesh_vertices=%d mesh_triangles=%d contour_points=%d lifted=%d "
      "rejected=%d grid_blocks=%d grid_mb=%.1f regions=%d edges=%d clipped=%d whole_across_seam=%d residuals=%d "
      "residual_px=%.3f->%.3f mesh_s=%.3f fuse_s=%.3f extract_s=%.3f refine_s=%.3f (solve %.3f) clip_s=%.3f "
      "total_s=%.3f",
      num_submaps, num_keyframes, num_keyframes_skipped, num_mesh_vertices, num_mesh_triangles, num_contour_points,
      num_points_lifted, num_points_rejected, num_grid_blocks, grid_bytes / 1048576.0, num_regions, num_edges,
      num_edges_clipped, num_outlines_across_seam, num_refine_residuals, mean_residual_before_px, mean_residual_after_px, mesh_seconds,
      fuse_seconds, extract_seconds, refine_seconds, refine_solve_seconds, clip_seconds, total_seconds);
}

absl::Status ReconstructCore::Options::Validate() const {
  if (absl::Status s = mesh.Validate(); !s.ok()) return absl::InvalidArgumentError(absl::StrCat("mesh.", s.message()));
  if (!(crown_view_min_m >= 0.0 && crown_view_max_m > crown_view_min_m))
    return absl::InvalidArgumentError("crown_view_min_m, crown_view_max_m: need 0 <= min < max");
  if (!(crown_min_road_width_m > 0.0 && crown_max_road_width_m > crown_min_road_width_m))
    return absl::InvalidArgumentError("crown_min_road_width_m, crown_max_road_width_m: need 0 < min < max");
  if (!(crown_carry_m >= 0.0)) return absl::InvalidArgumentError("crown_carry_m: must be >= 0");
  if (!(max_range_m > 0.0)) return absl::InvalidArgumentError("max_range_m: must be > 0");
  if (!(far_range_m == 0.0 || far_range_m > max_range_m) || !std::isfinite(far_range_m)) {
    return absl::InvalidArgumentError("far_range_m: must be 0 (off) or more than max_range_m");
  }
  if (!(min_grazing_deg >= 0.0 && min_grazing_deg < 90.0))
    return absl::InvalidArgumentError("min_grazing_deg: must be in [0, 90)");
  if (!(densify_px > 0.5)) return absl::InvalidArgumentError("densify_px: must be > 0.5");
  if (!(cell_m >= 0.005 && cell_m <= 1.0)) return absl::InvalidArgumentError("cell_m: must be in [0.005, 1]");
  if (!(band_m >= 2.0 * cell_m)) return absl::InvalidArgumentError("band_m: must be at least 2 cells");
  if (min_inside_votes < 1) return absl::InvalidArgumentError("min_inside_votes: must be >= 1");
  if (!(inside_ratio > 0.0 && inside_ratio <= 1.0)) return absl::InvalidArgumentError("inside_ratio: must be in (0, 1]");
  if (sure_inside_votes < 1) return absl::InvalidArgumentError("sure_inside_votes: must be >= 1");
  if (!(sure_inside_ratio > 0.0 && sure_inside_ratio <= 1.0))
    return absl::InvalidArgumentError("sure_inside_ratio: must be in (0, 1]");
  if (!(simplify_epsilon_m >= 0.0)) return absl::InvalidArgumentError("simplify_epsilon_m: must be >= 0");
  if (!(min_marking_area_m2 >= 0.0)) return absl::InvalidArgumentError("min_marking_area_m2: must be >= 0");
  if (!(min_boundary_length_m >= 0.0)) return absl::InvalidArgumentError("min_boundary_length_m: must be >= 0");
  if (!(max_dash_length_m > 0.0)) return absl::InvalidArgumentError("max_dash_length_m: must be > 0");
  if (!(core_margin_m >= 0.0)) return absl::InvalidArgumentError("core_margin_m: must be >= 0");
  if (!(whole_outline_radius_m >= 0.0 && whole_outline_radius_m <= geo::kMaxEdgeOverhangM &&
        (whole_outline_radius_m == 0.0 || whole_outline_radius_m < core_margin_m))) {
    return absl::InvalidArgumentError(absl::StrCat("whole_outline_radius_m: must be 0 or in (0, ", geo::kMaxEdgeOverhangM,
                                                   "] and below core_margin_m"));
  }
  if (max_mask_cells < 1) return absl::InvalidArgumentError("max_mask_cells: must be >= 1");
  if (refine_iterations < 0) return absl::InvalidArgumentError("refine_iterations: must be >= 0");
  if (!(huber_px > 0.0)) return absl::InvalidArgumentError("huber_px: must be > 0");
  if (!(association_gate_px > 0.0)) return absl::InvalidArgumentError("association_gate_px: must be > 0");
  if (!(max_direction_deg > 0.0 && max_direction_deg <= 90.0))
    return absl::InvalidArgumentError("max_direction_deg: must be in (0, 90]");
  if (!(corner_skip_px >= 0.0)) return absl::InvalidArgumentError("corner_skip_px: must be >= 0");
  if (!(sample_spacing_px > 0.1)) return absl::InvalidArgumentError("sample_spacing_px: must be > 0.1");
  if (!(smoothness_px_per_m >= 0.0)) return absl::InvalidArgumentError("smoothness_px_per_m: must be >= 0");
  if (!(prior_px_per_m > 0.0)) return absl::InvalidArgumentError("prior_px_per_m: must be > 0");
  return absl::OkStatus();
}

absl::StatusOr<ReconstructResult> ReconstructCore::Reconstruct(const ReconstructRequest& request) const {
  if (absl::Status s = options_.Validate(); !s.ok()) return s;
  if (!std::isfinite(request.frame_origin.latitude_deg) || !std::isfinite(request.frame_origin.longitude_deg) ||
      std::abs(request.frame_origin.latitude_deg) > 90.0) {
    return absl::InvalidArgumentError("frame_origin: not a valid WGS84 position");
  }
  if (request.core.has_value() && !(request.core->min_longitude_deg < request.core->max_longitude_deg &&
                                    request.core->min_latitude_deg < request.core->max_latitude_deg)) {
    return absl::InvalidArgumentError("core: empty box");
  }
  return Reconstruction(options_, request).Run();
}

}  // namespace semedge::reconstruct
