// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors

// The launch instances, one per translation unit: kernels/CMakeLists.txt makes
// raycast_instance_N.cu for N in [0, CUTAWAY_RAYCAST_INSTANCES), each defining
// CUTAWAY_RAYCAST_INSTANCE and including this file. Keep the count there equal to the entries here.

#include "kernels/cuda/raycast_kernels.cuh"

#ifndef CUTAWAY_RAYCAST_INSTANCE
#error "CUTAWAY_RAYCAST_INSTANCE must name the instance this file compiles"
#endif

namespace cutaway::gpu {

#if CUTAWAY_RAYCAST_INSTANCE == 0
CUTAWAY_LAUNCH_INSTANCE(float, HwSampler)
#elif CUTAWAY_RAYCAST_INSTANCE == 1
CUTAWAY_LAUNCH_INSTANCE(float, SwSampler<unsigned char, float>)
#elif CUTAWAY_RAYCAST_INSTANCE == 2
CUTAWAY_LAUNCH_INSTANCE(float, SwSampler<short, float>)
#elif CUTAWAY_RAYCAST_INSTANCE == 3
CUTAWAY_LAUNCH_INSTANCE(float, SwSampler<unsigned short, float>)
#elif CUTAWAY_RAYCAST_INSTANCE == 4
CUTAWAY_LAUNCH_INSTANCE(float, SwSampler<float, float>)
#elif CUTAWAY_RAYCAST_INSTANCE == 5
CUTAWAY_LAUNCH_INSTANCE(double, SwSampler<unsigned char, double>)
#elif CUTAWAY_RAYCAST_INSTANCE == 6
CUTAWAY_LAUNCH_INSTANCE(double, SwSampler<short, double>)
#elif CUTAWAY_RAYCAST_INSTANCE == 7
CUTAWAY_LAUNCH_INSTANCE(double, SwSampler<unsigned short, double>)
#elif CUTAWAY_RAYCAST_INSTANCE == 8
CUTAWAY_LAUNCH_INSTANCE(double, SwSampler<float, double>)
#else
#error "no such raycast instance"
#endif

}  // namespace cutaway::gpu
