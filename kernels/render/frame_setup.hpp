// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Host-side preparation shared by every backend: the per-frame parameter struct, the
// transfer-function table and the empty-space skipping structure.

#include <cstdint>
#include <memory>
#include <vector>

#include "kernels/core/derived_cache.hpp"
#include "kernels/core/scene.hpp"
#include "kernels/render/frame_params.hpp"

namespace cutaway {

struct RenderCounters;

// Per-brick value range over every voxel a trilinear sample inside the brick can touch.
struct BrickGrid {
  int shift = 4;  // 16^3 voxels
  int nx = 0, ny = 0, nz = 0;
  std::array<std::int64_t, 3> dims{};  // of the volume
  std::vector<float> lo, hi;
};

// Built once per volume (cached process-wide by volume id).
std::shared_ptr<const BrickGrid> brick_grid_for(const Volume& v);

// The table covers the volume's value range (samples never leave it): entry i holds colour and
// extinction at lo + i (hi - lo) / (n - 1).
template <class R>
struct Lut {
  std::vector<LutEntry<R>> entries;  // `tables` tables of `size` entries, back to back
  double lo = 0, scale = 1;  // index = (value - lo) * scale
  int size = 0, tables = 0;
  // > 0: the tables with their integrals follow (FrameParams::pre_offset), in the same order.
  int pre_offset = 0;
  // Entries [0, zero_to] and [zero_from, size) have zero extinction in every table (found when
  // baked; the defaults: none known), so values whose index lies there classify to nothing
  // (FrameParams::empty_below, empty_above).
  int zero_to = -1, zero_from = 0x7fffffff;
};

template <class R>
Lut<R> bake_lut(const TransferFunction& tf, double lo, double hi, int size);

// Several tables of one size back to back (the scene's first, then part overrides).
template <class R>
Lut<R> bake_tables(const std::vector<const TransferFunction*>& tables, double lo, double hi, int size);

// MinIP's body: values at or above this (CT: -500 HU, above lung and air, below fat and soft
// tissue; other volumes: a tenth of the way up their value range). A MinIP ray takes the minimum
// between its first and last sample in the body: airways and lungs, not the air around it.
inline constexpr double kMinipBodyFloorHu = -500;
double minip_body_floor(const Volume& v);

// Whether the transfer function's opacity rises or falls by more than kThinFeatureRise within
// 1 % of [lo, hi] (CT-AAA's 0 to 0.69 over 23 HU is; MR-Default, CT-Bone and CT-Muscle are not).
inline constexpr double kThinFeatureRise = 0.1;
bool has_thin_features(const TransferFunction& tf, double lo, double hi);

// Whether a composite frame of the scene classifies its segments pre-integrated: its quality's
// classification, where auto means where some table it draws with has thin features.
bool uses_preintegration(const Scene& s);

// The scene's tables over the volume's value range, with their integrals where it is
// pre-integrated (uses_preintegration), into `out`, reusing its storage: a renderer rebakes
// whenever a session switches quality or transfer function, and fresh buffers of a table's size
// each time (hundreds of KB with integrals) grew a sanitized server's memory in the chaos test.
template <class R>
void bake_scene_tables(const Scene& s, Lut<R>& out);
template <class R>
Lut<R> bake_scene_tables(const Scene& s);

// Points fp at the tables (`entries`: the host or device copy of lut.entries).
template <class R>
void set_tables(FrameParams<R>& fp, const Lut<R>& lut, const LutEntry<R>* entries);

// Per brick, bit t set where table t gives a non-zero extinction to some sample the brick can
// hold; and the index-space box around every occupied brick (empty when lo > hi).
struct Occupancy {
  std::vector<std::uint8_t> bricks;
  Vec3d lo{0, 0, 0}, hi{-1, -1, -1};
};
Occupancy classify_bricks(const BrickGrid& g, const Lut<float>& lut);

// The distinct transfer functions a scene draws with, by digest, in a fixed order: the scene's,
// then the overrides of the parts and the context that are drawn. At most kMaxTables.
std::vector<const TransferFunction*> scene_tables(const Scene& s);

// A scene's parts as the renderer's arrays (see FrameParams): built per frame in microseconds.
template <class R>
struct CompiledParts {
  std::vector<RenderGroup<R>> groups;
  std::vector<RenderPlane<R>> planes;
  std::vector<RenderPart<R>> parts;
  std::vector<std::uint16_t> label_slot;  // empty without a label map
  std::vector<int> slot_part;   // slot -> part (-1: planes tell its parts apart)
  std::vector<int> label_part;  // label -> part, from the two above
  std::shared_ptr<const std::vector<std::uint16_t>> label_voxels;  // null without a label map
  std::uint64_t key = 0;  // digest of the arrays above (not of the label voxels: see labels_id)
  std::uint64_t labels_id = 0;
  bool colored = false;  // some drawn part has its own colour
  // The drawn parts' extent in patient space (empty when lo > hi).
  Vec3d lo{0, 0, 0}, hi{-1, -1, -1};
};

// Throws InvalidArgument for label sets that overlap without planes to tell them apart, for
// more than kMaxTables transfer functions, or for a label map that is not aligned with the data.
template <class R>
CompiledParts<R> compile_parts(const Scene& s);

// Points fp at the compiled arrays (host or device copies with the same layout).
template <class R>
void set_parts(FrameParams<R>& fp, const CompiledParts<R>& c, const RenderGroup<R>* groups, const RenderPlane<R>* planes,
               const RenderPart<R>* parts, const std::uint16_t* labels, const std::uint16_t* label_slot,
               const int* label_part);

// Sets the skip fields of `fp` (occupancy may be null: no skipping, the whole box is visited).
template <class R>
void set_skipping(FrameParams<R>& fp, const BrickGrid* g, const Occupancy* occ, const std::uint8_t* bricks);

// What keys a backend's cached tables and skip structure: the transfer functions, the volume,
// the table size, the classification and the arithmetic. Equal keys mean nothing needs rebuilding.
std::uint64_t table_key(const Scene& s);

// The scene as the reference renders it: the reference quality, keeping the scene's shading
// (a look, not an approximation).
Scene reference_scene(const Scene& s);

// What every backend builds for a frame's tables, once per table_key: the baked tables and, for
// float (the reference does not skip), the skip structure classified against them. The CPU draws
// from them; the CUDA backend copies them to the device when they change.
template <class R>
struct FrameTables {
  Lut<R> lut;
  std::shared_ptr<const BrickGrid> grid;
  Occupancy occupancy;  // empty for double
  KeyedSlot built;
  // Rebuilds for s unless they were built for `key`, its table_key (which the caller also keys
  // its own copies by); true when they were rebuilt (ctr counts the builds).
  bool update(const Scene& s, std::uint64_t key, RenderCounters& ctr);
  // Points fp at them: `entries` and `bricks` the host's or a device copy of the same layout
  // (skipping only where the quality asks for it and there is a skip structure).
  void apply(FrameParams<R>& fp, const Scene& s, const LutEntry<R>* entries, const std::uint8_t* bricks) const;
};

// Internal image size for a scene (its size times the quality's resolution scale, at least 1).
void internal_size(const Scene& s, int& w, int& h);

// Everything but the table and occupancy pointers, for an internal image of w x h.
template <class R>
FrameParams<R> make_frame_params(const Scene& s, int w, int h);

}  // namespace cutaway
