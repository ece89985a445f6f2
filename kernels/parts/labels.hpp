// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Label maps: a segmentation aligned with the data (e.g. mricron-data's aal.nii.gz over
// ch2.nii.gz, 116 labels). The partition — which labels occur, where and how much — is built once
// per label map and shared; parts refer to label sets, never to copies of voxels.

#include <cstdint>
#include <memory>
#include <vector>

#include "kernels/core/math.hpp"
#include "kernels/core/volume.hpp"

namespace cutaway {

struct LabelInfo {
  int label = 0;
  std::int64_t voxels = 0;
  std::array<std::int64_t, 3> index_lo{}, index_hi{};  // inclusive voxel index bounds
  Vec3d centroid;                                      // patient space, mm
};

struct LabelPartition {
  std::uint64_t label_volume_id = 0;
  std::vector<LabelInfo> labels;  // every non-zero label present, ascending
  const LabelInfo* find(int label) const;
};

// Built on first use per label volume, then shared. Throws InvalidArgument for a float label map
// with non-integer values or labels outside [0, 65535].
std::shared_ptr<const LabelPartition> label_partition(const Volume& labels);

// The label map as one 16-bit label per voxel (the renderer's lookup grid), built once per label
// volume and shared. Validates as label_partition does.
std::shared_ptr<const std::vector<std::uint16_t>> label_voxels(const Volume& labels);

// A label map can cut a data volume when both have the same dimensions and their geometries agree
// within `tolerance_mm` at every corner. Throws InvalidArgument saying how they differ.
void check_aligned(const VolumeGeometry& data, const VolumeGeometry& labels, double tolerance_mm = 1e-3);

}  // namespace cutaway
