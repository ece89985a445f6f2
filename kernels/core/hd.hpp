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
