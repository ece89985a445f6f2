// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// CUDA backend against the CPU backend and the reference. Skips, saying why, where no GPU is.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <thread>
#include <tuple>

#include "kernels/core/error.hpp"
#include "kernels/io/volume_io.hpp"
#include "kernels/render/renderer.hpp"
#include "server/encode/encode.hpp"
#include "tests/parts_scenes.hpp"
#include "tests/test_util.hpp"

#if defined(CUTAWAY_HAVE_CUDA)
#include "kernels/cuda/cuda_renderer.hpp"
#endif

namespace cutaway {
namespace {

#define REQUIRE_GPU()                                                  \
  do {                                                                 \
    std::string why;                                                   \
    if (!cuda_available(&why)) GTEST_SKIP() << "GPU test skipped: " << why; \
  } while (0)

// The device JPEG encoder, or why there is none.
std::string jpeg_encoder() {
#if defined(CUTAWAY_HAVE_CUDA)
  return cuda_jpeg_encoder();
#else
  return "none: built without CUDA";
#endif
}

VolumePtr volume_for(const std::string& name) {
  static std::map<std::string, VolumePtr> cache;
  auto& v = cache[name];
  if (!v) v = open_volume(name);
  return v;
}

using Params = std::tuple<std::string, std::string, std::string, double>;  // volume, preset, quality, azimuth

class CudaAgreesWithCpu : public ::testing::TestWithParam<Params> {};

TEST_P(CudaAgreesWithCpu, WithinTolerance) {
  REQUIRE_GPU();
  const auto& [vol, preset, quality, az] = GetParam();
  if (vol[0] == '/') CUTAWAY_REQUIRE_FILE(vol, "mricron-data");
  Scene s;
  s.volume = volume_for(vol);
  s.transfer_function = make_preset(preset, s.volume->min_value(), s.volume->max_value());
  s.quality = quality_preset(quality);
  s.width = s.height = 192;
  s.camera = orbit_camera(s.volume->geometry(), az, 15, 1.0);
  auto cpu = make_renderer("cpu");
  auto gpu = make_renderer("cuda");
  FrameStats cs, gs;
  const Image a = cpu->render(s, &cs);
  const Image b = gpu->render(s, &gs);
  const ImageError e = compare(b, a);
  // Hardware trilinear filtering uses 8-bit fixed-point weights; software filtering matches the
  // CPU to float rounding. Tolerances: 35 dB / 40 dB PSNR.
  const double want = s.quality.interpolation == Interpolation::Software ? 40 : 35;
  EXPECT_GT(e.psnr_db, want) << "max abs " << e.max_abs_err;
  EXPECT_NEAR(double(gs.samples), double(cs.samples), 0.05 * double(cs.samples) + 1000);
}

INSTANTIATE_TEST_SUITE_P(
    Grid, CudaAgreesWithCpu,
    ::testing::Combine(::testing::Values(std::string("phantom:96"), std::string("/usr/share/mricron/templates/ch2.nii.gz")),
                       ::testing::Values(std::string("CT-AAA"), std::string("MR-Default"), std::string("MIP")),
                       ::testing::Values(std::string("interactive"), std::string("standard"), std::string("high")),
                       ::testing::Values(0.0, 135.0, 260.0)));

// Pre-integrated classification on both backends, with software interpolation (the hardware
// filter's 9-bit weights aside): within one 8-bit level, all but a few pixels.
TEST(Cuda, PreIntegrationAgreesWithTheCpuWithinOneLevel) {
  REQUIRE_GPU();
  for (const char* preset : {"CT-AAA", "CT-Soft-Tissue"}) {
    SCOPED_TRACE(preset);
    Scene s;
    s.volume = volume_for("phantom:96");
    s.transfer_function = make_preset(preset, s.volume->min_value(), s.volume->max_value());
    s.quality = quality_preset("standard");
    s.quality.classification = Classification::PreIntegrated;
    s.quality.interpolation = Interpolation::Software;
    s.width = s.height = 160;
    s.camera = orbit_camera(s.volume->geometry(), 35, 15, 1.0);
    const Image a = make_renderer("cpu")->render(s);
    const Image b = make_renderer("cuda")->render(s);
    std::size_t off = 0, n = 0;
    for (int y = 0; y < a.height; ++y)
      for (int x = 0; x < a.width; ++x)
        for (int c = 0; c < 3; ++c, ++n) off += std::abs(int(a.pixel(x, y)[c]) - int(b.pixel(x, y)[c])) > 1;
    EXPECT_LE(double(off), 1e-3 * double(n)) << "channels more than one level apart";
    EXPECT_GT(compare(b, a).psnr_db, 45);
  }
}

TEST(Cuda, ReferenceOnTheGpuMatchesTheCpuReference) {
  REQUIRE_GPU();
  Scene s;
  s.volume = volume_for("phantom:64");
  s.transfer_function = make_preset("CT-Muscle", s.volume->min_value(), s.volume->max_value());
  s.width = s.height = 64;
  s.camera = orbit_camera(s.volume->geometry(), 40, 20, 1.0);
  for (bool shading : {false, true}) {
    s.quality.shading = shading;
    const ImageF cpu = render_reference(s, false);
    auto gpu = make_renderer("cuda-reference");
    EXPECT_GT(compare(gpu->render(s), cpu).psnr_db, 50) << "shading " << shading;
  }
}

// A far eye (RENDERING.md): a view from 1e8 mm is the near view's. Orthographic: the same rays.
// Perspective: a cone narrowed to frame the focal plane as the orthographic view does, which from
// that far is parallel to 1e-6, so it matches the near orthographic image. A MIP from 1e8 mm
// once never ended.
void expect_far_eyes_render_the_near_image(const std::string& backend) {
  Scene s;
  s.volume = volume_for("phantom:64");
  s.width = s.height = 48;
  auto r = make_renderer(backend);
  for (const char* preset : {"CT-Bone", "MIP"}) {
    s.transfer_function = make_preset(preset, s.volume->min_value(), s.volume->max_value());
    s.camera = orbit_camera(s.volume->geometry(), 30, 10, 1.0, Projection::Orthographic);
    const Image near = r->render(s);
    const Vec3d f = normalize(s.camera.focal_point - s.camera.position);
    s.camera.position = s.camera.focal_point - f * 1e8;
    const ImageError ortho = compare(r->render(s), near);
    EXPECT_GT(ortho.psnr_db, 60) << backend << " " << preset << " orthographic, max abs " << ortho.max_abs_err;
    s.camera.projection = Projection::Perspective;
    s.camera.fov_y_deg = 2 * std::atan(s.camera.parallel_scale / 1e8) * 180 / 3.14159265358979323846;
    const ImageError persp = compare(r->render(s), near);
    EXPECT_GT(persp.psnr_db, 40) << backend << " " << preset << " perspective, max abs " << persp.max_abs_err;
  }
}

TEST(FarEye, CpuRendersTheNearImage) { expect_far_eyes_render_the_near_image("cpu"); }

TEST(Cuda, FarEyesRenderTheNearImage) {
  REQUIRE_GPU();
  expect_far_eyes_render_the_near_image("cuda");
}

#if defined(CUTAWAY_HAVE_CUDA)
// A small scene of volume v under `preset`, size x size, orbited to (az, el).
Scene small_scene(const VolumePtr& v, const char* preset, int size, double az, double el) {
  Scene s;
  s.volume = v;
  s.transfer_function = make_preset(preset, v->min_value(), v->max_value());
  s.width = s.height = size;
  s.camera = orbit_camera(v->geometry(), az, el, 1.0);
  return s;
}

TEST(Cuda, OneDeviceCopyPerVolumeHoweverManyRenderers) {
  REQUIRE_GPU();
  const VolumePtr v = make_phantom(40, 40, 40);
  Scene s = small_scene(v, "CT-Bone", 32, 0, 0);
  const std::uint64_t before = cuda_volume_uploads();
  auto a = make_renderer("cuda");
  auto b = make_renderer("cuda");
  auto c = make_renderer("cuda-reference");
  a->render(s);
  b->render(s);
  c->render(s);
  s.transfer_function = make_preset("CT-AAA", v->min_value(), v->max_value());
  a->render(s);
  EXPECT_EQ(cuda_volume_uploads() - before, 1u);
  EXPECT_EQ(a->counters().lut_builds, 2u);
  for (double az : {10.0, 20.0}) {
    s.camera = orbit_camera(v->geometry(), az, 0, 1.0);
    a->render(s);
  }
  EXPECT_EQ(a->counters().lut_builds, 2u);
  EXPECT_EQ(a->counters().occupancy_builds, 2u);
}

// The device holds one arithmetic's tables at a time; the host keeps both (FrameTables per
// arithmetic). Float and double frames in turn on one renderer bake each table once, and every
// frame draws with its own arithmetic's tables: the float frames are byte for byte the first.
TEST(Cuda, FloatAndDoubleFramesInTurnKeepTheirOwnTables) {
  REQUIRE_GPU();
  const Scene f = small_scene(make_phantom(40, 40, 40), "CT-AAA", 48, 30, 10);
  Scene d = f;
  d.quality.double_precision = true;
  d.quality.interpolation = Interpolation::Software;
  auto r = make_renderer("cuda");
  const Image first = r->render(f);
  const Image dbl = r->render(d);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(r->render(f).rgba, first.rgba) << "round " << i;
    EXPECT_EQ(r->render(d).rgba, dbl.rgba) << "round " << i;
  }
  EXPECT_EQ(r->counters().lut_builds, 2u);        // one per arithmetic
  EXPECT_EQ(r->counters().occupancy_builds, 1u);  // float's only
  EXPECT_GT(compare(first, dbl).psnr_db, 35) << "the two arithmetics draw the same scene (hardware against software filtering)";
}
#endif

// Parts on the GPU: the same scenes as the CPU tests and golden images.
TEST(CudaParts, AgreeWithTheCpu) {
  REQUIRE_GPU();
  std::vector<std::pair<std::string, Scene>> scenes;
  scenes.push_back({"plane-cut phantom", test::plane_cut_phantom_scene(160)});
  Scene slabs = test::phantom_parts_scene(96, 160, "CT-Muscle");
  CutSpec cut;
  cut.slab_axis = 2, cut.slabs = 32;
  ExplodeSpec ex;
  ex.k.progress = 0.7;
  slabs.parts = explode_parts(*slabs.volume, nullptr, cut, ex, slabs.camera.position).parts;
  scenes.push_back({"32 slabs", slabs});
  if (test::file_exists(std::string(test::kMricron) + "aal.nii.gz")) {
    scenes.push_back({"AAL exploded", test::aal_scene(160, 1.0, 0.1)});
    scenes.push_back({"AAL at rest", test::aal_scene(160, 0.0, 1.0)});
    scenes.push_back({"AAL half", test::aal_scene(160, 0.3, 0.0)});
    Scene colored = test::aal_scene(160, 1.0, 0.1);  // every region its own colour
    for (std::size_t i = 0; i < colored.parts.size(); ++i)
      colored.parts[i].color = Vec3d{double(i % 5) / 4, double(i % 7) / 6, double(i % 3) / 2};
    scenes.push_back({"AAL exploded, part colours", colored});
  } else if (std::getenv("CUTAWAY_REQUIRE_DATA")) {
    FAIL() << "mricron-data missing";
  }
  auto cpu = make_renderer("cpu");
  auto gpu = make_renderer("cuda");
  for (auto& [name, s] : scenes) {
    FrameStats cs, gs;
    const Image a = cpu->render(s, &cs);
    const Image b = gpu->render(s, &gs);
    const ImageError e = compare(b, a);
    EXPECT_GT(e.psnr_db, 35) << name << ": max abs " << e.max_abs_err;
    EXPECT_NEAR(double(gs.samples), double(cs.samples), 0.05 * double(cs.samples) + 1000) << name;
  }
}

TEST(CudaParts, GoldenImages) {
  REQUIRE_GPU();
  auto gpu = make_renderer("cuda");
  auto check = [&](const Scene& s, const std::string& name) {
    const Image want = read_png_file(std::string(CUTAWAY_SOURCE_DIR) + "/tests/golden/" + name);
    const ImageError e = compare(gpu->render(s), want);
    EXPECT_GT(e.psnr_db, 35) << name;
  };
  check(test::plane_cut_phantom_scene(128), "phantom96_planes_exploded_128.png");
  if (test::file_exists(std::string(test::kMricron) + "aal.nii.gz"))
    check(test::aal_scene(160, 1.0, 0.1), "aal_ch2_exploded_160.png");
}

TEST(CudaParts, MovingPartsUploadsOnlyThePartTables) {
  REQUIRE_GPU();
  auto r = make_renderer("cuda");
  test::render_exploding_slabs(*r, 0, 6, 2);  // the second render of each layout uploads nothing
  EXPECT_EQ(r->counters().lut_builds, 1u);
  EXPECT_EQ(r->counters().parts_uploads, 3u);
}

TEST(Cuda, InvalidScenesAreRejectedBeforeTheDevice) {
  REQUIRE_GPU();
  auto r = make_renderer("cuda");
  Scene s;
  s.volume = volume_for("phantom:64");
  s.transfer_function = make_preset("CT-Bone", 0, 1);
  s.quality.step_voxels = -1;
  EXPECT_THROW(r->render(s), InvalidArgument);
}

// Frames encoded on the device (nvJPEG) decode to the image render() returns, at full and at a
// reduced internal resolution (upscaled on the device), as closely as libjpeg-turbo's do.
TEST(CudaJpeg, DeviceEncodedFramesDecodeToTheRenderedImage) {
  REQUIRE_GPU();
  auto r = make_renderer("cuda");
  Scene s;
  s.volume = volume_for("phantom:96");
  s.transfer_function = make_preset("CT-Bone", s.volume->min_value(), s.volume->max_value());
  s.width = 320;
  s.height = 200;
  s.camera = orbit_camera(s.volume->geometry(), 30, 20, double(s.width) / s.height);
  std::vector<std::uint8_t> jpeg;
  if (!r->render_jpeg(s, 90, &jpeg)) {
    if (std::getenv("CUTAWAY_REQUIRE_NVJPEG"))
      FAIL() << "CUTAWAY_REQUIRE_NVJPEG is set, but render_jpeg is unavailable: " << jpeg_encoder();
    GTEST_SKIP() << "GPU JPEG test skipped: " << jpeg_encoder();
  }
  std::printf("device JPEG encoder: %s\n", jpeg_encoder().c_str());
  for (const char* quality : {"standard", "interactive"}) {
    s.quality = quality_preset(quality);
    FrameStats st;
    ASSERT_TRUE(r->render_jpeg(s, 90, &jpeg, &st));
    const Image gpu = decode_jpeg(jpeg);
    ASSERT_EQ(gpu.width, s.width);
    ASSERT_EQ(gpu.height, s.height);
    EXPECT_GT(st.encode_ms, 0) << quality;
    EXPECT_GT(st.samples, 0u) << quality;
    const Image rendered = r->render(s);
    const Image cpu = decode_jpeg(encode_jpeg(rendered, 90));
    const double gpu_db = compare(gpu, rendered).psnr_db, cpu_db = compare(cpu, rendered).psnr_db;
    // JPEG at quality 90 of a rendering: above 35 dB, and within 2 dB of libjpeg-turbo's.
    EXPECT_GT(gpu_db, 35) << quality;
    EXPECT_GT(gpu_db, cpu_db - 2) << quality << ": libjpeg-turbo " << cpu_db << " dB";
  }
  EXPECT_THROW(r->render_jpeg(s, 0, &jpeg), InvalidArgument);
}

// Renderers on several threads at once (as the server's render threads) share one nvJPEG library:
// every frame still decodes to its own renderer's image.
TEST(CudaJpeg, RenderersOnSeveralThreadsEncodeTheirOwnFrames) {
  REQUIRE_GPU();
  {
    auto probe = make_renderer("cuda");
    std::vector<std::uint8_t> jpeg;
    Scene s;
    s.volume = volume_for("phantom:32");
    s.transfer_function = make_preset("CT-Bone", s.volume->min_value(), s.volume->max_value());
    s.width = s.height = 16;
    if (!probe->render_jpeg(s, 90, &jpeg)) GTEST_SKIP() << "GPU JPEG test skipped: " << jpeg_encoder();
  }
  const VolumePtr v = volume_for("phantom:96");
  std::vector<double> worst(4, 1e9);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&, t] {
      auto r = make_renderer("cuda");
      Scene s;
      s.volume = v;
      s.transfer_function = make_preset("CT-Bone", v->min_value(), v->max_value());
      s.width = 256;
      s.height = 192;
      std::vector<std::uint8_t> jpeg;
      for (int k = 0; k < 8; ++k) {
        s.camera = orbit_camera(v->geometry(), 40.0 * t + 5.0 * k, 15, double(s.width) / s.height);
        if (!r->render_jpeg(s, 90, &jpeg)) return;
        const Image gpu = decode_jpeg(jpeg);
        worst[std::size_t(t)] = std::min(worst[std::size_t(t)], compare(gpu, r->render(s)).psnr_db);
      }
    });
  for (auto& th : threads) th.join();
  for (int t = 0; t < 4; ++t) EXPECT_GT(worst[std::size_t(t)], 35) << "thread " << t;
}

}  // namespace
}  // namespace cutaway
