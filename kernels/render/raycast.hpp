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

// The ray through pixel (px, py) in index space, the part of it inside the volume box [t0, t1]
// (after the near clip), and the sample grid's phase. False when the ray misses the box.
template <class R>
CUTAWAY_HD bool ray_in_box(const FrameParams<R>& fp, int px, int py, Vec3<R>& o, Vec3<R>& d, Vec3<R>& dir, R& t0,
                           R& t1, R& phase) {
  const Ray<R> ray = make_ray(fp.camera, px, py, fp.width, fp.height);
  o = fp.patient_to_index.apply(ray.origin);
  d = fp.patient_to_index.apply_vector(ray.dir);
  dir = ray.dir;
  phase = R(0);
  if (!intersect_box(o, d, Vec3<R>(R(-0.5), R(-0.5), R(-0.5)), fp.box_hi, t0, t1)) return false;
  t0 = t0 > ray.t_min ? t0 : ray.t_min;
  if (!(t0 < t1)) return false;
  if (fp.jitter) {
    const std::uint32_t h = hash32<R>(std::uint32_t(px) * 0x9E3779B1U ^ hash32<R>(std::uint32_t(py) ^ (fp.seed * 0x85EBCA77U)));
    phase = fp.step_mm * R(h >> 8) * R(1.0 / 16777216.0);
  }
  return true;
}

// The state of one composite ray between calls to advance_ray.
template <class R>
struct RayState {
  Vec3<R> o, d, inv_d;  // index-space origin and direction (t in mm), reciprocal direction
  Vec3<R> dir;          // patient-space unit direction (shading)
  R t0, t1;             // the ray inside the volume box
  R u1;                 // end of the occupied box along the ray
  R base, inv_dt;       // segment j spans [base + j dt, base + (j + 1) dt]
  R sa;                 // start of the current segment's unvisited part
  R brick_end;          // where the ray leaves the brick last looked up
  R T, tau;             // transmittance and optical depth so far
  Vec3<R> acc;          // premultiplied colour so far
  int j;
  std::uint32_t samples;
};

// Front-to-back emission-absorption along one ray. The sample grid is global: segment k spans
// [phase + k dt, phase + (k+1) dt] in distance from the ray origin, clipped to where the ray is
// inside the volume box, and is sampled at the midpoint of its clipped part with its clipped
// length, so the integral over any partition of the ray is exact for piecewise-constant media.
//
// Composite rays run as init_ray, advance_ray until it returns true, finish_ray: the CPU calls
// advance_ray once with no budget; a GPU kernel can advance in slices and give a finished lane a
// new ray. init_ray returns false when the ray has nothing to composite (the result is then
// finish_ray of the initial state: transparent).
template <class R>
CUTAWAY_HD bool init_ray(const FrameParams<R>& fp, int px, int py, RayState<R>& s) {
  using std::floor;
  s.T = R(1);
  s.tau = R(0);
  s.acc = Vec3<R>{R(0), R(0), R(0)};
  s.samples = 0;
  R phase;
  if (!ray_in_box(fp, px, py, s.o, s.d, s.dir, s.t0, s.t1, phase)) return false;
  const R dt = fp.step_mm;
  // Visit only the segments that overlap the occupied box; they keep their clipping to [t0, t1],
  // so the result is the same as marching the whole box.
  R u0;
  if (!intersect_box(s.o, s.d, fp.occupied_lo, fp.occupied_hi, u0, s.u1)) return false;
  u0 = u0 > s.t0 ? u0 : s.t0;
  s.u1 = s.u1 < s.t1 ? s.u1 : s.t1;
  if (!(u0 < s.u1)) return false;
  // A 32-bit j counts from the first segment visited, so the loop needs no 64-bit arithmetic.
  s.base = phase + R((long long)floor((u0 - phase) / dt)) * dt;
  s.inv_dt = R(1) / dt;
  s.sa = s.base > s.t0 ? s.base : s.t0;
  s.inv_d = Vec3<R>{s.d.x != R(0) ? R(1) / s.d.x : R(0), s.d.y != R(0) ? R(1) / s.d.y : R(0),
                    s.d.z != R(0) ? R(1) / s.d.z : R(0)};
  // Without a skip structure the whole box counts as one occupied brick (so batching still applies).
  s.brick_end = fp.occupancy ? -big<R>() : big<R>();
  s.j = 0;
  return true;
}

// Runs at most `budget` loop iterations (a batch, a single sample or a skipped brick each);
// true when the ray is finished.
template <class R, class Sampler>
CUTAWAY_HD bool advance_ray(const FrameParams<R>& fp, const Sampler& sampler, RayState<R>& s, int budget) {
  using std::ceil;
  const R dt = fp.step_mm;
  for (int it = 0; it < budget; ++it, ++s.j) {
    R sb = s.base + R(s.j + 1) * dt;
    sb = sb < s.t1 ? sb : s.t1;
    if (sb > s.sa) {
      const R tm = R(0.5) * (s.sa + sb);
      const Vec3<R> p = s.o + s.d * tm;
      if (fp.occupancy && tm >= s.brick_end) {
        const int bx = brick_of(p.x, fp.index_max.x, fp.brick_shift, fp.bricks_x);
        const int by = brick_of(p.y, fp.index_max.y, fp.brick_shift, fp.bricks_y);
        const int bz = brick_of(p.z, fp.index_max.z, fp.brick_shift, fp.bricks_z);
        R ex = brick_exit(s.o.x, s.inv_d.x, s.d.x, bx, fp.brick_shift, fp.bricks_x);
        const R ey = brick_exit(s.o.y, s.inv_d.y, s.d.y, by, fp.brick_shift, fp.bricks_y);
        const R ez = brick_exit(s.o.z, s.inv_d.z, s.d.z, bz, fp.brick_shift, fp.bricks_z);
        ex = ey < ex ? ey : ex;
        ex = ez < ex ? ez : ex;
        s.brick_end = ex;
        if (!fp.occupancy[bx + fp.bricks_x * (by + fp.bricks_y * bz)]) {
          // Every segment whose midpoint lies before the exit samples this empty brick: skip
          // them all. The first segment at or past the exit has j >= (exit - base)/dt - 1/2.
          if (s.brick_end >= s.u1) return true;
          int jn = int(ceil((s.brick_end - s.base) * s.inv_dt - R(0.5)));
          if (jn <= s.j) jn = s.j + 1;
          s.j = jn - 1;  // the loop's ++j lands on jn
          const R next = s.base + R(jn) * dt;
          s.sa = next > s.t0 ? next : s.t0;
          if (s.sa >= s.u1) return true;
          continue;
        }
      }
      // Where the next kBatch whole segments all lie in this occupied brick, fetch their samples
      // before compositing any: independent fetches in flight hide the memory latency that one
      // dependent fetch per iteration would expose.
      const R bj = s.base + R(s.j) * dt;
      if (bj >= s.t0 && s.base + (R(s.j + kBatch) - R(0.5)) * dt < s.brick_end && s.base + R(s.j + kBatch) * dt <= s.u1) {
        R v[kBatch];
#if defined(__CUDA_ARCH__)
#pragma unroll
#endif
        for (int i = 0; i < kBatch; ++i) v[i] = sampler(s.o + s.d * (s.base + (R(s.j + i) + R(0.5)) * dt));
        bool done = false;
#if defined(__CUDA_ARCH__)
#pragma unroll
#endif
        for (int i = 0; i < kBatch; ++i) {
          if (!done) {
            ++s.samples;
            done = composite(fp, sampler, classify(fp, v[i]), dt, s.o + s.d * (s.base + (R(s.j + i) + R(0.5)) * dt),
                             s.dir, s.T, s.tau, s.acc);
          }
        }
        if (done) return true;
        s.j += kBatch - 1;  // the loop's ++j moves past the batch
        s.sa = s.base + R(s.j + 1) * dt;
        if (s.sa >= s.u1) return true;
        continue;
      }
      const R v = sampler(p);
      ++s.samples;
      if (composite(fp, sampler, classify(fp, v), sb - s.sa, p, s.dir, s.T, s.tau, s.acc)) return true;
      s.sa = sb;
    }
    if (sb >= s.u1) return true;
  }
  return false;
}

template <class R>
CUTAWAY_HD RayResult<R> finish_ray(const RayState<R>& s) {
  return {s.acc, absorb(s.tau), s.samples};
}

// MIP and MinIP: the extreme interpolated value inside the box, classified once; no skipping or
// termination.
template <class R, class Sampler>
CUTAWAY_HD RayResult<R> cast_projection_ray(const FrameParams<R>& fp, const Sampler& sampler, int px, int py) {
  using std::floor;
  RayResult<R> out{{R(0), R(0), R(0)}, R(0), 0u};
  Vec3<R> o, d, dir;
  R t0, t1, phase;
  if (!ray_in_box(fp, px, py, o, d, dir, t0, t1, phase)) return out;
  const R dt = fp.step_mm;
  const R base = phase + R((long long)floor((t0 - phase) / dt)) * dt;
  const bool is_max = fp.mode == kModeMip;
  R extreme = R(0), sa = t0;
  bool any = false;
  for (int j = 0;; ++j) {
    R sb = base + R(j + 1) * dt;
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

template <class R, class Sampler>
CUTAWAY_HD RayResult<R> cast_ray(const FrameParams<R>& fp, const Sampler& sampler, int px, int py) {
  if (fp.mode != kModeComposite) return cast_projection_ray(fp, sampler, px, py);
  RayState<R> s;
  if (init_ray(fp, px, py, s)) advance_ray(fp, sampler, s, 0x7fffffff);
  return finish_ray(s);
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
