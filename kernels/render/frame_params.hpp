// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <cstdint>
#include <type_traits>

#include "kernels/core/math.hpp"

namespace cutaway {

// One transfer-function table entry: colour and extinction per mm, linearly interpolated.
template <class R>
struct alignas(sizeof(R) * 4) LutEntry {
  R r, g, b, sigma;
};

// A part as the renderer sees it: which table colours it and how much its opacity is scaled.
template <class R>
struct RenderPart {
  int lut;     // index of its table (tables are lut_size entries each, back to back)
  R opacity;   // multiplies the table's extinction
  int group;   // the group it is drawn in
  int slot;    // its label set in label_slot, or -1: no label test
  // Its own colour, which replaces the table's where color_mix is 1 (0: the table's colour).
  Vec3<R> color;
  R color_mix;
};

// A cut plane in a group's index space: the group keeps dot(n, p) <= c (< c when strict).
template <class R>
struct RenderPlane {
  Vec3<R> n;
  R c;
  int strict;
};

// Parts that move together and are convex (or one labelled set at rest): a ray crosses a group
// in one interval. Ray points map to the group's rest-frame index space through `to_index`.
template <class R>
struct RenderGroup {
  Affine<R> to_index;  // patient space (where the part is drawn) -> the volume's index space at rest
  Vec3<R> lo, hi;      // index-space box every sample of the group lies in
  int plane_begin, plane_count;
  int part;            // the group's one part, or -1: each sample's label picks the part
  int labeled;         // samples need a label lookup
  unsigned tf_mask;    // occupancy bits of the tables its parts use
  int same_ray;        // 1: the same transform and box as the group before it (rays reuse its
                       // index-space ray and box interval; only the planes differ)
  int medium;          // groups with one part, no labels, the same transform, table and opacity
                       // share this (>= 0): where their intervals touch, one march runs on
};

inline constexpr int kNoSlot = 0xFFFF;

// The camera reduced to what ray generation needs.
template <class R>
struct RayCamera {
  Vec3<R> eye, forward, right, up;
  R tan_x, tan_y;    // perspective: half-angle tangents
  R half_w, half_h;  // orthographic: half extents in mm
  R near_clip;       // along forward, from the plane the rays start on
  // Perspective: rays start on the plane `shift` mm ahead of the eye (eye holds that plane's
  // centre), not at the eye; 0 unless the eye is far from the scene (make_frame_params).
  R shift;
  int orthographic;
};

// Everything a ray needs, one plain struct per frame, passed by value to kernels. Pointers are
// host or device memory as the backend requires; none is owned here.
template <class R>
struct FrameParams {
  int width, height;  // the internal image
  RayCamera<R> camera;
  Affine<R> patient_to_index;   // index space: voxel centres at integers
  Vec3<R> box_hi;               // N - 0.5 per axis; the low corner is -0.5
  Vec3<R> index_max;            // N - 1 per axis
  R step_mm;
  R unit_mm;  // the transfer function's unit distance
  int jitter;
  std::uint32_t seed;
  R pass_phase;  // the sample grid's shift along each ray, in steps in [0, 1) (Scene::pass)
  R stop_transmittance;  // 1 - termination opacity; 0 disables termination
  int mode;              // RenderMode
  // MinIP: values at or above this are the body; the minimum is taken between a ray's first and
  // last body sample, so the air around the body is not the answer everywhere.
  R body_floor;
  int shading;
  R ambient, diffuse, specular, shininess;
  // Transfer function table over [lut_lo, lut_lo + (lut_size - 1) / lut_scale].
  const LutEntry<R>* lut;
  int lut_size;
  R lut_lo, lut_scale;
  // Pre-integrated classification where > 0: the tables again from this entry on, each entry
  // followed by its integrals (of colour times extinction, and of extinction, from entry 0 to it),
  // table t's pairs at pre_offset + 2 t lut_size. 0: post classification.
  int pre_offset;
  // Values at or below empty_below, and at or above empty_above, have zero extinction in every
  // table of the frame (half an entry inside the tables' zero ends; -big and big: none): a
  // sample there, or a pre-integrated segment whose ends both lie on one such side (the value
  // runs between them), is empty without a table lookup.
  R empty_below, empty_above;
  // Parts: at least one group. Every pointer is an array the backend owns for the frame.
  const RenderGroup<R>* groups;
  int group_count;
  const RenderPlane<R>* planes;
  const RenderPart<R>* parts;
  int part_colors;  // some part has its own colour (RenderPart::color_mix)
  // Label map (same grid as the volume; nearest lookup): label -> slot (its label set), and
  // label -> part (-1 where planes tell the parts of its set apart, or none draws it).
  const std::uint16_t* labels;
  const std::uint16_t* label_slot;
  int label_count;
  const int* label_part;
  // Brick occupancy for empty-space skipping (bit t: table t has a non-zero extinction in the
  // brick); null disables it.
  const std::uint8_t* occupancy;
  int brick_shift;  // bricks are (1 << brick_shift) voxels on a side
  int bricks_x, bricks_y, bricks_z;
  // The index-space box around every occupied brick (bricks on the volume's faces reach to the
  // face): rays visit only the grid segments that overlap it.
  Vec3<R> occupied_lo, occupied_hi;
  Vec3<R> background;
};

// Calls f(std::integral_constant<int, Cap>) with the smallest instantiated ray capacity (the
// groups one ray can cross) that holds `groups`: 1, 8, 32 or kMaxGroups.
inline constexpr int kMaxGroups = 257;  // kMaxParts and the context
template <class F>
decltype(auto) with_group_capacity(int groups, F&& f) {
  if (groups <= 1) return f(std::integral_constant<int, 1>{});
  if (groups <= 8) return f(std::integral_constant<int, 8>{});
  if (groups <= 32) return f(std::integral_constant<int, 32>{});
  return f(std::integral_constant<int, kMaxGroups>{});
}

}  // namespace cutaway
