// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The ray-casting kernels' launch, declared for the renderer. Each (precision, sampler) pair is
// instantiated in a translation unit of its own (raycast_instances.cuh lists them; CMake makes
// one .cu file per entry), so that a many-core build compiles the kernels in parallel: in one
// file they were the build's critical path.

#include "kernels/cuda/device_volume.cuh"
#include "kernels/render/frame_params.hpp"

namespace cutaway::gpu {

// Launches the kernel the frame needs (per pixel or persistent; ray capacity, labels and
// classification chosen from fp) on `stream`. `fout` (optional) receives the floats; `samples`
// accumulates the samples taken; `counter` is the persistent kernel's pixel counter.
template <class R, class S>
void launch(const FrameParams<R>& fp, const S& s, uchar4* out, float* fout, unsigned long long* samples,
            unsigned int* counter, cudaStream_t stream);

// launch's kernels for unshaded composite frames with the hardware sampler (interactive and
// standard): compiled in a translation unit of their own.
void launch_composite_unshaded(const FrameParams<float>& fp, const HwSampler& s, uchar4* out, float* fout,
                               unsigned long long* samples, cudaStream_t stream);

// The software sampler of the volume's scalar type.
template <class R>
void launch_sw(const FrameParams<R>& fp, const DeviceVolume& dv, uchar4* out, float* fout,
               unsigned long long* samples, unsigned int* counter, cudaStream_t stream) {
  const Vec3<R> m(dv.index_max);
  switch (dv.type) {
    case ScalarType::U8: launch(fp, SwSampler<unsigned char, R>{dv.point.get(), m}, out, fout, samples, counter, stream); break;
    case ScalarType::I16: launch(fp, SwSampler<short, R>{dv.point.get(), m}, out, fout, samples, counter, stream); break;
    case ScalarType::U16: launch(fp, SwSampler<unsigned short, R>{dv.point.get(), m}, out, fout, samples, counter, stream); break;
    case ScalarType::F32: launch(fp, SwSampler<float, R>{dv.point.get(), m}, out, fout, samples, counter, stream); break;
  }
}

}  // namespace cutaway::gpu
