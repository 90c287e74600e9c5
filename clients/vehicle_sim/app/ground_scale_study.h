// Where the frontend's ground scale goes wrong: the motion between consecutive keyframes that
// GroundMotion registers, on one drive's markings seen three ways, against the true motion.
//
// - true ground: the markings' exact outlines, placed in each vehicle frame from the world
//   (no camera at all): what the registration itself does.
// - plane: the same outlines projected into the image exactly and from there onto the plane
//   under the car (GroundMotion::Project): what taking the road for that plane does. A
//   marking z below the plane looks nearer by z / h of its distance (h the camera's height),
//   in both keyframes alike, so that the motion comes out short by z / h: 0.07 % per mm at
//   1.4 m. The crown of a two-way road puts the far lane's markings several centimetres
//   below it; vertical curvature bends the ground away from it farther ahead.
// - extracted: label images rendered without noise (LabelRenderer::ExactOptions) through the
//   recorder's contour extractor, onto the plane: what the rendering and the extraction add.
//
// The three are compared on the keyframe pairs that all three registered.
//
// Example:
//   absl::StatusOr<GroundScaleBias> bias =
//       MeasureGroundScaleBias(world, Recorder::Options(), /*drives=*/6, /*length_m=*/1000.0, /*seed=*/1);
//   std::printf("%s\n", bias->BriefReport().c_str());

#pragma once

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "clients/vehicle_sim/app/recorder.h"
#include "clients/vehicle_sim/world/world.h"

namespace semedge::vehicle_sim {

struct GroundScaleBias {
  // Registered motion along the true one, less one, over the pairs: weighted by the
  // registration's forward sigma (as the recorder weights them), and their median.
  struct Source {
    double weighted_mean = 0.0;
    double median = 0.0;
  };
  Source true_ground;
  Source plane;
  Source extracted;
  // Keyframe pairs looked at, and those that all three registered.
  int pairs = 0;
  int common_pairs = 0;

  std::string BriefReport() const;
};

// Drives `drives` routes of `length_m` through the world (options.drive, options.calibration,
// options.contours, options.ground_motion, options.keyframe_spacing_m), the odometry's guess
// 1 % long.
absl::StatusOr<GroundScaleBias> MeasureGroundScaleBias(const World& world, const Recorder::Options& options,
                                                       int drives, double length_m, uint64_t seed);

}  // namespace semedge::vehicle_sim
