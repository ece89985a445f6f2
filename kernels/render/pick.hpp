// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Which part the user points at: the part that makes a pixel opaque.

#include "kernels/core/scene.hpp"

namespace cutaway {

struct Pick {
  int part = -1;          // index into scene.parts, or -1: no part (background, context, no parts)
  double opacity = 0;     // the ray's opacity where the part was found (or in all, for -1)
  Vec3d point{0, 0, 0};   // patient space, where the ray met the part (rest frame of the part)
};

// The part seen at view position (x, y), fractions of the view's width and height from the top
// left corner (the pixel of a scene.width x scene.height frame under them): marching the pixel's
// ray front to back through the moved parts, the part at which the ray's opacity first passes
// one half, or failing that the part that gave the ray the most opacity (when it has any at
// all). Context (voxels of no visible part) is never picked. Throws InvalidArgument for x or y
// outside [0, 1].
Pick pick_part(const Scene& scene, double x, double y);

}  // namespace cutaway
