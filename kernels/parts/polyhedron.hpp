// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Convex polyhedra in patient space: the region of the volume a part covers, as the volume's box
// clipped by the part's half-spaces. Parts use it for their centre, bounds and emptiness; the
// layout uses the centres and radii, the renderer the bounds (each part group's box).

#include <vector>

#include "kernels/core/halfspace.hpp"
#include "kernels/core/math.hpp"
#include "kernels/core/volume.hpp"

namespace cutaway {

// The half-space on the side of `normal` opposite to it through `point`: dot(n, x - p) <= 0.
HalfSpace half_space_below(const Vec3d& point, const Vec3d& normal);

class ConvexPolyhedron {
 public:
  // The box of cells of a volume (its eight corners in patient space).
  static ConvexPolyhedron volume_box(const VolumeGeometry& g);

  // Keeps the part inside h. Cheap; exact up to rounding.
  void clip(const HalfSpace& h);

  bool empty() const { return faces_.empty() || volume() <= 1e-9; }
  double volume() const;         // mm^3
  Vec3d centroid() const;        // of the solid; the origin when empty
  void bounds(Vec3d& lo, Vec3d& hi) const;
  const std::vector<std::vector<Vec3d>>& faces() const { return faces_; }

 private:
  // Each face a convex polygon, counter-clockwise seen from outside.
  std::vector<std::vector<Vec3d>> faces_;
};

}  // namespace cutaway
