// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/parts/cuts.hpp"

#include <cmath>

#include "kernels/core/error.hpp"

namespace cutaway {

bool contains(const Cell& c, const Vec3d& x) {
  for (const auto& h : c)
    if (!h.contains(x)) return false;
  return true;
}

namespace {

HalfSpace below(const std::pair<Vec3d, Vec3d>& plane) {
  const Vec3d& n = plane.second;
  if (!(length(n) > 0) || !std::isfinite(length(n))) throw InvalidArgument("cut plane normal must be non-zero and finite");
  if (!std::isfinite(dot(plane.first, plane.first))) throw InvalidArgument("cut plane point must be finite");
  const Vec3d u = normalize(n);
  return half_space_below(plane.first, u);
}

// The outside of a convex cell {h0, ..., h5} as disjoint convex cells: not h0; h0 and not h1; ...
std::vector<Cell> complement(const Cell& inside) {
  std::vector<Cell> out;
  Cell prefix;
  for (const auto& h : inside) {
    Cell c = prefix;
    c.push_back(h.flipped());
    out.push_back(std::move(c));
    prefix.push_back(h);
  }
  return out;
}

}  // namespace

std::vector<Cell> cut_by_planes(const std::vector<std::pair<Vec3d, Vec3d>>& planes) {
  if (planes.empty() || planes.size() > 12) throw InvalidArgument("cut: 1 to 12 planes");
  std::vector<Cell> cells(1);
  for (const auto& p : planes) {
    const HalfSpace h = below(p);
    std::vector<Cell> next;
    for (const auto& c : cells) {
      Cell a = c, b = c;
      a.push_back(h);
      b.push_back(h.flipped());
      next.push_back(std::move(a));
      next.push_back(std::move(b));
    }
    cells = std::move(next);
  }
  return cells;
}

std::vector<Cell> cut_slabs(int axis, int k, double lo, double hi) {
  if (axis < 0 || axis > 2) throw InvalidArgument("slabs: axis must be x, y or z");
  if (k < 1 || k > 256) throw InvalidArgument("slabs: count must be in [1, 256]");
  if (!(hi > lo) || !std::isfinite(lo) || !std::isfinite(hi)) throw InvalidArgument("slabs: need a finite extent");
  Vec3d n{0, 0, 0};
  n[axis] = 1;
  std::vector<Cell> cells;
  for (int i = 0; i < k; ++i) {
    Cell c;
    if (i > 0) c.push_back(HalfSpace{n, lo + (hi - lo) * i / k}.flipped());  // x > plane i
    if (i < k - 1) c.push_back(HalfSpace{n, lo + (hi - lo) * (i + 1) / k});  // x <= plane i + 1
    cells.push_back(std::move(c));
  }
  return cells;
}

std::vector<Cell> cut_wedge(const std::pair<Vec3d, Vec3d>& a, const std::pair<Vec3d, Vec3d>& b) {
  const HalfSpace ha = below(a), hb = below(b);
  return {{ha, hb}, {ha, hb.flipped()}, {ha.flipped()}};
}

std::vector<Cell> cut_box(const Vec3d& center, const Vec3d& half, const Mat3d& axes) {
  Cell box;
  for (int i = 0; i < 3; ++i) {
    if (!(half[i] > 0) || !std::isfinite(half[i])) throw InvalidArgument("box: half extents must be positive and finite");
    const Vec3d u = normalize(axes.column(i));
    box.push_back(half_space_below(center + u * half[i], u));
    box.push_back(half_space_below(center - u * half[i], -u));
  }
  std::vector<Cell> out = {box};
  for (auto& c : complement(box)) out.push_back(std::move(c));
  return out;
}

std::vector<Cell> cut_block(const VolumeGeometry& g, const std::array<std::int64_t, 3>& start,
                            const std::array<std::int64_t, 3>& size) {
  // In index space the block is [start - 0.5, start + size - 0.5]; its faces map to planes
  // whose normals are the rows of the patient-to-index matrix.
  const Affine<double> p2i = g.patient_to_index();
  Cell box;
  for (int a = 0; a < 3; ++a) {
    if (size[std::size_t(a)] < 1) throw InvalidArgument("block: sizes must be at least 1");
    const Vec3d row{p2i.linear.m[a][0], p2i.linear.m[a][1], p2i.linear.m[a][2]};
    // index_a(x) = row . x + offset_a, so index_a <= s  <=>  row . x <= s - offset_a.
    const double lo = double(start[std::size_t(a)]) - 0.5, hi = double(start[std::size_t(a)] + size[std::size_t(a)]) - 0.5;
    box.push_back({row, hi - p2i.offset[a], false});
    box.push_back({-row, -(lo - p2i.offset[a]), true});
  }
  std::vector<Cell> out = {box};
  for (auto& c : complement(box)) out.push_back(std::move(c));
  return out;
}

}  // namespace cutaway
