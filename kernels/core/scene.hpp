// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "kernels/core/camera.hpp"
#include "kernels/core/halfspace.hpp"
#include "kernels/core/quality.hpp"
#include "kernels/core/transfer_function.hpp"
#include "kernels/core/volume.hpp"

namespace cutaway {

// A part: a view of the scene's one volume, never a copy of voxels. Its region is where it takes
// voxels from at rest (every half-space holds and, when `labels` is not empty, the voxel's label
// is one of them); it is drawn moved rigidly: x -> rotation (x - pivot) + pivot + offset.
struct ScenePart {
  std::string name;
  std::vector<HalfSpace> region;  // patient space, rest frame; at most kMaxPartPlanes
  std::vector<int> labels;        // label values in Scene::labels, each in [1, 65535]
  Vec3d offset{0, 0, 0};          // mm
  Mat3d rotation = Mat3d::identity();
  Vec3d pivot{0, 0, 0};
  bool visible = true;
  double opacity = 1;  // scales the extinction, in [0, 10]
  std::optional<TransferFunction> transfer_function;  // replaces the scene's for this part
  // Replaces its transfer function's colour (RGB in [0, 1]; the opacity stays the table's): a
  // label's colour from its table, say.
  std::optional<Vec3d> color;

  // Where the part is drawn: x -> rotation (x - pivot) + pivot + offset (rest frame to patient).
  Affine<double> motion() const { return {rotation, pivot + offset - rotation * pivot}; }
};

inline constexpr int kMaxParts = 256, kMaxPartPlanes = 32, kMaxTables = 8;
// A rendered image's largest side, pixels (a scene document's size, the tools' --size); a server
// takes at most kMaxViewSide (protocol/messages.hpp) from its clients.
inline constexpr int kMaxImageSide = 16384;
// Parts times cells one stage of a cut may test (kernels/parts/exploded.cpp): 256 slabs, or
// 256 labels, times the 8 cells of 3 planes; 12 planes on the whole volume.
inline constexpr int kMaxCutCandidates = 4096;

// Everything one frame needs, as plain data. The volume is shared, never copied.
struct Scene {
  VolumePtr volume;
  TransferFunction transfer_function;
  Camera camera;
  Quality quality;
  int width = 512, height = 512;  // output pixels, each in [1, 16384]
  Vec3d background{0, 0, 0};
  std::uint32_t frame_index = 0;  // seeds the jitter
  // A progressive still's pass (Quality::passes): pass k > 0 shifts the sample grid along every
  // ray by the fraction pass_phase(k) of a step. 0: unshifted (every other frame, and the still).
  std::uint32_t pass = 0;
  // Parts (none: the whole volume is drawn as one). With parts, only what they cover is drawn,
  // plus the context: every voxel no visible part takes (hidden parts, and with a label map every
  // label no visible part lists, label 0 included), drawn at rest with context_opacity (0 hides
  // it) and context_transfer_function (or the scene's).
  std::vector<ScenePart> parts;
  VolumePtr labels;  // a label map on the volume's grid, or null
  double context_opacity = 0;
  std::optional<TransferFunction> context_transfer_function;
};

// Throws InvalidArgument naming the bad field.
void validate(const Scene& s);

}  // namespace cutaway
