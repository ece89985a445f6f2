// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The ray caster's first pieces (kernels/render/raycast.hpp is the whole): rays through pixels,
// the box test, stable opacity (absorb), the jitter hash and the load of a table entry.

#include <cmath>
#include <cstdint>

#include "kernels/core/math.hpp"
#include "kernels/render/frame_params.hpp"

namespace cutaway {

inline constexpr int kModeComposite = 0, kModeMip = 1, kModeMinip = 2;

template <class R>
struct Ray {
  Vec3<R> origin, dir;  // dir is a unit vector in patient space
  R t_min;              // distance along dir where the near clip plane cuts the ray
};

template <class R>
struct RayResult {
  Vec3<R> color;  // premultiplied by alpha
  R alpha;
  std::uint32_t samples;
};

template <class R>
CUTAWAY_HD R big() {
  return R(1e30);
}

// Ray through pixel centre (px, py) of a width x height image; row 0 is the top.
template <class R>
CUTAWAY_HD Ray<R> make_ray(const RayCamera<R>& c, int px, int py, int width, int height) {
  const R u = (R(2) * (R(px) + R(0.5))) / R(width) - R(1);
  const R v = R(1) - (R(2) * (R(py) + R(0.5))) / R(height);
  Ray<R> r;
  if (c.orthographic) {
    r.origin = c.eye + c.right * (u * c.half_w) + c.up * (v * c.half_h);
    r.dir = c.forward;
    r.t_min = c.near_clip;
  } else {
    const Vec3<R> side = c.right * (u * c.tan_x) + c.up * (v * c.tan_y);
    const Vec3<R> d = c.forward + side;
    const R len = length(d);
    r.origin = c.eye + side * c.shift;  // the eye itself while shift is 0
    r.dir = d / len;
    r.t_min = c.near_clip * len;  // the near plane is perpendicular to forward
  }
  return r;
}

// Slab test of o + t d against the index-space box [lo, hi]. Faces count as inside, so a ray
// lying in a face plane hits. Returns false on a miss.
template <class R>
CUTAWAY_HD bool intersect_box(Vec3<R> o, Vec3<R> d, Vec3<R> lo, Vec3<R> hi, R& t0, R& t1) {
  t0 = -big<R>();
  t1 = big<R>();
  for (int a = 0; a < 3; ++a) {
    const R lo_a = lo[a], hi_a = hi[a];
    if (d[a] == R(0)) {
      if (o[a] < lo_a || o[a] > hi_a) return false;
      continue;
    }
    const R inv = R(1) / d[a];
    R ta = (lo_a - o[a]) * inv, tb = (hi_a - o[a]) * inv;
    if (ta > tb) {
      const R s = ta;
      ta = tb;
      tb = s;
    }
    t0 = ta > t0 ? ta : t0;
    t1 = tb < t1 ? tb : t1;
  }
  // A ray no axis bounded (a direction of zeros or NaNs) misses: every march gets a finite span.
  return t0 <= t1 && t1 < big<R>();
}

// 1 - exp(-x) for x >= 0, accurate for tiny x (no cancellation) and exactly 1 for huge x.
template <class R>
CUTAWAY_HD_HOT R absorb(R x) {
  if (sizeof(R) == 4) {
    const R series = x * (R(1) - x * (R(0.5) - x * (R(1) / R(6) - x * (R(1) / R(24)))));
#if defined(__CUDA_ARCH__)
    // Both branches, then a select: no divergence between neighbouring rays.
    const R e = 1.0f - __expf(-float(x));
    return x < R(0.03) ? series : e;
#else
    return x < R(0.03) ? series : R(1) - std::exp(-x);
#endif
  }
  using std::expm1;
  return -expm1(-x);
}

template <class R>
CUTAWAY_HD std::uint32_t hash32(std::uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352dU;
  x ^= x >> 15;
  x *= 0x846ca68bU;
  x ^= x >> 16;
  return x;
}

template <class R>
CUTAWAY_HD_HOT LutEntry<R> load_lut(const LutEntry<R>* p) {
#if defined(__CUDA_ARCH__)
  if constexpr (sizeof(R) == 4) {
    const float4 v = __ldg(reinterpret_cast<const float4*>(p));
    return {v.x, v.y, v.z, v.w};
  }
#endif
  return *p;
}

}  // namespace cutaway
