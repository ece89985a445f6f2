// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors

// The launch instances, one per translation unit: kernels/CMakeLists.txt reads
// CUTAWAY_RAYCAST_INSTANCES below and makes raycast_instance_N.cu for N in [0, that), each
// defining CUTAWAY_RAYCAST_INSTANCE and including this file. Instance 0 is the hardware-filtered
// float kernel; 1-4 the software samplers in float and 5-8 in double (the reference), by the
// volume's scalar type; 9 the hardware-filtered float kernels of unshaded composite frames.

#include <tuple>
#include <type_traits>

#include "kernels/cuda/raycast_kernels.cuh"

#define CUTAWAY_RAYCAST_INSTANCES 10

#if !defined(CUTAWAY_RAYCAST_INSTANCE) || CUTAWAY_RAYCAST_INSTANCE < 0 || CUTAWAY_RAYCAST_INSTANCE >= CUTAWAY_RAYCAST_INSTANCES
#error "CUTAWAY_RAYCAST_INSTANCE must name an instance in [0, CUTAWAY_RAYCAST_INSTANCES)"
#endif

namespace cutaway::gpu {

#if CUTAWAY_RAYCAST_INSTANCE == 0
CUTAWAY_LAUNCH_INSTANCE(float, HwSampler)
#elif CUTAWAY_RAYCAST_INSTANCE == 9
void launch_composite_unshaded(const FrameParams<float>& fp, const HwSampler& s, uchar4* out, float* fout,
                               unsigned long long* samples, cudaStream_t stream) {
  launch_per_pixel<kCompositeUnshaded>(fp, s, out, fout, samples, stream);
}
#else
using InstanceR = std::conditional_t<(CUTAWAY_RAYCAST_INSTANCE <= 4), float, double>;
using InstanceT = std::tuple_element_t<(CUTAWAY_RAYCAST_INSTANCE - 1) % 4, std::tuple<unsigned char, short, unsigned short, float>>;
CUTAWAY_LAUNCH_INSTANCE(InstanceR, SwSampler<InstanceT, InstanceR>)
#endif

}  // namespace cutaway::gpu
