// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// One segment of a composite ray (kernels/render/raycast.hpp is the whole): the ray's state,
// compositing, pre-integrated classification and the medium a segment lies in.

#include "kernels/render/ray_lookup.hpp"

namespace cutaway {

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
  // Both ends on one side of the tables' non-zero range: so is every value between them, and the
  // segment is empty (what the lookups would give: no extinction, so it adds nothing). The next
  // segment looks its front up again.
  if ((vb <= fp.empty_below && s.vf <= fp.empty_below) || (vb >= fp.empty_above && s.vf >= fp.empty_above)) {
    s.vf = vb;
    s.front_lut = nullptr;
    return LutEntry<R>{R(0), R(0), R(0), R(0)};
  }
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

}  // namespace cutaway
