// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include <gtest/gtest.h>

#include <cmath>

#include "kernels/core/camera.hpp"
#include "kernels/core/error.hpp"

namespace cutaway {

namespace {
VolumeGeometry box(std::array<std::int64_t, 3> d, Vec3d s = {1, 1, 1}) {
  VolumeGeometry g;
  g.dims = d;
  g.spacing = s;
  return g;
}
// Normalised screen coordinates of a point (perspective).
void project(const Camera& c, double aspect, const Vec3d& p, double& u, double& v) {
  const Vec3d f = normalize(c.focal_point - c.position), r = normalize(cross(f, c.view_up)), up = cross(r, f);
  const Vec3d q = p - c.position;
  const double ty = std::tan(c.fov_y_deg * M_PI / 360);
  u = dot(q, r) / dot(q, f) / (ty * aspect);
  v = dot(q, up) / dot(q, f) / ty;
}
}  // namespace

TEST(OrbitCamera, ZeroZeroLooksAtThePatientsFrontHeadUp) {
  const VolumeGeometry g = box({100, 120, 80});
  const Camera c = orbit_camera(g, 0, 0, 1.0);
  const Vec3d f = normalize(c.focal_point - c.position);
  EXPECT_NEAR(f.y, 1, 1e-12);  // looking posterior: the camera is anterior (-y in LPS)
  EXPECT_NEAR(c.view_up.z, 1, 1e-12);
  // Patient's left (+x) appears on the right of the screen, as in an anterior view.
  const Vec3d right = cross(f, c.view_up);
  EXPECT_NEAR(right.x, 1, 1e-12);
}

TEST(OrbitCamera, AzimuthAndElevationSwingTowardLeftAndHead) {
  const VolumeGeometry g = box({50, 50, 50});
  const Camera l = orbit_camera(g, 90, 0, 1.0);
  EXPECT_GT(l.position.x - g.center().x, 0);  // from the patient's left
  const Camera s = orbit_camera(g, 0, 90, 1.0);
  EXPECT_GT(s.position.z - g.center().z, 0);  // from above
  EXPECT_NO_THROW(validate(s));
}

TEST(OrbitCamera, FramesTheWholeBoxTightly) {
  const VolumeGeometry g = box({181, 217, 181});
  for (double az : {0.0, 37.0, 90.0, 200.0})
    for (double aspect : {1.0, 16.0 / 9.0, 0.5}) {
      const Camera c = orbit_camera(g, az, 15, aspect);
      double um = 0, vm = 0;
      for (const Vec3d& p : g.corners()) {
        double u, v;
        project(c, aspect, p, u, v);
        um = std::max(um, std::fabs(u));
        vm = std::max(vm, std::fabs(v));
      }
      EXPECT_LE(std::max(um, vm), 1 + 1e-9);
      EXPECT_NEAR(std::max(um, vm), 1, 1e-9);  // at least one corner touches the edge
    }
}

TEST(Camera, ValidationRejectsDegenerateCameras) {
  Camera c;
  EXPECT_NO_THROW(validate(c));
  Camera same = c;
  same.focal_point = same.position;
  EXPECT_THROW(validate(same), InvalidArgument);
  Camera up = c;
  up.view_up = {0, 1, 0};  // parallel to the view direction
  EXPECT_THROW(validate(up), InvalidArgument);
  Camera fov = c;
  fov.fov_y_deg = 0;
  EXPECT_THROW(validate(fov), InvalidArgument);
  Camera nan = c;
  nan.position.x = std::nan("");
  EXPECT_THROW(validate(nan), InvalidArgument);
  Camera ortho = c;
  ortho.projection = Projection::Orthographic;
  ortho.parallel_scale = -1;
  EXPECT_THROW(validate(ortho), InvalidArgument);
}

}  // namespace cutaway
