// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <limits>

#include "kernels/core/error.hpp"
#include "kernels/core/thread_pool.hpp"
#include "kernels/core/volume.hpp"
#include "tests/test_util.hpp"

namespace cutaway {

TEST(VolumeGeometry, IndexAndPatientSpaceRoundTrip) {
  VolumeGeometry g;
  g.dims = {10, 20, 30};
  g.spacing = {0.5, 2, 3};
  g.origin = {-10, 5, 7};
  const double c = std::cos(0.3), s = std::sin(0.3);
  g.direction = Mat3d::from_columns({c, s, 0}, {-s, c, 0}, {0, 0, 1});
  const Vec3d i{3.25, 7.5, 11};
  const Vec3d p = g.index_to_patient().apply(i);
  const Vec3d back = g.patient_to_index().apply(p);
  EXPECT_NEAR(back.x, i.x, 1e-12);
  EXPECT_NEAR(back.y, i.y, 1e-12);
  EXPECT_NEAR(back.z, i.z, 1e-12);
  // Voxel (1,0,0) is one spacing along the first direction column from the origin.
  const Vec3d q = g.index_to_patient().apply({1, 0, 0});
  EXPECT_NEAR(q.x, -10 + 0.5 * c, 1e-12);
  EXPECT_NEAR(q.y, 5 + 0.5 * s, 1e-12);
}

TEST(VolumeGeometry, CornersEncloseTheCellsAroundTheSamples) {
  VolumeGeometry g;
  g.dims = {4, 2, 1};
  g.spacing = {1, 2, 3};
  const auto c = g.corners();
  EXPECT_DOUBLE_EQ(c[0].x, -0.5);
  EXPECT_DOUBLE_EQ(c[7].x, 3.5);
  EXPECT_DOUBLE_EQ(c[7].y, 3.0);
  EXPECT_DOUBLE_EQ(c[7].z, 1.5);
  EXPECT_DOUBLE_EQ(g.center().x, 1.5);
}

TEST(VolumeGeometry, CountsOf2048CubedDoNotOverflow) {
  VolumeGeometry g;
  g.dims = {2048, 2048, 2048};
  EXPECT_EQ(g.voxel_count(), std::int64_t(1) << 33);
  EXPECT_NO_THROW(validate(g));
  g.dims = {65536, 65536, 65536};
  EXPECT_THROW(validate(g), InvalidArgument);
}

TEST(VolumeGeometry, RejectsDegenerateGeometry) {
  VolumeGeometry g;
  g.dims = {0, 1, 1};
  EXPECT_THROW(validate(g), InvalidArgument);
  g.dims = {1, 1, 1};
  g.spacing = {1, 0, 1};
  EXPECT_THROW(validate(g), InvalidArgument);
  g.spacing = {1, std::numeric_limits<double>::quiet_NaN(), 1};
  EXPECT_THROW(validate(g), InvalidArgument);
  g.spacing = {1, 1, 1};
  g.direction = Mat3d::from_columns({1, 0, 0}, {1, 0, 0}, {0, 0, 1});
  EXPECT_THROW(validate(g), InvalidArgument);
}

TEST(Volume, RangeAndValues) {
  VolumeGeometry g;
  g.dims = {3, 2, 2};
  auto data = Volume::allocate(g, ScalarType::I16);
  auto* p = reinterpret_cast<std::int16_t*>(data.get());
  for (int i = 0; i < 12; ++i) p[i] = std::int16_t(-1000 + 250 * i);
  const VolumePtr v = Volume::create(g, ScalarType::I16, std::move(data), "v", "HU");
  EXPECT_EQ(v->min_value(), -1000);
  EXPECT_EQ(v->max_value(), 1750);
  EXPECT_EQ(v->value(1, 1, 1), -1000 + 250 * (1 + 3 * (1 + 2 * 1)));
  EXPECT_EQ(v->bytes(), 24u);
  EXPECT_EQ(v->units(), "HU");
}

TEST(Volume, RejectsNaNInFloatData) {
  VolumeGeometry g;
  g.dims = {2, 1, 1};
  auto data = Volume::allocate(g, ScalarType::F32);
  auto* p = reinterpret_cast<float*>(data.get());
  p[0] = 1;
  p[1] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(Volume::create(g, ScalarType::F32, std::move(data), "nan"), InvalidArgument);
}

TEST(Volume, IdsAreUnique) {
  auto a = test::uniform_volume<std::uint8_t>({2, 2, 2}, 1);
  auto b = test::uniform_volume<std::uint8_t>({2, 2, 2}, 1);
  EXPECT_NE(a->id(), b->id());
}

TEST(ThreadPool, RunsEveryIndexOnceAndRethrows) {
  ThreadPool pool(3);
  std::vector<std::atomic<int>> hits(1000);
  pool.parallel_for(1000, [&](std::int64_t i) { ++hits[std::size_t(i)]; });
  for (auto& h : hits) EXPECT_EQ(h.load(), 1);
  EXPECT_THROW(pool.parallel_for(100, [](std::int64_t i) {
    if (i == 57) throw std::runtime_error("boom");
  }),
               std::runtime_error);
  // The pool still works after an exception, also when a worker wakes late for the failed call
  // (it must find no items of a task that is gone): many rounds to give the race its chances.
  for (int round = 0; round < 300; ++round) {
    EXPECT_THROW(pool.parallel_for(50, [](std::int64_t i) {
      if (i == 0) throw std::runtime_error("boom");
    }),
                 std::runtime_error);
    std::atomic<int> n{0};
    pool.parallel_for(10, [&](std::int64_t) { ++n; });
    ASSERT_EQ(n.load(), 10) << "round " << round;
  }
}

}  // namespace cutaway
