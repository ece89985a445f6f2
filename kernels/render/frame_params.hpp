// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <cstdint>

#include "kernels/core/math.hpp"

namespace cutaway {

// One transfer-function table entry: colour and extinction per mm, linearly interpolated.
template <class R>
struct alignas(sizeof(R) * 4) LutEntry {
  R r, g, b, sigma;
};

// The camera reduced to what ray generation needs.
template <class R>
struct RayCamera {
  Vec3<R> eye, forward, right, up;
  R tan_x, tan_y;    // perspective: half-angle tangents
  R half_w, half_h;  // orthographic: half extents in mm
  R near_clip;
  int orthographic;
};

// Everything a ray needs, one plain struct per frame, passed by value to kernels. Pointers are
// host or device memory as the backend requires; none is owned here.
template <class R>
struct FrameParams {
  int width, height;  // the internal image
  RayCamera<R> camera;
  Affine<R> patient_to_index;   // index space: voxel centres at integers
  Mat3<R> gradient_to_patient;  // transpose of patient_to_index.linear
  Vec3<R> box_hi;               // N - 0.5 per axis; the low corner is -0.5
  Vec3<R> index_max;            // N - 1 per axis
  R step_mm;
  R unit_mm;  // the transfer function's unit distance
  int jitter;
  std::uint32_t seed;
  R stop_transmittance;  // 1 - termination opacity; 0 disables termination
  int mode;              // RenderMode
  int shading;
  R ambient, diffuse, specular, shininess;
  // Transfer function table over [lut_lo, lut_lo + (lut_size - 1) / lut_scale].
  const LutEntry<R>* lut;
  int lut_size;
  R lut_lo, lut_scale;
  // Brick occupancy for empty-space skipping; null disables it.
  const std::uint8_t* occupancy;
  int brick_shift;  // bricks are (1 << brick_shift) voxels on a side
  int bricks_x, bricks_y, bricks_z;
  // The index-space box around every occupied brick (bricks on the volume's faces reach to the
  // face): rays visit only the grid segments that overlap it.
  Vec3<R> occupied_lo, occupied_hi;
  Vec3<R> background;
};

}  // namespace cutaway
