// Renders the per-pixel semantic label image that a segmentation network would give
// for one camera frame, by projecting the world's exact geometry (the ground truth).
//
// Layers, each drawn over the previous one: the drivable area (the road surface inside
// the world's boundary rings, holes excluded), the markings by class (lane markings,
// crosswalks, stop lines, arrows), false blobs (noise), and the other cars as the
// filled projection of their visible box faces. Polygon edges are densified along
// GroundHeight() near the camera, clipped against the near plane and the range limit
// in the camera frame (Sutherland-Hodgman), projected and scan converted with the
// pixel-centre rule of polygon_raster.h, so with noise off a pixel is labelled by the
// world surface seen through its centre. The drivable area's rings, which may span the
// whole world and its hills, are first cut to the ground in front of the camera (vertical
// planes, the joins of the cut pieces following the ground), so that no chord through the
// air between distant pieces images across the view.
//
// Nothing farther than Options::max_range_m is drawn (markings: deeper in camera z; the
// drivable area: farther ahead, horizontally): the drivable area and markings that reach
// beyond it end along the image line of that range, which is not a world boundary.
// Consumers of contours should ignore points farther than the range. The painter's order
// ignores the ground hiding itself behind a crest.
//
// The ground-following vertices of an edge are computed once and kept: Render() fills that
// cache, so a renderer must not be used by two threads at once (make one per thread).
//
// Example:
//   absl::StatusOr<LabelRenderer> renderer =
//       LabelRenderer::Create(world, calibration, LabelRenderer::Options());
//   std::mt19937_64 rng(seed);
//   LabelImage image = renderer->Render(enu_from_camera, frame_truth.other_cars, rng);
//   // image.labels is CV_8UC1 holding LabelClass values.

#ifndef SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_LABEL_RENDERER_H_
#define SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_LABEL_RENDERER_H_

#include <cstdint>
#include <random>
#include <string>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "clients/vehicle_sim/drive/drive_types.h"
#include "clients/vehicle_sim/sensors/pinhole.h"
#include "clients/vehicle_sim/sensors/polygon_raster.h"
#include "clients/vehicle_sim/world/world.h"
#include "common/geo/rigid3.h"
#include "common/submap/submap.h"

namespace semedge::vehicle_sim {

// Pixel values of a label image.
enum class LabelClass : uint8_t {
  kBackground = 0,
  kDrivable = 1,
  kLaneMarking = 2,
  kCrosswalk = 3,
  kStopLine = 4,
  kArrow = 5,
  kVehicle = 6,
};

// The label of a marking of a world edge class.
LabelClass LabelClassOf(EdgeClass edge_class);

// A rendered frame and what went into it.
struct LabelImage {
  // CV_8UC1, height x width of the calibration, LabelClass values.
  cv::Mat labels;
  int num_boundary_rings = 0;
  int num_markings_drawn = 0;
  // Markings dropped by the miss noise.
  int num_markings_missed = 0;
  int num_false_blobs = 0;
  int num_cars_drawn = 0;

  std::string BriefReport() const;
};

class LabelRenderer {
 public:
  struct Options {
    // Depth of the near clipping plane in the camera frame, m.
    double near_plane_m = 0.1;
    // Largest depth (camera z) drawn, m.
    double max_range_m = 60.0;
    // Largest spacing of the ground-following vertices inserted into polygon edges, m.
    double densify_spacing_m = 0.25;
    // Only edges passing within this horizontal distance of the camera are densified, m.
    // The world's vertices are at most 1 m apart and their chords depart from the ground
    // by millimetres, which beyond about 20 m projects to well under 0.1 px.
    double densify_radius_m = 20.0;

    // Noise; every source at zero gives the exact image.
    // Standard deviation of the displacement of projected boundary vertices, px.
    double jitter_sigma_px = 0.5;
    // Correlation length of that displacement along a boundary, px; neighbouring
    // vertices move together, so regions locally dilate or erode.
    double jitter_correlation_px = 10.0;
    // Probability that a marking polygon is missed entirely.
    double miss_probability = 0.02;
    // Mean number of false marking blobs per image (Poisson), placed on the drivable area.
    double false_blobs_per_image = 1.0;
    // Semi-axes of a false blob are uniform in [min, max], px.
    double false_blob_min_radius_px = 1.5;
    double false_blob_max_radius_px = 6.0;

    absl::Status Validate() const;
  };

  // The options with every noise source off.
  static Options ExactOptions();

  // `world` must outlive the renderer.
  static absl::StatusOr<LabelRenderer> Create(const World& world,
                                              const submap::CameraCalibration& calibration,
                                              const Options& options);

  // The label image seen from `enu_from_camera` (camera frame x right, y down, z forward).
  // Noise draws come from `rng` in a fixed order, so the same rng state gives the same
  // image; with all noise off `rng` is not used.
  LabelImage Render(const geo::Rigid3d& enu_from_camera,
                    const std::vector<CarBox>& other_cars,
                    std::mt19937_64& rng) const;

  const PinholeCamera& camera() const { return camera_; }
  const Options& options() const { return options_; }

 private:
  struct Pose;
  struct ClipPlane;

  LabelRenderer(const World& world, const PinholeCamera& camera, const Options& options);

  // A world ring, for the cache of ground-following vertices.
  enum class RingKind : uint64_t { kBoundary = 0, kMarking = 1 };

  // The ring with ground-following vertices inserted into edges near the camera; `ring_in_enu`
  // is the world's ring `index` of `kind`. Only the edges in `candidate_edges` (sorted; a
  // superset of those within densify_radius_m), or every edge where it is null, are looked at.
  Ring3 DensifyOnGround(const Polyline3& ring_in_enu,
                        RingKind kind,
                        uint32_t index,
                        const Eigen::Vector2d& camera_xy,
                        const std::vector<int>* candidate_edges) const;
  // Clips a drivable-area ring given in the ENU frame to the ground in front of the camera
  // (the half-spaces of `window`, vertical planes), the joins of its pieces following the
  // ground; empty if nothing is left.
  Ring3 ClipToGroundWindow(const Ring3& ring_in_enu, const std::vector<ClipPlane>& window) const;
  // Clips a ring given in the camera frame to [near, max_range] (or [near, inf) when
  // `far_clip` is false), projects it and applies the jitter noise, which leaves the vertices
  // on a clip plane (and on those of `pinned`, in the camera frame) where they are; empty if
  // nothing is left.
  Ring2 ProjectRing(const Ring3& ring_in_camera, bool far_clip, std::mt19937_64& rng,
                    const std::vector<ClipPlane>& pinned) const;
  void DrawCar(const Pose& pose, const CarBox& car, std::mt19937_64& rng, LabelImage* image) const;
  void DrawFalseBlobs(std::mt19937_64& rng, LabelImage* image) const;

  const World* world_;
  PinholeCamera camera_;
  Options options_;
  // Horizontal bounds of each world boundary, grown by a metre: a point outside them lies
  // outside the ring.
  std::vector<Eigen::AlignedBox2d> boundary_boxes_;
  // The inserted vertices of each densified edge, by (kind, ring index, edge index); cleared
  // when it holds kMaxCachedEdges, so that a long drive's memory stays bounded.
  static constexpr size_t kMaxCachedEdges = 1 << 18;
  mutable std::unordered_map<uint64_t, std::vector<Eigen::Vector3d>> ground_vertices_;
};

}  // namespace semedge::vehicle_sim

#endif  // SEMEDGE_CLIENTS_VEHICLE_SIM_SENSORS_LABEL_RENDERER_H_
