// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Cuts as partitions of space into convex cells. A part cut by a partition becomes one child per
// cell (parent region ∩ cell); since the cells partition space exactly (a point on a shared plane
// belongs to one cell), the children tile the parent exactly.

#include <vector>

#include "kernels/parts/polyhedron.hpp"

namespace cutaway {

using Cell = std::vector<HalfSpace>;

bool contains(const Cell& c, const Vec3d& x);

// n planes, each given by a point and a normal: the cells of every side combination (2^n,
// n <= 12), the side below each normal first.
std::vector<Cell> cut_by_planes(const std::vector<std::pair<Vec3d, Vec3d>>& planes);

// k slabs of equal thickness along patient axis `axis` (0 = x, 1 = y, 2 = z) over [lo, hi] mm:
// k - 1 parallel planes; the outermost slabs extend to infinity.
std::vector<Cell> cut_slabs(int axis, int k, double lo, double hi);

// A wedge between two planes: {below a and below b}, {below a, above b}, {above a}.
std::vector<Cell> cut_wedge(const std::pair<Vec3d, Vec3d>& a, const std::pair<Vec3d, Vec3d>& b);

// An oriented box (centre, half extents along the columns of `axes`, which are orthonormal):
// the box, then six convex cells that together make its outside.
std::vector<Cell> cut_box(const Vec3d& center, const Vec3d& half, const Mat3d& axes);

// The seed paper's block split, in index space: the block of voxels [start, start + size) and
// the rest, mapped into patient space through the volume's geometry.
std::vector<Cell> cut_block(const VolumeGeometry& g, const std::array<std::int64_t, 3>& start,
                            const std::array<std::int64_t, 3>& size);

}  // namespace cutaway
