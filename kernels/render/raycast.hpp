// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The per-ray code every backend runs: the CPU renderer, the CUDA kernels and the reference
// renderer instantiate these templates; only the sampler (how a value is read at a point in index
// space) and the arithmetic type differ. See docs/RENDERING.md for the derivations.
//
// In five headers, each including the one before, read in this order: ray_basics.hpp (rays,
// the box, absorb), ray_lookup.hpp (tables, labels, bricks, shading), ray_segment.hpp (the ray's
// state, compositing, pre-integration), ray_span.hpp (spans and their segment grid) and this one:
// the march along a span, composite and projection rays, and cast_ray, which backends call.

#include "kernels/render/ray_span.hpp"

namespace cutaway {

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
    // The point whose brick is looked up: post the segment's midpoint (the segment belongs to the
    // brick its sample lies in); pre-integration the segment's start, since it reads the whole
    // segment: where that brick is empty the ray skips from there to its exit, mid-segment if
    // need be, and looks up the brick it enters (no brick entries, no segment straddling two).
    R at = kPre ? s.sa : R(0.5) * (s.sa + sb);
    while (at >= s.brick_end) {  // never without a skip structure (begin_span)
      const Vec3<R> p = s.o + s.d * at;
      const int bx = brick_of(p.x, fp.index_max.x, fp.brick_shift, fp.bricks_x);
      const int by = brick_of(p.y, fp.index_max.y, fp.brick_shift, fp.bricks_y);
      const int bz = brick_of(p.z, fp.index_max.z, fp.brick_shift, fp.bricks_z);
      R ex = brick_exit(s.o.x, s.inv_d.x, s.d.x, bx, fp.brick_shift, fp.bricks_x);
      const R ey = brick_exit(s.o.y, s.inv_d.y, s.d.y, by, fp.brick_shift, fp.bricks_y);
      const R ez = brick_exit(s.o.z, s.inv_d.z, s.d.z, bz, fp.brick_shift, fp.bricks_z);
      ex = ey < ex ? ey : ex;
      ex = ez < ex ? ez : ex;
      const bool occupied = load_ro(fp.occupancy + (bx + fp.bricks_x * (by + fp.bricks_y * bz))) & s.mask;
      if constexpr (kPre) {
        // Rounding can put the point in the brick it is leaving (its exit at or before it): the
        // segment is sampled, which is right whatever the bricks hold.
        if (occupied || !(ex > at)) {
          s.brick_end = ex > at ? ex : sb;
          break;
        }
        // Every point of the ray inside an empty brick has a value its range holds, so the
        // values between the ends of any piece of the ray that stays in empty bricks all classify
        // to zero extinction (the field is continuous): the ray skips to the brick's exit (the
        // rest of that segment is then sampled from the exit on; the grid is unchanged).
        s.brick_end = ex;
        if (ex >= s.u1) return true;
        int jn = int(floor((ex - s.base) * s.inv_dt));  // the segment the exit falls in
        s.j = jn > s.j ? jn : s.j;
        s.sa = ex;
        while (!(s.base + R(s.j + 1) * dt > s.sa)) ++s.j;  // rounding: the segment must end past it
      } else {
        // The segment whose midpoint found the brick belongs to it, even where rounding puts the
        // exit at or before that midpoint.
        s.brick_end = ex > at ? ex : at + R(0.5) * dt;
        if (occupied) break;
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
      // Pre: the brick the ray enters at the exit, looked up a hair past it (the exit's point
      // rounds to either side of the face; the hair lies in the empty brick or the next one).
      at = kPre ? s.sa + dt * R(1.0 / 1024) : R(0.5) * (s.sa + sb);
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
      ok[i] = i == 0 || (ok[i - 1] && a < s.u1 && b > a);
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
