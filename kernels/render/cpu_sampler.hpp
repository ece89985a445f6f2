// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <cstdint>

#include "kernels/core/math.hpp"

namespace cutaway {

// Software trilinear interpolation of typed voxels at a point in index space. Points outside the
// sample grid clamp to its edge, as CUDA's clamp address mode does.
template <class T, class R>
struct CpuSampler {
  const T* data;
  std::int64_t nx, nxy;
  R mx, my, mz;  // N - 1 per axis

  CUTAWAY_HD_HOT R operator()(Vec3<R> p) const {
    const R x = clamp(p.x, R(0), mx), y = clamp(p.y, R(0), my), z = clamp(p.z, R(0), mz);
    const std::int64_t i = std::int64_t(x), j = std::int64_t(y), k = std::int64_t(z);
    const R fx = x - R(i), fy = y - R(j), fz = z - R(k);
    // At the last sample the neighbour is the sample itself (its weight is then zero or one).
    const std::int64_t sx = R(i) < mx ? 1 : 0, sy = R(j) < my ? nx : 0, sz = R(k) < mz ? nxy : 0;
    const T* b = data + i + j * nx + k * nxy;
    const R c00 = R(b[0]) + (R(b[sx]) - R(b[0])) * fx;
    const R c10 = R(b[sy]) + (R(b[sy + sx]) - R(b[sy])) * fx;
    const R c01 = R(b[sz]) + (R(b[sz + sx]) - R(b[sz])) * fx;
    const R c11 = R(b[sz + sy]) + (R(b[sz + sy + sx]) - R(b[sz + sy])) * fx;
    const R c0 = c00 + (c10 - c00) * fy, c1 = c01 + (c11 - c01) * fy;
    return c0 + (c1 - c0) * fz;
  }
};

}  // namespace cutaway
