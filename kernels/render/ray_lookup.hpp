// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// What a sample looks up (kernels/render/raycast.hpp is the whole): the transfer-function tables
// and their integrals, the label and part at a point, the bricks of the skip structure, shading.

#include "kernels/render/ray_basics.hpp"

namespace cutaway {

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
  // Beyond the tables' zero ends (FrameParams::empty_below, empty_above): no extinction, no lookup.
  if (v <= fp.empty_below || v >= fp.empty_above) return LutEntry<R>{R(0), R(0), R(0), R(0)};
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

}  // namespace cutaway
