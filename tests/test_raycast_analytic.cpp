// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The ray caster against closed-form results: uniform media, grazing rays, degenerate volumes,
// anisotropic spacing, extreme steps and opacities, in float (the CPU and GPU arithmetic) and
// double (the reference).

#include <gtest/gtest.h>

#include <cmath>
#include <tuple>

#include "kernels/io/volume_io.hpp"
#include "kernels/render/cpu_sampler.hpp"
#include "kernels/render/frame_setup.hpp"
#include "kernels/render/raycast.hpp"
#include "kernels/render/renderer.hpp"
#include "tests/test_util.hpp"

namespace cutaway {
namespace {

// Traces one pixel of a scene's internal image with the shared per-ray code (the general variant
// unless kVariant names another: advance_ray).
// empty_values false: without the tables' empty values (FrameParams::empty_below, empty_above),
// every sample and segment classified by its lookups.
template <class R, int kVariant = kEitherClass>
RayResult<R> trace(const Scene& s, int px, int py, bool empty_values = true) {
  int w, h;
  internal_size(s, w, h);
  FrameParams<R> fp = make_frame_params<R>(s, w, h);
  const auto tables = scene_tables(s);
  const Lut<R> lut = bake_scene_tables<R>(s);
  const CompiledParts<R> parts = compile_parts<R>(s);
  set_parts(fp, parts, parts.groups.data(), parts.planes.data(), parts.parts.data(),
            parts.label_voxels ? parts.label_voxels->data() : nullptr, parts.label_slot.data(), parts.label_part.data());
  set_tables(fp, lut, lut.entries.data());
  if (!empty_values) {
    fp.empty_below = -big<R>();
    fp.empty_above = big<R>();
  }
  Occupancy occ;
  std::shared_ptr<const BrickGrid> grid;
  if (s.quality.empty_space_skipping) {
    grid = brick_grid_for(*s.volume);
    occ = classify_bricks(*grid, bake_tables<float>(tables, s.volume->min_value(), s.volume->max_value(), s.quality.lut_size));
    set_skipping(fp, grid.get(), &occ, occ.bricks.data());
  }
  const auto& d = s.volume->dims();
  return visit_voxels(*s.volume, [&](const auto* p) {
    using T = std::remove_cv_t<std::remove_pointer_t<decltype(p)>>;
    const CpuSampler<T, R> sampler{p, d[0], d[0] * d[1], R(d[0] - 1), R(d[1] - 1), R(d[2] - 1)};
    return cast_ray<kMaxGroups, true, kVariant>(fp, sampler, px, py);
  });
}

// One pixel, orthographic, looking along `dir` through `through` (patient space).
Scene single_ray(VolumePtr v, TransferFunction tf, Vec3d through, Vec3d dir, double step) {
  Scene s;
  s.volume = std::move(v);
  s.transfer_function = std::move(tf);
  s.width = s.height = 1;
  s.quality = quality_preset("standard");
  s.quality.step_voxels = step;
  s.quality.termination_opacity = 1;
  s.camera.projection = Projection::Orthographic;
  s.camera.position = through - dir * 1000.0;
  s.camera.focal_point = through;
  s.camera.view_up = std::fabs(dir.z) > 0.9 ? Vec3d{0, 1, 0} : Vec3d{0, 0, 1};
  s.camera.parallel_scale = 1e-3;
  return s;
}

double expected_alpha(double a, double length_mm, double unit = 1.0) { return 1 - std::pow(1 - a, length_mm / unit); }

// The 64^3 phantom under a preset, size x size pixels, from azimuth 30 and elevation 10, at the
// standard quality.
Scene phantom_view(const char* preset, int size) {
  static const VolumePtr v = make_phantom(64, 64, 64);
  Scene s;
  s.volume = v;
  s.transfer_function = make_preset(preset, v->min_value(), v->max_value());
  s.width = s.height = size;
  s.camera = orbit_camera(v->geometry(), 30, 10, 1.0);
  s.quality = quality_preset("standard");
  return s;
}

class UniformBox : public ::testing::TestWithParam<std::tuple<double, double, Classification>> {};

TEST_P(UniformBox, HeadOnOpacityMatchesTheClosedForm) {
  const auto [step, a, classification] = GetParam();
  // 4 x 4 x 8 voxels of 1 mm: the ray crosses 8 mm along z.
  const VolumePtr v = test::uniform_volume<std::uint8_t>({4, 4, 8}, 100);
  Scene s = single_ray(v, test::constant_tf(a), {1.5, 1.5, 3.5}, {0, 0, 1}, step);
  s.quality.classification = classification;
  const double want = expected_alpha(a, 8.0);
  const RayResult<float> f = trace<float>(s, 0, 0);
  const RayResult<double> d = trace<double>(s, 0, 0);
  ASSERT_TRUE(std::isfinite(f.alpha) && std::isfinite(d.alpha));
  EXPECT_NEAR(f.alpha, want, 1.0 / 255);
  EXPECT_NEAR(d.alpha, want, 1e-9);
  if (want > 0 && want < 1e-3) EXPECT_NEAR(f.alpha / want, 1.0, 1e-3) << "small opacities keep relative precision";
  EXPECT_NEAR(f.color.x, f.alpha, 2e-3) << "white emission: colour equals opacity";
  EXPECT_LE(f.alpha, 1.0f);
  EXPECT_GE(f.alpha, 0.0f);
}

INSTANTIATE_TEST_SUITE_P(StepsAndOpacities, UniformBox,
                         ::testing::Combine(::testing::Values(1e-3, 0.01, 0.1, 0.37, 0.5, 1.0, 2.0, 4.0, 16.0),
                                            ::testing::Values(0.0, 1e-7, 0.5, 1 - 1e-7, 1.0),
                                            ::testing::Values(Classification::Post, Classification::PreIntegrated)));

TEST(Analytic, UnitDistanceScalesOpacity) {
  const VolumePtr v = test::uniform_volume<std::uint8_t>({4, 4, 8}, 100);
  const Scene s = single_ray(v, test::constant_tf(0.2, 4.0), {1.5, 1.5, 3.5}, {0, 0, 1}, 0.5);
  EXPECT_NEAR(trace<double>(s, 0, 0).alpha, expected_alpha(0.2, 8.0, 4.0), 1e-9);
}

TEST(Analytic, RaysInAFacePlaneAlongAnEdgeAndThroughACorner) {
  const VolumePtr v = test::uniform_volume<std::uint8_t>({4, 4, 8}, 100);
  const double a = 0.3, want = expected_alpha(a, 8.0);
  // In the face plane x = -0.5 (faces count as inside).
  EXPECT_NEAR(trace<float>(single_ray(v, test::constant_tf(a), {-0.5, 1.5, 3.5}, {0, 0, 1}, 0.5), 0, 0).alpha, want, 1.0 / 255);
  // Along the edge x = y = -0.5.
  EXPECT_NEAR(trace<float>(single_ray(v, test::constant_tf(a), {-0.5, -0.5, 3.5}, {0, 0, 1}, 0.5), 0, 0).alpha, want, 1.0 / 255);
  // Just outside the face: a miss.
  EXPECT_EQ(trace<float>(single_ray(v, test::constant_tf(a), {-0.5001, 1.5, 3.5}, {0, 0, 1}, 0.5), 0, 0).alpha, 0.0f);
  // Through a corner only: zero length, zero opacity, no NaN.
  const Vec3d diag = normalize(Vec3d{1, -1, 0});
  const RayResult<float> c = trace<float>(single_ray(v, test::constant_tf(a), {-0.5, -0.5, -0.5}, diag, 0.5), 0, 0);
  EXPECT_TRUE(std::isfinite(c.alpha));
  EXPECT_NEAR(c.alpha, 0.0f, 1e-6);
  // A grazing ray at 1e-6 rad to the face is still finite and crosses the full length.
  const Vec3d graze = normalize(Vec3d{1e-6, 0, 1});
  const RayResult<float> g = trace<float>(single_ray(v, test::constant_tf(a), {-0.4999, 1.5, 3.5}, graze, 0.5), 0, 0);
  EXPECT_TRUE(std::isfinite(g.alpha));
  EXPECT_NEAR(g.alpha, want, 2.0 / 255);
}

TEST(Analytic, CameraInsideTheVolumeAndNearClip) {
  const VolumePtr v = test::uniform_volume<std::uint8_t>({4, 4, 8}, 100);
  Scene s;
  s.volume = v;
  s.transfer_function = test::constant_tf(0.25);
  s.width = s.height = 1;
  s.quality.termination_opacity = 1;
  s.camera.position = {1.5, 1.5, 3.5};  // the box centre; 4 mm to the far face
  s.camera.focal_point = {1.5, 1.5, 10};
  s.camera.view_up = {0, 1, 0};
  EXPECT_NEAR(trace<float>(s, 0, 0).alpha, expected_alpha(0.25, 4.0), 1.0 / 255);
  EXPECT_NEAR(trace<double>(s, 0, 0).alpha, expected_alpha(0.25, 4.0), 1e-9);
  s.camera.near_clip = 1.0;
  EXPECT_NEAR(trace<double>(s, 0, 0).alpha, expected_alpha(0.25, 3.0), 1e-9);
  s.camera.near_clip = 100;  // beyond the volume
  EXPECT_EQ(trace<double>(s, 0, 0).alpha, 0.0);
}

// An eye up to 1e9 mm away (the camera's limit): distances that large leave a float no digits
// for millimetre steps. The march must end (a float segment count once stopped growing there:
// a MIP never finished) and give the near eye's answer, the rays starting before the scene.
TEST(Analytic, FarEyesGiveTheNearEyesResult) {
  const VolumePtr v = test::uniform_volume<std::uint8_t>({4, 4, 8}, 100);
  const double want = expected_alpha(0.25, 8.0);
  for (const double distance : {1e3, 1e6, 1e8, 9.9e8}) {
    for (const Projection projection : {Projection::Orthographic, Projection::Perspective}) {
      Scene s = single_ray(v, test::constant_tf(0.25), {1.5, 1.5, 3.5}, {0, 0, 1}, 0.5);
      s.camera.position = Vec3d{1.5, 1.5, 3.5 - distance};
      s.camera.projection = projection;
      s.camera.fov_y_deg = 1e-4;
      SCOPED_TRACE(testing::Message() << "eye " << distance << " mm away, "
                                      << (projection == Projection::Orthographic ? "orthographic" : "perspective"));
      EXPECT_NEAR(trace<float>(s, 0, 0).alpha, want, 1.0 / 255);
      EXPECT_NEAR(trace<double>(s, 0, 0).alpha, want, 1e-9);
      s.camera.near_clip = distance - 2;  // the near plane 2 mm into the box (its face is at z = -0.5): 6 mm left
      EXPECT_NEAR(trace<float>(s, 0, 0).alpha, expected_alpha(0.25, 6.0), 1.0 / 255);
      s.camera.near_clip = 0;
      s.transfer_function = make_preset("MIP", v->min_value(), v->max_value());
      const RayResult<float> mip = trace<float>(s, 0, 0);
      EXPECT_GT(mip.samples, 0u);
      EXPECT_NEAR(mip.color.x, trace<double>(s, 0, 0).color.x, 1e-4);
    }
  }
}

TEST(Analytic, OneVoxelAndOneByNByOneVolumes) {
  const VolumePtr one = test::uniform_volume<std::uint8_t>({1, 1, 1}, 7, {2, 2, 2});
  EXPECT_NEAR(trace<float>(single_ray(one, test::constant_tf(0.5), {0, 0, 0}, {0, 0, 1}, 0.5), 0, 0).alpha,
              expected_alpha(0.5, 2.0), 1.0 / 255);
  const VolumePtr line = test::uniform_volume<std::uint8_t>({1, 7, 1}, 7, {1, 1, 2});
  EXPECT_NEAR(trace<float>(single_ray(line, test::constant_tf(0.1), {0, 3, 0}, {0, 1, 0}, 0.5), 0, 0).alpha,
              expected_alpha(0.1, 7.0), 1.0 / 255);
  EXPECT_NEAR(trace<float>(single_ray(line, test::constant_tf(0.1), {0, 3, 0}, {0, 0, 1}, 0.5), 0, 0).alpha,
              expected_alpha(0.1, 2.0), 1.0 / 255);
}

TEST(Analytic, NegativeHounsfieldUnitsInSignedData) {
  const VolumePtr v = test::uniform_volume<std::int16_t>({4, 4, 8}, -700, {1, 1, 1}, ScalarType::I16);
  TransferFunction tf;
  tf.opacity = {{-1000, 0}, {-700, 0.5}, {0, 0}};
  tf.color = {{-1000, {1, 1, 1}}};
  const Scene s = single_ray(v, tf, {1.5, 1.5, 3.5}, {0, 0, 1}, 0.5);
  EXPECT_NEAR(trace<float>(s, 0, 0).alpha, expected_alpha(0.5, 8.0), 1.0 / 255);
}

TEST(Analytic, MipAndMinipFindTheExtremeAlongTheRay) {
  VolumeGeometry g;
  g.dims = {11, 3, 3};
  auto data = Volume::allocate(g, ScalarType::U8);
  for (std::int64_t i = 0; i < g.voxel_count(); ++i) data[std::size_t(i)] = std::byte(10 * (i % 11) + 50);  // 50..150 along x
  const VolumePtr v = Volume::create(g, ScalarType::U8, std::move(data), "ramp");
  const TransferFunction mip = make_preset("MIP", v->min_value(), v->max_value());
  Scene s = single_ray(v, mip, {5, 1, 1}, {1, 0, 0}, 0.5);
  RayResult<double> r = trace<double>(s, 0, 0);
  EXPECT_NEAR(r.color.x, 1.0, 1e-9);  // the maximum maps to white
  s = single_ray(v, mip, {3, 1, 1}, {0, 1, 0}, 0.5);  // across: constant 80
  EXPECT_NEAR(trace<double>(s, 0, 0).color.x, 30.0 / 100.0, 1e-6);
  s.transfer_function = make_preset("MinIP", v->min_value(), v->max_value());
  s.camera = single_ray(v, mip, {5, 1, 1}, {1, 0, 0}, 0.5).camera;
  // The body starts at 60 (a tenth of the way up 50..150): the minimum is the first sample in it,
  // at x = 1.25 (value 62.5), not the 50 before it.
  EXPECT_NEAR(trace<double>(s, 0, 0).color.x, 0.125, 1e-9);
}

// MinIP as radiologists use it (airways, lungs): the minimum inside the body, not the air around it.
TEST(Analytic, MinipFindsTheAirwayInsideTheBodyNotTheAirAroundIt) {
  VolumeGeometry g;
  g.dims = {21, 3, 3};
  auto data = Volume::allocate(g, ScalarType::U8);
  // Air (0) | body (100) with an airway of 5 at x = 10 | air (0), along x. Like air and lung on
  // CT, the airway lies below the body floor (10 here): the body's edges, where values fall
  // through the floor, give at least the floor.
  for (std::int64_t i = 0; i < g.voxel_count(); ++i) {
    const std::int64_t x = i % 21;
    data[std::size_t(i)] = std::byte(x < 3 || x > 17 ? 0 : x == 10 ? 5 : 100);
  }
  const VolumePtr v = Volume::create(g, ScalarType::U8, std::move(data), "airway");
  EXPECT_DOUBLE_EQ(minip_body_floor(*v), 10);
  Scene s = single_ray(v, make_preset("MinIP", v->min_value(), v->max_value()), {10, 1, 1}, {1, 0, 0}, 0.1);
  // The sample nearest x = 10 is within 0.05 voxel of it: value at most 9.75 (grey 0.0975 on
  // 0..100); everything else on the ray in the body is at least 10.
  const double airway = trace<double>(s, 0, 0).color.x;
  EXPECT_GE(airway, 0.05 - 1e-9);
  EXPECT_LE(airway, 0.0975 + 1e-9);
  EXPECT_NEAR(trace<float>(s, 0, 0).color.x, airway, 1e-3);
  // Across the body away from the airway (along y at x = 5): only body, 100 everywhere.
  s = single_ray(v, s.transfer_function, {5, 1, 1}, {0, 1, 0}, 0.1);
  EXPECT_NEAR(trace<double>(s, 0, 0).color.x, 1.0, 1e-9);
  // A ray through air only (x = 1, along y) has no body: the minimum over all, black.
  s = single_ray(v, s.transfer_function, {1, 1, 1}, {0, 1, 0}, 0.1);
  EXPECT_NEAR(trace<double>(s, 0, 0).color.x, 0.0, 1e-9);
  EXPECT_DOUBLE_EQ(minip_body_floor(*make_phantom(16, 16, 16)), kMinipBodyFloorHu);
}

TEST(Analytic, AnisotropicSpacingGivesAPhysicallyProportionedImage) {
  // ITK's KmeansTest volumes have 2 x 2 x 3 mm voxels: a 10^3 block is 20 x 20 x 30 mm.
  const VolumePtr v = test::uniform_volume<std::uint8_t>({10, 10, 10}, 200, {2, 2, 3});
  Scene s;
  s.volume = v;
  s.transfer_function = test::constant_tf(1.0);
  s.width = s.height = 300;
  s.camera = orbit_camera(v->geometry(), 0, 0, 1.0, Projection::Orthographic);
  auto r = make_renderer("cpu");
  const Image img = r->render(s);
  int row = 0, col = 0;
  for (int x = 0; x < 300; ++x) row += img.pixel(x, 150)[0] > 128;
  for (int y = 0; y < 300; ++y) col += img.pixel(150, y)[0] > 128;
  EXPECT_NEAR(col, 300, 1);  // 30 mm fills the height
  EXPECT_NEAR(row, 200, 2);  // 20 mm is two thirds of it
}

TEST(Analytic, ExtremeImageSizes) {
  const VolumePtr v = test::uniform_volume<std::uint8_t>({1, 1, 1}, 9);
  Scene s;
  s.volume = v;
  s.transfer_function = test::constant_tf(1.0);
  s.camera = orbit_camera(v->geometry(), 0, 0, 1.0, Projection::Orthographic);
  auto r = make_renderer("cpu");
  s.width = s.height = 1;
  EXPECT_EQ(r->render(s).pixel(0, 0)[0], 255);
  s.width = s.height = 4096;
  const Image big = r->render(s);
  ASSERT_EQ(big.width, 4096);
  EXPECT_EQ(big.pixel(2048, 2048)[0], 255);
  EXPECT_EQ(big.pixel(0, 0)[0], 255);  // the orthographic frame is the box itself
  EXPECT_EQ(big.pixel(4095, 4095)[0], 255);
}

TEST(Analytic, ImagesDoNotDependOnTheStep) {
  // Opacity correction: a finer step must converge to the same image, not a darker one.
  Scene s = phantom_view("CT-Muscle", 96);
  s.quality = quality_preset("reference");
  s.quality.step_voxels = 0.125;
  const ImageF fine = render_reference(s);
  s.quality = quality_preset("standard");
  s.quality.step_voxels = 0.25;
  auto cpu = make_renderer("cpu");
  EXPECT_GT(compare(cpu->render(s), fine).psnr_db, 35);
  s.quality.step_voxels = 0.0625;
  EXPECT_GT(compare(cpu->render(s), fine).psnr_db, 40);
}

TEST(Analytic, SkippingAndTerminationChangeAtMostOneLevel) {
  Scene s = phantom_view("CT-AAA", 128);
  s.quality.classification = Classification::Post;  // PreIntegration.SkippingLeavesOutOnlyEmptySpace
  s.quality.termination_opacity = 1;
  s.quality.empty_space_skipping = false;
  auto r = make_renderer("cpu");
  FrameStats full, skip, term;
  const Image a = r->render(s, &full);
  s.quality.empty_space_skipping = true;
  const Image b = r->render(s, &skip);
  s.quality.termination_opacity = 1 - 1.0 / 255;
  const Image c = r->render(s, &term);
  EXPECT_LE(compare(b, a).max_abs_err, 1);
  EXPECT_LE(compare(c, a).max_abs_err, 1);
  EXPECT_LT(skip.samples, full.samples / 2) << "skipping removes most air samples";
  EXPECT_LT(term.samples, skip.samples);
}

// The GPU's kernels for unshaded composite frames (kCompositeUnshaded: shade() and the MIP/MinIP
// ray compiled out, 64 registers) trace the general kernels' rays bit for bit, in both
// classifications, through the phantom under CT-AAA (its thin feature) from an oblique view.
TEST(Analytic, TheUnshadedCompositeVariantTracesTheGeneralRays) {
  for (const Classification c : {Classification::Post, Classification::PreIntegrated}) {
    Scene s = phantom_view("CT-AAA", 16);
    s.quality.classification = c;
    ASSERT_FALSE(s.quality.shading);
    int w, h;
    internal_size(s, w, h);
    int seen = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const RayResult<float> a = trace<float>(s, x, y);
        const RayResult<float> b = c == Classification::Post ? trace<float, kPostOnly | kCompositeUnshaded>(s, x, y)
                                                             : trace<float, kPreOnly | kCompositeUnshaded>(s, x, y);
        ASSERT_EQ(a.alpha, b.alpha) << x << "," << y;
        ASSERT_EQ(a.color.x, b.color.x) << x << "," << y;
        ASSERT_EQ(a.color.y, b.color.y) << x << "," << y;
        ASSERT_EQ(a.color.z, b.color.z) << x << "," << y;
        ASSERT_EQ(a.samples, b.samples) << x << "," << y;
        seen += a.alpha > 0.05f;
      }
    EXPECT_GT(seen, w * h / 8) << "the view must see the phantom";
  }
}

TEST(Analytic, JitterIsDeterministicPerFrameAndUnbiased) {
  const VolumePtr v = make_phantom(48, 48, 48);
  Scene s;
  s.volume = v;
  s.transfer_function = make_preset("CT-Muscle", v->min_value(), v->max_value());
  s.width = s.height = 64;
  s.camera = orbit_camera(v->geometry(), 0, 0, 1.0);
  s.quality.step_voxels = 1.0;
  auto r = make_renderer("cpu");
  const Image plain = r->render(s);
  s.quality.jitter = true;
  const Image j1 = r->render(s);
  const Image j1b = r->render(s);
  s.frame_index = 1;
  const Image j2 = r->render(s);
  EXPECT_EQ(compare(j1, j1b).max_abs_err, 0);
  EXPECT_GT(compare(j1, j2).max_abs_err, 0);
  EXPECT_GT(compare(j1, plain).psnr_db, 30);
}

// Pre-integrated classification (docs/RENDERING.md, Classification table).

// 4 x 4 x 64 voxels of 1 mm whose value rises by `per_voxel` per voxel along z: trilinear
// interpolation keeps it exactly linear along a ray in z, the case pre-integration's model holds.
VolumePtr ramp_volume(double per_voxel) {
  VolumeGeometry g;
  g.dims = {4, 4, 64};
  g.spacing = {1, 1, 1};
  auto data = Volume::allocate(g, ScalarType::U16);
  auto* p = reinterpret_cast<std::uint16_t*>(data.get());
  for (std::int64_t z = 0; z < 64; ++z)
    for (std::int64_t i = 0; i < 16; ++i) p[z * 16 + i] = std::uint16_t(std::lround(per_voxel * double(z)));
  return Volume::create(g, ScalarType::U16, std::move(data), "ramp");
}

// Opacity 0 below 1000, rising linearly to `peak` at 1030 and falling back to 0 at 1060: a
// feature 0.6 voxel thick on the ramp of 100 per voxel, thinner than any usual step.
TransferFunction spike_tf(double peak, double unit = 1.0) {
  TransferFunction tf;
  tf.name = "spike";
  tf.opacity = {{1000, 0}, {1030, peak}, {1060, 0}};
  tf.color = {{0, {1, 1, 1}}, {7000, {1, 1, 1}}};
  tf.unit_distance_mm = unit;
  return tf;
}

// The ray's opacity through the spike on a ramp of g per mm, in closed form: the optical depth
// is (1/g) times the integral of -log(1 - alpha(v)) over v, each flank of width 30 giving
// 30 (A + (1 - A) log(1 - A)) / A for peak A.
double spike_alpha(double peak, double g, double unit = 1.0) {
  // (A + (1 - A) log(1 - A)) / A = A/2 + A^2/6 + A^3/12 + ...: the series where the closed form
  // cancels.
  const double A = peak;
  const double flank = 30 * (A < 1e-3 ? A / 2 + A * A / 6 + A * A * A / 12 : A < 1 ? (A + (1 - A) * std::log1p(-A)) / A : 1);
  return -std::expm1(-2 * flank / (g * unit));
}

Scene spike_ray(double step, Classification c, double peak = 0.6, double unit = 1.0) {
  Scene s = single_ray(ramp_volume(100), spike_tf(peak, unit), {1.5, 1.5, 31.5}, {0, 0, 1}, step);
  s.quality.classification = c;
  s.quality.lut_size = 65536;  // the table's own error (it is linear in extinction) out of the way
  return s;
}

TEST(PreIntegration, ALinearRampThroughAThinFeatureMatchesTheClosedForm) {
  const double want = spike_alpha(0.6, 100);  // about 0.0083: a feature a post sample can miss
  double worst_post = 0;
  for (const double step : {0.25, 0.5, 1.0, 2.0, 4.0, 16.0}) {
    SCOPED_TRACE(step);
    EXPECT_NEAR(trace<double>(spike_ray(step, Classification::PreIntegrated), 0, 0).alpha, want, 2e-3 * want);
    EXPECT_NEAR(trace<float>(spike_ray(step, Classification::PreIntegrated), 0, 0).alpha, want, 5e-3 * want);
    worst_post = std::max(worst_post, std::fabs(trace<double>(spike_ray(step, Classification::Post), 0, 0).alpha - want));
  }
  EXPECT_GT(worst_post, 0.3 * want) << "post classification misses or overweights the feature at coarse steps";
}

TEST(PreIntegration, NoNanOrInfinityAtExtremeOpacitiesUnitsAndSegments) {
  for (const double peak : {0.0, 1e-7, 1 - 1e-7, 1.0})
    for (const double unit : {1e-6, 1e-3, 1.0, 1e3, 1e6})
      for (const double step : {1e-3, 0.5, 16.0}) {
        SCOPED_TRACE(testing::Message() << "peak " << peak << " unit " << unit << " step " << step);
        const Scene s = spike_ray(step, Classification::PreIntegrated, peak, unit);
        const RayResult<float> f = trace<float>(s, 0, 0);
        const RayResult<double> d = trace<double>(s, 0, 0);
        for (const double x : {double(f.alpha), double(f.color.x), d.alpha, d.color.x}) {
          EXPECT_TRUE(std::isfinite(x));
          EXPECT_GE(x, 0);
          EXPECT_LE(x, 1 + 1e-6);
        }
        if (peak == 0) EXPECT_EQ(f.alpha, 0.f);
        // Opacity 1 at one point is an integrable singularity of the extinction (the closed form
        // holds), but a table entry that lands on it is capped at 1e20 per mm: only bounds then.
        if (peak < 1) {
          const double want = spike_alpha(peak, 100, unit);
          EXPECT_NEAR(d.alpha, want, std::max(1e-2 * want, 1e-6));
          EXPECT_NEAR(f.alpha, want, std::max(1e-2 * want, 1e-5));
        }
      }
  // Segments of zero length: a ray lying in the box's face, and a near clip at the far face.
  Scene face = single_ray(ramp_volume(100), spike_tf(0.6), {-0.5, 1.5, 31.5}, {0, 0, 1}, 0.5);
  face.quality.classification = Classification::PreIntegrated;
  EXPECT_TRUE(std::isfinite(trace<float>(face, 0, 0).alpha));
  Scene clipped = spike_ray(0.5, Classification::PreIntegrated);
  clipped.camera.near_clip = 1e6;
  EXPECT_EQ(trace<float>(clipped, 0, 0).alpha, 0.f);
}

TEST(PreIntegration, AgreesWithPostWhereTheTransferFunctionIsSmooth) {
  Scene s = phantom_view("CT-Bone", 96);  // no thin features
  auto r = make_renderer("cpu");
  s.quality.classification = Classification::Post;
  const Image post = r->render(s);
  s.quality.classification = Classification::PreIntegrated;
  const Image pre = r->render(s);
  EXPECT_GT(compare(pre, post).psnr_db, 45);
}

TEST(PreIntegration, RemovesMostOfTheErrorOfAThinFeature) {
  Scene s = phantom_view("CT-AAA", 96);
  auto r = make_renderer("cpu");
  for (const char* q : {"standard", "high"}) {
    SCOPED_TRACE(q);
    s.quality = quality_preset(q);
    const ImageF ref = render_reference(s);  // with the quality's shading
    s.quality.classification = Classification::Post;
    const double post = compare(r->render(s), ref).psnr_db;
    s.quality.classification = Classification::PreIntegrated;
    const double pre = compare(r->render(s), ref).psnr_db;
    EXPECT_GT(pre, post + 4) << "post " << post << " dB, pre-integrated " << pre << " dB";
  }
}

TEST(PreIntegration, SkippingLeavesOutOnlyEmptySpace) {
  Scene s = phantom_view("CT-AAA", 96);
  s.quality.classification = Classification::PreIntegrated;
  s.quality.termination_opacity = 1;
  auto r = make_renderer("cpu");
  const ImageF ref = render_reference(s);
  for (const double step : {0.3, 1.0, 3.0, 8.0}) {
    SCOPED_TRACE(step);
    s.quality.step_voxels = step;
    s.quality.empty_space_skipping = false;
    FrameStats full, skip;
    const Image a = r->render(s, &full);
    s.quality.empty_space_skipping = true;
    const Image b = r->render(s, &skip);
    EXPECT_LT(skip.samples, full.samples * 3 / 4);
    // What a skip leaves out is empty; where the ray leaves an empty brick mid-segment the rest
    // of that segment is integrated on its own. Up to steps of a fifth of a brick that changes no
    // pixel by more than rounding; over longer segments (8 voxels: half a brick) it is a finer
    // model of the field than the unsplit segment, not the same one (an opaque segment's front
    // colour moves): there the image must be as close to the reference as the unskipped one.
    if (step <= 3) {
      EXPECT_LE(compare(b, a).max_abs_err, 1);
    } else {
      EXPECT_GE(compare(b, ref).psnr_db, compare(a, ref).psnr_db - 0.1);
    }
  }
}

// The tables' empty values only spare lookups: every ray the same bit for bit with and without
// them, post and pre-integrated, on a table with zero ends (CT-AAA over the phantom: nothing
// below its contrast, so the phantom's air and soft tissue take the shortcut).
TEST(Classification, EmptyValuesChangeNoRay) {
  Scene s = phantom_view("CT-AAA", 24);
  {
    int w, h;
    internal_size(s, w, h);
    FrameParams<float> fp = make_frame_params<float>(s, w, h);
    const Lut<float> lut = bake_scene_tables<float>(s);
    set_tables(fp, lut, lut.entries.data());
    ASSERT_GT(fp.empty_below, float(s.volume->min_value()));  // the shortcut is taken
    EXPECT_GT(lut.zero_to, 0);
    EXPECT_GT(lut.entries[std::size_t(lut.zero_to) + 1].sigma, 0.f);  // the end is the last zero entry
    EXPECT_EQ(lut.entries[std::size_t(lut.zero_to)].sigma, 0.f);
    // Several tables: zero only where every table is.
    const TransferFunction bone = make_preset("CT-Bone", s.volume->min_value(), s.volume->max_value());
    const Lut<float> one = bake_lut<float>(bone, s.volume->min_value(), s.volume->max_value(), lut.size);
    const Lut<float> both = bake_tables<float>({&s.transfer_function, &bone}, s.volume->min_value(), s.volume->max_value(), lut.size);
    EXPECT_EQ(both.zero_to, std::min(lut.zero_to, one.zero_to));
    EXPECT_EQ(both.zero_from, std::max(lut.zero_from, one.zero_from));
    EXPECT_NE(lut.zero_to, one.zero_to);  // the two differ: the merge is tested
  }
  for (const Classification c : {Classification::Post, Classification::PreIntegrated}) {
    SCOPED_TRACE(classification_name(c));
    s.quality.classification = c;
    int w, h;
    internal_size(s, w, h);
    int lit = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const RayResult<float> a = trace<float>(s, x, y), b = trace<float>(s, x, y, false);
        ASSERT_EQ(a.color.x, b.color.x) << x << "," << y;
        ASSERT_EQ(a.color.y, b.color.y) << x << "," << y;
        ASSERT_EQ(a.color.z, b.color.z) << x << "," << y;
        ASSERT_EQ(a.alpha, b.alpha) << x << "," << y;
        lit += a.alpha > 0.01f;
      }
    EXPECT_GT(lit, w * h / 10);  // the view shows the body, not only air
  }
}

TEST(PreIntegration, AutoChoosesItForThinFeaturesOnly) {
  const VolumePtr v = make_phantom(32, 32, 32);
  Scene s;
  s.volume = v;
  s.quality = quality_preset("standard");
  EXPECT_EQ(s.quality.classification, Classification::Auto);
  for (const char* name : {"CT-AAA", "CT-Soft-Tissue", "CT-Lung", "MR-Angio"}) {
    s.transfer_function = make_preset(name, v->min_value(), v->max_value());
    EXPECT_TRUE(uses_preintegration(s)) << name;
  }
  for (const char* name : {"CT-Bone", "CT-Muscle", "MIP"}) {
    s.transfer_function = make_preset(name, v->min_value(), v->max_value());
    EXPECT_FALSE(uses_preintegration(s)) << name;
  }
  s.transfer_function = make_preset("CT-AAA", v->min_value(), v->max_value());
  s.quality.classification = Classification::Post;
  EXPECT_FALSE(uses_preintegration(s));
  EXPECT_EQ(quality_preset("reference").classification, Classification::Post) << "the ground truth assumes nothing";
}

TEST(PreIntegration, TheTableIsBuiltOncePerTransferFunctionNotPerCameraOrStep) {
  Scene s = phantom_view("CT-AAA", 16);
  auto r = make_renderer("cpu");
  r->render(s);
  const auto builds = r->counters().lut_builds;
  s.camera = orbit_camera(s.volume->geometry(), 40, 10, 1.0);
  s.quality.step_voxels = 0.8;  // the integral tables do not depend on the step
  r->render(s);
  EXPECT_EQ(r->counters().lut_builds, builds);
  s.transfer_function.window = WindowLevel{400, 100};
  r->render(s);
  EXPECT_EQ(r->counters().lut_builds, builds + 1);
}

}  // namespace
}  // namespace cutaway
