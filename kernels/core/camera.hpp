// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <array>

#include "kernels/core/math.hpp"
#include "kernels/core/volume.hpp"

namespace cutaway {

enum class Projection : std::uint8_t { Perspective, Orthographic };

// A camera in patient space (LPS, mm). It may sit inside the volume.
struct Camera {
  Projection projection = Projection::Perspective;
  Vec3d position{0, -500, 0};
  Vec3d focal_point{0, 0, 0};
  Vec3d view_up{0, 0, 1};
  double fov_y_deg = 30;        // perspective: full vertical angle, in (0, 170]
  double parallel_scale = 100;  // orthographic: half the view's height in mm, > 0
  double near_clip = 0;         // mm in front of the camera along the view direction, >= 0
};

// Throws InvalidArgument for a degenerate or non-finite camera.
void validate(const Camera& c);

// An orbit about the volume's centre: azimuth 0, elevation 0 looks at the patient's front
// (camera anterior, head up). Positive azimuth swings the camera toward the patient's left,
// positive elevation toward the head. The distance (perspective) or the scale (orthographic) is
// the smallest that shows the whole volume box in a view of the given aspect (width / height).
Camera orbit_camera(const VolumeGeometry& g, double azimuth_deg, double elevation_deg, double aspect,
                    Projection projection = Projection::Perspective, double fov_y_deg = 30);
// The same orbit framing any box given by its corners (an exploded view's extent), about the
// box's centre.
Camera orbit_camera(const std::array<Vec3d, 8>& corners, double azimuth_deg, double elevation_deg, double aspect,
                    Projection projection = Projection::Perspective, double fov_y_deg = 30);

}  // namespace cutaway
