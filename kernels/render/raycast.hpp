// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The per-ray code every backend runs: the CPU renderer, the CUDA kernels and the reference
// renderer instantiate these templates; only the sampler (how a value is read at a point in index
// space) and the arithmetic type differ. See docs/RENDERING.md for the derivations.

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
    const Vec3<R> d = c.forward + c.right * (u * c.tan_x) + c.up * (v * c.tan_y);
    const R len = length(d);
    r.origin = c.eye;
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
  return t0 <= t1;
}

// 1 - exp(-x) for x >= 0, accurate for tiny x (no cancellation) and exactly 1 for huge x.
template <class R>
CUTAWAY_HD R absorb(R x) {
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
CUTAWAY_HD LutEntry<R> load_lut(const LutEntry<R>* p) {
#if defined(__CUDA_ARCH__)
  if constexpr (sizeof(R) == 4) {
    const float4 v = __ldg(reinterpret_cast<const float4*>(p));
    return {v.x, v.y, v.z, v.w};
  }
#endif
  return *p;
}

// Table lookup with linear interpolation; values outside the table clamp to its ends.
template <class R>
CUTAWAY_HD LutEntry<R> classify(const FrameParams<R>& fp, R v) {
  R u = (v - fp.lut_lo) * fp.lut_scale;
  const R last = R(fp.lut_size - 1);
  u = u < R(0) ? R(0) : (u > last ? last : u);
  int i = int(u);
  i = i < fp.lut_size - 2 ? i : fp.lut_size - 2;
  const R f = u - R(i);
  const LutEntry<R> a = load_lut(fp.lut + i), b = load_lut(fp.lut + i + 1);
  return {a.r + (b.r - a.r) * f, a.g + (b.g - a.g) * f, a.b + (b.b - a.b) * f,
          a.sigma + (b.sigma - a.sigma) * f};
}

template <class R>
CUTAWAY_HD int brick_of(R p, R pmax, int shift, int count) {
  const int i = int(p < R(0) ? R(0) : (p > pmax ? pmax : p));
  const int b = i >> shift;
  return b < count ? b : count - 1;
}

// Distance along the ray at which it leaves brick b of an axis (bricks at the ends extend to
// infinity, since samples beyond the grid clamp into them).
template <class R>
CUTAWAY_HD R brick_exit(R o, R inv_d, R d, int b, int shift, int count) {
  if (d > R(0)) return b == count - 1 ? big<R>() : (R((b + 1) << shift) - o) * inv_d;
  if (d < R(0)) return b == 0 ? big<R>() : (R(b << shift) - o) * inv_d;
  return big<R>();
}

template <class R, class Sampler>
CUTAWAY_HD Vec3<R> shade(const FrameParams<R>& fp, const Sampler& s, Vec3<R> p, Vec3<R> c, Vec3<R> dir) {
  const Vec3<R> g{s(Vec3<R>{p.x + R(1), p.y, p.z}) - s(Vec3<R>{p.x - R(1), p.y, p.z}),
                  s(Vec3<R>{p.x, p.y + R(1), p.z}) - s(Vec3<R>{p.x, p.y - R(1), p.z}),
                  s(Vec3<R>{p.x, p.y, p.z + R(1)}) - s(Vec3<R>{p.x, p.y, p.z - R(1)})};
  const Vec3<R> n = fp.gradient_to_patient * g;
  const R len = length(n);
  // A flat neighbourhood has no normal: light it as if it faced the viewer.
  R ndl = R(1);
  if (len > R(1e-12)) {
    ndl = dot(n, dir) / len;
    ndl = ndl < R(0) ? -ndl : ndl;  // two-sided
  }
  using std::pow;
  const R lit = fp.ambient + fp.diffuse * ndl;
  // Headlight: light, view and half vector coincide, so n.h = n.l.
  const R spec = fp.specular > R(0) ? fp.specular * pow(ndl, fp.shininess) : R(0);
  return Vec3<R>{c.x * lit + spec, c.y * lit + spec, c.z * lit + spec};
}

#ifndef CUTAWAY_BATCH
#define CUTAWAY_BATCH 4
#endif
inline constexpr int kBatch = CUTAWAY_BATCH;

// Adds one segment of length `len` classified as `e` to the ray; true once the ray is opaque
// enough to stop.
template <class R, class Sampler>
CUTAWAY_HD bool composite(const FrameParams<R>& fp, const Sampler& sampler, const LutEntry<R>& e, R len, Vec3<R> p,
                          Vec3<R> dir, R& T, R& tau, Vec3<R>& acc) {
  if (!(e.sigma > R(0))) return false;
  const R x = e.sigma * len;
  const R a = absorb(x);
  tau += x;
  Vec3<R> c{e.r, e.g, e.b};
  if (fp.shading) c = shade(fp, sampler, p, c, dir);
  acc = acc + c * (T * a);
  T = T * (R(1) - a);
  return T <= fp.stop_transmittance;
}

// Front-to-back emission-absorption along one ray. The sample grid is global: segment k spans
// [phase + k dt, phase + (k+1) dt] in distance from the ray origin, clipped to where the ray is
// inside the volume box, and is sampled at the midpoint of its clipped part with its clipped
// length, so the integral over any partition of the ray is exact for piecewise-constant media.
template <class R, class Sampler>
CUTAWAY_HD RayResult<R> cast_ray(const FrameParams<R>& fp, const Sampler& sampler, int px, int py) {
  RayResult<R> out{{R(0), R(0), R(0)}, R(0), 0u};
  const Ray<R> ray = make_ray(fp.camera, px, py, fp.width, fp.height);
  const Vec3<R> o = fp.patient_to_index.apply(ray.origin);
  const Vec3<R> d = fp.patient_to_index.apply_vector(ray.dir);
  R t0, t1;
  if (!intersect_box(o, d, Vec3<R>(R(-0.5), R(-0.5), R(-0.5)), fp.box_hi, t0, t1)) return out;
  t0 = t0 > ray.t_min ? t0 : ray.t_min;
  if (!(t0 < t1)) return out;

  using std::ceil;
  using std::floor;
  const R dt = fp.step_mm;
  R phase = R(0);
  if (fp.jitter) {
    const std::uint32_t h = hash32<R>(std::uint32_t(px) * 0x9E3779B1U ^ hash32<R>(std::uint32_t(py) ^ (fp.seed * 0x85EBCA77U)));
    phase = dt * R(h >> 8) * R(1.0 / 16777216.0);
  }
  long long k = (long long)floor((t0 - phase) / dt);
  R sa = t0;

  if (fp.mode != kModeComposite) {
    const bool is_max = fp.mode == kModeMip;
    R extreme = R(0);
    bool any = false;
    for (;; ++k) {
      R sb = phase + R(k + 1) * dt;
      sb = sb < t1 ? sb : t1;
      if (sb > sa) {
        const R v = sampler(o + d * (R(0.5) * (sa + sb)));
        ++out.samples;
        if (!any || (is_max ? v > extreme : v < extreme)) extreme = v;
        any = true;
        sa = sb;
      }
      if (sb >= t1) break;
    }
    if (any) {
      const LutEntry<R> e = classify(fp, extreme);
      const R a = absorb(e.sigma * fp.unit_mm);
      out.color = Vec3<R>{e.r, e.g, e.b} * a;
      out.alpha = a;
    }
    return out;
  }

  // Visit only the segments that overlap the occupied box; they keep their clipping to [t0, t1],
  // so the result is the same as marching the whole box.
  R u0, u1;
  if (!intersect_box(o, d, fp.occupied_lo, fp.occupied_hi, u0, u1)) return out;
  u0 = u0 > t0 ? u0 : t0;
  u1 = u1 < t1 ? u1 : t1;
  if (!(u0 < u1)) return out;
  // Segment j spans [base + j dt, base + (j + 1) dt]; a 32-bit j counts from the first segment
  // visited, so the loop needs no 64-bit arithmetic.
  const R base = phase + R((long long)floor((u0 - phase) / dt)) * dt;
  const R inv_dt = R(1) / dt;
  sa = base > t0 ? base : t0;
  const Vec3<R> inv_d{d.x != R(0) ? R(1) / d.x : R(0), d.y != R(0) ? R(1) / d.y : R(0),
                      d.z != R(0) ? R(1) / d.z : R(0)};
  R brick_end = -big<R>();
  R T = R(1);
  // Optical depth alongside T: the final opacity is 1 - exp(-tau), which keeps full relative
  // precision for nearly transparent rays where 1 - T cancels.
  R tau = R(0);
  Vec3<R> acc{R(0), R(0), R(0)};
  for (int j = 0;; ++j) {
    R sb = base + R(j + 1) * dt;
    sb = sb < t1 ? sb : t1;
    if (sb > sa) {
      const R tm = R(0.5) * (sa + sb);
      const Vec3<R> p = o + d * tm;
      if (fp.occupancy && tm >= brick_end) {
        const int bx = brick_of(p.x, fp.index_max.x, fp.brick_shift, fp.bricks_x);
        const int by = brick_of(p.y, fp.index_max.y, fp.brick_shift, fp.bricks_y);
        const int bz = brick_of(p.z, fp.index_max.z, fp.brick_shift, fp.bricks_z);
        R ex = brick_exit(o.x, inv_d.x, d.x, bx, fp.brick_shift, fp.bricks_x);
        const R ey = brick_exit(o.y, inv_d.y, d.y, by, fp.brick_shift, fp.bricks_y);
        const R ez = brick_exit(o.z, inv_d.z, d.z, bz, fp.brick_shift, fp.bricks_z);
        ex = ey < ex ? ey : ex;
        ex = ez < ex ? ez : ex;
        brick_end = ex;
        if (!fp.occupancy[bx + fp.bricks_x * (by + fp.bricks_y * bz)]) {
          // Every segment whose midpoint lies before the exit samples this empty brick: skip
          // them all. The first segment at or past the exit has j >= (exit - base)/dt - 1/2.
          if (brick_end >= u1) break;
          int jn = int(ceil((brick_end - base) * inv_dt - R(0.5)));
          if (jn <= j) jn = j + 1;
          j = jn - 1;  // the loop's ++j lands on jn
          const R next = base + R(jn) * dt;
          sa = next > t0 ? next : t0;
          if (sa >= u1) break;
          continue;
        }
      }
      // Where the next kBatch whole segments all lie in this occupied brick, fetch their samples
      // before compositing any: independent fetches in flight hide the memory latency that one
      // dependent fetch per iteration would expose.
      const R bj = base + R(j) * dt;
      if (bj >= t0 && base + (R(j + kBatch) - R(0.5)) * dt < brick_end && base + R(j + kBatch) * dt <= u1) {
        R v[kBatch];
#if defined(__CUDA_ARCH__)
#pragma unroll
#endif
        for (int i = 0; i < kBatch; ++i) v[i] = sampler(o + d * (base + (R(j + i) + R(0.5)) * dt));
        bool done = false;
#if defined(__CUDA_ARCH__)
#pragma unroll
#endif
        for (int i = 0; i < kBatch; ++i) {
          if (!done) {
            ++out.samples;
            done = composite(fp, sampler, classify(fp, v[i]), dt, o + d * (base + (R(j + i) + R(0.5)) * dt), ray.dir,
                             T, tau, acc);
          }
        }
        if (done) break;
        j += kBatch - 1;  // the loop's ++j moves past the batch
        sa = base + R(j + 1) * dt;
        if (sa >= u1) break;
        continue;
      }
      const R v = sampler(p);
      ++out.samples;
      if (composite(fp, sampler, classify(fp, v), sb - sa, p, ray.dir, T, tau, acc)) break;
      sa = sb;
    }
    if (sb >= u1) break;
  }
  out.color = acc;
  out.alpha = absorb(tau);
  return out;
}

// Final pixel: the ray's colour over the background, clamped to [0, 1].
template <class R>
CUTAWAY_HD Vec3<R> over_background(const RayResult<R>& r, Vec3<R> bg) {
  Vec3<R> c = r.color + bg * (R(1) - r.alpha);
  c.x = clamp(c.x, R(0), R(1));
  c.y = clamp(c.y, R(0), R(1));
  c.z = clamp(c.z, R(0), R(1));
  return c;
}

}  // namespace cutaway
