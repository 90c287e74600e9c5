#include "services/reconstruct/reconstruct_test_util.h"

#include <algorithm>

#include "clients/vehicle_sim/app/recorder.h"

namespace semedge::reconstruct::testing {

geo::Rigid3d PoseOnPlane(const PlaneScene& scene, const Eigen::Vector2d& xy, bool backwards) {
  const Eigen::Vector3d up = scene.Up();
  Eigen::Vector3d forward(backwards ? -1.0 : 1.0, 0.0, 0.0);
  forward = (forward - forward.dot(up) * up).normalized();
  Eigen::Matrix3d rotation;
  rotation.col(0) = forward;
  rotation.col(1) = up.cross(forward);
  rotation.col(2) = up;
  return geo::Rigid3d(Eigen::Quaterniond(rotation).normalized(), Eigen::Vector3d(xy.x(), xy.y(), scene.Height(xy)));
}

submap::Submap MakeSubmap(const PlaneScene& scene,
                          const std::string& submap_id,
                          const std::vector<Eigen::Vector2d>& positions,
                          double range_m,
                          std::map<merge::KeyframeId, geo::Rigid3d>* poses) {
  submap::Submap submap;
  submap.submap_id = submap_id;
  submap.session_id = submap_id;
  submap.vehicle_id = "v-" + submap_id;
  submap.calibration = vehicle_sim::Recorder::DefaultCalibration();
  const submap::CameraCalibration& calibration = submap.calibration;
  for (size_t k = 0; k < positions.size(); ++k) {
    const geo::Rigid3d tile_from_vehicle = PoseOnPlane(scene, positions[k]);
    (*poses)[merge::KeyframeId{submap_id, static_cast<int>(k)}] = tile_from_vehicle;
    const geo::Rigid3d camera_from_tile = calibration.camera_from_vehicle * tile_from_vehicle.Inverse();
    const Eigen::Vector3d camera_in_tile = camera_from_tile.Inverse().translation;
    submap::Keyframe keyframe;
    keyframe.anchor_from_vehicle = tile_from_vehicle;
    for (const std::vector<Eigen::Vector2d>& rectangle : scene.rectangles) {
      std::vector<Eigen::Vector2d> image;
      bool visible = true;
      for (const Eigen::Vector2d& corner : rectangle) {
        const Eigen::Vector3d point(corner.x(), corner.y(), scene.Height(corner));
        const Eigen::Vector3d in_camera = camera_from_tile * point;
        if ((point - camera_in_tile).head<2>().norm() > range_m || in_camera.z() < 0.5) {
          visible = false;
          break;
        }
        const Eigen::Vector2d px(calibration.fx_px * in_camera.x() / in_camera.z() + calibration.cx_px,
                                 calibration.fy_px * in_camera.y() / in_camera.z() + calibration.cy_px);
        if (px.x() < 1 || px.y() < 1 || px.x() > calibration.width_px - 1 || px.y() > calibration.height_px - 1) {
          visible = false;
          break;
        }
        image.push_back(px);
      }
      if (!visible) continue;
      double area = 0.0;
      for (size_t i = 0; i < image.size(); ++i) {
        const Eigen::Vector2d& a = image[i];
        const Eigen::Vector2d& b = image[(i + 1) % image.size()];
        area += a.x() * b.y() - a.y() * b.x();
      }
      if (area > 0) std::reverse(image.begin(), image.end());
      submap::Contour contour;
      contour.semantic_class = v1::SEMANTIC_CLASS_LANE_MARKING;
      contour.closed = true;
      contour.points_px = image;
      keyframe.contours.push_back(contour);
    }
    submap.keyframes.push_back(std::move(keyframe));
  }
  return submap;
}

}  // namespace semedge::reconstruct::testing
