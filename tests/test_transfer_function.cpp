// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include <gtest/gtest.h>

#include <cmath>

#include "kernels/core/error.hpp"
#include "kernels/core/transfer_function.hpp"
#include "kernels/render/frame_setup.hpp"

namespace cutaway {

TEST(TransferFunction, PiecewiseLinearAndClampedBeyondTheEnds) {
  TransferFunction tf;
  tf.opacity = {{0, 0}, {100, 0.5}, {200, 1}};
  tf.color = {{0, {0, 0, 0}}, {200, {1, 0.5, 0}}};
  EXPECT_DOUBLE_EQ(tf.alpha_at(-50), 0);
  EXPECT_DOUBLE_EQ(tf.alpha_at(50), 0.25);
  EXPECT_DOUBLE_EQ(tf.alpha_at(150), 0.75);
  EXPECT_DOUBLE_EQ(tf.alpha_at(500), 1);
  EXPECT_DOUBLE_EQ(tf.color_at(100).x, 0.5);
  EXPECT_DOUBLE_EQ(tf.color_at(100).y, 0.25);
}

TEST(TransferFunction, WindowLevelMapsTheSpanOntoTheWindow) {
  TransferFunction tf;
  tf.opacity = {{0, 0}, {100, 1}};
  tf.color = {{0, {0, 0, 0}}, {100, {1, 1, 1}}};
  tf.window = WindowLevel{400, 40};  // [-160, 240]
  EXPECT_NEAR(tf.alpha_at(-160), 0, 1e-12);
  EXPECT_NEAR(tf.alpha_at(40), 0.5, 1e-12);
  EXPECT_NEAR(tf.alpha_at(240), 1, 1e-12);
  EXPECT_NEAR(tf.color_at(140).x, 0.75, 1e-12);
}

TEST(TransferFunction, StepFunctionsWithCoincidentPoints) {
  TransferFunction tf;
  tf.opacity = {{0, 0}, {10, 0}, {10, 1}, {20, 1}};
  tf.color = {{0, {1, 1, 1}}};
  EXPECT_DOUBLE_EQ(tf.alpha_at(9.999), 0);
  EXPECT_DOUBLE_EQ(tf.alpha_at(10.001), 1);
  EXPECT_NO_THROW(validate(tf));
}

TEST(TransferFunction, ValidationNamesTheField) {
  TransferFunction tf;
  tf.opacity = {{0, 0}, {1, 1.5}};
  tf.color = {{0, {1, 1, 1}}};
  try {
    validate(tf);
    FAIL();
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("opacity[1].alpha"), std::string::npos) << e.what();
  }
  tf.opacity = {{5, 0}, {1, 1}};
  EXPECT_THROW(validate(tf), InvalidArgument);
  tf.opacity = {{0, 0}};
  tf.unit_distance_mm = 0;
  EXPECT_THROW(validate(tf), InvalidArgument);
  tf.unit_distance_mm = 1;
  tf.color.clear();
  EXPECT_THROW(validate(tf), InvalidArgument);
}

TEST(TransferFunction, PresetsHaveSlicersNamesAndShapes) {
  for (const auto& n : {"CT-AAA", "CT-Bone", "CT-Cardiac", "CT-Lung", "CT-Muscle", "CT-Soft-Tissue", "MR-Angio",
                        "MR-Default", "MR-T2-Brain", "MIP", "MinIP"}) {
    const TransferFunction tf = make_preset(n, -1024, 3071);
    EXPECT_NO_THROW(validate(tf)) << n;
    EXPECT_EQ(tf.name, n);
  }
  EXPECT_EQ(preset_names().size(), 11u);
  // CT-Bone: transparent below -16 HU, 0.7157 at 641 HU (Slicer's presets.xml).
  const TransferFunction bone = make_preset("CT-Bone", -1024, 3071);
  EXPECT_DOUBLE_EQ(bone.alpha_at(-100), 0);
  EXPECT_NEAR(bone.alpha_at(641.385), 0.715686, 1e-9);
  EXPECT_EQ(make_preset("MIP", 0, 255).mode, RenderMode::Mip);
  EXPECT_EQ(make_preset("MinIP", 0, 255).mode, RenderMode::Minip);
  EXPECT_THROW(make_preset("CT-Nonsense", 0, 1), InvalidArgument);
}

TEST(TransferFunction, ExtinctionIsStableAtTheExtremes) {
  // -log1p(-a) keeps full relative precision where 1 - (1 - a)^r loses it.
  EXPECT_NEAR(extinction_from_alpha(1e-7, 1.0) / 1e-7, 1.0, 1e-6);
  EXPECT_NEAR(extinction_from_alpha(1e-12, 2.0) / 5e-13, 1.0, 1e-6);
  EXPECT_EQ(extinction_from_alpha(0, 1.0), 0);
  EXPECT_EQ(extinction_from_alpha(1, 1.0), kMaxExtinction);
  EXPECT_TRUE(std::isfinite(extinction_from_alpha(1 - 1e-16, 1e-6)));
}

TEST(TransferFunction, DigestChangesWithEveryImageAffectingField) {
  TransferFunction a = make_preset("CT-Bone", -1024, 3071);
  TransferFunction b = a;
  EXPECT_EQ(a.digest(), b.digest());
  b.window = WindowLevel{400, 40};
  EXPECT_NE(a.digest(), b.digest());
  b = a;
  b.unit_distance_mm = 2;
  EXPECT_NE(a.digest(), b.digest());
  b = a;
  b.opacity[2].alpha = 0.5;
  EXPECT_NE(a.digest(), b.digest());
}

TEST(Lut, EntriesSampleTheFunctionExactlyAtTheirValues) {
  const TransferFunction tf = make_preset("MR-Default", 0, 255);
  const Lut<double> lut = bake_lut<double>(tf, 0, 255, 256);
  for (int i = 0; i < 256; ++i) {
    EXPECT_NEAR(lut.entries[std::size_t(i)].sigma, extinction_from_alpha(tf.alpha_at(i), 1.0), 1e-12);
    EXPECT_NEAR(lut.entries[std::size_t(i)].r, tf.color_at(i).x, 1e-12);
  }
  EXPECT_DOUBLE_EQ(lut.scale, 1.0);
}

}  // namespace cutaway
