// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The ray-casting kernels and their launch's definition: included by the instance files only
// (raycast_instances.cuh), never by the renderer, which sees raycast_launch.cuh.

#include <algorithm>
#include <cstdlib>
#include <string>
#include <type_traits>

#include "kernels/cuda/raycast_launch.cuh"
#include "kernels/render/raycast.hpp"

namespace cutaway::gpu {

// 8 x 16 pixels per block: each warp is 8 x 4 pixels, squarer than 16 x 2, so its rays are more
// alike in length (8 % faster than 16 x 8 on an H200: docs/PERFORMANCE.md, kernel variants).
#ifndef CUTAWAY_BLOCK_X
#define CUTAWAY_BLOCK_X 8
#define CUTAWAY_BLOCK_Y 16
#endif
constexpr int kBlockX = CUTAWAY_BLOCK_X, kBlockY = CUTAWAY_BLOCK_Y;
// Blocks of 128 threads per SM the float kernels are built for: 6 allows 80 registers (24 warps
// per SM), which the batch of 8 fetches needs without spilling.
#ifndef CUTAWAY_MIN_BLOCKS
#define CUTAWAY_MIN_BLOCKS 6
#endif
constexpr int kMinBlocks = CUTAWAY_MIN_BLOCKS;
// The common frame's kernel (one group, no labels, post-classified, unshaded composite: the
// interactive and standard qualities) fits 64 registers without spilling (ptxas, sm_90): 8 blocks,
// 32 warps per SM (at 80 registers it was no faster on an H100: docs/PERFORMANCE.md).
#ifndef CUTAWAY_MIN_BLOCKS_PLAIN
#define CUTAWAY_MIN_BLOCKS_PLAIN 8
#endif
constexpr int kMinBlocksPlain = CUTAWAY_MIN_BLOCKS_PLAIN;
// The one-group pre-integrated kernel of unshaded frames: 5 blocks, 96 registers without
// spilling (at 6 blocks, 80 registers, it spilled about 100 bytes and was 2-5 % slower on an H100:
// docs/PERFORMANCE.md).
#ifndef CUTAWAY_MIN_BLOCKS_PRE
#define CUTAWAY_MIN_BLOCKS_PRE 5
#endif
constexpr int kMinBlocksPre = CUTAWAY_MIN_BLOCKS_PRE;

// The software samplers need more registers than the hardware path's cap leaves and would spill:
// 4 blocks (at most 128 registers) keeps them resident without spilling.
template <class S>
constexpr int kMinBlocksFor = 4;
template <>
constexpr int kMinBlocksFor<HwSampler> = kMinBlocks;
template <int kCap, bool kLabels, int kVariant, class R, class S>
constexpr int min_blocks() {
  if constexpr (sizeof(R) != 4) return 1;
  else if constexpr (std::is_same_v<S, HwSampler> && kCap == 1 && !kLabels && kVariant == (kPostOnly | kCompositeUnshaded))
    return kMinBlocksPlain;
  else if constexpr (std::is_same_v<S, HwSampler> && kCap == 1 && !kLabels && kVariant == (kPreOnly | kCompositeUnshaded))
    return kMinBlocksPre;
  else return kMinBlocksFor<S>;
}

template <class R>
__device__ void store_pixel(const FrameParams<R>& fp, uchar4* out, float* fout, int x, int y, const RayResult<R>& r) {
  const Vec3<R> c = over_background(r, fp.background);
  const std::size_t i = std::size_t(y) * fp.width + x;
  out[i] = make_uchar4((unsigned char)(c.x * R(255) + R(0.5)), (unsigned char)(c.y * R(255) + R(0.5)),
                       (unsigned char)(c.z * R(255) + R(0.5)), 255);
  if (fout) {
    fout[i * 3] = float(c.x);
    fout[i * 3 + 1] = float(c.y);
    fout[i * 3 + 2] = float(c.z);
  }
}

__device__ inline void add_samples(unsigned long long* samples, unsigned long long n) {
  for (int o = 16; o > 0; o >>= 1) n += __shfl_down_sync(0xffffffffu, n, o);
  // The first lane of each warp (warps are formed from the linear thread index).
  if (((threadIdx.y * blockDim.x + threadIdx.x) & 31) == 0 && n) atomicAdd(samples, n);
}

// One thread per pixel. The transfer-function table is read through the read-only data cache
// (load_lut): copying it into shared memory per block cost more than it saved.
// Float kernels are compiled once per classification (kVariant: kPostOnly or kPreOnly), so that
// pre-integration's registers do not make the post-classified loop spill; the double-precision
// (reference) ones pick at run time. Frames without shading in composite mode (interactive and
// standard) have kernels of their own, kCompositeUnshaded, without shade() and the MIP/MinIP ray.
template <int kCap, bool kLabels, int kVariant, class R, class S>
__global__ void __launch_bounds__(kBlockX * kBlockY, min_blocks<kCap, kLabels, kVariant, R, S>()) raycast_kernel(FrameParams<R> fp, S sampler, uchar4* out,
                                                                    float* fout, unsigned long long* samples) {
  const int x = blockIdx.x * blockDim.x + threadIdx.x, y = blockIdx.y * blockDim.y + threadIdx.y;
  unsigned long long n = 0;
  if (x < fp.width && y < fp.height) {
    const RayResult<R> r = cast_ray<kCap, kLabels, kVariant>(fp, sampler, x, y);
    n = r.samples;
    store_pixel(fp, out, fout, x, y, r);
  }
  add_samples(samples, n);
}

// Persistent threads for composite rays: each lane advances its ray a slice at a time and, once
// the ray is done, takes the next pixel from a global counter, so lanes whose rays end early
// (air, early termination) do not idle while their warp's longest ray finishes. Pixels are
// handed out in 8 x 4 tiles, a warp's worth, to keep neighbouring rays together.
constexpr int kSlice = 8;

template <class S>
__global__ void __launch_bounds__(128, kMinBlocksFor<S> > 4 ? kMinBlocksFor<S> - 2 : kMinBlocksFor<S>) raycast_persistent_kernel(FrameParams<float> fp, S sampler, uchar4* out,
                                                                 unsigned long long* samples, unsigned int* next_pixel,
                                                                 int tiles_x, unsigned int total) {
  const unsigned lane = threadIdx.x & 31;
  RayState<float> st;
  bool live = false, exhausted = false;
  int px = 0, py = 0;
  unsigned long long n = 0;
  for (;;) {
    const bool need = !live && !exhausted;
    const unsigned want = __ballot_sync(0xffffffffu, need);
    if (want) {
      const int leader = __ffs(want) - 1;
      unsigned first = 0;
      if (int(lane) == leader) first = atomicAdd(next_pixel, unsigned(__popc(want)));
      first = __shfl_sync(0xffffffffu, first, leader);
      if (need) {
        const unsigned idx = first + unsigned(__popc(want & ((1u << lane) - 1u)));
        if (idx >= total) {
          exhausted = true;
        } else {
          const unsigned tile = idx >> 5, w = idx & 31u;
          px = int(tile % unsigned(tiles_x)) * 8 + int(w & 7u);
          py = int(tile / unsigned(tiles_x)) * 4 + int(w >> 3);
          if (px < fp.width && py < fp.height) {
            if (init_ray(fp, px, py, st)) live = true;
            else store_pixel(fp, out, static_cast<float*>(nullptr), px, py, finish_ray(st));
          }
        }
      }
    }
    if (__all_sync(0xffffffffu, exhausted && !live)) break;
    if (live && advance_ray<false>(fp, sampler, st, kSlice)) {
      n += st.samples;
      store_pixel(fp, out, static_cast<float*>(nullptr), px, py, finish_ray(st));
      live = false;
    }
  }
  add_samples(samples, n);
}

// CUTAWAY_KERNEL picks the kernels for measurement: unset, one thread per pixel with the
// unshaded composite frames on their own kernels; "general", without those (every frame on the
// kernels that test shading and mode at run time: the baseline they are measured against);
// "persistent", the persistent kernel where it applies.
enum class KernelKind { PerPixel, General, Persistent };

inline KernelKind kernel_kind() {
  static const KernelKind k = [] {
    const char* e = std::getenv("CUTAWAY_KERNEL");
    const std::string v = e ? e : "";
    return v == "persistent" ? KernelKind::Persistent : v == "general" ? KernelKind::General : KernelKind::PerPixel;
  }();
  return k;
}

// One thread per pixel: the kernel of the frame's group capacity, labels and classification, of
// variant kBits (0, or kCompositeUnshaded).
template <int kBits, class R, class S>
void launch_per_pixel(const FrameParams<R>& fp, const S& s, uchar4* out, float* fout, unsigned long long* samples,
                      cudaStream_t stream) {
  const dim3 grid((fp.width + kBlockX - 1) / kBlockX, (fp.height + kBlockY - 1) / kBlockY);
  auto run = [&](auto cap, auto cls) {
    constexpr int kCap = decltype(cap)::value, kVariant = decltype(cls)::value | kBits;
    if (fp.label_count > 0)
      raycast_kernel<kCap, true, kVariant, R, S><<<grid, dim3(kBlockX, kBlockY), 0, stream>>>(fp, s, out, fout, samples);
    else
      raycast_kernel<kCap, false, kVariant, R, S><<<grid, dim3(kBlockX, kBlockY), 0, stream>>>(fp, s, out, fout, samples);
  };
  with_group_capacity(fp.group_count, [&](auto cap) {
    if constexpr (sizeof(R) == 4) {
      if (fp.pre_offset) run(cap, std::integral_constant<int, kPreOnly>{});
      else run(cap, std::integral_constant<int, kPostOnly>{});
    } else {
      run(cap, std::integral_constant<int, kEitherClass>{});
    }
  });
  CUDA_CHECK_LAUNCH();
}

template <class R, class S>
void launch(const FrameParams<R>& fp, const S& s, uchar4* out, float* fout, unsigned long long* samples,
            unsigned int* counter, cudaStream_t stream) {
  if constexpr (sizeof(R) == 4) {
    if (kernel_kind() == KernelKind::Persistent && fp.mode == kModeComposite && !fout && fp.group_count == 1 &&
        fp.label_count == 0) {
      // Enough blocks to fill every SM once; they stay resident until the image is done.
      static const int blocks = [] {
        int dev = 0, sms = 0, per_sm = 0;
        CUDA_CHECK(cudaGetDevice(&dev));
        CUDA_CHECK(cudaDeviceGetAttribute(&sms, cudaDevAttrMultiProcessorCount, dev));
        CUDA_CHECK(cudaOccupancyMaxActiveBlocksPerMultiprocessor(&per_sm, raycast_persistent_kernel<S>, 128, 0));
        return sms * std::max(1, per_sm);
      }();
      const int tiles_x = (fp.width + 7) / 8, tiles_y = (fp.height + 3) / 4;
      CUDA_CHECK(cudaMemsetAsync(counter, 0, sizeof(unsigned int), stream));
      raycast_persistent_kernel<S><<<blocks, 128, 0, stream>>>(fp, s, out, samples, counter, tiles_x,
                                                               unsigned(tiles_x) * unsigned(tiles_y) * 32u);
      CUDA_CHECK_LAUNCH();
      return;
    }
  }
  if constexpr (sizeof(R) == 4 && std::is_same_v<S, HwSampler>) {
    if (kernel_kind() != KernelKind::General && fp.mode == kModeComposite && !fp.shading) {
      launch_composite_unshaded(fp, s, out, fout, samples, stream);
      return;
    }
  }
  launch_per_pixel<0>(fp, s, out, fout, samples, stream);
}

}  // namespace cutaway::gpu

// An explicit instantiation of launch for precision R and sampler type __VA_ARGS__ (inside
// namespace cutaway::gpu).
#define CUTAWAY_LAUNCH_INSTANCE(R, ...)                                                                      \
  template void launch<R, __VA_ARGS__>(const FrameParams<R>&, const __VA_ARGS__&, uchar4*, float*, unsigned long long*, \
                                       unsigned int*, cudaStream_t);
