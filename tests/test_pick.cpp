// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// Picking a part under the pointer, against renders of each part alone.

#include <gtest/gtest.h>

#include "kernels/core/error.hpp"
#include "kernels/render/pick.hpp"
#include "kernels/render/renderer.hpp"
#include "tests/parts_scenes.hpp"

namespace cutaway {
namespace {

int brightness(const Image& img, int x, int y) {
  const std::uint8_t* p = img.pixel(x, y);
  return std::max({int(p[0]), int(p[1]), int(p[2])});
}

// Pixels that only one part covers (rendered alone it is bright there, every other part alone is
// black) pick that part; pixels no part covers pick none.
TEST(Pick, AgreesWithRendersOfEachPartAlone) {
  Scene s = test::plane_cut_phantom_scene(48);
  s.context_opacity = 0;
  s.parts[1].visible = true;
  auto r = make_renderer("cpu");
  std::vector<Image> alone;
  for (std::size_t k = 0; k < s.parts.size(); ++k) {
    Scene one = s;
    for (std::size_t i = 0; i < one.parts.size(); ++i) one.parts[i].visible = i == k;
    alone.push_back(r->render(one));
  }
  int sole = 0, sole_right = 0, empty = 0, empty_right = 0;
  for (int y = 0; y < s.height; ++y)
    for (int x = 0; x < s.width; ++x) {
      int covering = -1, count = 0, dark = 0;
      for (std::size_t k = 0; k < alone.size(); ++k) {
        const int b = brightness(alone[k], x, y);
        if (b > 60) covering = int(k), ++count;
        if (b < 2) ++dark;
      }
      const int got = pick_part(s, (x + 0.5) / s.width, (y + 0.5) / s.height).part;
      if (count == 1 && dark == int(alone.size()) - 1) {
        ++sole;
        sole_right += got == covering;
      } else if (dark == int(alone.size())) {
        ++empty;
        empty_right += got == -1;
      }
    }
  ASSERT_GT(sole, 200);
  ASSERT_GT(empty, 200);
  EXPECT_GE(sole_right, sole * 97 / 100) << sole_right << " of " << sole;
  EXPECT_GE(empty_right, empty * 97 / 100) << empty_right << " of " << empty;
  // A hidden part is never picked: hide the one at the centre pixel and pick again.
  const int centre = pick_part(s, 0.5, 0.5).part;
  if (centre >= 0) {
    s.parts[std::size_t(centre)].visible = false;
    EXPECT_NE(pick_part(s, 0.5, 0.5).part, centre);
  }
}

TEST(Pick, NoPartsOrPointsOutsideTheView) {
  Scene s = test::phantom_parts_scene(32, 32, "CT-AAA");
  EXPECT_EQ(pick_part(s, 0.5, 0.5).part, -1);  // no parts: the whole volume is not a part
  EXPECT_THROW(pick_part(s, -0.1, 0.5), InvalidArgument);
  EXPECT_THROW(pick_part(s, 0.5, 1.5), InvalidArgument);
  EXPECT_THROW(pick_part(s, std::nan(""), 0.5), InvalidArgument);
}

}  // namespace
}  // namespace cutaway
