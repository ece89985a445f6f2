// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// A ray's spans (kernels/render/raycast.hpp is the whole): its start, where it crosses each group
// of parts (box, then planes), and the segment grid of the span being marched.

#include "kernels/render/ray_segment.hpp"

namespace cutaway {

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

}  // namespace cutaway
