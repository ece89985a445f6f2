// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// CUTAWAY_HD marks code that compiles for the host and the device alike. Host-only translation
// units see plain inline functions; nvcc sees __host__ __device__.
#if defined(__CUDACC__)
#define CUTAWAY_HD __host__ __device__ __forceinline__
#else
#define CUTAWAY_HD inline
#endif

// For the small per-sample functions of the ray loop: always inlined on the host too (GCC leaves
// them out of line otherwise, which costs the CPU backend 10-15 %).
#if defined(__CUDACC__)
#define CUTAWAY_HD_HOT CUTAWAY_HD
#elif defined(__GNUC__)
#define CUTAWAY_HD_HOT inline __attribute__((always_inline))
#else
#define CUTAWAY_HD_HOT inline
#endif
