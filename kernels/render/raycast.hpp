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

// Value v as a table index, clamped to the table (samples outside it take its ends; NaN takes
// entry 0).
template <class R>
CUTAWAY_HD_HOT R table_index(const FrameParams<R>& fp, R v) {
  const R u = (v - fp.lut_lo) * fp.lut_scale;
  const R last = R(fp.lut_size - 1);
  return u > R(0) ? (u < last ? u : last) : R(0);
}

template <class R>
CUTAWAY_HD_HOT LutEntry<R> lerp(const LutEntry<R>& a, const LutEntry<R>& b, R f) {
  return {a.r + (b.r - a.r) * f, a.g + (b.g - a.g) * f, a.b + (b.b - a.b) * f, a.sigma + (b.sigma - a.sigma) * f};
}

// The cell of table index u in [0, lut_size - 1]: its first entry and u's fraction past it. An
// unsigned index, so that a table's address is one multiply-add from its start (a signed one
// cost the GPU's loop a sign extension and a 64-bit add per load: docs/PERFORMANCE.md).
template <class R>
CUTAWAY_HD_HOT unsigned table_cell(const FrameParams<R>& fp, R u, R& f) {
  const unsigned last = unsigned(fp.lut_size - 2);
  unsigned i = unsigned(u);
  i = i < last ? i : last;
  f = u - R(i);
  return i;
}

// Entry at table index u in [0, lut_size - 1] of a table whose entries lie `stride` apart,
// linearly interpolated.
template <class R>
CUTAWAY_HD_HOT LutEntry<R> table_at(const FrameParams<R>& fp, const LutEntry<R>* lut, R u, unsigned stride = 1) {
  R f;
  const LutEntry<R>* p = lut + stride * table_cell(fp, u, f);
  return lerp(load_lut(p), load_lut(p + stride), f);
}

// A table interleaved with its integrals (FrameParams::pre_offset): pair i is entry i, then its
// integrals. The entry and the integrals at index u, from the 4 entries of u's cell read at one
// address.
template <class R>
CUTAWAY_HD_HOT void pair_at(const FrameParams<R>& fp, const LutEntry<R>* pairs, R u, LutEntry<R>& entry,
                            LutEntry<R>& integral) {
  R f;
  const LutEntry<R>* p = pairs + 2 * table_cell(fp, u, f);
  entry = lerp(load_lut(p), load_lut(p + 2), f);
  integral = lerp(load_lut(p + 1), load_lut(p + 3), f);
}
template <class R>
CUTAWAY_HD_HOT LutEntry<R> pair_integral_at(const FrameParams<R>& fp, const LutEntry<R>* pairs, R u) {
  return table_at(fp, pairs + 1, u, 2);
}

// 1 / x where a few units in the last place do (the pre-integrated quotients): on the GPU the
// approximate reciprocal, one instruction. IEEE division there has a slow path for zero, and the
// compiler takes the reciprocal before the select that keeps zero away from it: empty segments
// (half of them) sent nearly every warp down that path, 6 % of the loop's instructions
// (docs/PERFORMANCE.md). x stays within [1e-30, 1e30] where it counts (classify_segment).
template <class R>
CUTAWAY_HD_HOT R quotient_rcp(R x) {
#if defined(__CUDA_ARCH__)
  if constexpr (sizeof(R) == 4) return __fdividef(1.0f, x);
#endif
  return R(1) / x;
}

// Whether the difference d of two integrals, the larger of which is `top`, keeps enough of its
// digits to divide by: 12 of a float's 24 bits (the integrals share the rest).
template <class R>
CUTAWAY_HD_HOT bool keeps_digits(R d, R top) {
  return (d < R(0) ? -d : d) > top * (sizeof(R) == 4 ? R(1.0 / 4096) : R(1e-12));
}

// Table lookup with linear interpolation; values outside the table clamp to its ends. `lut` is
// the first entry of one of the frame's tables.
template <class R>
CUTAWAY_HD_HOT LutEntry<R> classify(const FrameParams<R>& fp, const LutEntry<R>* lut, R v) {
  return table_at(fp, lut, table_index(fp, v));
}

template <class T>
CUTAWAY_HD_HOT T load_ro(const T* p) {
#if defined(__CUDA_ARCH__)
  return __ldg(p);
#else
  return *p;
#endif
}

// The label at index-space point p (nearest voxel, clamped to the grid).
template <class R>
CUTAWAY_HD_HOT int label_at(const FrameParams<R>& fp, Vec3<R> p) {
  const int x = int(clamp(p.x, R(0), fp.index_max.x) + R(0.5));
  const int y = int(clamp(p.y, R(0), fp.index_max.y) + R(0.5));
  const int z = int(clamp(p.z, R(0), fp.index_max.z) + R(0.5));
  const long long nx = (long long)fp.index_max.x + 1, ny = (long long)fp.index_max.y + 1;
  return load_ro(fp.labels + (x + nx * (y + ny * (long long)z)));
}

// The part a sample of group `gi` at index-space point p belongs to, or -1 (the sample lies in
// the group's box but in none of its parts).
template <class R>
CUTAWAY_HD_HOT int part_at(const FrameParams<R>& fp, int gi, int fixed_part, Vec3<R> p) {
  const int l = label_at(fp, p);
  if (l >= fp.label_count) return -1;
  if (fixed_part >= 0) return fp.parts[fixed_part].slot == int(load_ro(fp.label_slot + l)) ? fixed_part : -1;
  const int part = load_ro(fp.label_part + l);
  return part >= 0 && fp.parts[part].group == gi ? part : -1;
}

template <class R>
CUTAWAY_HD_HOT int brick_of(R p, R pmax, int shift, int count) {
  const int i = int(p < R(0) ? R(0) : (p > pmax ? pmax : p));
  const int b = i >> shift;
  return b < count ? b : count - 1;
}

// Distance along the ray at which it leaves brick b of an axis (bricks at the ends extend to
// infinity, since samples beyond the grid clamp into them).
template <class R>
CUTAWAY_HD_HOT R brick_exit(R o, R inv_d, R d, int b, int shift, int count) {
  if (d > R(0)) return b == count - 1 ? big<R>() : (R((b + 1) << shift) - o) * inv_d;
  if (d < R(0)) return b == 0 ? big<R>() : (R(b << shift) - o) * inv_d;
  return big<R>();
}

// Distance along the ray at which it enters brick b of an axis (-big: the brick reaches to
// infinity behind the ray, or the ray runs parallel to the axis' faces).
template <class R>
CUTAWAY_HD_HOT R brick_entry(R o, R inv_d, R d, int b, int shift, int count) {
  if (d > R(0)) return b == 0 ? -big<R>() : (R(b << shift) - o) * inv_d;
  if (d < R(0)) return b == count - 1 ? -big<R>() : (R((b + 1) << shift) - o) * inv_d;
  return -big<R>();
}

template <class R, class Sampler>
CUTAWAY_HD Vec3<R> shade(const FrameParams<R>& fp, const Sampler& s, const Mat3<R>& to_index, Vec3<R> p, Vec3<R> c,
                         Vec3<R> dir) {
  const Vec3<R> g{s(Vec3<R>{p.x + R(1), p.y, p.z}) - s(Vec3<R>{p.x - R(1), p.y, p.z}),
                  s(Vec3<R>{p.x, p.y + R(1), p.z}) - s(Vec3<R>{p.x, p.y - R(1), p.z}),
                  s(Vec3<R>{p.x, p.y, p.z + R(1)}) - s(Vec3<R>{p.x, p.y, p.z - R(1)})};
  // The index-space gradient maps to patient space through the transpose of the group's
  // patient-to-index linear part (a rotated part turns its normals with it).
  const Vec3<R> n = transpose(to_index) * g;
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

// Segments per batch (see advance_ray): 8 fetches in flight per lane.
#ifndef CUTAWAY_BATCH
#define CUTAWAY_BATCH 8
#endif
inline constexpr int kBatch = CUTAWAY_BATCH;


// The state of one composite ray: the span being marched (one group's interval, or part of it)
// and what the ray has gathered so far.
template <class R>
struct RayState {
  Vec3<R> origin, dir;  // patient-space ray (dir a unit vector)
  R t_min;              // near clip
  R phase;              // the global sample grid's phase
  // The span: the group's index-space ray, its reciprocal direction and the distances.
  Vec3<R> o, d, inv_d;
  R t0, t1;        // the span
  R u1;            // end of the part of the span inside the occupied box
  R base, inv_dt;  // segment j spans [base + j dt, base + (j + 1) dt]
  R sa;            // start of the current segment's unvisited part
  R brick_end;     // where the ray leaves the brick last looked up
  // Pre-integration: the value at sa (where have_front), its table index and entries in the
  // table and integral table that front_lut names (null: not looked up yet), kept from the last
  // segment's back: one lookup per segment. On the GPU too since the pre-integrated kernels are
  // compiled apart (kPreOnly): 13 % less time there than looking the front up again (H100,
  // docs/PERFORMANCE.md), and less spill, not more; on the CPU a tenth of the time.
  R vf;
  int have_front;
  const LutEntry<R>* front_lut;
  R front_u;
  LutEntry<R> front_post, front_int;
  int j;
  int group;       // the span's group
  int part;        // its fixed part, or -1: look up per sample
  int labeled;     // samples need a label lookup
  unsigned mask;   // occupancy bits of the group
  const LutEntry<R>* lut;  // the fixed part's table and opacity
  R opacity;
  // Accumulated.
  R T, tau;
  Vec3<R> acc;
  std::uint32_t samples;
};

// Adds one segment of length `len` classified as `e` (extinction already scaled) to the ray;
// true once the ray is opaque enough to stop.
// kShade false: a kernel compiled for unshaded frames (fp.shading false), shade() compiled out.
template <bool kShade, class R, class Sampler>
CUTAWAY_HD_HOT bool composite(const FrameParams<R>& fp, const Sampler& sampler, const LutEntry<R>& e, R len, Vec3<R> p,
                          RayState<R>& s) {
  if (!(e.sigma > R(0))) return false;
  const R x = e.sigma * len;
  const R a = absorb(x);
  s.tau += x;
  Vec3<R> c{e.r, e.g, e.b};
  if constexpr (kShade)
    if (fp.shading) c = shade(fp, sampler, fp.groups[s.group].to_index.linear, p, c, s.dir);
  s.acc = s.acc + c * (s.T * a);
  s.T = s.T * (R(1) - a);
  return s.T <= fp.stop_transmittance;
}

// Optical depth above which a pre-integrated segment takes the colour of its front (below).
inline constexpr double kOpaqueDepth = 2.0;

// Pre-integrated classification of the segment from the ray's front (s.vf) to value vb, the
// value running linearly between (Engel, Kraus and Ertl 2001, in the integral-function form):
// mean extinction (S(ub) - S(ua)) / (ub - ua) and extinction-weighted mean colour
// (K(ub) - K(ua)) / (S(ub) - S(ua)) from the integral table (FrameParams::pre_offset), S and K
// being the integrals of extinction and of colour times extinction over the table's index.
// The difference of two integrals loses the digits they share: where the ends are less than one
// entry apart, or the difference keeps fewer than 12 of the float's 24 bits (a segment in a faint
// range beyond a dense one), the mean of the table at the two ends takes its place, which is the
// exact integral where the table is linear between them and the limit the quotient tends to. A
// segment of one value is that value's entry exactly (uniform media stay exact at any step). The
// back's lookups are kept as the next segment's front: one lookup per table per segment.
//
// An opaque segment (optical depth over kOpaqueDepth) shows the colour of its front, not of its
// whole range: the extinction-weighted mean ignores the attenuation inside the segment, which for
// a step to opacity 1 (CT-Soft-Tissue) colours the surface by how far past it the segment's end
// fell, in rings. There the colour is the mean over the front part of the range that holds the
// first unit of optical depth, found by bisection in the integral table (once per ray: the ray
// ends there); `depth_per_unit` is the segment's length times its opacity multiplier.
// kDeferOpaque: an opaque segment is only reported (*deferred true, the front not moved) for the
// caller to classify again without kDeferOpaque, so that a batch's unrolled segments carry no
// copy of the bisection (half the pre-integrated kernel's code: docs/PERFORMANCE.md).
template <bool kDeferOpaque = false, class R>
CUTAWAY_HD_HOT LutEntry<R> classify_segment(const FrameParams<R>& fp, RayState<R>& s, const LutEntry<R>* lut, R vb,
                                            R depth_per_unit, bool* deferred = nullptr) {
  const LutEntry<R>* pairs = fp.lut + fp.pre_offset + 2 * (lut - fp.lut);
  if (s.front_lut != lut) {
    s.front_u = table_index(fp, s.vf);
    pair_at(fp, pairs, s.front_u, s.front_post, s.front_int);
    s.front_lut = lut;
  }
  const R ua = s.front_u;
  const LutEntry<R> A = s.front_post, Ai = s.front_int;
  const R ub = table_index(fp, vb);
  LutEntry<R> P, I;
  pair_at(fp, pairs, ub, P, I);
  const R du = ub - ua, ds = I.sigma - Ai.sigma;  // ds has du's sign
  // Both estimates, then a select: no branch to mispredict on the CPU, none to diverge on the GPU.
  // One reciprocal: q = 1 / (ds du) gives 1 / ds = du q and 1 / du = ds q (|ds du| stays below
  // 1e30 for any table: extinction is capped at 1e20 per mm, tables have at most 65536 entries;
  // below 1e-30 the segment's extinction is nothing a float image shows, and the mean of its ends
  // is as good).
  const R dsdu = ds * du;
  const bool integral_ok =
      (du >= R(1) || du <= R(-1)) && dsdu > R(1e-30) && keeps_digits(ds, I.sigma > Ai.sigma ? I.sigma : Ai.sigma);
  const R q = quotient_rcp(integral_ok ? dsdu : R(1));
  const R inv_ds = du * q;
  // Where the ends are less than one entry apart their colours are neighbours in the table: the
  // plain mean.
  LutEntry<R> e{integral_ok ? (I.r - Ai.r) * inv_ds : R(0.5) * (A.r + P.r),
                integral_ok ? (I.g - Ai.g) * inv_ds : R(0.5) * (A.g + P.g),
                integral_ok ? (I.b - Ai.b) * inv_ds : R(0.5) * (A.b + P.b),
                integral_ok ? ds * (ds * q) : R(0.5) * (A.sigma + P.sigma)};
  const bool opaque = integral_ok && e.sigma * depth_per_unit > R(kOpaqueDepth);
  if constexpr (kDeferOpaque) {
    if (opaque) {
      *deferred = true;
      return e;
    }
  } else if (opaque) {
    // Optical depth from the front to index u: (S(u) - S(ua)) (depth_per_unit / du).
    const R k = depth_per_unit / du;
    R lo = ua, hi = ub;
    for (int it = 0; it < 8; ++it) {  // to 1/256 of the range: a colour needs no more
      const R mid = R(0.5) * (lo + hi);
      ((pair_integral_at(fp, pairs, mid).sigma - Ai.sigma) * k > R(1) ? hi : lo) = mid;
    }
    const LutEntry<R> at = pair_integral_at(fp, pairs, hi);
    const R d1 = at.sigma - Ai.sigma;
    if (keeps_digits(d1, at.sigma > Ai.sigma ? at.sigma : Ai.sigma)) {
      const R inv = R(1) / d1;
      e.r = (at.r - Ai.r) * inv;
      e.g = (at.g - Ai.g) * inv;
      e.b = (at.b - Ai.b) * inv;
    } else {  // the first unit of depth lies within a hair of the front: its colour
      const LutEntry<R> c = table_at(fp, lut, R(0.5) * (ua + hi));
      e.r = c.r;
      e.g = c.g;
      e.b = c.b;
    }
  }
  s.front_u = ub;
  s.front_post = P;
  s.front_int = I;
  s.vf = vb;
  return e;
}

// Classifies the segment with midpoint p and length len in the span's group: the fixed part's table, or the part
// the label there picks (false: the sample belongs to no part of this group). Post
// classification reads the value v sampled at p; pre-integrated (kPre: fp.pre_offset, never for
// MIP's one value) the ray's front s.vf and v at the segment's end (classify_segment, which
// moves the front to v; with kDeferOpaque an opaque segment returns true with *deferred set and
// e unset, for the caller to classify it again without).
template <bool kLabels, bool kPre, bool kDeferOpaque = false, class R>
CUTAWAY_HD_HOT bool medium(const FrameParams<R>& fp, RayState<R>& s, Vec3<R> p, R v, R len, LutEntry<R>& e,
                           bool* deferred = nullptr) {
  const LutEntry<R>* lut = s.lut;
  R opacity = s.opacity;
  int part = s.part;
  if (kLabels && s.labeled) {
    part = part_at(fp, s.group, s.part, p);
    if (part < 0) {
      s.vf = v;  // the next segment starts here
      s.front_lut = nullptr;
      return false;
    }
    const RenderPart<R>& rp = fp.parts[part];
    lut = fp.lut + rp.lut * fp.lut_size;
    opacity = rp.opacity;
  }
  if constexpr (kPre) {
    e = classify_segment<kDeferOpaque>(fp, s, lut, v, len * opacity, deferred);
    if (kDeferOpaque && *deferred) return true;
  } else {
    e = classify(fp, lut, v);
  }
  e.sigma = e.sigma * opacity;
  // A part's own colour replaces the table's (uniform per frame: no cost where no part has one).
  if (fp.part_colors && part >= 0) {
    const RenderPart<R>& rp = fp.parts[part];
    e.r = e.r + (rp.color.x - e.r) * rp.color_mix;
    e.g = e.g + (rp.color.y - e.g) * rp.color_mix;
    e.b = e.b + (rp.color.z - e.b) * rp.color_mix;
  }
  return true;
}

// The ray through pixel (px, py) in patient space, its near clip and the sample grid's phase.
template <class R>
CUTAWAY_HD void start_ray(const FrameParams<R>& fp, int px, int py, RayState<R>& s) {
  const Ray<R> ray = make_ray(fp.camera, px, py, fp.width, fp.height);
  s.origin = ray.origin;
  s.dir = ray.dir;
  s.t_min = ray.t_min;
  s.phase = fp.step_mm * fp.pass_phase;
  if (fp.jitter) {
    const std::uint32_t h = hash32<R>(std::uint32_t(px) * 0x9E3779B1U ^ hash32<R>(std::uint32_t(py) ^ (fp.seed * 0x85EBCA77U)));
    s.phase += fp.step_mm * R(h >> 8) * R(1.0 / 16777216.0);
  }
  s.T = R(1);
  s.tau = R(0);
  s.acc = Vec3<R>{R(0), R(0), R(0)};
  s.samples = 0;
}

// Where the ray (index space of group g: o + d t) crosses the group's box, after the near clip.
template <class R>
CUTAWAY_HD bool group_box_interval(const FrameParams<R>& fp, const RayState<R>& s, int g, Vec3<R>& o, Vec3<R>& d, R& ta,
                                   R& tb) {
  const RenderGroup<R>& G = fp.groups[g];
  o = G.to_index.apply(s.origin);
  d = G.to_index.apply_vector(s.dir);
  if (!intersect_box(o, d, G.lo, G.hi, ta, tb)) return false;
  ta = ta > s.t_min ? ta : s.t_min;
  return ta < tb;
}

// Narrows [ta, tb] to group g's planes. False on a miss. A ray lying in a strict plane belongs to
// the other side only.
template <class R>
CUTAWAY_HD bool clip_to_planes(const FrameParams<R>& fp, int g, Vec3<R> o, Vec3<R> d, R& ta, R& tb) {
  const RenderGroup<R>& G = fp.groups[g];
  for (int i = 0; i < G.plane_count; ++i) {
    const RenderPlane<R>& P = fp.planes[G.plane_begin + i];
    const R nd = dot(P.n, d), no = dot(P.n, o);
    if (nd == R(0)) {
      if (P.strict ? !(no < P.c) : !(no <= P.c)) return false;
      continue;
    }
    const R t = (P.c - no) / nd;
    if (nd > R(0)) tb = t < tb ? t : tb;
    else ta = t > ta ? t : ta;
  }
  return ta < tb;
}

// Where the ray crosses group g (after the near clip): its box, then each of its planes.
template <class R>
CUTAWAY_HD bool group_interval(const FrameParams<R>& fp, const RayState<R>& s, int g, R& ta, R& tb) {
  Vec3<R> o, d;
  return group_box_interval(fp, s, g, o, d, ta, tb) && clip_to_planes(fp, g, o, d, ta, tb);
}

// Points the span at group g: its index-space ray and its part's table.
template <class R>
CUTAWAY_HD void set_group(const FrameParams<R>& fp, RayState<R>& s, int g) {
  const RenderGroup<R>& G = fp.groups[g];
  s.o = G.to_index.apply(s.origin);
  s.d = G.to_index.apply_vector(s.dir);
  s.group = g;
  s.part = G.part;
  s.labeled = G.labeled;
  s.mask = G.tf_mask;
  if (G.part >= 0) {
    const RenderPart<R>& rp = fp.parts[G.part];
    s.lut = fp.lut + rp.lut * fp.lut_size;
    s.opacity = rp.opacity;
  } else {
    s.lut = fp.lut;
    s.opacity = R(1);
  }
}

// Prepares the march of group g over the distances [a, b] of the ray; false when no segment
// there can contribute (outside the occupied box).
template <class R>
CUTAWAY_HD bool begin_span(const FrameParams<R>& fp, RayState<R>& s, int g, R a, R b) {
  using std::floor;
  set_group(fp, s, g);
  s.t0 = a;
  s.t1 = b;
  const R dt = fp.step_mm;
  // Visit only the segments that overlap the occupied box; they keep their clipping to [a, b],
  // so the result is the same as marching the whole span.
  R u0;
  if (!intersect_box(s.o, s.d, fp.occupied_lo, fp.occupied_hi, u0, s.u1)) return false;
  u0 = u0 > a ? u0 : a;
  s.u1 = s.u1 < b ? s.u1 : b;
  if (!(u0 < s.u1)) return false;
  // A 32-bit j counts from the first segment visited, so the loop needs no 64-bit arithmetic.
  s.base = s.phase + R((long long)floor((u0 - s.phase) / dt)) * dt;
  s.inv_dt = R(1) / dt;
  s.sa = s.base > a ? s.base : a;
  s.inv_d = Vec3<R>{s.d.x != R(0) ? R(1) / s.d.x : R(0), s.d.y != R(0) ? R(1) / s.d.y : R(0),
                    s.d.z != R(0) ? R(1) / s.d.z : R(0)};
  // Without a skip structure the whole box counts as one occupied brick: advance_ray never looks
  // one up.
  s.brick_end = fp.occupancy ? -big<R>() : big<R>();
  s.have_front = 0;
  s.front_lut = nullptr;
  s.j = 0;
  return true;
}

// Where segment s.j + k starts, k > 0: its grid line (the current one, k = 0, starts at s.sa,
// where its unvisited part does).
template <class R>
CUTAWAY_HD_HOT R segment_start(const RayState<R>& s, R dt, int k) {
  return s.base + R(s.j + k) * dt;
}

// Where segment s.j + k ends: its grid line, clipped to the span's end.
template <class R>
CUTAWAY_HD_HOT R segment_end(const RayState<R>& s, R dt, int k) {
  const R b = segment_start(s, dt, k);
  return b < s.t1 ? b : s.t1;
}

// Front-to-back emission-absorption along the span. The sample grid is global: segment k spans
// [phase + k dt, phase + (k+1) dt] in distance from the ray origin, clipped to the span, and is
// sampled at the midpoint of its clipped part with its clipped length, so the integral over any
// partition of the ray (the volume box, parts that touch at a cut) is exact for piecewise-constant
// media: a cut face is neither sampled twice nor skipped.
//
// Each iteration first looks up bricks while the current segment's midpoint has left the brick
// last looked up, skipping every empty one (a lane that skips goes on to sample in the same
// iteration, so the lanes of a GPU warp reach the batch together), then runs one batch: the
// current segment and the next kBatch - 1 that start before the occupied end. A batch does not
// stop at a brick's face: the samples it takes beyond it are the same the march would take there
// (an empty brick's samples classify to zero extinction and change nothing), and full batches
// keep a warp's lanes in step. The batch's fetches are issued before any compositing (independent
// fetches in flight hide memory latency), and every lane runs the same batch code whatever its
// position, with the segments it does not own predicated off.
//
// Runs at most `budget` iterations; true when the span is finished (s.T <= stop_transmittance:
// the whole ray is).
template <bool kLabels, bool kPre, bool kShade, class R, class Sampler>
CUTAWAY_HD bool advance_ray_as(const FrameParams<R>& fp, const Sampler& sampler, RayState<R>& s, int budget) {
  using std::ceil;
  using std::floor;
  const R dt = fp.step_mm;
  // Post classification samples each segment's midpoint; pre-integration (kPre) its end, the end
  // before it being the segment's start (one sample per segment, and one where a span or a run
  // after skipped bricks begins).
  for (int it = 0; it < budget; ++it) {
    R sb = segment_end(s, dt, 1);
    if (!(sb > s.sa)) {  // an empty first segment (it ends where the span starts)
      if (sb >= s.u1) return true;
      ++s.j;
      continue;
    }
    R tm = R(0.5) * (s.sa + sb);
    bool straddle = false;  // pre: the segment runs from an occupied brick into an empty one
    while (tm >= s.brick_end) {  // never without a skip structure (begin_span)
      const Vec3<R> p = s.o + s.d * tm;
      const int bx = brick_of(p.x, fp.index_max.x, fp.brick_shift, fp.bricks_x);
      const int by = brick_of(p.y, fp.index_max.y, fp.brick_shift, fp.bricks_y);
      const int bz = brick_of(p.z, fp.index_max.z, fp.brick_shift, fp.bricks_z);
      R ex = brick_exit(s.o.x, s.inv_d.x, s.d.x, bx, fp.brick_shift, fp.bricks_x);
      const R ey = brick_exit(s.o.y, s.inv_d.y, s.d.y, by, fp.brick_shift, fp.bricks_y);
      const R ez = brick_exit(s.o.z, s.inv_d.z, s.d.z, bz, fp.brick_shift, fp.bricks_z);
      ex = ey < ex ? ey : ex;
      ex = ez < ex ? ez : ex;
      // The segment whose midpoint found the brick belongs to it, even where rounding puts the
      // exit at or before that midpoint.
      s.brick_end = ex > tm ? ex : tm + R(0.5) * dt;
      if (load_ro(fp.occupancy + (bx + fp.bricks_x * (by + fp.bricks_y * bz))) & s.mask) break;
      if constexpr (kPre) {
        // Pre-integration reads a segment's ends, and every point of the ray inside an empty
        // brick has a value its range holds, so the values between the ends of any piece of the
        // ray that stays in empty bricks all classify to zero extinction (the field is
        // continuous): the ray skips from here to the brick's exit, mid-segment if need be (the
        // rest of that segment is then sampled from the exit on; the grid is unchanged). A
        // segment that starts in the brick before is sampled, and this brick looked up again
        // after it.
        R en = brick_entry(s.o.x, s.inv_d.x, s.d.x, bx, fp.brick_shift, fp.bricks_x);
        const R ey0 = brick_entry(s.o.y, s.inv_d.y, s.d.y, by, fp.brick_shift, fp.bricks_y);
        const R ez0 = brick_entry(s.o.z, s.inv_d.z, s.d.z, bz, fp.brick_shift, fp.bricks_z);
        en = ey0 > en ? ey0 : en;
        en = ez0 > en ? ez0 : en;
        if (s.sa < en) {
          s.brick_end = tm;
          straddle = true;
          break;
        }
        if (s.brick_end >= s.u1) return true;
        int jn = int(floor((s.brick_end - s.base) * s.inv_dt));  // the segment the exit falls in
        s.j = jn > s.j ? jn : s.j;
        s.sa = s.brick_end;
        while (!(s.base + R(s.j + 1) * dt > s.sa)) ++s.j;  // rounding: the segment must end past it
      } else {
        // Every segment whose midpoint lies before the exit samples this empty brick: skip them
        // all. The first segment at or past the exit has j >= (exit - base)/dt - 1/2; it starts
        // after the span's start (j >= 1) and before its end, so it is not empty.
        if (s.brick_end >= s.u1) return true;
        int jn = int(ceil((s.brick_end - s.base) * s.inv_dt - R(0.5)));
        if (jn <= s.j) jn = s.j + 1;
        s.j = jn;
        const R next = s.base + R(jn) * dt;
        s.sa = next > s.t0 ? next : s.t0;
      }
      s.have_front = 0;
      s.front_lut = nullptr;
      if (s.sa >= s.u1) return true;
      sb = segment_end(s, dt, 1);
      tm = R(0.5) * (s.sa + sb);
    }
    if (kPre && !s.have_front) {
      s.vf = sampler(s.o + s.d * s.sa);
      s.have_front = 1;
      ++s.samples;
    }
    R v[kBatch], len[kBatch], mid[kBatch];
    bool ok[kBatch];
    R a = s.sa, b = sb;
#if defined(__CUDA_ARCH__)
#pragma unroll
#endif
    for (int i = 0; i < kBatch; ++i) {
      if (i > 0) {
        a = segment_start(s, dt, i);
        b = segment_end(s, dt, i + 1);  // as the next iteration's start: no gap, no overlap
      }
      mid[i] = R(0.5) * (a + b);
      ok[i] = i == 0 || (ok[i - 1] && !straddle && a < s.u1 && b > a);  // after a straddle, only it
      len[i] = b - a;
      v[i] = ok[i] ? sampler(s.o + s.d * (kPre ? b : mid[i])) : R(0);
    }
    int taken = 0;
    bool done = false;
    // Pre-integration: an opaque segment (classify_segment) is held and the batch stops there;
    // it is classified again with its colour's bisection once, after the unrolled loop (its
    // geometry and value recomputed there rather than kept in registers), and the next iteration
    // takes the batch's later segments again (a few times per ray: each such segment leaves at
    // most e^-2 of the light).
    bool held = false;
#if defined(__CUDA_ARCH__)
#pragma unroll
#endif
    for (int i = 0; i < kBatch; ++i) {
      if (ok[i] && !done && !held) {
        ++taken;
        const Vec3<R> q = s.o + s.d * mid[i];
        LutEntry<R> e;
        bool opaque = false;
        if (medium<kLabels, kPre, kPre>(fp, s, q, v[i], len[i], e, &opaque)) {
          if (kPre && opaque) held = true;
          else done = composite<kShade>(fp, sampler, e, len[i], q, s);
        }
      }
    }
    if constexpr (kPre) {
      if (held) {  // the batch's last segment taken
        const R ha = taken == 1 ? s.sa : segment_start(s, dt, taken - 1), hb = segment_end(s, dt, taken);
        const Vec3<R> q = s.o + s.d * (R(0.5) * (ha + hb));
        LutEntry<R> e;
        if (medium<kLabels, true>(fp, s, q, sampler(s.o + s.d * hb), hb - ha, e))
          done = composite<kShade>(fp, sampler, e, hb - ha, q, s);
      }
    }
    s.samples += std::uint32_t(taken);
    if (done) return true;
    s.j += taken;
    s.sa = s.base + R(s.j) * dt;
    if (s.sa >= s.u1 || s.sa >= s.t1) return true;
  }
  return false;
}

// advance_ray_as with the frame's classification: two loops, so that the post-classified one
// (the common case) carries none of pre-integration's registers (a runtime branch inside one
// loop made the GPU kernel spill; docs/PERFORMANCE.md).
// kVariant: kEitherClass (the frame's fp.pre_offset picks at run time), or a GPU kernel compiled
// for one classification only (kPostOnly, kPreOnly), whose registers are then that loop's alone;
// with kCompositeUnshaded added, a kernel for composite frames without shading (interactive, standard):
// shade() and the MIP/MinIP ray are compiled out (the caller guarantees fp.shading false and
// fp.mode kModeComposite).
inline constexpr int kEitherClass = 0, kPostOnly = 1, kPreOnly = 2, kCompositeUnshaded = 4;
constexpr int class_of(int variant) { return variant & 3; }
constexpr bool shades(int variant) { return !(variant & kCompositeUnshaded); }
template <bool kLabels, int kVariant = kEitherClass, class R, class Sampler>
CUTAWAY_HD bool advance_ray(const FrameParams<R>& fp, const Sampler& sampler, RayState<R>& s, int budget) {
  constexpr int kClass = class_of(kVariant);
  constexpr bool kShade = shades(kVariant);
  if constexpr (kClass == kPostOnly) return advance_ray_as<kLabels, false, kShade>(fp, sampler, s, budget);
  else if constexpr (kClass == kPreOnly) return advance_ray_as<kLabels, true, kShade>(fp, sampler, s, budget);
  else
    return fp.pre_offset ? advance_ray_as<kLabels, true, kShade>(fp, sampler, s, budget)
                         : advance_ray_as<kLabels, false, kShade>(fp, sampler, s, budget);
}

// Ray set-up for a frame of one group (the persistent GPU kernel's case): the ray's interval
// through group 0 as the first span. False when the ray has nothing to composite (the result is
// then finish_ray of the initial state: transparent).
template <class R>
CUTAWAY_HD bool init_ray(const FrameParams<R>& fp, int px, int py, RayState<R>& s) {
  start_ray(fp, px, py, s);
  R ta, tb;
  return group_interval(fp, s, 0, ta, tb) && begin_span(fp, s, 0, ta, tb);
}

template <class R>
CUTAWAY_HD RayResult<R> finish_ray(const RayState<R>& s) {
  return {s.acc, absorb(s.tau), s.samples};
}

// Where several groups overlap in space (parts pushed into each other): the media add. Each
// segment of [a, b] samples every active group at its own point; extinctions add and colours
// mix in proportion to extinction. No skipping here: overlaps are rare and short.
template <bool kShade, class R, class Sampler>
CUTAWAY_HD bool march_overlap(const FrameParams<R>& fp, const Sampler& sampler, RayState<R>& s,
                              const short* active, const short* gid, int n_active, R a, R b) {
  using std::floor;
  const R dt = fp.step_mm;
  R sa = a;
  // An integer count from the first segment: a float count stops growing past 2^24 segments.
  const R base = s.phase + floor((a - s.phase) / dt) * dt;
  for (int k = 1;; ++k) {
    R sb = base + R(k) * dt;
    sb = sb < b ? sb : b;
    if (sb > sa) {
      const R tm = R(0.5) * (sa + sb);
      R sigma = R(0);
      Vec3<R> c{R(0), R(0), R(0)};
      for (int i = 0; i < n_active; ++i) {
        set_group(fp, s, gid[active[i]]);
        const Vec3<R> p = s.o + s.d * tm;
        // Pre-integration: the values at the segment's ends in this group's frame (no front is
        // kept across groups).
        const R v = sampler(fp.pre_offset ? s.o + s.d * sb : p);
        if (fp.pre_offset) {
          s.vf = sampler(s.o + s.d * sa);
          s.front_lut = nullptr;
          ++s.samples;
        }
        ++s.samples;
        LutEntry<R> e;
        const bool in = fp.pre_offset ? medium<true, true>(fp, s, p, v, sb - sa, e) : medium<true, false>(fp, s, p, v, sb - sa, e);
        if (!in || !(e.sigma > R(0))) continue;
        Vec3<R> ci{e.r, e.g, e.b};
        if constexpr (kShade)
          if (fp.shading) ci = shade(fp, sampler, fp.groups[s.group].to_index.linear, p, ci, s.dir);
        sigma += e.sigma;
        c = c + ci * e.sigma;
      }
      if (sigma > R(0)) {
        // The colours are already shaded per group.
        const R x = sigma * (sb - sa);
        const R al = absorb(x);
        s.tau += x;
        s.acc = s.acc + c * (s.T * al / sigma);
        s.T = s.T * (R(1) - al);
        if (s.T <= fp.stop_transmittance) return true;
      }
      sa = sb;
    }
    if (sb >= b) return false;
  }
}

// One ray through every group it crosses, front to back. kCap bounds the groups a frame may
// have (the backend picks the instantiation). The intervals are sorted by entry; between
// consecutive entry and exit events the set of groups the ray is inside is fixed: a lone group
// is marched with skipping and termination, several overlapping ones by march_overlap.
template <int kCap, bool kLabels, int kVariant, class R, class Sampler>
CUTAWAY_HD RayResult<R> cast_composite(const FrameParams<R>& fp, const Sampler& sampler, int px, int py) {
  RayState<R> s;
  if constexpr (kCap == 1) {  // one group: no sweep
    if (init_ray(fp, px, py, s)) advance_ray<kLabels, kVariant>(fp, sampler, s, 0x7fffffff);
    return finish_ray(s);
  }
  start_ray(fp, px, py, s);
  R ta[kCap], tb[kCap];
  short gid[kCap];
  int n = 0;
  // Groups that share a transform and box (the parts of one cut at rest, a slab stack) share the
  // index-space ray and its box interval: only their planes are tested per group.
  Vec3<R> o, d;
  R box_a = R(0), box_b = R(0);
  bool box_hit = false;
  for (int g = 0; g < fp.group_count && g < kCap; ++g) {
    if (g == 0 || !fp.groups[g].same_ray) box_hit = group_box_interval(fp, s, g, o, d, box_a, box_b);
    if (!box_hit) continue;
    R a = box_a, b = box_b;
    if (!clip_to_planes(fp, g, o, d, a, b)) continue;
    ta[n] = a;
    tb[n] = b;
    gid[n] = short(g);
    ++n;
  }
  // Sort by entry, ties by group index (deterministic). Cuts list their cells in order, so the
  // hits arrive sorted or reversed (a ray against the cut's direction): reversing first leaves the
  // insertion sort linear in both cases.
  if (n > 1 && ta[0] > ta[n - 1])
    for (int i = 0, k = n - 1; i < k; ++i, --k) {
      const R x = ta[i], y = tb[i];
      const short z = gid[i];
      ta[i] = ta[k], tb[i] = tb[k], gid[i] = gid[k];
      ta[k] = x, tb[k] = y, gid[k] = z;
    }
  for (int i = 1; i < n; ++i) {
    const R x = ta[i], y = tb[i];
    const short z = gid[i];
    int k = i;
    while (k > 0 && (ta[k - 1] > x || (ta[k - 1] == x && gid[k - 1] > z))) {
      ta[k] = ta[k - 1], tb[k] = tb[k - 1], gid[k] = gid[k - 1];
      --k;
    }
    ta[k] = x, tb[k] = y, gid[k] = z;
  }
  short active[kCap];
  int n_active = 0, next = 0;
  R cursor = n > 0 ? ta[0] : R(0);
  while (next < n || n_active > 0) {
    if (n_active == 0 && ta[next] > cursor) cursor = ta[next];
    while (next < n && ta[next] <= cursor) {
      if (tb[next] > cursor) active[n_active++] = short(next);
      ++next;
    }
    if (n_active == 0) continue;
    R end = next < n ? ta[next] : big<R>();
    for (int i = 0; i < n_active; ++i) end = tb[active[i]] < end ? tb[active[i]] : end;
    bool stop;
    if (n_active == 1) {
      // Groups of the same medium that touch (parts at rest on either side of a cut) march as one
      // span: the same samples as the uncut volume, and no restart at the cut.
      int cur = active[0];
      const int m = fp.groups[gid[cur]].medium;
      while (m >= 0 && next < n && tb[cur] == end && ta[next] == end && fp.groups[gid[next]].medium == m &&
             (next + 1 >= n || ta[next + 1] >= tb[next])) {
        cur = next++;
        end = tb[cur];
      }
      active[0] = short(cur);
      stop = begin_span(fp, s, gid[active[0]], cursor, end) && advance_ray<kLabels, kVariant>(fp, sampler, s, 0x7fffffff) &&
             s.T <= fp.stop_transmittance;
    } else {
      stop = march_overlap<shades(kVariant)>(fp, sampler, s, active, gid, n_active, cursor, end);
    }
    if (stop) break;
    cursor = end;
    int kept = 0;
    for (int i = 0; i < n_active; ++i)
      if (tb[active[i]] > cursor) active[kept++] = active[i];
    n_active = kept;
  }
  return finish_ray(s);
}

// MIP and MinIP: the extreme interpolated value over every part the ray crosses, classified once
// with the table of the part it came from; no skipping or termination. MinIP takes the minimum
// between the ray's first and last sample in the body (at or above fp.body_floor, over all
// parts): values below the floor count once a body sample follows them, so the air before and
// after the body never does. A ray that meets no body sample is the minimum over all.
// Different from MIP, its result can then depend on samples after it: the candidates since the
// last body sample wait in `pending`.
template <int kCap, class R, class Sampler>
CUTAWAY_HD RayResult<R> cast_projection_ray(const FrameParams<R>& fp, const Sampler& sampler, int px, int py) {
  using std::floor;
  RayResult<R> out{{R(0), R(0), R(0)}, R(0), 0u};
  RayState<R> s;
  start_ray(fp, px, py, s);
  const R dt = fp.step_mm;
  const bool is_max = fp.mode == kModeMip;
  R extreme = R(0);
  LutEntry<R> best{};
  bool any = false;
  // MinIP: the minimum over everything (the ray without body samples), and the minimum since the
  // last body sample, which counts once another body sample comes.
  R all_min = R(0), pend = R(0);
  LutEntry<R> all_best{}, pend_best{};
  bool any_all = false, any_pend = false, in_body = false;
  for (int g = 0; g < fp.group_count && g < kCap; ++g) {
    R a, b;
    if (!group_interval(fp, s, g, a, b)) continue;
    set_group(fp, s, g);
    R sa = a;
    const R base = s.phase + floor((a - s.phase) / dt) * dt;  // as in march_overlap
    for (int k = 1;; ++k) {
      R sb = base + R(k) * dt;
      sb = sb < b ? sb : b;
      if (sb > sa) {
        const Vec3<R> p = s.o + s.d * (R(0.5) * (sa + sb));
        const R v = sampler(p);
        ++out.samples;
        LutEntry<R> e;
        if (is_max) {
          if ((!any || v > extreme) && medium<true, false>(fp, s, p, v, R(0), e)) {
            extreme = v;
            best = e;
            any = true;
          }
        } else if (medium<true, false>(fp, s, p, v, R(0), e)) {
          if (!any_all || v < all_min) all_min = v, all_best = e, any_all = true;
          if (v >= fp.body_floor) {
            if (any_pend && (!any || pend < extreme)) extreme = pend, best = pend_best, any = true;
            any_pend = false;
            if (!any || v < extreme) extreme = v, best = e, any = true;
            in_body = true;
          } else if (in_body && (!any_pend || v < pend)) {
            pend = v;
            pend_best = e;
            any_pend = true;
          }
        }
        sa = sb;
      }
      if (sb >= b) break;
    }
  }
  if (!is_max && !any && any_all) {  // no body on this ray
    best = all_best;
    any = true;
  }
  if (any) {
    const R a = absorb(best.sigma * fp.unit_mm);
    out.color = Vec3<R>{best.r, best.g, best.b} * a;
    out.alpha = a;
  }
  return out;
}

// kLabels false: the frame has no label map (the label code is compiled out). kVariant: see
// advance_ray.
template <int kCap, bool kLabels = true, int kVariant = kEitherClass, class R, class Sampler>
CUTAWAY_HD RayResult<R> cast_ray(const FrameParams<R>& fp, const Sampler& sampler, int px, int py) {
  if constexpr (shades(kVariant))
    if (fp.mode != kModeComposite) return cast_projection_ray<kCap>(fp, sampler, px, py);
  return cast_composite<kCap, kLabels, kVariant>(fp, sampler, px, py);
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
