// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The device copies of volumes and label maps (one per volume, shared by every renderer), and the
// samplers the kernels read them through. CUDA code: included by the backend's .cu files only.

#include <cstdint>
#include <memory>

#include "kernels/core/derived_cache.hpp"
#include "kernels/core/math.hpp"
#include "kernels/core/volume.hpp"
#include "kernels/cuda/cuda_check.hpp"

namespace cutaway::gpu {

// The one device copy of a volume: a 3D array and two texture objects over it (hardware linear
// filtering, and point sampling for software trilinear).
struct DeviceVolume {
  UniqueCudaArray array;
  UniqueTextureObject linear, point;
  float scale = 1, offset = 0;  // normalised texture value to data value
  ScalarType type = ScalarType::U8;
  Vec3f index_max;
};

// The one device copy of a label map (16-bit labels, the volume's grid).
struct DeviceLabels {
  UniqueDevicePtr<std::uint16_t> voxels;
};

// Copies a volume to the device, uncached (the texture-rate benchmark's own volume).
std::shared_ptr<DeviceVolume> upload(const Volume& v);

// The process's shared copy of a volume, uploaded on first use; `uploaded` tells whether this
// call made it.
std::shared_ptr<DeviceVolume> shared_device_volume(const Volume& v, bool* uploaded);
// Uploads made by shared_device_volume so far in this process.
std::uint64_t volume_uploads();

// The process's shared label-map copies, keyed by the label volume's id.
DerivedCache<DeviceLabels>& device_labels();

struct HwSampler {
  cudaTextureObject_t tex;
  float scale;
  __device__ float operator()(Vec3f p) const {
    return tex3D<float>(tex, p.x + 0.5f, p.y + 0.5f, p.z + 0.5f) * scale;
  }
};

// Software trilinear from point fetches, in R arithmetic (the reference uses double). The clamp
// address mode supplies the edge neighbours.
template <class T, class R>
struct SwSampler {
  cudaTextureObject_t tex;
  Vec3<R> index_max;
  __device__ R fetch(R x, R y, R z) const {
    return R(tex3D<T>(tex, float(x) + 0.5f, float(y) + 0.5f, float(z) + 0.5f));
  }
  __device__ R operator()(Vec3<R> p) const {
    const R x = clamp(p.x, R(0), index_max.x), y = clamp(p.y, R(0), index_max.y),
            z = clamp(p.z, R(0), index_max.z);
    const R i = floor(x), j = floor(y), k = floor(z);
    const R fx = x - i, fy = y - j, fz = z - k;
    const R c000 = fetch(i, j, k), c100 = fetch(i + 1, j, k), c010 = fetch(i, j + 1, k),
            c110 = fetch(i + 1, j + 1, k), c001 = fetch(i, j, k + 1), c101 = fetch(i + 1, j, k + 1),
            c011 = fetch(i, j + 1, k + 1), c111 = fetch(i + 1, j + 1, k + 1);
    const R c00 = c000 + (c100 - c000) * fx, c10 = c010 + (c110 - c010) * fx;
    const R c01 = c001 + (c101 - c001) * fx, c11 = c011 + (c111 - c011) * fx;
    const R c0 = c00 + (c10 - c00) * fy, c1 = c01 + (c11 - c01) * fy;
    return c0 + (c1 - c0) * fz;
  }
};

}  // namespace cutaway::gpu
