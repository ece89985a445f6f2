// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include <gtest/gtest.h>

#include "kernels/core/derived_cache.hpp"
#include "kernels/core/error.hpp"
#include "kernels/io/volume_io.hpp"
#include "kernels/render/renderer.hpp"
#include "server/encode/encode.hpp"
#include "tests/test_util.hpp"

namespace cutaway {
namespace {

Scene phantom_scene(int n, int size, const std::string& preset = "CT-AAA") {
  Scene s;
  s.volume = make_phantom(n, n, n);
  s.transfer_function = make_preset(preset, s.volume->min_value(), s.volume->max_value());
  s.width = s.height = size;
  s.camera = orbit_camera(s.volume->geometry(), 30, 10, 1.0);
  return s;
}

TEST(Renderer, FactoryNamesAndErrors) {
  EXPECT_EQ(make_renderer("cpu")->name(), "cpu");
  EXPECT_EQ(make_renderer("reference")->name(), "reference");
  EXPECT_THROW(make_renderer("vulkan"), InvalidArgument);
  if (!cuda_available()) {
    EXPECT_THROW(make_renderer("cuda"), Error);
    EXPECT_EQ(make_renderer("auto")->name(), "cpu");
  }
}

TEST(Renderer, RejectsInvalidScenes) {
  auto r = make_renderer("cpu");
  Scene s = phantom_scene(16, 8);
  s.quality.step_voxels = 0;
  EXPECT_THROW(r->render(s), InvalidArgument);
  s = phantom_scene(16, 8);
  s.width = 0;
  EXPECT_THROW(r->render(s), InvalidArgument);
  s = phantom_scene(16, 8);
  s.volume.reset();
  EXPECT_THROW(r->render(s), InvalidArgument);
}

TEST(Renderer, StagesRerunOnlyWhenTheirInputsChange) {
  auto r = make_renderer("cpu");
  Scene s = phantom_scene(32, 32);
  r->render(s);
  EXPECT_EQ(r->counters().lut_builds, 1u);
  EXPECT_EQ(r->counters().occupancy_builds, 1u);
  for (double az : {10.0, 20.0, 30.0}) {  // camera changes: nothing rebuilt
    s.camera = orbit_camera(s.volume->geometry(), az, 0, 1.0);
    r->render(s);
  }
  EXPECT_EQ(r->counters().lut_builds, 1u);
  EXPECT_EQ(r->counters().occupancy_builds, 1u);
  s.transfer_function.window = WindowLevel{800, 100};  // transfer function changes: rebuilt once
  r->render(s);
  r->render(s);
  EXPECT_EQ(r->counters().lut_builds, 2u);
  EXPECT_EQ(r->counters().occupancy_builds, 2u);
  EXPECT_EQ(r->counters().frames, 6u);
}

// The renderers' record of what a kept thing was built for (KeyedSlot): a build per new key, none
// for the same key, and a build that throws leaves nothing recorded (the next call builds again).
TEST(Renderer, AKeyedSlotBuildsOncePerKeyAndNotAfterAFailedBuild) {
  KeyedSlot slot;
  int builds = 0;
  EXPECT_FALSE(slot.built());
  EXPECT_TRUE(slot.refresh(7, [&] { ++builds; }));
  EXPECT_FALSE(slot.refresh(7, [&] { ++builds; }));
  EXPECT_EQ(builds, 1);
  EXPECT_THROW(slot.refresh(8, [&] { throw Error("device lost"); }), Error);
  EXPECT_FALSE(slot.built());
  EXPECT_TRUE(slot.refresh(7, [&] { ++builds; })) << "the key of the build before the failed one is gone too";
  EXPECT_EQ(builds, 2);
  EXPECT_TRUE(slot.refresh(0, [&] { ++builds; })) << "0 is a key like any other";
  EXPECT_FALSE(slot.refresh(0, [&] { ++builds; }));
}

TEST(Renderer, ResolutionScaleRendersFewerRaysAtTheSameOutputSize) {
  auto r = make_renderer("cpu");
  Scene s = phantom_scene(32, 100);
  s.quality = quality_preset("interactive");
  FrameStats st;
  const Image img = r->render(s, &st);
  EXPECT_EQ(img.width, 100);
  EXPECT_EQ(st.internal_width, 50);
  EXPECT_EQ(st.internal_height, 50);
}

TEST(Renderer, HighQualityIsWithinFortyDecibelsOfTheReference) {
  const std::string p = std::string(test::kMricron) + "ch2.nii.gz";
  CUTAWAY_REQUIRE_FILE(p, "mricron-data");
  Scene s;
  s.volume = read_volume(p);
  s.transfer_function = make_preset("MR-Default", s.volume->min_value(), s.volume->max_value());
  s.width = s.height = 96;
  s.camera = orbit_camera(s.volume->geometry(), 30, 10, 1.0);
  s.quality = quality_preset("high");
  auto r = make_renderer("cpu");
  const ImageError e = compare(r->render(s), render_reference(s));
  EXPECT_GT(e.psnr_db, 40) << "max abs " << e.max_abs_err;
}

TEST(Renderer, SharpTransferFunctionsOnThePhantomOrderByQuality) {
  // CT-AAA's 0 -> 0.69 ramp spans 23 HU, a tenth of a voxel at a bone edge: the step decides how
  // well it is resolved (docs/RENDERING.md). Measured: interactive ~19 dB, standard ~25 dB,
  // high ~37 dB against the reference.
  Scene s = phantom_scene(64, 96);
  auto r = make_renderer("cpu");
  double last = 0;
  for (const char* q : {"interactive", "standard", "high"}) {
    s.quality = quality_preset(q);
    const double psnr = compare(r->render(s), render_reference(s)).psnr_db;
    EXPECT_GT(psnr, last + 3) << q;
    last = psnr;
  }
  EXPECT_GT(last, 33);
}

TEST(Renderer, RealVolumeAtEveryQualityAgreesWithTheReference) {
  const std::string p = std::string(test::kMricron) + "ch2.nii.gz";
  CUTAWAY_REQUIRE_FILE(p, "mricron-data");
  Scene s;
  s.volume = read_volume(p);
  s.transfer_function = make_preset("MR-Default", s.volume->min_value(), s.volume->max_value());
  s.width = s.height = 64;
  s.camera = orbit_camera(s.volume->geometry(), 0, 0, 1.0);
  auto r = make_renderer("cpu");
  double last = 0;
  for (const char* q : {"interactive", "standard", "high"}) {
    s.quality = quality_preset(q);
    const ImageError e = compare(r->render(s), render_reference(s));
    EXPECT_GT(e.psnr_db, 25) << q;
    if (std::string(q) != "high") EXPECT_GT(e.psnr_db, last) << q << " should beat the faster preset";
    last = e.psnr_db;
  }
}

// Golden image: the phantom under CT-AAA, standard quality, 128 x 128. Regenerate with
// CUTAWAY_UPDATE_GOLDEN=1 after checking the new image by eye.
TEST(Renderer, GoldenPhantom) {
  Scene s = phantom_scene(96, 128);
  auto r = make_renderer("cpu");
  const Image img = r->render(s);
  const std::string golden = std::string(CUTAWAY_SOURCE_DIR) + "/tests/golden/phantom96_ct-aaa_standard_128.png";
  if (std::getenv("CUTAWAY_UPDATE_GOLDEN")) write_image(golden, img);
  const Image want = read_png_file(golden);
  const ImageError e = compare(img, want);
  EXPECT_GT(e.psnr_db, 45);
  EXPECT_LE(e.max_abs_err, 8);
}

}  // namespace
}  // namespace cutaway
