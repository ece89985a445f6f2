// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include "kernels/core/camera.hpp"
#include "kernels/core/quality.hpp"
#include "kernels/core/transfer_function.hpp"
#include "kernels/core/volume.hpp"

namespace cutaway {

// Everything one frame needs, as plain data. The volume is shared, never copied.
struct Scene {
  VolumePtr volume;
  TransferFunction transfer_function;
  Camera camera;
  Quality quality;
  int width = 512, height = 512;  // output pixels, each in [1, 16384]
  Vec3d background{0, 0, 0};
  std::uint32_t frame_index = 0;  // seeds the jitter
};

// Throws InvalidArgument naming the bad field.
void validate(const Scene& s);

}  // namespace cutaway
