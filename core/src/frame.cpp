#include "semmap/core/frame.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace semmap {
namespace {

std::string framePrefix(const Frame& f) { return "frame " + std::to_string(f.sequence); }

bool finite(double v) { return std::isfinite(v); }

}  // namespace

Status FrameLimits::validate() const {
  if (max_image_side <= 0) return Status::InvalidArgument("frame limits: max_image_side must be > 0");
  if (!(rigid_tolerance > 0)) return Status::InvalidArgument("frame limits: rigid_tolerance must be > 0");
  if (max_detections == 0) return Status::InvalidArgument("frame limits: max_detections must be > 0");
  if (max_label_length == 0) return Status::InvalidArgument("frame limits: max_label_length must be > 0");
  if (!(max_camera_distance_m > 0) || !(max_camera_distance_m <= kMaxCoordinateM / 2)) {
    static_assert(kMaxCoordinateM / 2 == 1e6, "the message says 1e6");
    return Status::InvalidArgument("frame limits: max_camera_distance_m must be > 0 and <= 1e6 m (grid cells are int32)");
  }
  return Status::Ok();
}

Status validateFrame(const Frame& frame, const FrameLimits& limits) {
  const std::string at = framePrefix(frame);
  // Robot ids are stored per map and shown in every event: as bounded as labels.
  if (frame.robot_id.size() > limits.max_label_length) {
    return Status::InvalidArgument(at + ": robot_id is longer than " + std::to_string(limits.max_label_length) +
                                   " bytes (mapper.limits.max_label_length)");
  }
  // Objects store when they were first and last seen: a time must be one.
  if (!finite(frame.timestamp_s)) return Status::InvalidArgument(at + ": timestamp_s must be finite seconds");
  const PinholeIntrinsics& k = frame.intrinsics;
  if (k.width <= 0 || k.height <= 0 || k.width > limits.max_image_side || k.height > limits.max_image_side) {
    return Status::InvalidArgument(at + ": intrinsics size " + std::to_string(k.width) + "x" +
                                   std::to_string(k.height) + " is outside 1.." +
                                   std::to_string(limits.max_image_side) + " pixels per side");
  }
  if (!finite(k.fx) || !finite(k.fy) || !finite(k.cx) || !finite(k.cy) || k.fx <= 0 || k.fy <= 0) {
    return Status::InvalidArgument(at + ": intrinsics fx, fy must be finite and > 0, cx, cy finite");
  }

  const Eigen::Matrix4d& T = frame.T_map_camera;
  if (!T.allFinite()) return Status::InvalidArgument(at + ": T_map_camera contains NaN or inf");
  if (std::abs(T(3, 0)) > 0 || std::abs(T(3, 1)) > 0 || std::abs(T(3, 2)) > 0 || std::abs(T(3, 3) - 1.0) > 0) {
    return Status::InvalidArgument(at + ": T_map_camera's last row must be [0 0 0 1]");
  }
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  const double orthogonality_error = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (orthogonality_error > limits.rigid_tolerance || R.determinant() < 0) {
    std::ostringstream m;
    m << at << ": T_map_camera's rotation is not rigid (max |R^T R - I| = " << orthogonality_error
      << ", det = " << R.determinant() << "); send a proper rotation";
    return Status::InvalidArgument(m.str());
  }
  const double camera_distance_m = T.topRightCorner<3, 1>().norm();
  if (camera_distance_m > limits.max_camera_distance_m) {
    std::ostringstream m;
    m << at << ": T_map_camera puts the camera " << camera_distance_m << " m from the map origin, farther than "
      << limits.max_camera_distance_m << " m (mapper.limits.max_camera_distance_m); is the pose in metres and in "
      << "the map frame?";
    return Status::InvalidArgument(m.str());
  }

  const std::size_t pixels = static_cast<std::size_t>(k.width) * static_cast<std::size_t>(k.height);
  const std::string size = std::to_string(k.width) + "x" + std::to_string(k.height);
  std::size_t geometry_size = 0;
  const char* geometry_name = "";
  if (const auto* depth = std::get_if<DepthImage>(&frame.geometry)) {
    geometry_name = "depth image";
    geometry_size = std::visit([](const auto& v) { return v.size(); }, depth->data);
  } else {
    geometry_name = "organized cloud";
    geometry_size = std::get<OrganizedCloud>(frame.geometry).points_camera.size();
  }
  if (geometry_size != pixels) {
    return Status::InvalidArgument(at + ": " + geometry_name + " has " + std::to_string(geometry_size) +
                                   " pixels but intrinsics say " + size + " (" + std::to_string(pixels) + ")");
  }

  if (frame.detections.size() > limits.max_detections) {
    return Status::InvalidArgument(at + ": " + std::to_string(frame.detections.size()) +
                                   " detections exceed the limit of " + std::to_string(limits.max_detections));
  }
  for (std::size_t i = 0; i < frame.detections.size(); ++i) {
    const Detection& d = frame.detections[i];
    const std::string det = at + ": detection " + std::to_string(i);
    if (d.label.empty()) return Status::InvalidArgument(det + ": label is empty");
    if (d.label.size() > limits.max_label_length) {
      return Status::InvalidArgument(det + ": label is longer than " + std::to_string(limits.max_label_length) +
                                     " bytes");
    }
    if (!std::isfinite(d.score) || d.score < 0.0f || d.score > 1.0f) {
      return Status::InvalidArgument(det + " ('" + d.label + "'): score must be in [0, 1]");
    }
    const PixelBox& b = d.box;
    if (!finite(b.u_min) || !finite(b.v_min) || !finite(b.u_max) || !finite(b.v_max)) {
      return Status::InvalidArgument(det + " ('" + d.label + "'): box has NaN or inf coordinates");
    }
    if (b.u_min > b.u_max || b.v_min > b.v_max) {
      return Status::InvalidArgument(det + " ('" + d.label + "'): box min exceeds max");
    }
    // Half a pixel of slack: boxes are often drawn around pixel edges.
    if (b.u_min < -0.5 || b.v_min < -0.5 || b.u_max > k.width - 0.5 || b.v_max > k.height - 0.5) {
      std::ostringstream m;
      m << det << " ('" << d.label << "'): box [" << b.u_min << ", " << b.v_min << ", " << b.u_max << ", " << b.v_max
        << "] is outside the " << size << " image";
      return Status::InvalidArgument(m.str());
    }
    if (!d.mask.empty() && d.mask.size() != pixels) {
      return Status::InvalidArgument(det + " ('" + d.label + "'): mask has " + std::to_string(d.mask.size()) +
                                     " pixels but the image is " + size);
    }
  }
  return Status::Ok();
}

CameraProjection::CameraProjection(const Frame& frame) : k_(frame.intrinsics) {
  const Eigen::Matrix4d T_camera_map = frame.T_map_camera.inverse();
  R_camera_map_ = T_camera_map.topLeftCorner<3, 3>().cast<float>();
  t_camera_map_ = T_camera_map.topRightCorner<3, 1>().cast<float>();
}

DepthView::DepthView(const Frame& frame) : width_(frame.intrinsics.width), height_(frame.intrinsics.height) {
  if (const auto* depth = std::get_if<DepthImage>(&frame.geometry)) {
    if (const auto* mm = std::get_if<std::vector<std::uint16_t>>(&depth->data)) {
      mm_ = mm->data();
    } else {
      m_ = std::get<std::vector<float>>(depth->data).data();
    }
  } else {
    cloud_ = std::get<OrganizedCloud>(frame.geometry).points_camera.data();
  }
}

void DepthView::row(int v, float* out) const {
  if (v < 0 || v >= height_) {  // outside the image: no measurement, as depthAt
    std::fill(out, out + width_, 0.0f);
    return;
  }
  const std::size_t first = static_cast<std::size_t>(v) * static_cast<std::size_t>(width_);
  const auto width = static_cast<std::size_t>(width_);
  if (mm_) {
    for (std::size_t u = 0; u < width; ++u) out[u] = fromMillimetres(mm_[first + u]);
  } else {
    for (std::size_t u = 0; u < width; ++u) out[u] = fromMetres(m_ ? m_[first + u] : cloud_[first + u].z());
  }
}

}  // namespace semmap
