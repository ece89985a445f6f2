// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <cstdint>
#include <string>

#include "kernels/core/volume.hpp"

namespace cutaway {

struct ReadOptions {
  // Largest voxel buffer a header may ask for; guards against hostile headers and decompression
  // bombs (a .nii.gz of a few KiB can claim terabytes).
  std::uint64_t max_bytes = std::uint64_t(16) << 30;
};

// Reads a volume by its file name: .nii, .nii.gz, .hdr (NIfTI-1/-2), .nrrd, .nhdr, .mha, .mhd,
// .dat (text descriptor of a raw file). Throws VolumeError naming the file and the problem.
// Geometry is converted to LPS patient space.
VolumePtr read_volume(const std::string& path, const ReadOptions& opts = {});

VolumePtr read_nifti(const std::string& path, const ReadOptions& opts = {});
VolumePtr read_nrrd(const std::string& path, const ReadOptions& opts = {});
VolumePtr read_metaimage(const std::string& path, const ReadOptions& opts = {});
VolumePtr read_dat(const std::string& path, const ReadOptions& opts = {});

// A procedural CT phantom of a torso in HU (i16): air, fat, soft tissue, lungs, liver, kidneys,
// a contrast-filled heart and aorta, spine and ribs. 400 mm field of view on every axis, centred
// on the origin, deterministic for a given size.
VolumePtr make_phantom(int nx, int ny, int nz);

}  // namespace cutaway

namespace cutaway {

// Opens a volume named by `spec`: "phantom:N" (N^3) or "phantom:NXxNYxNZ" for the phantom, each
// size in [1, 2048]; anything else is a file path for read_volume.
VolumePtr open_volume(const std::string& spec, const ReadOptions& opts = {});

}  // namespace cutaway
