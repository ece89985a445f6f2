// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The texture-rate benchmark (the card's trilinear 3D-texture throughput), kept apart from the
// renderer: cutaway-bench prints the ray caster's rate against it.
#include <algorithm>
#include <vector>

#include "kernels/cuda/cuda_renderer.hpp"
#include "kernels/cuda/device_volume.cuh"

namespace cutaway {

namespace {

__global__ void texture_rate_kernel(cudaTextureObject_t tex, int nx, int ny, int nz, int steps, float* sink) {
  const int x = blockIdx.x * blockDim.x + threadIdx.x, y = blockIdx.y * blockDim.y + threadIdx.y;
  // Rays along z, slightly tilted, as a ray caster's neighbouring rays are.
  float px = (x + 0.5f) * nx / 1024.f, py = (y + 0.5f) * ny / 1024.f, pz = 0.25f;
  const float dx = 0.05f, dy = 0.03f, dz = float(nz) / float(steps);
  float sum = 0;
  for (int i = 0; i < steps; ++i) {
    sum += tex3D<float>(tex, px, py, pz);
    px += dx;
    py += dy;
    pz += dz;
  }
  if (sum == -1.f) sink[0] = sum;
}

}  // namespace

TextureRate measure_texture_rate(int nx, int ny, int nz) {
  VolumeGeometry g;
  g.dims = {nx, ny, nz};
  auto data = Volume::allocate(g, ScalarType::U8);
  for (std::int64_t i = 0; i < g.voxel_count(); ++i) data[std::size_t(i)] = std::byte((i * 2654435761u) >> 24);
  auto vol = Volume::create(g, ScalarType::U8, std::move(data), "texture-rate");
  auto dv = gpu::upload(*vol);
  UniqueStream stream = make_stream();
  UniqueEvent a = make_event(), b = make_event();
  auto sink = device_alloc<float>(1);
  const int steps = 2 * nz;
  const dim3 block(16, 8), grid(1024 / 16, 1024 / 8);
  std::vector<float> times;
  for (int rep = 0; rep < 12; ++rep) {
    CUDA_CHECK(cudaEventRecord(a.get(), stream.get()));
    texture_rate_kernel<<<grid, block, 0, stream.get()>>>(dv->linear.get(), nx, ny, nz, steps, sink.get());
    CUDA_CHECK_LAUNCH();
    CUDA_CHECK(cudaEventRecord(b.get(), stream.get()));
    CUDA_CHECK(cudaEventSynchronize(b.get()));
    float ms = 0;
    CUDA_CHECK(cudaEventElapsedTime(&ms, a.get(), b.get()));
    if (rep >= 2) times.push_back(ms);
  }
  std::sort(times.begin(), times.end());
  TextureRate r;
  r.ms = times[times.size() / 2];
  r.samples = std::uint64_t(1024) * 1024 * steps;
  r.samples_per_s = double(r.samples) / (r.ms * 1e-3);
  cudaDeviceProp p{};
  CUDA_CHECK(cudaGetDeviceProperties(&p, 0));
  r.device = p.name;
  return r;
}

}  // namespace cutaway
