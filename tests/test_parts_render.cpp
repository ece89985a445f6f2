// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// Rendering parts: cuts that tile, moved parts, depth order, overlaps, label maps, golden images.
// The GPU versions of the scenes here are in test_gpu.cpp.

#include <gtest/gtest.h>

#include <cmath>

#include "kernels/core/error.hpp"
#include "kernels/io/volume_io.hpp"
#include "kernels/parts/exploded.hpp"
#include "kernels/render/renderer.hpp"
#include "server/encode/encode.hpp"
#include "tests/parts_scenes.hpp"
#include "tests/test_util.hpp"

namespace cutaway {
namespace {

struct CutCase {
  const char* name;
  CutSpec cut;
};

class ExplodeZero : public ::testing::TestWithParam<int> {};

std::vector<CutCase> cut_cases() {
  std::vector<CutCase> c;
  CutSpec a;
  a.slab_axis = 2, a.slabs = 4;
  c.push_back({"4 z slabs", a});
  CutSpec b;
  b.slab_axis = 0, b.slabs = 32;
  c.push_back({"32 x slabs", b});
  CutSpec d;
  d.planes = {{{3, -2, 5}, {1, 0.4, -0.3}}, {{0, 0, 0}, {-0.2, 1, 0.7}}, {{-10, 4, 0}, {0, 0, 1}}};
  c.push_back({"3 oblique planes", d});
  return c;
}

// Parts at rest tile the volume: the image is the uncut one. Samples split at a cut face are
// two midpoint samples instead of one, so the images differ by quadrature, not by a missing or
// doubled face: within 4/255 and 50 dB (the uncut image itself is ~58 dB from the reference).
TEST_P(ExplodeZero, RendersTheUncutImage) {
  const CutCase cc = cut_cases()[std::size_t(GetParam())];
  Scene s = test::phantom_parts_scene(64, 128, "CT-Muscle");
  auto r = make_renderer("cpu");
  const Image uncut = r->render(s);
  s.parts = cut_parts(*s.volume, nullptr, cc.cut);
  ASSERT_GT(s.parts.size(), 1u);
  const Image cut = r->render(s);
  const ImageError e = compare(cut, uncut);
  EXPECT_GT(e.psnr_db, 50) << cc.name;
  EXPECT_LE(e.max_abs_err, 4) << cc.name;
}

INSTANTIATE_TEST_SUITE_P(Cuts, ExplodeZero, ::testing::Values(0, 1, 2));

TEST(PartsRender, LabelPartsAtRestWithTheWholeContextAreTheUncutImage) {
  CUTAWAY_REQUIRE_FILE(std::string(test::kMricron) + "aal.nii.gz", "mricron-data");
  Scene s = test::aal_scene(96, 0.0, 1.0);
  ASSERT_EQ(s.parts.size(), 116u);
  auto r = make_renderer("cpu");
  const Image cut = r->render(s);
  Scene whole = s;
  whole.parts.clear();
  const Image uncut = r->render(whole);
  // Every sample belongs to exactly one label part or the context, at rest: the same samples.
  EXPECT_LE(compare(cut, uncut).max_abs_err, 1);
}

TEST(PartsRender, TranslatingAPartMovesItsImageByTheProjectedVector) {
  Scene s = test::phantom_parts_scene(48, 96, "CT-Bone");
  s.camera.projection = Projection::Orthographic;
  s.camera.position = {0, -400, 0};
  s.camera.focal_point = {0, 0, 0};
  s.camera.view_up = {0, 0, 1};
  s.camera.parallel_scale = 48;
  s.parts.resize(1);
  auto r = make_renderer("cpu");
  const Image rest = r->render(s);
  // Right is patient -x seen from the front (camera at -y, up +z); a pixel is 1 mm. Along the
  // ray a whole number of steps keeps every sample on the data where it was.
  const double px = 2 * s.camera.parallel_scale / s.height;
  const double dt = s.quality.step_voxels;  // 1 mm spacing
  s.parts[0].offset = Vec3d{-5 * px, 0, 0} + Vec3d{0, 0, 3 * px} + Vec3d{0, 7 * dt, 0};
  const Image moved = r->render(s);
  int worst = 0, lit = 0;
  for (int y = 0; y < s.height; ++y)
    for (int x = 0; x < s.width; ++x) {
      const int sx = x - 5, sy = y + 3;  // where the pixel was at rest
      if (sx < 0 || sy >= s.height) continue;
      for (int c = 0; c < 3; ++c) worst = std::max(worst, std::abs(int(moved.pixel(x, y)[c]) - int(rest.pixel(sx, sy)[c])));
      lit += rest.pixel(sx, sy)[0] > 0;
    }
  EXPECT_GT(lit, 500);
  EXPECT_LE(worst, 2);
}

// Two slabs of a uniform block seen head-on: front red, back green, each 4 mm of alpha 0.5 per mm.
struct TwoSlabs {
  Scene s;
  double a = 1 - std::pow(0.5, 4.0);  // one slab's opacity
  TwoSlabs() {
    s.volume = test::uniform_volume<std::uint8_t>({8, 8, 8}, 100);
    s.transfer_function = test::constant_tf(0.5);
    s.width = s.height = 1;
    s.quality = quality_preset("standard");
    s.quality.termination_opacity = 1;
    s.camera.projection = Projection::Orthographic;
    s.camera.position = {3.5, -100, 3.5};
    s.camera.focal_point = {3.5, 3.5, 3.5};
    s.camera.view_up = {0, 0, 1};
    s.camera.parallel_scale = 1e-3;
    ScenePart front, back;
    front.region = {HalfSpace{{0, 1, 0}, 3.5}};  // y <= 3.5: the 4 mm nearer the camera
    back.region = {front.region[0].flipped()};
    front.transfer_function = colored(1, 0, 0);
    back.transfer_function = colored(0, 1, 0);
    s.parts = {front, back};
  }
  static TransferFunction colored(double r, double g, double b) {
    TransferFunction tf = test::constant_tf(0.5);
    tf.color = {{-1e6, {r, g, b}}, {1e6, {r, g, b}}};
    return tf;
  }
  Vec3d render() const {
    const ImageF f = render_reference(s);
    return {f.rgb[0], f.rgb[1], f.rgb[2]};
  }
};

TEST(PartsRender, PartsCompositeInDepthOrderWhereverTheyMove) {
  TwoSlabs t;
  Vec3d c = t.render();
  EXPECT_NEAR(c.x, t.a, 1e-4);
  EXPECT_NEAR(c.y, (1 - t.a) * t.a, 1e-4);
  // The front slab moved behind the back one: green now covers red.
  t.s.parts[0].offset = {0, 20, 0};
  c = t.render();
  EXPECT_NEAR(c.y, t.a, 1e-4);
  EXPECT_NEAR(c.x, (1 - t.a) * t.a, 1e-4);
  // The same on the float CPU backend, to 8 bits.
  auto r = make_renderer("cpu");
  const Image img = r->render(t.s);
  EXPECT_NEAR(img.pixel(0, 0)[1], 255 * t.a, 1.5);
  EXPECT_NEAR(img.pixel(0, 0)[0], 255 * (1 - t.a) * t.a, 1.5);
}

TEST(PartsRender, PartsPushedIntoEachOtherAddTheirMedia) {
  TwoSlabs t;
  t.s.parts[1].offset = {0, -4, 0};  // the back slab onto the front one
  const Vec3d c = t.render();
  const double alpha = 1 - std::pow(0.5, 8.0);  // 4 mm of twice the extinction
  EXPECT_NEAR(c.x, 0.5 * alpha, 1e-4);
  EXPECT_NEAR(c.y, 0.5 * alpha, 1e-4);
  EXPECT_NEAR(c.z, 0.0, 1e-9);
  // Coincident parts: the same, wherever the overlap starts.
  t.s.parts[1].offset = {0, -4, 0};
  t.s.parts[0].offset = {0, 0, 0};
  auto r = make_renderer("cpu");
  EXPECT_NEAR(r->render(t.s).pixel(0, 0)[0], 255 * 0.5 * alpha, 1.5);
}

TEST(PartsRender, ARayInACutPlaneIsCountedOnce) {
  TwoSlabs t;
  // A ray along y lying exactly in the plane x = 3.5 that cuts the block into left and right.
  t.s.parts[0].region = {HalfSpace{{1, 0, 0}, 3.5}};
  t.s.parts[1].region = {t.s.parts[0].region[0].flipped()};
  t.s.parts[0].transfer_function.reset();
  t.s.parts[1].transfer_function.reset();
  const Vec3d c = t.render();
  EXPECT_NEAR(c.x, 1 - std::pow(0.5, 8.0), 1e-6);
}

TEST(PartsRender, HiddenPartsAreGhostedOrGone) {
  TwoSlabs t;
  t.s.parts[0].visible = false;
  EXPECT_NEAR(t.render().y, t.a, 1e-4);  // only the back slab
  EXPECT_NEAR(t.render().x, 0, 1e-9);
  t.s.context_opacity = 0.25;  // the front slab as a ghost: a quarter of its extinction
  const double ghost = 1 - std::pow(0.5, 4 * 0.25);
  const Vec3d c = t.render();
  EXPECT_NEAR(c.x, ghost, 1e-4);  // the ghost takes the scene's (white) table
  EXPECT_NEAR(c.y, ghost + (1 - ghost) * t.a, 1e-4);
}

TEST(PartsRender, OpacityMultiplierScalesExtinction) {
  TwoSlabs t;
  t.s.parts[0].opacity = 2;
  const double a2 = 1 - std::pow(0.5, 8.0);
  EXPECT_NEAR(t.render().x, a2, 1e-4);
}

// A part's own colour replaces its table's and leaves its opacity: the front slab (its table
// red) drawn blue, the back one still green behind it.
TEST(PartsRender, APartsOwnColourReplacesItsTables) {
  TwoSlabs t;
  t.s.parts[0].color = Vec3d{0, 0, 1};
  Vec3d c = t.render();
  EXPECT_NEAR(c.x, 0, 1e-9);
  EXPECT_NEAR(c.y, (1 - t.a) * t.a, 1e-4);
  EXPECT_NEAR(c.z, t.a, 1e-4);
  t.s.parts[1].color = Vec3d{0.5, 0.25, 0};
  c = t.render();
  EXPECT_NEAR(c.x, (1 - t.a) * t.a * 0.5, 1e-4);
  EXPECT_NEAR(c.y, (1 - t.a) * t.a * 0.25, 1e-4);
  // The float CPU renderer: the same within an 8-bit level.
  const Image img = make_renderer("cpu")->render(t.s);
  EXPECT_NEAR(img.rgba[0], 255 * (1 - t.a) * t.a * 0.5, 1.0);
  EXPECT_NEAR(img.rgba[2], 255 * t.a, 1.0);
}

// Label parts take their colour per sample (the label picks the part): every AAL region
// coloured c, the context off, is the image of the scene whose transfer function's colour is c.
TEST(PartsRender, LabelPartsTakeTheirOwnColours) {
  CUTAWAY_REQUIRE_FILE(std::string(test::kMricron) + "aal.nii.gz", "mricron-data");
  Scene s = test::aal_scene(96, 0.5, 0.0);
  const Vec3d c{0.9, 0.3, 0.1};
  Scene colored = s;
  for (ScenePart& p : colored.parts) p.color = c;
  Scene tinted = s;
  for (ColorPoint& p : tinted.transfer_function.color) p.rgb = c;
  auto r = make_renderer("cpu");
  const Image a = r->render(colored), b = r->render(tinted);
  EXPECT_LE(compare(a, b).max_abs_err, 1);
  EXPECT_GT(compare(a, r->render(s)).max_abs_err, 20);  // and it is another image than the uncoloured one
}

TEST(PartsRender, BadPartsAreRefused) {
  TwoSlabs t;
  auto r = make_renderer("cpu");
  Scene s = t.s;
  s.parts[0].labels = {3};  // no label map
  EXPECT_THROW(r->render(s), InvalidArgument);
  s = t.s;
  s.parts[0].opacity = -1;
  EXPECT_THROW(r->render(s), InvalidArgument);
  s = t.s;
  s.parts[0].rotation.m[0][0] = -1;  // a reflection
  EXPECT_THROW(r->render(s), InvalidArgument);
  s = t.s;
  s.parts.clear();
  for (int i = 0; i < 9; ++i) {
    ScenePart p;
    p.transfer_function = TwoSlabs::colored(i / 9.0, 0, 0);
    s.parts.push_back(p);
  }
  EXPECT_THROW(r->render(s), InvalidArgument);  // nine tables
  s.parts.resize(kMaxParts + 1);
  EXPECT_THROW(r->render(s), InvalidArgument);
}

TEST(PartsRender, OverlappingLabelSetsAreRefused) {
  CUTAWAY_REQUIRE_FILE(std::string(test::kMricron) + "aal.nii.gz", "mricron-data");
  Scene s = test::aal_scene(32, 0.0, 0.0);
  auto r = make_renderer("cpu");
  s.parts[1].labels.push_back(s.parts[0].labels[0]);
  EXPECT_THROW(r->render(s), InvalidArgument);
}

TEST(PartsRender, MovingPartsRebuildsNoTable) {
  auto r = make_renderer("cpu");
  test::render_exploding_slabs(*r, 2, 8, 1);
  EXPECT_EQ(r->counters().lut_builds, 1u);
  EXPECT_EQ(r->counters().occupancy_builds, 1u);
}

// Golden images (regenerate with CUTAWAY_UPDATE_GOLDEN=1 after looking at them).
void check_golden(const Image& img, const std::string& name) {
  const std::string golden = std::string(CUTAWAY_SOURCE_DIR) + "/tests/golden/" + name;
  if (std::getenv("CUTAWAY_UPDATE_GOLDEN")) write_image(golden, img);
  const Image want = read_png_file(golden);
  const ImageError e = compare(img, want);
  EXPECT_GT(e.psnr_db, 45) << name;
  EXPECT_LE(e.max_abs_err, 8) << name;
}

TEST(PartsRender, GoldenExplodedAalOverColin27) {
  CUTAWAY_REQUIRE_FILE(std::string(test::kMricron) + "aal.nii.gz", "mricron-data");
  auto r = make_renderer("cpu");
  check_golden(r->render(test::aal_scene(160, 1.0, 0.1)), "aal_ch2_exploded_160.png");
}

TEST(PartsRender, GoldenPlaneCutPhantom) {
  auto r = make_renderer("cpu");
  check_golden(r->render(test::plane_cut_phantom_scene(128)), "phantom96_planes_exploded_128.png");
}

}  // namespace
}  // namespace cutaway
