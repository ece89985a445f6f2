// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Parts are views of the one resident volume: a region (the half-spaces of every cut from the
// root down, in the volume's rest frame) and a displacement. No part holds voxels.

#include <vector>

#include "kernels/parts/cuts.hpp"

namespace cutaway {

struct Part {
  int id = 0;
  int parent = -1;
  std::vector<int> children;
  Cell region;                 // rest frame, patient space
  ConvexPolyhedron shape;      // the volume box clipped by region
  Vec3d offset{0, 0, 0};       // displacement in mm (the exploded view)
  bool visible = true;
  double opacity = 1;          // multiplies the transfer function's opacity
};

class PartTree {
 public:
  // One root part: the whole volume.
  explicit PartTree(const VolumeGeometry& g);

  // Splits leaf `id` by a partition; children that do not overlap the volume are dropped.
  // Returns the new leaves' ids. Throws InvalidArgument for an unknown or inner part.
  std::vector<int> split(int id, const std::vector<Cell>& cells);

  std::vector<int> leaves() const;
  const Part& part(int id) const;
  Part& part(int id);
  std::size_t size() const { return parts_.size(); }
  // The leaf whose rest-frame region holds x, or -1 outside every leaf.
  int leaf_at(const Vec3d& x) const;

 private:
  std::vector<Part> parts_;
};

}  // namespace cutaway
