// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Host-side preparation shared by every backend: the per-frame parameter struct, the
// transfer-function table and the empty-space skipping structure.

#include <cstdint>
#include <memory>
#include <vector>

#include "kernels/core/scene.hpp"
#include "kernels/render/frame_params.hpp"

namespace cutaway {

// Per-brick value range over every voxel a trilinear sample inside the brick can touch.
struct BrickGrid {
  int shift = 3;  // 8^3 voxels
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
  std::vector<LutEntry<R>> entries;
  double lo = 0, scale = 1;  // index = (value - lo) * scale
};

template <class R>
Lut<R> bake_lut(const TransferFunction& tf, double lo, double hi, int size);

// 1 where a brick holds any sample the table gives a non-zero extinction, else 0; and the
// index-space box around the occupied bricks (empty when lo > hi).
struct Occupancy {
  std::vector<std::uint8_t> bricks;
  Vec3d lo{0, 0, 0}, hi{-1, -1, -1};
};
Occupancy classify_bricks(const BrickGrid& g, const Lut<float>& lut);

// Sets the skip fields of `fp` (occupancy may be null: no skipping, the whole box is visited).
template <class R>
void set_skipping(FrameParams<R>& fp, const BrickGrid* g, const Occupancy* occ, const std::uint8_t* bricks);

// What keys a backend's cached table and skip structure: the transfer function, the volume, the
// table size and the arithmetic. Equal keys mean nothing needs rebuilding.
std::uint64_t table_key(const Scene& s);

// The scene as the reference renders it: the reference quality, keeping the scene's shading
// (a look, not an approximation).
Scene reference_scene(const Scene& s);

// Internal image size for a scene (its size times the quality's resolution scale, at least 1).
void internal_size(const Scene& s, int& w, int& h);

// Everything but the table and occupancy pointers, for an internal image of w x h.
template <class R>
FrameParams<R> make_frame_params(const Scene& s, int w, int h);

}  // namespace cutaway
