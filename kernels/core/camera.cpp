// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/core/camera.hpp"

#include <algorithm>
#include <cmath>

#include "kernels/core/error.hpp"

namespace cutaway {

namespace {
bool finite3(const Vec3d& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }
constexpr double kPi = 3.14159265358979323846;
}  // namespace

void validate(const Camera& c) {
  if (!finite3(c.position) || !finite3(c.focal_point) || !finite3(c.view_up))
    throw InvalidArgument("camera: position, focal_point and view_up must be finite");
  const Vec3d f = c.focal_point - c.position;
  const double fl = length(f);
  if (!(fl > 1e-9)) throw InvalidArgument("camera: focal_point must differ from position");
  if (std::fabs(c.position.x) > 1e9 || std::fabs(c.position.y) > 1e9 || std::fabs(c.position.z) > 1e9)
    throw InvalidArgument("camera: position must be within 1e9 mm");
  const double ul = length(c.view_up);
  if (!(ul > 1e-12) || length(cross(f / fl, c.view_up / ul)) < 1e-6)
    throw InvalidArgument("camera: view_up must be non-zero and not parallel to the view direction");
  if (c.projection == Projection::Perspective && !(c.fov_y_deg > 0 && c.fov_y_deg <= 170))
    throw InvalidArgument("camera: fov_y must be in (0, 170] degrees");
  if (c.projection == Projection::Orthographic &&
      !(c.parallel_scale > 0 && c.parallel_scale <= 1e9))
    throw InvalidArgument("camera: parallel_scale must be in (0, 1e9] mm");
  if (!(c.near_clip >= 0 && c.near_clip <= 1e9)) throw InvalidArgument("camera: near_clip must be in [0, 1e9] mm");
}

Camera orbit_camera(const VolumeGeometry& g, double azimuth_deg, double elevation_deg, double aspect,
                    Projection projection, double fov_y_deg) {
  return orbit_camera(g.corners(), azimuth_deg, elevation_deg, aspect, projection, fov_y_deg);
}

Camera orbit_camera(const std::array<Vec3d, 8>& corners, double azimuth_deg, double elevation_deg, double aspect,
                    Projection projection, double fov_y_deg) {
  Vec3d center{0, 0, 0};
  for (const Vec3d& q : corners) center = center + q * 0.125;
  if (!(aspect > 0) || !std::isfinite(aspect)) aspect = 1;
  const double az = azimuth_deg * kPi / 180, el = elevation_deg * kPi / 180;
  // LPS: anterior is -y, the patient's left is +x, superior is +z.
  const Vec3d from_center = normalize(Vec3d{std::sin(az) * std::cos(el), -std::cos(az) * std::cos(el), std::sin(el)});
  const Vec3d forward = -from_center;
  // Keep the head up; at the poles fall back to the posterior direction as "up".
  Vec3d up{0, 0, 1};
  if (length(cross(forward, up)) < 1e-6) up = Vec3d{0, el > 0 ? 1.0 : -1.0, 0};
  const Vec3d right = normalize(cross(forward, up));
  up = cross(right, forward);

  const Vec3d c = center;
  Camera cam;
  cam.projection = projection;
  cam.view_up = up;
  cam.fov_y_deg = fov_y_deg;
  const double ty = std::tan(0.5 * fov_y_deg * kPi / 180), tx = ty * aspect;
  double dist = 0, scale = 0;
  for (const Vec3d& corner : corners) {
    const Vec3d q = corner - c;
    const double u = std::fabs(dot(q, right)), v = std::fabs(dot(q, up)), w = dot(q, forward);
    // Perspective: the corner projects inside when u / (d + w) <= tx and v / (d + w) <= ty.
    dist = std::max({dist, u / tx - w, v / ty - w});
    scale = std::max({scale, v, u / aspect});
  }
  if (projection == Projection::Orthographic) {
    // Far enough that no corner is behind the camera.
    double extent = 0;
    for (const Vec3d& corner : corners) extent = std::max(extent, length(corner - c));
    dist = 2 * extent + 1;
  }
  cam.parallel_scale = std::max(scale, 1e-6);
  cam.position = c + from_center * dist;
  cam.focal_point = c;
  return cam;
}

}  // namespace cutaway
