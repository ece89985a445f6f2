// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Host-only declarations of the CUDA backend; no CUDA header is needed to include this.

#include <cstdint>
#include <memory>
#include <string>

#include "kernels/core/image.hpp"
#include "kernels/core/scene.hpp"
#include "kernels/render/renderer.hpp"

namespace cutaway {

// True when the runtime finds a device of compute capability 7.0 or newer; `why` says why not.
bool cuda_device_present(std::string* why);

// A renderer with its own stream. Device copies of volumes are shared process-wide: a volume is
// uploaded once, however many renderers (sessions) show it. `reference` selects the
// double-precision software-trilinear path with the reference quality.
std::unique_ptr<Renderer> make_cuda_renderer(bool reference);

// The reference image as floats, on the GPU (the scene's quality is used as given).
ImageF cuda_render_reference(const Scene& scene);

// cudaMemGetInfo of the current device: bytes in use (by every process) and total.
bool cuda_memory_info(std::uint64_t* used, std::uint64_t* total);

// Device copies made so far in this process (tests check that sharing works).
std::uint64_t cuda_volume_uploads();

// The device JPEG encoder as last made ("nvJPEG, stream-ordered device memory", ...), or why
// there is none.
std::string cuda_jpeg_encoder();

struct TextureRate {
  double samples_per_s = 0;
  double ms = 0;  // median kernel time
  std::uint64_t samples = 0;
  std::string device;
};

// Trilinear u8 3D-texture throughput of this card: 1024 x 1024 threads marching through a volume
// of the given dimensions at half-voxel steps, the access pattern of a ray caster.
TextureRate measure_texture_rate(int nx, int ny, int nz);

}  // namespace cutaway
