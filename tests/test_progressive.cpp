// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// Progressive stills (issue 22): the passes' grid shifts, the exact running mean, and the
// convergence of the averaged passes toward the reference on a thin CT transfer function.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "kernels/core/camera.hpp"
#include "kernels/core/transfer_function.hpp"
#include "kernels/io/volume_io.hpp"
#include "kernels/render/progressive.hpp"
#include "kernels/render/renderer.hpp"

namespace cutaway {
namespace {

TEST(Progressive, PassShiftsAreTheVanDerCorputSequence) {
  const double want[] = {0, 0.5, 0.25, 0.75, 0.125, 0.625, 0.375, 0.875, 0.0625};
  for (std::uint32_t k = 0; k < 9; ++k) EXPECT_EQ(pass_phase(k), want[k]) << k;
  // The first n shifts leave no gap wider than 2/n; the first 2^m are the grid i / 2^m.
  for (int n = 1; n <= 64; ++n) {
    std::set<double> s;
    for (int k = 0; k < n; ++k) {
      const double p = pass_phase(std::uint32_t(k));
      ASSERT_TRUE(p >= 0 && p < 1);
      s.insert(p);
    }
    double gap = 1 - *s.rbegin() + *s.begin(), prev = *s.begin();
    for (double p : s) gap = std::max(gap, p - prev), prev = p;
    EXPECT_LE(gap, 2.0 / n) << n << " passes";
    if ((n & (n - 1)) == 0) EXPECT_DOUBLE_EQ(gap, 1.0 / n) << n << " passes: a regular grid";
  }
}

Image filled(int w, int h, std::uint8_t v) {
  Image i(w, h);
  for (std::size_t k = 0; k < i.rgba.size(); ++k) i.rgba[k] = (k % 4 == 3) ? 255 : v;
  return i;
}

TEST(Progressive, TheMeansSentArePowersOfTwoAndTheLast) {
  // From the still (1 pass) to 8: 2, 4, 8; to 6: 2, 4, 6; to 1: nothing after the still.
  std::vector<int> sent;
  for (int done = 1; done < 8; done = next_sent_passes(done, 8)) sent.push_back(next_sent_passes(done, 8));
  EXPECT_EQ(sent, (std::vector<int>{2, 4, 8}));
  sent.clear();
  for (int done = 1; done < 6; done = next_sent_passes(done, 6)) sent.push_back(next_sent_passes(done, 6));
  EXPECT_EQ(sent, (std::vector<int>{2, 4, 6}));
  EXPECT_EQ(next_sent_passes(1, 1), 1);
  EXPECT_EQ(next_sent_passes(32, 64), 64);
  for (const auto& [n, p] : std::vector<std::pair<int, int>>{{1, 1}, {2, 2}, {3, 2}, {7, 4}, {8, 8}, {63, 32}, {64, 64}})
    EXPECT_EQ(whole_grid_passes(n), p) << n;
}

TEST(Progressive, TheMeanIsExactAndConvergenceIsNoLevelChanged) {
  StillAccumulator a;
  a.start(filled(3, 2, 10));
  Image m;
  EXPECT_TRUE(a.add(filled(3, 2, 11), m));  // 10.5 rounds to 11
  EXPECT_EQ(m.rgba[0], 11);
  EXPECT_EQ(m.rgba[3], 255);
  EXPECT_FALSE(a.add(filled(3, 2, 11), m)) << "(10 + 11 + 11) / 3 = 10.67: still 11";
  EXPECT_TRUE(a.add(filled(3, 2, 0), m));  // 32 / 4 = 8
  EXPECT_EQ(m.rgba[1], 8);
  EXPECT_EQ(a.passes(), 4);
  // 64 passes of 255 sum without overflow; a 65th is refused.
  a.start(filled(1, 1, 255));
  for (int k = 2; k <= 64; ++k) EXPECT_FALSE(a.add(filled(1, 1, 255), m));
  EXPECT_EQ(m.rgba[0], 255);
  EXPECT_THROW(a.add(filled(1, 1, 255), m), InvalidArgument);
  a.start(filled(2, 2, 1));
  EXPECT_THROW(a.add(filled(3, 2, 1), m), InvalidArgument);
}

// CT-AAA on the phantom at the standard step: the thin rise (0 to 0.69 over 23 HU) between
// samples draws rings. Averaging the shifted passes takes them toward the reference: the error
// falls at 2, 4 and 8 passes, measured against the reference (1/16 voxel, double precision).
TEST(Progressive, AveragedPassesConvergeTowardTheReference) {
  const VolumePtr v = make_phantom(96, 96, 96);
  Scene s;
  s.volume = v;
  s.transfer_function = make_preset("CT-AAA", v->min_value(), v->max_value());
  s.width = s.height = 128;
  s.camera = orbit_camera(v->geometry(), 30, 10, 1.0);
  s.quality = quality_preset("standard");
  for (const Classification c : {Classification::Post, Classification::PreIntegrated}) {
    s.quality.classification = c;
    const ImageF ref = render_reference(s);
    auto cpu = make_renderer("cpu");
    StillAccumulator acc;
    Image mean = cpu->render(s);
    acc.start(mean);
    double last = compare(mean, ref).psnr_db;
    const double first = last;
    std::printf("%s: 1 pass %.2f dB\n", classification_name(c), first);
    for (std::uint32_t k = 1; k < 8; ++k) {
      Scene p = s;
      p.pass = k;
      acc.add(cpu->render(p), mean);
      if (k == 1 || k == 3 || k == 7) {
        const double psnr = compare(mean, ref).psnr_db;
        std::printf("%s: %u passes %.2f dB\n", classification_name(c), k + 1, psnr);
        EXPECT_GT(psnr, last) << classification_name(c) << ", " << k + 1 << " passes";
        last = psnr;
      }
    }
    EXPECT_GT(last, first + 4.0) << classification_name(c) << ": 8 passes against 1";
  }
}

}  // namespace
}  // namespace cutaway
