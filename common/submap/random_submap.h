#pragma once

#include <cstdint>
#include <string>

#include "common/submap/submap.h"

namespace semedge::submap {

// Generates valid submaps of realistic size and shape (a smooth curved drive with landmarks,
// observations and contours) from a seed, for codec tests, service tests and benchmarks.
// Geometry is random, not a simulation: use clients/vehicle_sim for meaningful content.
//
//   RandomSubmapOptions options;
//   options.seed = 7;
//   Submap submap = RandomSubmap(options);
struct RandomSubmapOptions {
  uint64_t seed = 1;
  std::string vehicle_id = "vehicle-1";
  std::string session_id = "session-1";
  uint32_t sequence = 0;
  // WGS84 start of the drive.
  double latitude_deg = 47.14;
  double longitude_deg = 9.52;
  double altitude_m = 455.0;
  // Length of the drive, metres.
  double length_m = 300.0;
  // Distance between keyframes, metres.
  double keyframe_spacing_m = 1.5;
  // Mean landmark observations per keyframe.
  int observations_per_keyframe = 40;
  // Contours per keyframe and points per contour.
  int contours_per_keyframe = 6;
  int points_per_contour = 24;
};

Submap RandomSubmap(const RandomSubmapOptions& options);

}  // namespace semedge::submap
