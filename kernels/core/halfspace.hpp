// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include "kernels/core/math.hpp"

namespace cutaway {

// The points x with dot(normal, x) <= offset (or < offset when strict). A half-space and its
// flipped() partition space exactly: a point on the plane belongs to one side only.
struct HalfSpace {
  Vec3d normal;
  double offset;
  bool strict = false;
  bool contains(const Vec3d& x) const {
    const double v = dot(normal, x);
    return strict ? v < offset : v <= offset;
  }
  HalfSpace flipped() const { return {-normal, -offset, !strict}; }
};

}  // namespace cutaway
