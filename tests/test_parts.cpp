// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// Cuts partition the volume exactly: every voxel lies in exactly one leaf part, and the leaves'
// volumes add up to the volume's.

#include <gtest/gtest.h>

#include <cmath>

#include "kernels/core/error.hpp"
#include "kernels/parts/part_tree.hpp"

namespace cutaway {
namespace {

VolumeGeometry oblique_geometry() {
  VolumeGeometry g;
  g.dims = {23, 17, 11};
  g.spacing = {1.5, 1, 2.5};
  g.origin = {-10, 4, 30};
  const double c = std::cos(0.4), s = std::sin(0.4);
  g.direction = Mat3d::from_columns({c, s, 0}, {-s, c, 0}, {0, 0, -1});  // left-handed, oblique
  return g;
}

double box_volume(const VolumeGeometry& g) {
  return double(g.dims[0]) * g.spacing.x * double(g.dims[1]) * g.spacing.y * double(g.dims[2]) * g.spacing.z;
}

// Every voxel centre in exactly one leaf, and leaf_at agrees.
void expect_tiling(const PartTree& t, const VolumeGeometry& g) {
  const Affine<double> i2p = g.index_to_patient();
  const std::vector<int> leaves = t.leaves();
  for (std::int64_t k = 0; k < g.dims[2]; ++k)
    for (std::int64_t j = 0; j < g.dims[1]; ++j)
      for (std::int64_t i = 0; i < g.dims[0]; ++i) {
        const Vec3d x = i2p.apply({double(i), double(j), double(k)});
        int owners = 0, owner = -1;
        for (int l : leaves)
          if (contains(t.part(l).region, x)) ++owners, owner = l;
        ASSERT_EQ(owners, 1) << "voxel " << i << "," << j << "," << k;
        ASSERT_EQ(t.leaf_at(x), owner);
      }
  double v = 0;
  for (int l : leaves) v += t.part(l).shape.volume();
  EXPECT_NEAR(v, box_volume(g), 1e-6 * box_volume(g));
}

TEST(Polyhedron, VolumeBoxAndClipping) {
  const VolumeGeometry g = oblique_geometry();
  ConvexPolyhedron p = ConvexPolyhedron::volume_box(g);
  EXPECT_NEAR(p.volume(), box_volume(g), 1e-6);
  const Vec3d c = p.centroid();
  EXPECT_NEAR(length(c - g.center()), 0, 1e-9);
  // A plane through the centre halves it.
  p.clip(half_space_below(g.center(), {0.3, -0.2, 0.9}));
  EXPECT_NEAR(p.volume(), box_volume(g) / 2, 1e-6);
  p.clip(half_space_below(g.center() + Vec3d{0, 0, -1000}, {0, 0, 1}));  // far below: nothing left
  EXPECT_TRUE(p.empty());
}

TEST(Cuts, PlanesSlabsWedgeBoxAndBlockTileTheVolume) {
  const VolumeGeometry g = oblique_geometry();
  const Vec3d c = g.center();
  {
    PartTree t(g);
    const auto kids = t.split(0, cut_by_planes({{c, {1, 0.2, 0}}, {c + Vec3d{0, 2, 0}, {0, 1, 0.5}}}));
    EXPECT_EQ(kids.size(), 4u);
    t.split(kids[1], cut_slabs(2, 5, c.z - 20, c.z + 20));
    expect_tiling(t, g);
  }
  {
    PartTree t(g);
    t.split(0, cut_wedge({c, {1, 0, 0}}, {c, {0, 1, 0}}));
    expect_tiling(t, g);
  }
  {
    PartTree t(g);
    const auto kids = t.split(0, cut_box(c, {6, 5, 7}, Mat3d::identity()));
    EXPECT_GE(kids.size(), 2u);
    EXPECT_NEAR(t.part(kids[0]).shape.volume(), 12.0 * 10 * 14, 1e-6);  // the box lies inside the volume
    expect_tiling(t, g);
  }
  {
    PartTree t(g);
    const auto kids = t.split(0, cut_block(g, {4, 3, 2}, {10, 9, 5}));
    expect_tiling(t, g);
    // The block's voxels are exactly those with index in [start, start + size).
    const Affine<double> i2p = g.index_to_patient();
    for (std::int64_t k = 0; k < g.dims[2]; ++k)
      for (std::int64_t j = 0; j < g.dims[1]; ++j)
        for (std::int64_t i = 0; i < g.dims[0]; ++i) {
          const bool in = i >= 4 && i < 14 && j >= 3 && j < 12 && k >= 2 && k < 7;
          ASSERT_EQ(contains(t.part(kids[0]).region, i2p.apply({double(i), double(j), double(k)})), in);
        }
  }
}

TEST(Cuts, PlanesThroughVoxelCentresStillGiveEachVoxelOneOwner) {
  VolumeGeometry g;
  g.dims = {8, 8, 8};
  PartTree t(g);
  // Planes exactly through rows of voxel centres: the strict side convention decides.
  t.split(0, cut_by_planes({{{3, 0, 0}, {1, 0, 0}}, {{0, 4, 0}, {0, 1, 0}}, {{0, 0, 2}, {0, 0, -1}}}));
  expect_tiling(t, g);
}

TEST(Cuts, BadDefinitionsAreRejected) {
  EXPECT_THROW(cut_by_planes({{{0, 0, 0}, {0, 0, 0}}}), InvalidArgument);
  EXPECT_THROW(cut_by_planes({}), InvalidArgument);
  EXPECT_THROW(cut_slabs(3, 2, 0, 1), InvalidArgument);
  EXPECT_THROW(cut_slabs(0, 0, 0, 1), InvalidArgument);
  EXPECT_THROW(cut_slabs(0, 2, 1, 1), InvalidArgument);
  EXPECT_THROW(cut_box({0, 0, 0}, {1, 0, 1}, Mat3d::identity()), InvalidArgument);
  VolumeGeometry g;
  g.dims = {4, 4, 4};
  PartTree t(g);
  t.split(0, cut_slabs(0, 2, -0.5, 3.5));
  EXPECT_THROW(t.split(0, cut_slabs(0, 2, -0.5, 3.5)), InvalidArgument);  // already cut
  EXPECT_THROW(t.split(99, cut_slabs(0, 2, -0.5, 3.5)), InvalidArgument);
}

}  // namespace
}  // namespace cutaway

#include "kernels/io/volume_io.hpp"
#include "kernels/parts/labels.hpp"
#include "tests/test_util.hpp"

namespace cutaway {
namespace {

TEST(Labels, AalOverColin27) {
  const std::string aal = std::string(test::kMricron) + "aal.nii.gz", ch2 = std::string(test::kMricron) + "ch2.nii.gz";
  CUTAWAY_REQUIRE_FILE(aal, "mricron-data");
  const VolumePtr labels = read_volume(aal), data = read_volume(ch2);
  EXPECT_NO_THROW(check_aligned(data->geometry(), labels->geometry()));
  const auto part = label_partition(*labels);
  // Expected values counted with nibabel and numpy.
  ASSERT_EQ(part->labels.size(), 116u);
  std::int64_t total = 0;
  for (const auto& l : part->labels) total += l.voxels;
  EXPECT_EQ(total, 1479969);
  const LabelInfo* one = part->find(1);
  ASSERT_NE(one, nullptr);
  EXPECT_EQ(one->voxels, 28174);
  EXPECT_EQ(one->index_lo, (std::array<std::int64_t, 3>{26, 94, 86}));
  EXPECT_EQ(one->index_hi, (std::array<std::int64_t, 3>{76, 141, 153}));
  const Vec3d c = labels->geometry().index_to_patient().apply({50.35042947, 119.31667495, 121.94420388});
  EXPECT_NEAR(length(one->centroid - c), 0, 1e-6);
  EXPECT_EQ(part->find(116)->voxels, 874);
  EXPECT_EQ(part->find(117), nullptr);
  // Built once per label map: a second request shares the first.
  EXPECT_EQ(label_partition(*labels).get(), part.get());
}

TEST(Labels, MisalignedOrNonIntegerMapsAreRefused) {
  VolumeGeometry a, b;
  a.dims = b.dims = {4, 4, 4};
  b.origin = {0.5, 0, 0};
  EXPECT_THROW(check_aligned(a, b), InvalidArgument);
  b = a;
  b.dims = {4, 4, 5};
  EXPECT_THROW(check_aligned(a, b), InvalidArgument);
  auto data = Volume::allocate(a, ScalarType::F32);
  auto* p = reinterpret_cast<float*>(data.get());
  for (int i = 0; i < 64; ++i) p[i] = i == 5 ? 2.5f : float(i % 3);
  const VolumePtr v = Volume::create(a, ScalarType::F32, std::move(data), "fractional");
  EXPECT_THROW(label_partition(*v), InvalidArgument);
}

}  // namespace
}  // namespace cutaway
