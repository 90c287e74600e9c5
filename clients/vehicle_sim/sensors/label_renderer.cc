#include "clients/vehicle_sim/sensors/label_renderer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>

#include <opencv2/imgproc.hpp>

#include "absl/strings/str_cat.h"
#include "clients/vehicle_sim/world/geometry.h"

namespace semedge::vehicle_sim {

// The camera pose in the forms the renderer needs.
struct LabelRenderer::Pose {
  Eigen::Matrix3d camera_from_enu_rotation;
  Eigen::Vector3d camera_from_enu_translation;
  Eigen::Vector3d camera_in_enu;

  Eigen::Vector3d ToCamera(const Eigen::Vector3d& point_in_enu) const {
    return camera_from_enu_rotation * point_in_enu + camera_from_enu_translation;
  }
};

// One side of the part of the ground whose drivable-area rings are drawn: the half-space
// {p : normal . p >= offset}, in the frame of the points it is used with.
struct LabelRenderer::ClipPlane {
  Eigen::Vector3d normal;
  double offset = 0.0;

  double Distance(const Eigen::Vector3d& p) const { return normal.dot(p) - offset; }
};

namespace {

// The vertices where clipping joins pieces of a ring lie this close to a clip plane, m.
constexpr double kOnClipPlaneTolerance_m = 1e-6;
// Vertices inserted along the joins of clipped pieces, m apart.
constexpr double kJoinSpacing_m = 1.0;
// The drivable area is drawn from this far ahead of the camera (horizontally), m: a camera
// 1.2 m high with a vertical field of view of 90 degrees, pitched down by 5 degrees, sees
// the ground from 1.2 m / tan(50 deg) = 1.0 m ahead.
constexpr double kNearestGround_m = 1.0;

// Order in which marking classes are painted; later ones win where they overlap.
constexpr std::array<EdgeClass, 5> kMarkingPaintOrder = {
    EdgeClass::kDrivableArea,
    EdgeClass::kLaneMarking,
    EdgeClass::kCrosswalk,
    EdgeClass::kStopLine,
    EdgeClass::kArrow,
};

constexpr std::array<LabelClass, 4> kFalseBlobClasses = {
    LabelClass::kLaneMarking,
    LabelClass::kCrosswalk,
    LabelClass::kStopLine,
    LabelClass::kArrow,
};

// Even-odd crossing test of a point against the horizontal projection of a closed ring.
bool RingContainsXy(const Polyline3& ring, const Eigen::Vector2d& xy) {
  bool inside = false;
  for (size_t i = 0, j = ring.size() - 1; i < ring.size(); j = i++) {
    const Eigen::Vector3d& a = ring[i];
    const Eigen::Vector3d& b = ring[j];
    if ((a.y() > xy.y()) != (b.y() > xy.y()) &&
        xy.x() < a.x() + (xy.y() - a.y()) * (b.x() - a.x()) / (b.y() - a.y())) {
      inside = !inside;
    }
  }
  return inside;
}

absl::Status CheckNonNegative(const char* name, double value) {
  if (!(value >= 0.0) || !std::isfinite(value)) {
    return absl::InvalidArgumentError(absl::StrCat("LabelRenderer::Options.", name, " = ", value,
                                                   " must be finite and >= 0"));
  }
  return absl::OkStatus();
}

}  // namespace

LabelClass LabelClassOf(EdgeClass edge_class) {
  switch (edge_class) {
    case EdgeClass::kLaneMarking:
      return LabelClass::kLaneMarking;
    case EdgeClass::kDrivableArea:
      return LabelClass::kDrivable;
    case EdgeClass::kCrosswalk:
      return LabelClass::kCrosswalk;
    case EdgeClass::kStopLine:
      return LabelClass::kStopLine;
    case EdgeClass::kArrow:
      return LabelClass::kArrow;
  }
  return LabelClass::kBackground;
}

std::string LabelImage::BriefReport() const {
  return absl::StrCat("labels=", labels.cols, "x", labels.rows, " boundary_rings=", num_boundary_rings,
                      " markings=", num_markings_drawn, " missed=", num_markings_missed,
                      " false_blobs=", num_false_blobs, " cars=", num_cars_drawn);
}

absl::Status LabelRenderer::Options::Validate() const {
  if (!(near_plane_m > 0.0)) {
    return absl::InvalidArgumentError("LabelRenderer::Options.near_plane_m must be > 0");
  }
  if (!(max_range_m > near_plane_m) || !std::isfinite(max_range_m)) {
    return absl::InvalidArgumentError(
        "LabelRenderer::Options.max_range_m must be finite and > near_plane_m");
  }
  if (!(densify_spacing_m > 0.0)) {
    return absl::InvalidArgumentError("LabelRenderer::Options.densify_spacing_m must be > 0");
  }
  for (const auto& [name, value] : {std::pair<const char*, double>{"densify_radius_m", densify_radius_m},
                                    {"jitter_sigma_px", jitter_sigma_px},
                                    {"false_blobs_per_image", false_blobs_per_image},
                                    {"false_blob_min_radius_px", false_blob_min_radius_px}}) {
    if (absl::Status status = CheckNonNegative(name, value); !status.ok()) return status;
  }
  if (!(jitter_correlation_px > 0.0)) {
    return absl::InvalidArgumentError("LabelRenderer::Options.jitter_correlation_px must be > 0");
  }
  if (!(miss_probability >= 0.0 && miss_probability <= 1.0)) {
    return absl::InvalidArgumentError("LabelRenderer::Options.miss_probability must be in [0, 1]");
  }
  if (!(false_blob_max_radius_px >= false_blob_min_radius_px) ||
      !std::isfinite(false_blob_max_radius_px)) {
    return absl::InvalidArgumentError(
        "LabelRenderer::Options.false_blob_max_radius_px must be finite and >= the minimum");
  }
  return absl::OkStatus();
}

LabelRenderer::Options LabelRenderer::ExactOptions() {
  Options options;
  options.jitter_sigma_px = 0.0;
  options.miss_probability = 0.0;
  options.false_blobs_per_image = 0.0;
  return options;
}

LabelRenderer::LabelRenderer(const World& world, const PinholeCamera& camera, const Options& options)
    : world_(&world), camera_(camera), options_(options) {
  boundary_boxes_.reserve(world.boundaries().size());
  for (const Boundary& boundary : world.boundaries()) {
    Eigen::AlignedBox2d box;
    for (const Eigen::Vector3d& p : boundary.points_in_enu) box.extend(p.head<2>());
    if (!box.isEmpty()) {
      box.min() -= Eigen::Vector2d::Ones();
      box.max() += Eigen::Vector2d::Ones();
    }
    boundary_boxes_.push_back(box);
  }
}

absl::StatusOr<LabelRenderer> LabelRenderer::Create(const World& world,
                                                    const submap::CameraCalibration& calibration,
                                                    const Options& options) {
  if (absl::Status status = options.Validate(); !status.ok()) return status;
  absl::StatusOr<PinholeCamera> camera = PinholeCamera::Create(calibration);
  if (!camera.ok()) return camera.status();
  return LabelRenderer(world, *camera, options);
}

Ring3 LabelRenderer::DensifyOnGround(const Polyline3& ring_in_enu,
                                     RingKind kind,
                                     uint32_t index,
                                     const Eigen::Vector2d& camera_xy,
                                     const std::vector<int>* candidate_edges) const {
  Ring3 dense;
  const size_t n = ring_in_enu.size();
  dense.reserve(n);
  if (ground_vertices_.size() >= kMaxCachedEdges) ground_vertices_.clear();
  const uint64_t ring_key = (static_cast<uint64_t>(kind) << 63) | (uint64_t{index} << 32);
  size_t next_candidate = 0;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& a = ring_in_enu[i];
    const Eigen::Vector3d& b = ring_in_enu[i + 1 == n ? 0 : i + 1];
    dense.push_back(a);
    if (candidate_edges != nullptr) {
      if (next_candidate == candidate_edges->size() ||
          (*candidate_edges)[next_candidate] != static_cast<int>(i)) {
        continue;
      }
      ++next_candidate;
    }
    const Eigen::Vector2d a_xy = a.head<2>();
    const Eigen::Vector2d b_xy = b.head<2>();
    const double length_m = (b_xy - a_xy).norm();
    if (length_m <= options_.densify_spacing_m) continue;
    if (DistanceToSegment(camera_xy, a_xy, b_xy) > options_.densify_radius_m) continue;
    const auto [cached, added] = ground_vertices_.try_emplace(ring_key | static_cast<uint32_t>(i));
    std::vector<Eigen::Vector3d>& inserted = cached->second;
    if (added) {
      const int pieces = static_cast<int>(std::ceil(length_m / options_.densify_spacing_m));
      inserted.reserve(pieces - 1);
      for (int k = 1; k < pieces; ++k) {
        const Eigen::Vector2d xy = a_xy + (b_xy - a_xy) * (static_cast<double>(k) / pieces);
        inserted.emplace_back(xy.x(), xy.y(), world_->GroundHeight(xy));
      }
    }
    dense.insert(dense.end(), inserted.begin(), inserted.end());
  }
  return dense;
}

Ring3 LabelRenderer::ClipToGroundWindow(const Ring3& ring_in_enu,
                                        const std::vector<ClipPlane>& window) const {
  Ring3 clipped = ring_in_enu;
  for (const ClipPlane& plane : window) {
    if (clipped.empty()) return clipped;
    clipped = ClipRingToHalfSpace(clipped, plane.normal, plane.offset);
  }
  if (clipped.size() < 3) return {};
  // Where clipping cut the ring, its vertices go onto the ground (from the chord of the edge
  // it cut), as the joins' vertices below do.
  for (Eigen::Vector3d& p : clipped) {
    for (const ClipPlane& plane : window) {
      if (std::abs(plane.Distance(p)) <= kOnClipPlaneTolerance_m) {
        p.z() = world_->GroundHeight(p.head<2>());
        break;
      }
    }
  }
  // An edge whose two ends lie on one clip plane joins two pieces of the ring. It follows
  // the ground through vertices at fixed places along the plane's line, so that the joins
  // of one plane, which overlap pairwise in the plane, coincide on the ground too and
  // enclose no area for the even-odd fill.
  Ring3 joined;
  joined.reserve(clipped.size());
  const size_t n = clipped.size();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& a = clipped[i];
    const Eigen::Vector3d& b = clipped[(i + 1) % n];
    joined.push_back(a);
    for (const ClipPlane& plane : window) {
      if (std::abs(plane.Distance(a)) > kOnClipPlaneTolerance_m ||
          std::abs(plane.Distance(b)) > kOnClipPlaneTolerance_m) {
        continue;
      }
      const Eigen::Vector2d normal = plane.normal.head<2>();
      const Eigen::Vector2d along(-normal.y(), normal.x());
      const Eigen::Vector2d base = plane.offset * normal;
      const double from = along.dot(a.head<2>());
      const double to = along.dot(b.head<2>());
      const auto insert = [&](double k) {
        const Eigen::Vector2d xy = base + k * kJoinSpacing_m * along;
        joined.emplace_back(xy.x(), xy.y(), world_->GroundHeight(xy));
      };
      // The multiples of the spacing strictly between the two ends, in the edge's direction.
      if (to > from) {
        const double last = std::ceil(to / kJoinSpacing_m);
        for (double k = std::floor(from / kJoinSpacing_m) + 1.0; k < last; k += 1.0) insert(k);
      } else {
        const double last = std::floor(to / kJoinSpacing_m);
        for (double k = std::ceil(from / kJoinSpacing_m) - 1.0; k > last; k -= 1.0) insert(k);
      }
      break;
    }
  }
  return joined;
}

Ring2 LabelRenderer::ProjectRing(const Ring3& ring_in_camera, bool far_clip, std::mt19937_64& rng,
                                 const std::vector<ClipPlane>& pinned) const {
  // The camera's near plane, and its far one where `far_clip` is set.
  const std::array<ClipPlane, 2> camera_planes = {
      ClipPlane{Eigen::Vector3d::UnitZ(), options_.near_plane_m},
      ClipPlane{-Eigen::Vector3d::UnitZ(), -options_.max_range_m},
  };
  const auto planes_end = camera_planes.begin() + (far_clip ? 2 : 1);
  Ring3 clipped = ring_in_camera;
  for (auto plane = camera_planes.begin(); plane != planes_end && !clipped.empty(); ++plane) {
    clipped = ClipRingToHalfSpace(clipped, plane->normal, plane->offset);
  }
  Ring2 ring_px;
  if (clipped.size() < 3) return ring_px;
  ring_px.reserve(clipped.size());
  for (const Eigen::Vector3d& point_in_camera : clipped) ring_px.push_back(camera_.Project(point_in_camera));
  if (options_.jitter_sigma_px <= 0.0) return ring_px;

  // A first-order autoregressive displacement along the ring: vertices d px apart have
  // correlation exp(-d / correlation). Vertices made by clipping stay put, so the edges
  // that join clipped pieces along a clip plane keep coinciding and enclose no area.
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Vector2d offset_px(normal(rng), normal(rng));
  offset_px *= options_.jitter_sigma_px;
  for (size_t i = 0; i < ring_px.size(); ++i) {
    if (i > 0) {
      const double step_px = (ring_px[i] - ring_px[i - 1]).norm();
      const double rho = std::exp(-std::min(step_px, 1e6) / options_.jitter_correlation_px);
      const double innovation = options_.jitter_sigma_px * std::sqrt(1.0 - rho * rho);
      const double du = normal(rng);
      const double dv = normal(rng);
      offset_px = rho * offset_px + innovation * Eigen::Vector2d(du, dv);
    }
    const auto holds_vertex = [&](const ClipPlane& plane) {
      return std::abs(plane.Distance(clipped[i])) < kOnClipPlaneTolerance_m;
    };
    const bool on_clip_plane = std::any_of(camera_planes.begin(), planes_end, holds_vertex) ||
                               std::any_of(pinned.begin(), pinned.end(), holds_vertex);
    if (!on_clip_plane) ring_px[i] += offset_px;
  }
  return ring_px;
}

LabelImage LabelRenderer::Render(const geo::Rigid3d& enu_from_camera,
                                 const std::vector<CarBox>& other_cars,
                                 std::mt19937_64& rng) const {
  LabelImage image;
  image.labels = cv::Mat::zeros(camera_.height_px(), camera_.width_px(), CV_8UC1);

  Pose pose;
  const geo::Rigid3d camera_from_enu = enu_from_camera.Inverse();
  pose.camera_from_enu_rotation = camera_from_enu.rotation.normalized().toRotationMatrix();
  pose.camera_from_enu_translation = camera_from_enu.translation;
  pose.camera_in_enu = enu_from_camera.translation;
  const Eigen::Vector2d camera_xy = pose.camera_in_enu.head<2>();
  // Every point in the view up to the range lies within this horizontal distance.
  const double query_radius_m = options_.max_range_m * camera_.MaxDistancePerDepth() + 1.0;

  auto to_camera = [&](const Ring3& ring_in_enu) {
    Ring3 ring_in_camera;
    ring_in_camera.reserve(ring_in_enu.size());
    for (const Eigen::Vector3d& p : ring_in_enu) ring_in_camera.push_back(pose.ToCamera(p));
    return ring_in_camera;
  };

  // Drivable area: all boundary rings at once with the even-odd rule, so holes (and
  // anything nested in them) come out right. Each ring is first cut to the ground in front
  // of the camera within the range (vertical planes: from kNearestGround_m to max_range_m
  // ahead, query_radius_m to either side), with the joins of its pieces on the ground.
  // Clipped against the camera's near and far planes alone, a ring of a hilly world (the
  // roads of a town around a valley's slopes) would be joined by straight chords through
  // the air: they image across the view, and the even-odd fill would swap road and
  // background (the sky too) in the region between them.
  std::vector<ClipPlane> window_in_enu;
  // Keeps the points whose horizontal offset from the camera along `direction` (a unit
  // vector) is at least `min_m`.
  auto bound = [&](const Eigen::Vector2d& direction, double min_m) {
    window_in_enu.push_back(
        {Eigen::Vector3d(direction.x(), direction.y(), 0.0), direction.dot(camera_xy) + min_m});
  };
  const Eigen::Vector2d ahead = (enu_from_camera.rotation * Eigen::Vector3d::UnitZ()).head<2>();
  if (ahead.norm() > 1e-3) {
    const Eigen::Vector2d forward = ahead.normalized();
    const Eigen::Vector2d left(-forward.y(), forward.x());
    bound(forward, kNearestGround_m);
    bound(-forward, -options_.max_range_m);
    bound(left, -query_radius_m);
    bound(-left, -query_radius_m);
  } else {
    // Looking straight down or up: a square around the camera.
    for (const Eigen::Vector2d& axis : {Eigen::Vector2d(1.0, 0.0), Eigen::Vector2d(0.0, 1.0)}) {
      bound(axis, -query_radius_m);
      bound(-axis, -query_radius_m);
    }
  }
  std::vector<ClipPlane> window_in_camera;
  for (const ClipPlane& plane : window_in_enu) {
    window_in_camera.push_back({pose.camera_from_enu_rotation * plane.normal,
                                plane.offset - plane.normal.dot(pose.camera_in_enu)});
  }
  std::vector<BoundaryId> boundary_ids = world_->BoundariesNear(camera_xy, query_radius_m);
  std::sort(boundary_ids.begin(), boundary_ids.end());
  // A ring that stays beyond the query radius either misses the view or encloses all of
  // it (the outer ring of a town seen from its middle). The latter flips the parity of
  // every pixel, so it is drawn too; leaving it out would swap road and blocks.
  const size_t num_near = boundary_ids.size();
  for (const Boundary& boundary : world_->boundaries()) {
    if (!boundary.closed || boundary.points_in_enu.size() < 3) continue;
    if (std::binary_search(boundary_ids.begin(), boundary_ids.begin() + num_near, boundary.id)) continue;
    if (!boundary_boxes_[boundary.id.value].contains(camera_xy)) continue;
    if (RingContainsXy(boundary.points_in_enu, camera_xy)) boundary_ids.push_back(boundary.id);
  }
  std::sort(boundary_ids.begin(), boundary_ids.end());
  // The few edges of each (possibly long) ring that may need densifying, sorted as the rings.
  const std::vector<World::BoundarySegment> near_segments =
      world_->BoundarySegmentsNear(camera_xy, options_.densify_radius_m);
  auto next_segment = near_segments.begin();
  std::vector<int> candidate_edges;
  std::vector<Ring2> drivable_rings_px;
  for (BoundaryId id : boundary_ids) {
    const Boundary& boundary = world_->boundary(id);
    if (!boundary.closed) continue;
    candidate_edges.clear();
    while (next_segment != near_segments.end() && next_segment->boundary < id) ++next_segment;
    for (; next_segment != near_segments.end() && next_segment->boundary == id; ++next_segment) {
      candidate_edges.push_back(next_segment->index);
    }
    const Ring3 dense = DensifyOnGround(boundary.points_in_enu, RingKind::kBoundary,
                                        static_cast<uint32_t>(id.value), camera_xy,
                                        &candidate_edges);
    const Ring3 local = ClipToGroundWindow(dense, window_in_enu);
    if (local.empty()) continue;
    Ring2 ring_px = ProjectRing(to_camera(local), /*far_clip=*/false, rng, window_in_camera);
    if (!ring_px.empty()) drivable_rings_px.push_back(std::move(ring_px));
  }
  image.num_boundary_rings = static_cast<int>(drivable_rings_px.size());
  FillRingsEvenOdd(drivable_rings_px, static_cast<uint8_t>(LabelClass::kDrivable), &image.labels);

  // Markings, class by class.
  std::vector<MarkingId> marking_ids = world_->MarkingsNear(camera_xy, query_radius_m);
  std::sort(marking_ids.begin(), marking_ids.end());
  std::bernoulli_distribution missed(options_.miss_probability);
  for (EdgeClass edge_class : kMarkingPaintOrder) {
    const uint8_t value = static_cast<uint8_t>(LabelClassOf(edge_class));
    for (MarkingId id : marking_ids) {
      const Marking& marking = world_->marking(id);
      if (marking.edge_class != edge_class) continue;
      const Ring3 dense = DensifyOnGround(marking.outline_in_enu, RingKind::kMarking,
                                          static_cast<uint32_t>(id.value), camera_xy,
                                          /*candidate_edges=*/nullptr);
      Ring2 ring_px = ProjectRing(to_camera(dense), /*far_clip=*/true, rng, {});
      if (ring_px.empty()) continue;
      if (options_.miss_probability > 0.0 && missed(rng)) {
        ++image.num_markings_missed;
        continue;
      }
      FillRingsEvenOdd({ring_px}, value, &image.labels);
      ++image.num_markings_drawn;
    }
  }

  DrawFalseBlobs(rng, &image);
  for (const CarBox& car : other_cars) DrawCar(pose, car, rng, &image);
  return image;
}

void LabelRenderer::DrawCar(const Pose& pose,
                            const CarBox& car,
                            std::mt19937_64& rng,
                            LabelImage* image) const {
  const Eigen::Matrix3d enu_from_car =
      Eigen::AngleAxisd(car.yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::Vector3d half_size_m = 0.5 * car.size_m;
  // Corner k has box coordinates (+-l/2, +-w/2, +-h/2) with bit 0, 1, 2 of k setting the
  // sign of x, y, z.
  std::array<Eigen::Vector3d, 8> corners_in_camera;
  double min_depth_m = std::numeric_limits<double>::infinity();
  double max_depth_m = -std::numeric_limits<double>::infinity();
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d corner_in_car((k & 1) ? half_size_m.x() : -half_size_m.x(),
                                        (k & 2) ? half_size_m.y() : -half_size_m.y(),
                                        (k & 4) ? half_size_m.z() : -half_size_m.z());
    corners_in_camera[k] = pose.ToCamera(car.center_in_enu + enu_from_car * corner_in_car);
    min_depth_m = std::min(min_depth_m, corners_in_camera[k].z());
    max_depth_m = std::max(max_depth_m, corners_in_camera[k].z());
  }
  if (max_depth_m < options_.near_plane_m || min_depth_m > options_.max_range_m) return;

  // Faces as corner indices, counterclockwise seen from outside, with their axis and side.
  struct Face {
    std::array<int, 4> corners;
    int axis;
    double sign;
  };
  static constexpr std::array<Face, 6> kFaces = {{
      {{1, 3, 7, 5}, 0, 1.0},
      {{0, 4, 6, 2}, 0, -1.0},
      {{2, 6, 7, 3}, 1, 1.0},
      {{0, 1, 5, 4}, 1, -1.0},
      {{4, 5, 7, 6}, 2, 1.0},
      {{0, 2, 3, 1}, 2, -1.0},
  }};
  const Eigen::Vector3d camera_in_car = enu_from_car.transpose() * (pose.camera_in_enu - car.center_in_enu);
  bool drawn = false;
  for (const Face& face : kFaces) {
    // The union of the faces that look at the camera is the box's silhouette.
    if (face.sign * camera_in_car[face.axis] <= half_size_m[face.axis]) continue;
    Ring3 face_in_camera;
    for (int k : face.corners) face_in_camera.push_back(corners_in_camera[k]);
    Ring2 face_px = ProjectRing(face_in_camera, /*far_clip=*/false, rng, {});
    if (face_px.empty()) continue;
    FillRingsEvenOdd({face_px}, static_cast<uint8_t>(LabelClass::kVehicle), &image->labels);
    drawn = true;
  }
  if (drawn) ++image->num_cars_drawn;
}

void LabelRenderer::DrawFalseBlobs(std::mt19937_64& rng, LabelImage* image) const {
  if (options_.false_blobs_per_image <= 0.0) return;
  std::poisson_distribution<int> count(options_.false_blobs_per_image);
  std::uniform_int_distribution<int> col(0, camera_.width_px() - 1);
  std::uniform_int_distribution<int> row(0, camera_.height_px() - 1);
  std::uniform_real_distribution<double> radius_px(options_.false_blob_min_radius_px,
                                                   options_.false_blob_max_radius_px);
  std::uniform_real_distribution<double> angle_deg(0.0, 180.0);
  std::uniform_int_distribution<size_t> blob_class(0, kFalseBlobClasses.size() - 1);
  constexpr int kPlacementAttempts = 20;
  const int blobs = count(rng);
  for (int b = 0; b < blobs; ++b) {
    // Blobs sit on the road, where a network would mistake stains or glare for paint.
    for (int attempt = 0; attempt < kPlacementAttempts; ++attempt) {
      const cv::Point center(col(rng), row(rng));
      if (image->labels.at<uint8_t>(center) != static_cast<uint8_t>(LabelClass::kDrivable)) continue;
      const double a_px = radius_px(rng);
      const double b_px = radius_px(rng);
      const cv::Size axes(std::max(1, static_cast<int>(std::lround(a_px))),
                          std::max(1, static_cast<int>(std::lround(b_px))));
      const LabelClass label = kFalseBlobClasses[blob_class(rng)];
      cv::ellipse(image->labels, center, axes, angle_deg(rng), 0.0, 360.0,
                  cv::Scalar(static_cast<uint8_t>(label)), cv::FILLED);
      ++image->num_false_blobs;
      break;
    }
  }
}

}  // namespace semedge::vehicle_sim
