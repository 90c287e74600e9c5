#pragma once

#include "absl/status/status.h"
#include "common/submap/codec.h"
#include "semedge/v1/submap.pb.h"

namespace semedge::submap {

// Format version 3 sends what version 2 sends, entropy-coded: the keyframes (with their
// observations), their contours and the landmarks' positions each become one range-coded
// stream for the whole submap, and the descriptors one string of bytes
// (proto/semedge/v1/submap.proto gives the grammar; range_coder.h the coder). The models adapt
// over the submap, so that what a keyframe step, a keypoint residual or a dash usually looks
// like is paid for once; zstd, which sees bytes, gets about 25 % off the same values.
//
// The codec builds a version-2 message and packs it; on decode it unpacks the streams into
// the version-2 fields and reads those as it reads version 2, so that both versions share one
// decoder, its checks and its error messages.
//
//   v1::Submap message = ...;           // version 2's fields, format_version 3 or 4
//   PackStreams(&message);              // keyframes and landmarks now in the streams
//   UnpackStreams(CodecOptions(), &message);  // and back, exactly

// Format version 4 sends the contour points in half pixels (ToProto rounds them so; the
// extractor's outlines run through pixel centres and the midpoints between them, so nothing is
// lost) and codes them anew: a cut end on an image edge or on the row where the contours begin
// sends only its other coordinate, a first point goes from the previous contour's end, a step
// against the direction of the one before. 0.81x version 3's contour bytes on Vaduz drives.
// Version 3's contour stream is read as it was.
inline constexpr int kFirstHalfPixelContourVersion = 4;
// From format version 4 on, keypoints (and the projections their residuals are taken against)
// go in quarter pixels, and the keyframe stream sends the residuals in quarter pixels: the
// keypoints' own noise is about half a pixel, and the residuals cost a quarter less.
inline constexpr int kFirstQuarterPixelKeypointVersion = 4;
// Format version 5 sends keypoints and their residuals in half pixels: rounding adds 0.14 px
// rms to a detector noise of about half a pixel (4 % more spread), and the observations cost
// a quarter less. On the standard scenario the merge registered 7920 keyframe pairs against
// 7925 and the map's relative F1 at 0.1 m stayed 0.811.
inline constexpr int kFirstHalfPixelKeypointVersion = 5;

// Format version 5 sends the keyframes' rotations in steps of 10 microradians (0.15 mm at the
// 15 m the reconstruction lifts to) and codes each keyframe's values against what the decoder
// can predict from the ones before: the odometry first, then the position step as the
// odometry's distance and half its turn in the previous keyframe's frame, scaled by how the
// previous step compared with its odometry; the rotation as the previous one turned by the
// odometry's yaw change; a GPS fix's change as the poses' change since the previous fix, in
// east, north and up. 0.76x version 4's keyframe bytes, without the observations, on Vaduz
// drives. The predictions are computed in double precision from decoded integers, by the same
// code on both sides.
inline constexpr int kFirstPredictedKeyframeVersion = 5;

// Microradians per step of a keyframe's rotation vector in `format_version`.
inline constexpr int KeyframeRotationStepUrad(int format_version) {
  return format_version >= kFirstPredictedKeyframeVersion ? 10 : 1;
}

// Quarter pixels per step of a contour point in `format_version`.
inline constexpr int ContourStepQuarters(int format_version) {
  return format_version >= kFirstHalfPixelContourVersion ? 2 : 1;
}

// Eighths of a pixel per step of a keypoint, and of its residual, in `format_version`.
inline constexpr int KeypointStepEighths(int format_version) {
  if (format_version >= kFirstHalfPixelKeypointVersion) return 4;
  return format_version >= kFirstQuarterPixelKeypointVersion ? 2 : 1;
}

// Moves keyframes[] and landmarks[] of `message` into keyframe_stream, contour_stream,
// landmark_stream and landmark_descriptors. INVALID_ARGUMENT, naming the field, where a value's
// change from one keyframe to the next is beyond what the integer code takes (2^32 - 1: only a
// stamp step of over an hour can be), and in version 4 where a contour point is not on a half
// pixel or lies beyond 2^28 quarter pixels either way.
absl::Status PackStreams(v1::Submap* message);

// The inverse: fills keyframes[] and landmarks[] from the streams and clears these. Exact for
// what ToProto writes; of the messages inside a keyframe, odometry is always present after it
// and observations only where there are some. Fails with INVALID_ARGUMENT starting with the
// field's name (for a stream, then the keyframe, contour or landmark it had reached) on a
// truncated, corrupt or overlong stream, on counts above `options`' limits, on values that do
// not fit their field, or where keyframes[] or landmarks[] are not empty.
absl::Status UnpackStreams(const CodecOptions& options, v1::Submap* message);

}  // namespace semedge::submap
